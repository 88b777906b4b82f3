"""The study figures and the CLI options of frf / compare / modes (issue 14, "figures an engineer
trusts").

Numbers in the CSVs and on the figures are checked against independent computations:
``H(jw) = (K - w^2 M + j w C)^-1 (K_in + j w C_in)`` solved frequency by frequency with
scipy from the model matrices; ``np.angle`` of it for the phase panel; Parseval for the Welch
PSD. Figures are read back through the ``gid`` of each line and the ``label`` of each axes
(:mod:`flexride_ros.studies.figures`).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from flexride_ros.solver.roadio import read_table

REPO = Path(__file__).resolve().parents[2]
# models with few modes on purpose (cheap); build_model's accuracy warning is beside the point here
pytestmark = pytest.mark.filterwarnings("ignore:model.basis = :RuntimeWarning")
OUTS = ("bounce", "pitch", "deflection_mid", "accel_cg")


def flexride(*args, check=True):
    res = subprocess.run(
        [sys.executable, "-m", "flexride_ros.cli", *map(str, args)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check:
        assert res.returncode == 0, res.stderr[-3000:]
    return res


def paper(modes: int = 4):
    from flexride_ros.config import load_preset

    p = load_preset("paper")
    return dataclasses.replace(p, model=dataclasses.replace(p.model, flexible_modes=modes))


def dynamic_stiffness_cond(model, omega) -> np.ndarray:
    """cond(K - w^2 M + j w C) per frequency: a solve's relative error is of order cond * eps."""
    S = model.system
    return np.array(
        [np.linalg.cond(S.K - w**2 * S.M + 1j * w * S.C) for w in np.atleast_1d(omega)]
    )


def direct_h(model, omega, wheel: int | None = 0, delay_s: float = 0.0) -> dict[str, np.ndarray]:
    """H_y(jw) of every output, one scipy solve per frequency (independent of analysis.frf):
    (K - w^2 M + j w C) Q = (K_in + j w C_in) U, y = (Cq + j w Cv - w^2 Ca) Q + (Du + j w Ddu) U,
    U = e_wheel (front 0, rear 1) or, for wheel None, [1, exp(-j w tau)]."""
    S, outs = model.system, model.outputs
    rows = []
    for w in np.atleast_1d(omega):
        U = np.zeros(S.n_inputs, complex)
        if wheel is None:
            U[0], U[1] = 1.0, np.exp(-1j * w * delay_s)
        else:
            U[wheel] = 1.0
        Z = S.K - w**2 * S.M + 1j * w * S.C
        Q = scipy.linalg.solve(Z, (S.K_in + 1j * w * S.C_in) @ U)
        rows.append(
            (outs.Cq + 1j * w * outs.Cv - w**2 * outs.Ca) @ Q + (outs.Du + 1j * w * outs.Ddu) @ U
        )
    Y = np.array(rows)
    return {n: Y[:, i] for i, n in enumerate(outs.names)}


def wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


# ------------------------------------------------------------- frf --frequencies-hz and --out FILE


@pytest.fixture(scope="module")
def frf_at_given(tmp_path_factory):
    d = tmp_path_factory.mktemp("frf_given")
    freqs = [0.5, 38.0, 1.3, 7.0, 150.0]  # not sorted: the CSV keeps the order given
    res = flexride(
        "frf",
        "--frequencies-hz",
        ",".join(map(str, freqs)),
        "--flexible-modes",
        "4",
        "--plot",
        "--out",
        d / "given.csv",
    )
    return d, freqs, res


