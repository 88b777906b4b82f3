"""flexride sweep: spec validation (line-numbered errors), case generation, metrics, Parquet,
resume.

The cluster runs (LocalCluster, separate scheduler/worker processes) are in test_sweep_cluster.py.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from flexride_ros.cli.commands import main as cli_main
from flexride_ros.sweep import evaluate_case, load_spec, parse_spec
from flexride_ros.sweep.spec import SpecError
from flexride_ros.sweep.store import META_SPEC, META_VERSIONS, parts_dir, read_results

ROOT = Path(__file__).resolve().parents[2]
WHEELS = (
    "fixed: {wheels.front.mass: 40, wheels.front.tyre_stiffness: 200000, "
    "wheels.rear.mass: 40, wheels.rear.tyre_stiffness: 200000}"
)


def write(tmp_path: Path, text: str, name: str = "spec.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text).lstrip())
    return p


def line_of(path: Path, needle: str) -> int:
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if needle in line)


def run_cli(capsys, *argv) -> tuple[int, str]:
    rc = cli_main(["sweep", *map(str, argv)])
    return rc, capsys.readouterr().err


# ------------------------------------------------------------------------------ bad specs


BAD = {
    "unknown key": (
        """
        method: time
        parameters:
          suspension.front.damping: [1000, 2000]
          suspension.front.dampng: [1000, 2000]
        """,
        "suspension.front.dampng",
        ["unknown solver parameter", "did you mean 'suspension.front.damping'"],
    ),
    "bad range": (
        """
        design: grid
        parameters:
          suspension.front.stiffness:
            min: 40000
            max: 20000
            num: 3
        """,
        "max: 20000",
        ["bad range", "max (20000) must be > min (40000)"],
    ),
    "negative value": (
        """
        parameters:
          suspension.rear.damping: [1000,
                                    -5]
        """,
        "-5]",
        ["suspension.rear.damping", "must be >= 0"],
    ),
    "unknown metric": (
        """
        parameters:
          suspension.rear.damping: [1000, 2000]
        metrics: [a_w,
                  susp_travle_rms]
        """,
        "susp_travle_rms",
        ["unknown metric 'susp_travle_rms'", "did you mean 'susp_travel_rms'"],
    ),
    "metric not for method": (
        """
        method: spectral
        metrics:
          - a_w
          - vdv
        """,
        "- vdv",
        ["'vdv' is not available for method spectral"],
    ),
    "tyre load without wheels": (
        """
        method: time
        metrics: [a_w, tyre_load_rms]
        """,
        "metrics:",
        ["needs wheels"],
    ),
    "unknown top-level key": (
        """
        method: time
        paramters: {suspension.rear.damping: [1000]}
        """,
        "paramters",
        ["unknown key (did you mean 'parameters'?)"],
    ),
    "lhs without seed": (
        """
        design: lhs
        samples: 4
        parameters:
          suspension.rear.damping: {min: 1000, max: 2000}
        """,
        "design: lhs",
        ["needs seed"],
    ),
    "not sweepable": (
        """
        parameters:
          chassis.fem_elements: [10, 20]
        """,
        "chassis.fem_elements",
        ["cannot be swept"],
    ),
    "bad road class": (
        """
        road:
          classes: [C, J]
        """,
        "classes",
        ["road classes are A-H, got 'J'"],
    ),
    "seeds with spectral": (
        """
        method: spectral
        road:
          seeds: [1, 2]
        """,
        "seeds",
        ["applies to method time only"],
    ),
    "rate too low for comfort": (
        """
        method: time
        time: {rate_hz: 200}
        """,
        "rate_hz",
        ["time.rate_hz: too low for the comfort metrics"],
    ),
    "bad fixed value": (
        """
        fixed:
          vehicle.mass: -3
        """,
        "vehicle.mass",
        ["vehicle.mass", "must be > 0"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_spec_is_one_line_with_key_and_line_exit_2(tmp_path, capsys, case):
    text, needle, phrases = BAD[case]
    spec = write(tmp_path, text)
    out = tmp_path / "r.parquet"
    rc, err = run_cli(capsys, spec, "--out", out, "--workers", "0")
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"flexride sweep: error: {spec}:{line_of(spec, needle)}: "), lines[
        0
    ]
    for phrase in phrases:
        assert phrase in lines[0]
    assert not out.exists() and not parts_dir(out).exists()  # nothing ran


def test_bad_spec_from_the_console_script_has_no_traceback(tmp_path):
    spec = write(
        tmp_path,
        """
        parameters:
          suspension.front.damping: {min: 1000, max: 2000, num: 1}
        """,
    )
    r = subprocess.run(
        [
            str(ROOT / ".venv/bin/flexride"),
            "sweep",
            str(spec),
            "--out",
            str(tmp_path / "r.parquet"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert (
        r.stderr.strip()
        == f"flexride sweep: error: {spec}:2: parameters.suspension.front.damping.num: "
        f"bad range: num must be >= 2, got 1"
    )


def test_invalid_yaml_and_bad_options(tmp_path, capsys):
    spec = write(tmp_path, "parameters:\n  a: [1,\n")
    rc, err = run_cli(capsys, spec, "--out", tmp_path / "r.parquet")
    assert rc == 2 and "invalid YAML" in err and len(err.strip().splitlines()) == 1
    good = write(tmp_path, "method: spectral\n", "good.yaml")
    rc, err = run_cli(capsys, good, "--out", tmp_path / "r.csv")
    assert rc == 2 and "expected a .parquet file" in err
    rc, err = run_cli(
        capsys,
        good,
        "--out",
        tmp_path / "r.parquet",
        "--scheduler",
        "tcp://127.0.0.1:1",
        "--workers",
        "2",
    )
    assert rc == 2 and "--workers applies to the local cluster" in err
    noplot = write(tmp_path, "method: time\nmetrics: [vdv]\n", "noplot.yaml")
    rc, err = run_cli(
        capsys,
        noplot,
        "--out",
        tmp_path / "n.parquet",
        "--workers",
        "0",
        "--plot",
        tmp_path / "n.png",
    )
    assert (
        rc == 2
        and "a heat map needs two swept keys" in err
        and not (tmp_path / "n.parquet").exists()
    )
    (tmp_path / "other.parquet").write_bytes(b"not parquet")
    rc, err = run_cli(capsys, good, "--out", tmp_path / "other.parquet")
    assert rc == 2 and "refusing to overwrite" in err
    assert (tmp_path / "other.parquet").read_bytes() == b"not parquet"


# ------------------------------------------------------------------------------ case generation


def test_grid_cases_are_the_product_in_order_with_linspace_and_log_ranges(tmp_path):
    spec = parse_spec(
        textwrap.dedent("""
        method: time
        parameters:
          suspension.front.damping: {min: 1000, max: 4000, num: 4}
          suspension.rear.damping: {min: 1000, max: 100000, num: 3, log: true}
          model.type: [flexible, rigid]
        road: {classes: [B, C], speeds_mps: [10, 20], seeds: [3, 4], length_m: 200}
        """)
    )
    assert len(spec.cases) == 4 * 3 * 2 * 2 * 2 * 2
    fronts = sorted({c.point["suspension.front.damping"] for c in spec.cases})
    rears = sorted({c.point["suspension.rear.damping"] for c in spec.cases})
    np.testing.assert_allclose(fronts, [1000, 2000, 3000, 4000], rtol=1e-15)
    np.testing.assert_allclose(rears, [1e3, 1e4, 1e5], rtol=1e-12)
    first = spec.cases[:8]  # one design point crossed with class x speed x seed, seeds innermost
    assert [(c.road_class, c.speed_mps, c.seed) for c in first] == [
        (k, v, s) for k in "BC" for v in (10.0, 20.0) for s in (3, 4)
    ]
    assert len(set(spec.case_ids)) == len(spec.cases)


def test_lhs_is_stratified_in_every_key_and_reproducible():
    text = textwrap.dedent("""
        design: lhs
        samples: 20
        seed: 11
        parameters:
          suspension.front.damping: {min: 1000, max: 3000}
          suspension.rear.stiffness: {min: 20000, max: 50000, log: true}
          model.flexible_modes: [1, 2, 3, 4]
        """)
    a, b = parse_spec(text), parse_spec(text)
    assert a.case_ids == b.case_ids
    assert parse_spec(text.replace("seed: 11", "seed: 12")).case_ids != a.case_ids
    n = 20
    damp = np.array([c.point["suspension.front.damping"] for c in a.cases])
    stiff = np.array([c.point["suspension.rear.stiffness"] for c in a.cases])
    # Latin hypercube: exactly one sample in each of the n equal strata of every dimension
    assert sorted(np.floor(n * (damp - 1000) / 2000).astype(int)) == list(range(n))
    u = np.log(stiff / 20000) / np.log(50000 / 20000)
    assert sorted(np.floor(n * u).astype(int)) == list(range(n))
    modes = [c.point["model.flexible_modes"] for c in a.cases]
    assert sorted(modes) == sorted([1, 2, 3, 4] * 5)  # choices: n / 4 strata each


def test_case_id_depends_on_what_sets_the_result_only(tmp_path):
    base = """
        method: time
        {fixed}
        parameters:
          suspension.front.damping: [1000, 2000]
          suspension.rear.damping: [1500, 2500]
        road: {{classes: [C], speeds_mps: [20], seeds: [1], length_m: 200}}
        """
    a = parse_spec(textwrap.dedent(base.format(fixed="")))
    swapped = textwrap.dedent(base.format(fixed="")).replace(
        "  suspension.front.damping: [1000, 2000]\n  suspension.rear.damping: [1500, 2500]",
        "  suspension.rear.damping: [1500, 2500]\n  suspension.front.damping: [1000.0, 2000.0]",
    )
    assert set(parse_spec(swapped).case_ids) == set(a.case_ids)  # key order and 1000 vs 1000.0
    changed = parse_spec(textwrap.dedent(base.format(fixed="fixed: {vehicle.mass: 600}")))
    assert not set(changed.case_ids) & set(a.case_ids)
    longer = parse_spec(
        textwrap.dedent(base.format(fixed="")).replace("length_m: 200", "length_m: 300")
    )
    assert not set(longer.case_ids) & set(a.case_ids)


# ------------------------------------------------------------------------------ metrics


def test_time_metrics_against_an_independent_computation():
    """A case's time metrics equal the same road simulated by hand through the public solver
    API."""
    from flexride_ros.solver import (
        build_model,
        comfort_metrics,
        discretize,
        make_road_source,
        params_from_mapping,
    )
    from flexride_ros.solver.params import params_to_flat

    spec = parse_spec(
        textwrap.dedent(f"""
        method: time
        {WHEELS}
        parameters: {{suspension.front.damping: [3000]}}
        road: {{classes: [D], speeds_mps: [15], seeds: [5], length_m: 150}}
        time: {{rate_hz: 500, discard_s: 1.5}}
        metrics: [a_w, vdv, mtvv, susp_travel_rms, susp_travel_peak, tyre_load_rms, \
deflection_mid_peak]
        """)
    )
    row = evaluate_case(spec.cases[0].task(spec.metrics))
    assert row["error"] is None
    flat = params_to_flat(params_from_mapping(spec.cases[0].flat))
    model = build_model(params_from_mapping(flat))
    dm = discretize(model.system, model.outputs, 1 / 500)
    src = make_road_source(
        "iso8608", road_class="D", seed=5, length=150.0, speed=15.0, wheelbase=model.wheelbase
    )
    t = np.arange(5000) / 500
    front, rear = src.sample(t)
    np.testing.assert_array_equal(rear, src.front(t - model.wheelbase / 15.0))
    # an independent integration: the real-time Stepper, one step at a time (not simulate_batch)
    from flexride_ros.solver import Stepper, simulate_batch

    u = np.column_stack([front, rear])
    stepper = Stepper(dm, u0=u[0])
    names = list(dm.output_names)
    y = np.empty((t.size, len(names)))
    y[0] = simulate_batch(dm, u[:1]).outputs[0]  # the output at t_0 (static equilibrium, u' = 0)
    for k in range(1, t.size):
        y[k] = stepper.step(front[k], rear[k])
    start = int(1.5 * 500)
    col = {n: y[:, i] for i, n in enumerate(names)}
    cm = comfort_metrics(col["accel_cg"], 500, "Wk", discard_s=1.5)
    rms = lambda x: math.sqrt(np.mean(x[start:] ** 2))  # noqa: E731
    expect = {
        "a_w": cm.a_w,
        "vdv": cm.vdv,
        "mtvv": cm.mtvv,
        "susp_travel_rms": max(rms(col["susp_defl_front"]), rms(col["susp_defl_rear"])),
        "susp_travel_peak": max(
            np.abs(col["susp_defl_front"][start:]).max(),
            np.abs(col["susp_defl_rear"][start:]).max(),
        ),
        "tyre_load_rms": max(rms(col["tyre_load_front"]), rms(col["tyre_load_rear"])),
        "deflection_mid_peak": np.abs(col["deflection_mid"][start:]).max(),
    }
    for k, v in expect.items():
        # the same exact-FOH recursion evaluated two ways: rounding differences only
        assert row[k] == pytest.approx(v, rel=1e-9), k


def test_spectral_and_time_sweeps_agree_within_3_percent(tmp_path):
    """The two methods of the sweep describe the same road: 3 % is the issue's agreement target.

    The time road is one pass over a periodic sum of harmonics at n_k = k / length, so its
    mean square is the spectral integral sampled at df = V / length (no seed scatter beyond
    the discarded start and the evaluated window not being a whole period); the measured
    remainder (up to ~2 %, largest for accelerations at low speed) is the road generator's
    linear interpolation between its dx = 0.05 m samples, which removes power near n_max.
    """
    pytest.importorskip("flexride_ros.solver.spectral")
    common = f"""
        {WHEELS}
        parameters: {{suspension.front.damping: [1000, 4000]}}
        metrics: [a_w, susp_travel_rms, tyre_load_rms]
        """
    t = parse_spec(
        textwrap.dedent(
            common
            + """
        method: time
        road: {classes: [C], speeds_mps: [10, 25], seeds: [1, 2], length_m: 1000}
        time: {rate_hz: 1000, discard_s: 2}
        """
        )
    )
    s = parse_spec(
        textwrap.dedent(
            common
            + """
        method: spectral
        road: {classes: [C], speeds_mps: [10, 25]}
        """
        )
    )
    spectral = {
        (c.point["suspension.front.damping"], c.speed_mps): evaluate_case(c.task(s.metrics))
        for c in s.cases
    }
    for c in t.cases:
        row = evaluate_case(c.task(t.metrics))
        ref = spectral[(c.point["suspension.front.damping"], c.speed_mps)]
        assert row["error"] is None and ref["error"] is None
        for m in t.metrics:
            assert row[m] == pytest.approx(ref[m], rel=0.03), (m, c.point, c.speed_mps, c.seed)


# ------------------------------------------------------------------------------ runs and files


def test_failing_cases_are_recorded_and_do_not_stop_the_sweep(tmp_path, capsys):
    # wheels.front.mass 40 needs a tyre, a tyre needs a mass: two of the four combinations do not
    # validate (recorded without running); (0, 0) validates but has no front tyre, so its
    # rms:tyre_load_front fails while running; (40, 2e5) succeeds.
    spec = write(
        tmp_path,
        """
        method: time
        fixed: {wheels.rear.mass: 40, wheels.rear.tyre_stiffness: 200000}
        parameters:
          wheels.front.mass: [40, 0]
          wheels.front.tyre_stiffness: [200000, 0]
        road: {classes: [C], speeds_mps: [20], seeds: [1], length_m: 120}
        time: {rate_hz: 500, discard_s: 1}
        metrics: [a_w, rms:tyre_load_front]
        """,
    )
    out = tmp_path / "r.parquet"
    rc, err = run_cli(capsys, spec, "--out", out, "--workers", "0", "--quiet")
    assert rc == 0, err
    assert "ran 4 cases (3 failed)" in err
    t = pq.read_table(out).to_pydict()
    by = {
        (m, k): i
        for i, (m, k) in enumerate(zip(t["wheels.front.mass"], t["wheels.front.tyre_stiffness"]))
    }
    ok = by[(40.0, 200000.0)]
    assert t["error"][ok] is None and t["a_w"][ok] > 0 and t["rms:tyre_load_front"][ok] > 0
    assert (
        "ParamsError" in t["error"][by[(40.0, 0.0)]]
        and "wheels.front.tyre_stiffness" in t["error"][by[(40.0, 0.0)]]
    )
    assert (
        "ParamsError" in t["error"][by[(0.0, 200000.0)]]
        and "wheels.front.mass" in t["error"][by[(0.0, 200000.0)]]
    )
    bad = by[(0.0, 0.0)]
    assert "has none of the outputs tyre_load_front" in t["error"][bad]
    assert math.isnan(t["a_w"][bad]) and math.isnan(t["rms:tyre_load_front"][bad])


def test_results_file_has_spec_versions_and_one_row_per_case(tmp_path, capsys):
    spec = write(
        tmp_path,
        """
        method: time
        parameters: {suspension.front.damping: [1500, 2500]}
        road: {classes: [B, C], speeds_mps: [20], seeds: [1], length_m: 120}
        time: {rate_hz: 500, discard_s: 1}
        metrics: [a_w, susp_travel_rms]
        """,
    )
    out = tmp_path / "r.parquet"
    rc, err = run_cli(capsys, spec, "--out", out, "--workers", "0", "--quiet")
    assert rc == 0, err
    table = pq.read_table(out)
    meta = table.schema.metadata
    assert meta[META_SPEC].decode() == spec.read_text()
    versions = json.loads(meta[META_VERSIONS])
    assert {"flexride_ros", "numpy", "scipy", "dask"} <= set(versions)
    assert table.column("case_id").to_pylist() == list(load_spec(spec).case_ids)
    assert table.column("road_class").to_pylist() == ["B", "C", "B", "C"]
    assert not parts_dir(out).exists()
    # rerun: everything skipped, the file unchanged
    before = out.read_bytes()
    rc, err = run_cli(capsys, spec, "--out", out, "--workers", "0", "--quiet")
    assert rc == 0 and "4 of 4 cases already in" in err and "ran 0 cases" in err
    assert out.read_bytes() == before
    # another metric set into the same file is refused
    spec2 = write(tmp_path, spec.read_text().replace("susp_travel_rms", "vdv"), "spec2.yaml")
    rc, err = run_cli(capsys, spec2, "--out", out, "--workers", "0")
    assert rc == 2 and "choose another --out" in err


def test_extended_spec_runs_only_the_new_cases(tmp_path, capsys):
    text = """
        method: time
        parameters: {suspension.front.damping: [1500, 2500]}
        road: {classes: [C], speeds_mps: [20], seeds: [1], length_m: 120}
        time: {rate_hz: 500, discard_s: 1}
        metrics: [a_w]
        """
    spec = write(tmp_path, text)
    out = tmp_path / "r.parquet"
    assert run_cli(capsys, spec, "--out", out, "--workers", "0", "--quiet")[0] == 0
    first = {r["case_id"]: r for r in pq.read_table(out).to_pylist()}
    spec.write_text(textwrap.dedent(text.replace("[1500, 2500]", "[1500, 2500, 3500]")).lstrip())
    rc, err = run_cli(capsys, spec, "--out", out, "--workers", "0", "--quiet")
    assert rc == 0 and "2 of 3 cases already in" in err and "ran 1 cases" in err
    rows = pq.read_table(out).to_pylist()
    assert [r["suspension.front.damping"] for r in rows] == [1500.0, 2500.0, 3500.0]
    assert all(first[r["case_id"]] == r for r in rows[:2])


@pytest.mark.slow
def test_resume_after_the_sweep_process_is_killed(tmp_path):
    """SIGKILL mid-way keeps the finished parts; the rerun runs only the missing cases."""
    spec = write(
        tmp_path,
        """
        method: time
        parameters:
          suspension.front.damping: {min: 1000, max: 4000, num: 10}
          suspension.rear.damping: {min: 1000, max: 4000, num: 4}
        road: {classes: [C], speeds_mps: [20], seeds: [1], length_m: 200}
        time: {rate_hz: 500, discard_s: 1}
        metrics: [a_w, susp_travel_rms]
        """,
    )
    out = tmp_path / "r.parquet"
    cmd = [
        str(ROOT / ".venv/bin/flexride"),
        "sweep",
        str(spec),
        "--out",
        str(out),
        "--workers",
        "0",
        "--quiet",
        "--flush-every",
        "0",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    try:
        while not (parts_dir(out).is_dir() and list(parts_dir(out).glob("*.parquet"))):
            assert proc.poll() is None, (
                f"the sweep ended before it could be interrupted: {proc.stderr.read()}"
            )
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    first = read_results(out)
    n_first = first.num_rows
    assert 0 < n_first < 40
    first_rows = {r["case_id"]: r for r in first.to_pylist()}
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (
        f"{n_first} of 40 cases already in" in r.stderr and f"ran {40 - n_first} cases" in r.stderr
    )
    final = pq.read_table(out)
    ids = final.column("case_id").to_pylist()
    assert sorted(ids) == sorted(load_spec(spec).case_ids) and len(set(ids)) == 40
    assert not parts_dir(out).exists()
    rows = final.to_pylist()
    run_ids = {row["run_id"] for row in rows}
    assert len(run_ids) == 2
    for row in rows:
        if row["case_id"] in first_rows:  # not recomputed: same run and the same timing
            assert row == first_rows[row["case_id"]]
        else:
            assert row["run_id"] != next(iter(first_rows.values()))["run_id"]
    assert sum(row["case_id"] not in first_rows for row in rows) == 40 - n_first


def test_plot_pareto_and_heatmap(tmp_path, capsys):
    spec = write(
        tmp_path,
        """
        method: time
        parameters:
          suspension.front.damping: [1000, 3000]
          suspension.rear.damping: [1000, 3000]
        road: {classes: [C], speeds_mps: [20], seeds: [1], length_m: 120}
        time: {rate_hz: 500, discard_s: 1}
        metrics: [a_w, susp_travel_rms]
        """,
    )
    out = tmp_path / "r.parquet"
    rc, err = run_cli(
        capsys, spec, "--out", out, "--workers", "0", "--quiet", "--plot", tmp_path / "p.png"
    )
    assert rc == 0, err
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    heat = write(
        tmp_path,
        spec.read_text() + "plot: {kind: heatmap, x: suspension.front.damping, "
        "y: suspension.rear.damping, metric: a_w}\n",
        "heat.yaml",
    )
    rc, err = run_cli(
        capsys, heat, "--out", out, "--workers", "0", "--quiet", "--plot", tmp_path / "h.png"
    )
    assert rc == 0, err
    assert (tmp_path / "h.png").stat().st_size > 10_000


def test_pareto_mask_against_brute_force():
    from flexride_ros.sweep.plot import pareto_mask

    rng = np.random.default_rng(3)
    x, y = rng.random(200), rng.random(200)
    x[5], y[7] = np.nan, np.nan
    mask = pareto_mask(x, y)
    for i in range(200):
        ok = np.isfinite(x[i]) and np.isfinite(y[i])
        dominated = np.any((x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i])))
        assert mask[i] == (ok and not dominated), i


def test_worked_example_spec_is_valid():
    spec = load_spec(ROOT / "config" / "sweep.yaml")
    assert len(spec.cases) == 64 and spec.method in ("spectral", "time")
    assert {"a_w", "susp_travel_rms"} <= set(spec.metrics)


def test_spec_error_names_file_line_and_key_directly():
    with pytest.raises(SpecError, match=r"^<spec>:3: parameters\.vehicle\.mass\.max: bad range"):
        parse_spec("method: time\nparameters:\n  vehicle.mass: {min: 5, max: 5, num: 2}\n")


def test_solver_warnings_are_recorded_per_case_not_printed(monkeypatch, recwarn):
    import warnings

    import flexride_ros.solver as solver

    real = solver.build_model

    def warning_build_model(params):
        warnings.warn("model truncation estimate: 1.2 %", RuntimeWarning, stacklevel=1)
        return real(params)

    monkeypatch.setattr(solver, "build_model", warning_build_model)
    spec = parse_spec(
        textwrap.dedent("""
        method: time
        parameters: {suspension.front.damping: [1500, 2500]}
        road: {classes: [C], speeds_mps: [20], seeds: [1, 2], length_m: 120}
        time: {rate_hz: 500, discard_s: 1}
        metrics: [a_w]
        """)
    )
    from flexride_ros.sweep import evaluate_cases

    rows = evaluate_cases([c.task(spec.metrics) for c in spec.cases])
    # every case carries the warning of its model, also the ones that reused the cached model
    assert all(r["warning"].startswith("model truncation estimate: 1.2 %") for r in rows)
    assert all(r["error"] is None for r in rows)
    assert not [w for w in recwarn if "truncation" in str(w.message)]


def test_parts_merge_keeps_first_row_per_case_and_cleans_up(tmp_path):
    from flexride_ros.sweep import store

    spec = parse_spec(
        "method: time\nparameters: {suspension.front.damping: [1000, 2000, 3000]}\n"
        "road: {length_m: 120}\ntime: {rate_hz: 500, discard_s: 1}\nmetrics: [a_w]\n"
    )
    out = tmp_path / "r.parquet"
    rows = [
        {"case_id": c.case_id, "a_w": float(i), "error": None, "elapsed_s": 0.0}
        for i, c in enumerate(spec.cases)
    ]
    w1 = store.PartWriter(out, spec, run_id="first")
    w1.write(rows[2:])
    w1.write(rows[:1])
    w2 = store.PartWriter(out, spec, run_id="second")
    w2.write(
        [dict(rows[0], a_w=99.0), rows[1]]
    )  # case 0 again (a crash between replace and unlink)
    (store.parts_dir(out) / ".part-x-000009.parquet.0a1b2c3d4e5f.partial").write_bytes(
        b"half a part"
    )  # an interrupted write
    assert sorted(store.done_ids(out)) == sorted(spec.case_ids)
    assert store.consolidate(out, spec) == 3
    table = pq.read_table(out).to_pydict()
    assert table["case_id"] == list(spec.case_ids)  # the spec's order
    assert table["a_w"] == [0.0, 1.0, 2.0] and table["run_id"] == ["first", "second", "first"]
    assert not store.parts_dir(out).exists()
    store.parts_dir(out).mkdir()
    (store.parts_dir(out) / ".part-y-000001.parquet.0a1b2c3d4e5f.partial").write_bytes(b"")
    assert store.consolidate(out, spec) == 3 and not store.parts_dir(out).exists()


def test_spec_duplicate_key_is_refused_naming_both_lines():
    """A key given twice (PyYAML keeps the last silently; the spec ran): refused like in params
    files."""
    text = (
        "method: spectral\nparameters:\n  suspension.front.damping: [1000, 2000]\n"
        "  suspension.front.damping: [3000, 4000]\n"
    )
    with pytest.raises(
        SpecError,
        match=r"^s\.yaml:4: duplicate key parameters\.suspension\.front\.damping "
        r"\(first at line 3\)$",
    ):
        parse_spec(text, "s.yaml")
    with pytest.raises(SpecError, match=r"^s\.yaml:3: duplicate key method \(first at line 1\)$"):
        parse_spec("method: spectral\nparameters: {}\nmethod: time\n", "s.yaml")


def test_spec_alias_bomb_is_refused_before_expanding(tmp_path):
    """8 levels of x10 aliases (1e9 items): 'out of memory ()' naming no file; now one line naming
    the file, in well under the time and memory an expansion would take."""
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    (tmp_path / "bomb.yaml").write_text("\n".join(lines) + "\nmethod: spectral\n")
    with pytest.raises(
        SpecError,
        match=r"bomb\.yaml: more than 10000 keys and list items once its YAML aliases "
        r"are expanded",
    ):
        load_spec(tmp_path / "bomb.yaml")
    # a few aliases reusing a list are fine
    spec = parse_spec(
        "method: time\nparameters:\n  suspension.front.damping: &d [1000, 2000]\n"
        "  suspension.rear.damping: *d\n"
    )
    assert len(spec.cases) >= 4


def test_a_huge_grid_num_is_refused_before_any_value_is_made():
    """num: 1e9 was expanded into a billion values (24 GB, then the OOM killer) before the case
    limit was checked; it is refused at once, naming num, in bounded memory (a peak resident
    size below 200 MB, imports included)."""
    import subprocess

    # VmHWM: this process's peak resident size (ru_maxrss would carry the forking parent's)
    code = (
        "import time\n"
        "from flexride_ros.sweep.spec import parse_spec, SpecError\n"
        "t = time.monotonic()\n"
        "try:\n"
        "    parse_spec('design: grid\\nparameters:\\n  "
        "vehicle.mass: {min: 100, max: 200, num: 1000000000}\\n')\n"
        "except SpecError as e:\n"
        "    print(e)\n"
        "hwm = [ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM:')][0]\n"
        "print(time.monotonic() - t, hwm)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    msg, figures = res.stdout.strip().splitlines()
    seconds, rss_kb = map(float, figures.split())
    assert "num" in msg and "1000000000" in msg and "more than" in msg, msg
    assert seconds < 2.0 and rss_kb < 200 * 1024, (seconds, rss_kb)


@pytest.mark.parametrize("reply", [b"", b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nhi"])
def test_a_scheduler_address_that_is_no_dask_scheduler_is_one_line_in_bounded_time(
    tmp_path, reply
):
    """--scheduler at a listener that never answers, or answers HTTP: distributed's connect
    timeout does not cover the handshake, and the sweep waited for good. Now one line naming
    --scheduler, exit 2, within CONNECT_TIMEOUT_S and a margin."""
    import socket
    import subprocess
    import threading
    import time

    from flexride_ros.sweep.execute import CONNECT_TIMEOUT_S

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    port = srv.getsockname()[1]
    held = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            held.append(c)
            if reply:
                c.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    spec = write(tmp_path, "method: spectral\n")
    t0 = time.monotonic()
    try:
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "flexride_ros.cli",
                "sweep",
                str(spec),
                "--out",
                str(tmp_path / "r.parquet"),
                "--scheduler",
                f"tcp://127.0.0.1:{port}",
            ],
            capture_output=True,
            text=True,
            timeout=CONNECT_TIMEOUT_S + 60,
        )
    finally:
        srv.close()
        for c in held:
            c.close()
    took = time.monotonic() - t0
    lines = [
        ln
        for ln in r.stderr.splitlines()
        if ln.strip() and not ln.startswith("flexride sweep: 1 cases")
    ]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"flexride sweep: error: --scheduler tcp://127.0.0.1:{port}: "), (
        r.stderr
    )
    assert took < CONNECT_TIMEOUT_S + 30, took
    assert not (tmp_path / "r.parquet").exists()


SPEC_A = """
    method: time
    parameters: {suspension.front.damping: [1500, 2500, 3500]}
    road: {classes: [C], speeds_mps: [20], seeds: [1], length_m: 120}
    time: {rate_hz: 500, discard_s: 1}
    metrics: [a_w]
    """


def test_a_results_file_belongs_to_one_spec(tmp_path, capsys):
    """Spec B (other cases, same metrics) onto A's --out is refused with one line and A's file
    is unchanged; the same spec with another comment resumes; a spec that extends A
    (a superset of its cases) extends the file, whose metadata then names that spec."""
    from flexride_ros.sweep.store import META_SPEC_HASH, spec_hash

    spec_a = write(tmp_path, SPEC_A, "a.yaml")
    out = tmp_path / "r.parquet"
    assert run_cli(capsys, spec_a, "--out", out, "--workers", "0", "--quiet")[0] == 0
    before = out.read_bytes()
    assert pq.read_schema(out).metadata[META_SPEC_HASH].decode() == spec_hash(load_spec(spec_a))
    spec_b = write(tmp_path, SPEC_A.replace("[1500, 2500, 3500]", "[1000, 2500]"), "b.yaml")
    rc, err = run_cli(capsys, spec_b, "--out", out, "--workers", "0", "--quiet")
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert (
        "holds 2 of its 3 cases from another sweep spec" in lines[0]
        and "choose another --out" in lines[0]
    )
    assert out.read_bytes() == before and not parts_dir(out).exists()
    commented = write(tmp_path, "# the same sweep\n" + textwrap.dedent(SPEC_A), "a2.yaml")
    rc, err = run_cli(capsys, commented, "--out", out, "--workers", "0", "--quiet")
    assert rc == 0 and "3 of 3 cases already in" in err, err
    wider = write(
        tmp_path, SPEC_A.replace("[1500, 2500, 3500]", "[1500, 2500, 3500, 4500]"), "c.yaml"
    )
    rc, err = run_cli(capsys, wider, "--out", out, "--workers", "0", "--quiet")
    assert rc == 0 and "ran 1 cases" in err, err
    assert pq.read_schema(out).metadata[META_SPEC_HASH].decode() == spec_hash(load_spec(wider))
    assert sorted(pq.read_table(out).column("case_id").to_pylist()) == sorted(
        load_spec(wider).case_ids
    )


def test_a_second_sweep_on_the_same_out_is_refused_at_once(tmp_path):
    """While one sweep runs on --out, another (any spec) is refused within seconds with one line,
    before it runs a case; the first goes on, and the file holds only its cases."""
    spec_a = write(
        tmp_path,
        SPEC_A.replace("[1500, 2500, 3500]", "{min: 1000, max: 4000, num: 2000}"),
        "a.yaml",
    )
    spec_b = write(tmp_path, SPEC_A.replace("[1500, 2500, 3500]", "[1000, 2500]"), "b.yaml")
    out = tmp_path / "r.parquet"
    flexride = str(ROOT / ".venv/bin/flexride")
    first = subprocess.Popen(
        [
            flexride,
            "sweep",
            str(spec_a),
            "--out",
            str(out),
            "--workers",
            "0",
            "--quiet",
            "--flush-every",
            "0",
        ],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not (parts_dir(out).is_dir() and list(parts_dir(out).glob("*.parquet"))):
            assert first.poll() is None and time.monotonic() < deadline, first.stderr.read()
            time.sleep(0.02)
        for spec in (spec_b, spec_a):
            t0 = time.monotonic()
            r = subprocess.run(
                [flexride, "sweep", str(spec), "--out", str(out), "--workers", "0", "--quiet"],
                capture_output=True,
                text=True,
                timeout=60,
            )
            lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
            assert (
                r.returncode == 2
                and len(lines) == 1
                and "another flexride sweep is writing it" in lines[0]
            ), r.stderr
            assert time.monotonic() - t0 < 30
            assert first.poll() is None, "the first sweep ended: the test did not overlap the two"
    finally:
        first.send_signal(signal.SIGINT)
        first.wait(timeout=60)
    # Ctrl-C keeps the cases done (it removed the whole results file): a rerun resumes
    assert first.returncode == 130 and "the cases done are kept in" in first.stderr.read()
    ids = set(read_results(out).column("case_id").to_pylist())
    assert ids and ids <= set(load_spec(spec_a).case_ids)


def test_read_only_out_folder_is_refused_before_any_case(tmp_path, capsys):
    """A folder --out cannot be written in: one line before any case runs (as root, whom a
    read-only mode does not stop, /proc: nobody creates files there)."""
    spec = write(tmp_path, SPEC_A)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    folder = Path("/proc") if os.geteuid() == 0 else ro
    try:
        rc, err = run_cli(capsys, spec, "--out", folder / "r.parquet", "--workers", "0", "--quiet")
    finally:
        ro.chmod(0o755)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "is the folder writable?" in lines[0], err


def test_a_tls_scheduler_is_one_line_before_anything_runs(tmp_path, capsys):
    spec = write(tmp_path, SPEC_A)
    rc, err = run_cli(
        capsys, spec, "--out", tmp_path / "r.parquet", "--scheduler", "tls://127.0.0.1:1"
    )
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "a TLS scheduler needs certificates" in lines[0], err
    assert not (tmp_path / "r.parquet").exists()


@pytest.mark.parametrize("workers", ["-1", "257", "300", "100000"])
def test_one_workers_limit_in_one_message(tmp_path, capsys, workers):
    """--workers had two limits (1024 in the option check, 256 in the sweep): one now."""
    spec = write(tmp_path, SPEC_A)
    rc, err = run_cli(capsys, spec, "--out", tmp_path / "r.parquet", "--workers", workers)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert (
        rc == 2
        and len(lines) == 1
        and f"--workers: must be >= 0 and <= 256, got {workers}" in lines[0]
    ), err
