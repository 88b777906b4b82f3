"""Ride analysis toolkit: road, comfort, modes --plot, frf, compare and report commands.

Every command runs in a real subprocess of ``python -m flexride_ros.cli`` on small sizes and
writes its files.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


STUDIES_MODULE = "flexride_ros.cli"


def run(module, *args, check=True):
    res = subprocess.run(
        [sys.executable, "-m", module, *map(str, args)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    return res


def flexride(*args, check=True):
    return run(STUDIES_MODULE, *args, check=check)


def read_csv(path):
    from flexride_ros.solver.roadio import read_table

    return read_table(path)


# ---------------------------------------------------------------------------- road


def test_road_profile_is_written_and_reproducible(tmp_path):
    out = tmp_path / "road.csv"
    flexride(
        "road", "--class", "C", "--length", "200", "--dx", "0.05", "--seed", "1", "--out", out
    )
    cols = read_csv(out)
    assert list(cols) == ["x", "z"]
    assert len(cols["x"]) == 4000
    np.testing.assert_allclose(np.diff(cols["x"]), 0.05, rtol=1e-9)
    from flexride_ros.studies.toolkit import road_columns

    again = road_columns("C", 200.0, 0.05, 1)
    np.testing.assert_array_equal(cols["z"], again["z"])  # %.17g round-trips exactly
    other = road_columns("C", 200.0, 0.05, 2)
    assert not np.allclose(other["z"], again["z"])
    # class C: rms of the band 0.01-10 cycles/m is of order 1 cm
    assert 2e-3 < np.std(cols["z"]) < 5e-2


def test_road_time_domain_rear_is_delayed_front_and_simulate_reads_it(tmp_path):
    from flexride_ros.config import load_preset
    from flexride_ros.solver.model import build_model

    out = tmp_path / "road_t.csv"
    V, rate = 10.0, 1000.0
    flexride(
        "road",
        "--class",
        "D",
        "--length",
        "200",
        "--dx",
        "0.05",
        "--seed",
        "3",
        "--speed",
        V,
        "--rate",
        rate,
        "--duration",
        "3",
        "--preset",
        "paper",
        "--out",
        out,
    )
    cols = read_csv(out)
    assert list(cols) == ["time", "front", "rear"]
    t, front, rear = cols["time"], cols["front"], cols["rear"]
    np.testing.assert_allclose(np.diff(t), 1 / rate, rtol=1e-9)
    assert t[-1] == pytest.approx(3.0)
    L = build_model(load_preset("paper")).wheelbase
    tau = L / V
    late = t >= tau
    expected = np.interp(t[late] - tau, t, front)
    # linear interpolation of the sampled front (1 cm per sample, road knots every 5 cm)
    assert np.max(np.abs(rear[late] - expected)) < 2e-3 * np.max(np.abs(front))
    assert np.corrcoef(rear[late], expected)[0, 1] > 0.99999
    # the same road, on a grid that puts every sample on a road knot, is exact
    from flexride_ros.studies.toolkit import road_columns

    c = road_columns("D", 200.0, 0.05, 3, speed=V, rate=V / 0.05, wheelbase=L, duration=3.0)
    k = int(round(tau * V / 0.05))
    np.testing.assert_allclose(c["rear"][k:], c["front"][:-k], atol=1e-15)
    # flexride simulate accepts the file
    res_path = tmp_path / "res.csv"
    run("flexride_ros.cli", "simulate", "--road", out, "--rate", "1000", "--out", res_path)
    res = read_csv(res_path)
    np.testing.assert_allclose(res["road_front"], front, atol=1e-12)
    np.testing.assert_allclose(res["road_rear"], rear, atol=1e-12)
    assert np.all(np.isfinite(res["bounce"]))


def test_road_bad_input_is_one_line_error(tmp_path):
    res = flexride("road", "--speed", "10", "--out", tmp_path / "r.csv", check=False)
    assert res.returncode == 2
    assert "--rate" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    res = flexride(
        "road", "--length", "5", "--out", tmp_path / "r.csv", check=False
    )  # below the 10 m minimum
    assert res.returncode == 2 and "length" in res.stderr


# ---------------------------------------------------------------------------- comfort


def _write_signal(path, t, a):
    from flexride_ros.solver.roadio import write_table

    write_table(path, {"time": t, "accel": a})


def test_comfort_json_is_pure_and_a_w_of_a_sine_is_the_weighting(tmp_path):
    from flexride_ros.solver.comfort import weighting_response

    fs, f = 1000.0, 4.0
    t = np.arange(int(30 * fs)) / fs
    a = np.sqrt(2.0) * np.sin(2 * np.pi * f * t)  # 1 m/s^2 r.m.s.
    path = tmp_path / "sig.csv"
    _write_signal(path, t, a)
    res = flexride("comfort", "--in", path, "--column", "accel", "--weighting", "Wk", "--json")
    data = json.loads(res.stdout)  # nothing but JSON on stdout
    assert res.stdout.strip().startswith("{") and res.stdout.count("\n") == 1
    assert set(data) == {"a_w", "vdv", "mtvv", "crest_factor"}
    W = abs(complex(np.atleast_1d(weighting_response("Wk", f))[0]))
    assert data["a_w"] == pytest.approx(W, rel=0.02)
    assert data["crest_factor"] == pytest.approx(np.sqrt(2.0), rel=0.05)
    assert data["mtvv"] == pytest.approx(W, rel=0.05)
    # text output and other weightings work too
    txt = flexride("comfort", "--in", path, "--column", "ACCEL", "--weighting", "wd")
    assert "a_w" in txt.stdout


def test_comfort_rejects_non_uniform_time(tmp_path):
    t = np.cumsum(np.r_[0.0, np.full(999, 1e-3)])
    t[500:] += 3e-4
    path = tmp_path / "bad.csv"
    _write_signal(path, t, np.sin(t))
    res = flexride("comfort", "--in", path, "--column", "accel", "--json", check=False)
    assert res.returncode == 2 and res.stdout == ""
    assert "uniform" in res.stderr
    res = flexride("comfort", "--in", path, "--column", "nope", check=False)
    assert res.returncode == 2 and "nope" in res.stderr


# ---------------------------------------------------------------------------- modes --plot


def test_plot_modes_overlays_analytical_and_fem(tmp_path):
    from flexride_ros.config import load_preset
    from flexride_ros.solver.analytical import mode_shapes
    from flexride_ros.studies.toolkit import plot_modes

    p = load_preset("paper")
    paths = plot_modes(p, tmp_path, count=4, elements=60)
    assert [x.name for x in paths] == ["modes.png", "modes.csv"] and all(
        x.stat().st_size > 0 for x in paths
    )
    cols = read_csv(paths[1])
    for i in range(1, 5):
        np.testing.assert_allclose(cols[f"w{i}_fem"], cols[f"w{i}_analytical"], atol=1e-5)
    np.testing.assert_allclose(
        cols["w3_analytical"], mode_shapes(p.vehicle, p.suspension, 4)[2].w(cols["x"])
    )
    # mean W^2 = 1 normalisation
    assert np.trapezoid(cols["w3_analytical"] ** 2, cols["x"]) / p.vehicle.length == pytest.approx(
        1.0, rel=1e-3
    )


def test_modes_cli_plot(tmp_path):
    run(
        "flexride_ros.cli",
        "modes",
        "--preset",
        "rig",
        "--count",
        "4",
        "--elements",
        "40",
        "--plot",
        tmp_path,
    )
    assert (tmp_path / "modes.png").stat().st_size > 0 and (tmp_path / "modes.csv").is_file()


# ---------------------------------------------------------------------------- frf


def test_frf_cli_writes_direct_h(tmp_path):
    from flexride_ros.config import load_preset
    from flexride_ros.solver.analysis import frf
    from flexride_ros.solver.model import build_model

    flexride(
        "frf", "--plot", "--preset", "paper", "--points", "60", "--paper-method", "--out", tmp_path
    )
    assert (tmp_path / "frf.png").stat().st_size > 0
    cols = read_csv(tmp_path / "frf.csv")
    w = cols["omega_rad_s"]
    assert np.all(np.diff(w) > 0) and len(w) > 60  # log grid plus resonance refinement
    m = build_model(load_preset("paper"))
    ref = frf(m.system, m.outputs, w, input="front")
    for o in ("bounce", "pitch", "deflection_mid", "accel_cg"):
        np.testing.assert_allclose(cols[f"flexible_{o}_mag"], np.abs(ref[o]), rtol=1e-9)
    # a front wheel input alone lifts the CG by half at low frequency; the paper's sum by 4 x that
    assert cols["flexible_bounce_mag"][0] == pytest.approx(0.5, rel=0.02)
    assert cols["rigid_bounce_mag"][0] == pytest.approx(0.5, rel=0.02)
    assert cols["paper_per_mode_bounce_mag"][0] == pytest.approx(2.0, rel=0.02)


# ---------------------------------------------------------------------------- compare


@pytest.mark.parametrize(
    "excitation,extra",
    [
        ("impulse", ["--duration", "0.5"]),
        ("sine", ["--duration", "6", "--speed", "10", "--omega", "6"]),
        ("bump", ["--duration", "1", "--fem-elements", "20"]),
        ("iso8608", ["--duration", "1.5", "--dt", "0.002"]),
    ],
)
def test_compare_cli_writes_png_and_csv(tmp_path, excitation, extra):
    res = flexride(
        "compare",
        "--excitation",
        excitation,
        "--plot",
        "--preset",
        "paper",
        "--json",
        "--out",
        tmp_path,
        *extra,
    )
    summary = json.loads(res.stdout)
    assert (tmp_path / f"compare_{excitation}.png").stat().st_size > 0
    cols = read_csv(tmp_path / f"compare_{excitation}.csv")
    assert "time" in cols and "flexible_bounce" in cols and "rigid_pitch" in cols
    assert np.all(np.isfinite(cols["flexible_bounce"]))
    assert summary["flexible_bounce_peak"] == pytest.approx(
        np.max(np.abs(cols["flexible_bounce"]))
    )
    if excitation == "bump":
        assert summary["flexible_vs_fem_bounce_rel_l2"] < 0.02
    if excitation == "iso8608":
        assert summary["flexible_accel_cg_Wk_a_w"] > 0


def test_sine_steady_state_matches_frf():
    """Time stepping and the direct H(jw) agree on the steady-state amplitude (within 1 %)."""
    import tempfile

    from flexride_ros.config import load_preset
    from flexride_ros.solver.analysis import frf
    from flexride_ros.solver.model import build_model
    from flexride_ros.studies.compare import compare_study

    p = load_preset("paper")
    with tempfile.TemporaryDirectory() as d:
        st = compare_study(p, "sine", d, duration=8.0, speed=10.0, omega=12.0, plot=False)
    m = build_model(p)
    H = frf(m.system, m.outputs, [12.0], input="both", wheelbase_m=m.wheelbase, speed_mps=10.0)
    for o in ("bounce", "pitch"):
        assert st.summary[f"flexible_{o}_amplitude"] == pytest.approx(
            0.01 * abs(H[o][0]), rel=0.01
        )


def test_paper_per_mode_sine_is_four_times_the_road():
    import tempfile

    from flexride_ros.config import load_preset
    from flexride_ros.studies.compare import compare_study

    with tempfile.TemporaryDirectory() as d:
        st = compare_study(load_preset("paper"), "sine", d, paper=True, plot=False)
    s = st.summary
    assert s["flexible_bounce_amplitude"] == pytest.approx(0.0100, abs=1e-4)  # model.md §8.3
    assert s["paper_per_mode_bounce_amplitude"] == pytest.approx(0.0401, abs=2e-4)


# ---------------------------------------------------------------------------- report


def _table_rows(md: str, title: str) -> list[list[str]]:
    sec = md.split(f"## {title}", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in sec.splitlines() if ln.startswith("| ") and not ln.startswith("| mode")]
    return [[c.strip() for c in r.strip("|").split("|")] for r in rows]


def test_report_tables_agree_with_analytical(tmp_path):
    from flexride_ros.config import load_preset
    from flexride_ros.solver.analytical import beam_frequencies as natural_frequencies

    flexride("report", "--preset", "paper", "--out", tmp_path, "--quick")
    md = (tmp_path / "report.md").read_text()
    p, rig = load_preset("paper"), load_preset("rig")
    w = natural_frequencies(p.vehicle, p.suspension, 4)
    rows = _table_rows(md, "Table 1")
    assert len(rows) == 4
    for i, r in enumerate(rows):
        assert r[1] == f"{w[i]:.4f}"  # printed to 4 decimals
        assert float(r[-2]) == pytest.approx(w[i], rel=1e-5)  # the paper's printed value
    wr = natural_frequencies(rig.vehicle, rig.suspension, 4)
    rows = _table_rows(md, "Table 2")
    assert len(rows) == 4
    for i, r in enumerate(rows):
        assert r[1] == f"{wr[i]:.3f}"
    # the figures the page links to exist
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(links) >= 6
    for link in links:
        assert (tmp_path / link).stat().st_size > 0
    for word in ("per-mode", "m L²/3", "rad/s", "Figure 5", "Figure 6", "Figure 7", "Figure 8"):
        assert word in md
    numbers = json.loads((tmp_path / "report.json").read_text())
    assert numbers["sine"]["paper_per_mode_bounce_amplitude"] == pytest.approx(0.0401, abs=2e-4)
    assert numbers["bump"]["flexible_bounce_peak"] == pytest.approx(
        8.28e-3, rel=0.01
    )  # model.md §5