def test_frf_at_given_frequencies_equals_direct_solve(frf_at_given):
    from flexride_ros.solver.model import build_model
    from flexride_ros.studies.support import rigid_counterpart

    d, freqs, _ = frf_at_given
    cols = read_table(d / "given.csv")
    assert sorted(p.name for p in d.iterdir()) == [
        "given.csv",
        "given.png",
    ]  # --out FILE.csv: PNG beside it
    np.testing.assert_array_equal(cols["frequency_hz"], freqs)  # exactly these, nothing added
    np.testing.assert_allclose(cols["omega_rad_s"], 2 * np.pi * np.array(freqs), rtol=1e-15)
    p = paper(4)
    for key, model in (("flexible", build_model(p)), ("rigid", build_model(rigid_counterpart(p)))):
        ref = direct_h(model, cols["omega_rad_s"])
        for o in OUTS:
            if f"{key}_{o}_mag" not in cols:
                continue
            H = cols[f"{key}_{o}_mag"] * np.exp(1j * cols[f"{key}_{o}_phase_rad"])
            # 1e-12: both are LU solves of the same well-scaled 6x6 systems away from any
            # undamped resonance; the residual difference is rounding (~1e-15)
            np.testing.assert_allclose(H, ref[o], rtol=1e-12, atol=0, err_msg=f"{key} {o}")
    assert (d / "given.png").stat().st_size > 20_000


def test_frf_out_directory_form_still_works(tmp_path):
    flexride(
        "frf",
        "--points",
        "30",
        "--omega-max",
        "500",
        "--flexible-modes",
        "2",
        "--out",
        tmp_path / "dir",
    )
    assert (tmp_path / "dir" / "frf.csv").is_file()
    (tmp_path / "x.csv").mkdir()  # an existing folder named *.csv stays a folder
    flexride(
        "frf",
        "--points",
        "30",
        "--omega-max",
        "500",
        "--flexible-modes",
        "2",
        "--out",
        tmp_path / "x.csv",
    )
    assert (tmp_path / "x.csv" / "frf.csv").is_file()


# --------------------------------------------------------- the FRF figure: phase, Hz axis, markers


@pytest.fixture(scope="module")
def frf_fig(tmp_path_factory):
    from flexride_ros.studies.support import pyplot
    from flexride_ros.studies.toolkit import frf_study

    d = tmp_path_factory.mktemp("frf_fig")
    st = frf_study(paper(4), d, omega_max=3000.0, points=300, keep_figures=True)
    yield st, st.figures["frf"]
    pyplot().close(st.figures["frf"])


def _axes(fig, label):
    return next(ax for ax in fig.axes if ax.get_label() == label)


def _line(ax, gid):
    return next(ln for ln in ax.get_lines() if ln.get_gid() == gid)


def test_frf_phase_panel_is_np_angle_and_magnitude_is_h(frf_fig):
    from flexride_ros.solver.model import build_model

    _st, fig = frf_fig
    model = build_model(paper(4))
    wm = (
        2 * np.pi * np.asarray(_line(_axes(fig, "mag:bounce"), "flexible").get_xdata(), float)
    )  # axis in Hz
    ref = direct_h(model, wm)
    # two LU solves of the same system differ by rounding amplified by its condition number
    rtol = 1e-12 + 16 * np.finfo(float).eps * dynamic_stiffness_cond(model, wm)
    for o in ("bounce", "pitch", "deflection_mid"):
        ph = _line(_axes(fig, f"phase:{o}"), "flexible")
        x, y = np.asarray(ph.get_xdata(), float), np.asarray(ph.get_ydata(), float)
        ok = ~np.isnan(y)
        np.testing.assert_array_equal(2 * np.pi * x[ok], wm)  # NaN only at the wraps
        d = y[ok] - np.degrees(np.angle(ref[o]))
        edge = (
            np.abs(np.abs(y[ok]) - 180.0) < 1e-6
        )  # at +-180 either sign is np.angle's value to rounding
        d[edge] = wrap_deg(d[edge])
        np.testing.assert_allclose(
            d, 0.0, atol=1e-9
        )  # degrees, wrapped to (-180, 180] like np.angle
        mag = _line(_axes(fig, f"mag:{o}"), "flexible")
        err = np.abs(mag.get_ydata() - np.abs(ref[o])) / np.abs(ref[o])
        assert np.all(err <= rtol), (o, float(np.max(err / rtol)))
    ax = _axes(fig, "mag:bounce")
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert "Hz" in _axes(fig, "phase:accel_cg").get_xlabel()


def test_frf_natural_frequency_markers_are_not_grid_lines(frf_fig):
    from flexride_ros.solver.analysis import natural_frequencies
    from flexride_ros.solver.model import build_model
    from flexride_ros.studies.figures import NATURAL_FREQUENCY_COLOR

    st, fig = frf_fig
    f_nat = np.asarray(natural_frequencies(build_model(paper(4)))) / (2 * np.pi)
    f_nat = f_nat[f_nat <= 3000.0 / (2 * np.pi)]
    ax = _axes(fig, "mag:bounce")
    marks = [ln for ln in ax.get_lines() if ln.get_color() == NATURAL_FREQUENCY_COLOR]
    assert len(marks) == 1 and marks[0].get_marker() == 7 and marks[0].get_linestyle() == "None"
    np.testing.assert_allclose(marks[0].get_xdata(), f_nat, rtol=1e-12)
    grid = [ln for ln in ax.get_xgridlines() if ln.get_visible()]
    assert all(g.get_color() != NATURAL_FREQUENCY_COLOR for g in grid)
    texts = [t.get_text() for t in ax.texts]  # the values, labelled
    assert "1.67" in texts and "38.8" in texts
    assert fig.legends and all(
        a.get_legend() is None for a in fig.axes
    )  # legend outside the panels


def test_frf_rad_s_axis_option(tmp_path):
    from flexride_ros.studies.support import pyplot
    from flexride_ros.studies.toolkit import frf_study

    st = frf_study(paper(2), tmp_path, omega_max=500.0, points=50, axis="rad_s", keep_figures=True)
    fig = st.figures["frf"]
    cols = read_table(tmp_path / "frf.csv")
    x = _line(_axes(fig, "mag:bounce"), "flexible").get_xdata()
    np.testing.assert_allclose(np.sort(cols["omega_rad_s"]), x, rtol=1e-15)
    assert "rad/s" in _axes(fig, "phase:accel_cg").get_xlabel()
    pyplot().close(fig)


def test_frf_both_wheels_equals_delayed_sum_and_is_bounded(tmp_path):
    from flexride_ros.solver.model import build_model
    from flexride_ros.studies.support import pyplot
    from flexride_ros.studies.toolkit import COMB_POINTS_PER_PERIOD, frf_study

    V = 20.0
    st = frf_study(
        paper(2), tmp_path, omega_max=2000.0, points=200, input="both", speed=V, keep_figures=True
    )
    fig = st.figures["frf"]
    cols = read_table(tmp_path / "frf.csv")
    model = build_model(paper(2))
    tau = model.wheelbase / V
    w = cols["omega_rad_s"]
    ref = direct_h(model, w, wheel=None, delay_s=tau)
    for o in ("bounce", "pitch"):
        H = cols[f"flexible_{o}_mag"] * np.exp(1j * cols[f"flexible_{o}_phase_rad"])
        np.testing.assert_allclose(H, ref[o], rtol=1e-11)
        lo, hi = cols[f"flexible_{o}_min_mag"], cols[f"flexible_{o}_max_mag"]
        assert np.all(lo <= np.abs(H) * (1 + 1e-12)) and np.all(np.abs(H) <= hi * (1 + 1e-12))
    # the comb (period 2 pi / tau in omega) is resolved where it is drawn
    limit = st.summary["comb_drawn_to_rad_s"]
    assert limit is not None and 20 < limit < 2000
    step = np.diff(w[w <= limit])
    assert step.max() <= 2 * np.pi / tau / COMB_POINTS_PER_PERIOD * (1 + 1e-9)
    drawn = _line(_axes(fig, "mag:bounce"), "flexible")
    y = np.asarray(drawn.get_ydata(), float)
    x = np.asarray(drawn.get_xdata(), float) * 2 * np.pi
    assert np.all(np.isnan(y[x > limit])) and not np.any(np.isnan(y[x <= limit]))
    upper = _line(_axes(fig, "mag:bounce"), "flexible:max")
    assert np.all(np.asarray(upper.get_xdata()) * 2 * np.pi > limit)
    assert "the both" not in fig._suptitle.get_text() and "both wheels" in fig._suptitle.get_text()
    pyplot().close(fig)


# ------------------------------------------------------------- time responses: every curve visible


@pytest.fixture(scope="module")
def bump_fig(tmp_path_factory):
    from flexride_ros.studies.compare import compare_study
    from flexride_ros.studies.support import pyplot

    d = tmp_path_factory.mktemp("bump")
    st = compare_study(
        paper(4), "bump", d, duration=1.5, paper=True, fem_elements=24, keep_figures=True
    )
    yield d, st, st.figures["time"]
    pyplot().close(st.figures["time"])


def test_bump_figure_shows_every_curve_on_its_own_scale(bump_fig):
    d, st, fig = bump_fig
    assert (d / "compare_bump.png").stat().st_size > 50_000
    for o in ("bounce", "pitch"):
        ax = _axes(fig, f"time:{o}")
        gids = {ln.get_gid() for ln in ax.get_lines()}
        assert {"fem", "flexible", "rigid"} <= gids and not gids & {
            "paper_per_mode",
            "paper_rigid",
        }
        lo, hi = ax.get_ylim()
        for g in ("fem", "flexible", "rigid"):  # none flattened: each spans most of its axis
            y = _line(ax, g).get_ydata()
            assert np.ptp(y) > 0.6 * (hi - lo), (o, g)
        pax = _axes(fig, f"paper:{o}")  # the paper's method on a panel of its own
        assert {"paper_per_mode", "paper_rigid"} <= {ln.get_gid() for ln in pax.get_lines()}
    # the modal and FEM curves differ in style so that their agreement can be seen
    ax = _axes(fig, "time:bounce")
    fem, flex = _line(ax, "fem"), _line(ax, "flexible")
    assert fem.get_linewidth() >= 3 * flex.get_linewidth() and flex.get_zorder() > fem.get_zorder()
    assert flex.get_linestyle() != "-"
    assert fig.legends and all(a.get_legend() is None for a in fig.axes)
    # the plotted data are the CSV's
    cols = read_table(d / "compare_bump.csv")
    np.testing.assert_allclose(flex.get_ydata(), cols["flexible_bounce"] * 1e3, rtol=1e-15)


# --------------------------------------------------------------- PSD: Welch, Parseval, the Wk band


@pytest.fixture(scope="module")
def iso_run(tmp_path_factory):
    from flexride_ros.solver.frequencies import natural_frequencies
    from flexride_ros.solver.model import build_model
    from flexride_ros.studies.compare import compare_study
    from flexride_ros.studies.support import psd_run_s, pyplot

    d = tmp_path_factory.mktemp("iso")
    # long enough for 8 averaged Welch segments of the resolution the body modes need
    f1 = float(natural_frequencies(build_model(paper(4)))[0]) / (2 * np.pi)
    T = psd_run_s(f1, 1.0)
    st = compare_study(paper(4), "iso8608", d, duration=T, dt=2e-3, keep_figures=True)
    yield d, st
    for f in st.figures.values():
        pyplot().close(f)


def test_psd_integrates_to_the_variance(iso_run):
    d, st = iso_run
    t_cols, p_cols = (
        read_table(d / "compare_iso8608.csv"),
        read_table(d / "compare_iso8608_psd.csv"),
    )
    t = t_cols["time"]
    fs = 1.0 / (t[1] - t[0])
    f = p_cols["frequency_hz"]
    df = f[1] - f[0]
    nper = st.summary["psd_segment_samples"]
    assert df == pytest.approx(fs / nper, rel=1e-12)
    for key in ("flexible", "rigid"):
        for o in ("accel_cg", "pitch_acceleration"):
            x = t_cols[f"{key}_{o}"][t >= st.summary["psd_discard_s"] - 1e-12]
            power = float(
                np.sum(p_cols[f"{key}_{o}_psd"]) * df
            )  # one-sided, the full band 0..fs/2
            # Parseval, exactly: the mean over the Welch segments of their Hann-weighted variance
            w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nper) / nper)  # periodic Hann
            starts = range(0, x.size - nper + 1, nper // 2)
            seg = np.array(
                [
                    np.sum((w * (x[s : s + nper] - x[s : s + nper].mean())) ** 2) / np.sum(w**2)
                    for s in starts
                ]
            )
            assert power == pytest.approx(seg.mean(), rel=1e-10)
            # ... which estimates the signal's variance: within 4 standard errors of the mean of
            # the segment estimates (sampling error; 50 % overlapping Hann segments are nearly
            # independent for a broadband signal)
            tol = 4 * seg.std(ddof=1) / np.sqrt(seg.size)
            assert abs(power - np.var(x)) < tol, (key, o, power, np.var(x), tol)
            assert tol < 0.5 * np.var(x)  # the bound is not vacuous


def test_psd_figure_marks_the_wk_band_and_is_log_log(iso_run):
    from flexride_ros.solver.weighting import weighting_response

    d, st = iso_run
    fig = st.figures["psd"]
    assert (d / "compare_iso8608_psd.png").stat().st_size > 50_000
    p_cols = read_table(d / "compare_iso8608_psd.csv")
    ax = _axes(fig, "psd:accel_cg")
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    spans = sorted((round(p.get_x(), 9), round(p.get_x() + p.get_width(), 9)) for p in ax.patches)
    assert (0.5, 80.0) in spans and (4.0, 8.0) in spans
    ln = _line(ax, "flexible")
    f = p_cols["frequency_hz"]
    np.testing.assert_allclose(ln.get_ydata(), p_cols["flexible_accel_cg_psd"][f > 0], rtol=1e-15)
    weighted = _line(ax, "flexible:weighted")
    np.testing.assert_allclose(
        weighted.get_ydata(),
        np.abs(weighting_response("Wk", f[f > 0])) ** 2 * p_cols["flexible_accel_cg_psd"][f > 0],
        rtol=1e-12,
    )
    wk = [ln for ln in _axes(fig, "weighting").get_lines() if "Wk" in ln.get_label()]
    np.testing.assert_allclose(
        wk[0].get_ydata(), np.abs(weighting_response("Wk", wk[0].get_xdata())), rtol=1e-12
    )


# ------------------------------------------------------------------ --flexible-modes is used


def test_flexible_modes_option_reaches_the_model(tmp_path):
    import json

    from flexride_ros.solver.frequencies import natural_frequencies
    from flexride_ros.solver.model import build_model

    res = flexride(
        "modes", "--method", "system", "--count", "6", "--flexible-modes", "2", "--json"
    )
    got = json.loads(res.stdout)["omega_rad_s"]
    np.testing.assert_allclose(
        got, natural_frequencies(build_model(paper(2)), "system")[:6], rtol=1e-12
    )
    default = natural_frequencies(build_model(paper(16)), "system")[:6]
    assert got[4] > 1.05 * default[4]  # 2 bending modes (a Ritz upper bound), not 16
    flexride(
        "compare",
        "--excitation",
        "bump",
        "--duration",
        "0.5",
        "--flexible-modes",
        "2",
        "--out",
        tmp_path,
    )
    cols = read_table(tmp_path / "compare_bump.csv")
    from flexride_ros.studies.support import simulate

    _n, _u, y = simulate(paper(2), np.column_stack([cols["road_front"], cols["road_rear"]]), 1e-3)
    np.testing.assert_allclose(cols["flexible_bounce"], y[:, 0], rtol=1e-9, atol=1e-15)


# ------------------------------------------------------------------ bad values: one line, exit 2


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["frf", "--frequencies-hz", "1,x"], "--frequencies-hz"),
        (["frf", "--frequencies-hz", "1,-2"], "--frequencies-hz"),
        (["frf", "--frequencies-hz", "0"], "--frequencies-hz"),
        (["frf", "--frequencies-hz", "nan"], "--frequencies-hz"),
        (["frf", "--frequencies-hz", "1,inf"], "--frequencies-hz"),
        (["frf", "--frequencies-hz", ","], "--frequencies-hz"),
        (["frf", "--frequencies-hz", ""], "--frequencies-hz"),
        (["frf", "--frequencies-hz", "1e30"], "--frequencies-hz"),
        (["frf", "--frequencies-hz", "1,2", "--points", "50"], "--points"),
        (["frf", "--frequencies-hz", "1,2", "--omega-max", "50"], "--omega-max"),
        (["frf", "--flexible-modes", "-1"], "--flexible-modes"),
        (["frf", "--flexible-modes", "39"], "--flexible-modes"),
        (["frf", "--flexible-modes", "two"], "--flexible-modes"),
        (["compare", "--excitation", "bump", "--flexible-modes", "-1"], "--flexible-modes"),
        (["compare", "--excitation", "bump", "--flexible-modes", "1.5"], "--flexible-modes"),
        (["modes", "--flexible-modes", "-1"], "--flexible-modes"),
        (["modes", "--flexible-modes", "99"], "--flexible-modes"),
        (["frf", "--rad-s", "3"], "unrecognized"),
    ],
)
def test_bad_new_options_are_one_line_exit_2(argv, fragment, capsys, tmp_path, monkeypatch):
    from flexride_ros.cli import commands as cli

    monkeypatch.chdir(tmp_path)
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors (OneLineParser: one line)
        rc = exc.code
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in err, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_bad_option_in_a_real_process_has_no_traceback(tmp_path):
    res = flexride("frf", "--frequencies-hz", "3,abc", "--out", tmp_path / "f.csv", check=False)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr and "'abc'" in res.stderr
    res = flexride(
        "frf",
        "--frequencies-hz",
        "1",
        "--out",
        tmp_path / "nodir" / "deeper" / "f.csv",
        check=False,
    )
    assert res.returncode == 0, res.stderr  # the CSV's folder is created, like the folder form


def test_impulse_under_both_wheels_title_and_scale(tmp_path):
    """Both wheels: the title names them properly, and the y axis is scaled on the response
    outside the 0.3 s after EACH impulse (front at 0, rear at L/V), so the rigid curve is
    readable."""
    from flexride_ros.studies.compare import compare_study
    from flexride_ros.studies.support import SETTLE_S, pyplot

    st = compare_study(
        paper(2), "impulse", tmp_path, duration=1.5, input="both", speed=10.0, keep_figures=True
    )
    fig = st.figures["time"]
    title = fig._suptitle.get_text()
    assert "the both" not in title and "under both wheels" in title
    tau = st.summary["rear_delay_s"]
    ax = _axes(fig, "time:bounce")
    t = np.asarray(_line(ax, "rigid").get_xdata())
    quiet = ~(((t >= 0) & (t < SETTLE_S)) | ((t >= tau) & (t < tau + SETTLE_S)))
    peak = max(
        np.max(np.abs(np.asarray(_line(ax, g).get_ydata())[quiet])) for g in ("rigid", "flexible")
    )
    assert ax.get_ylim()[1] == pytest.approx(1.35 * peak, rel=1e-9)
    pyplot().close(fig)
