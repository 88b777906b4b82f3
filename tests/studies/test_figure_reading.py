"""The figures read right: one shared, labelled time axis; x ranges that hold the action;
every curve the legend names visible; random roads as envelopes; FRF ranges from the modes;
PSD resolution from the lowest mode; titles that name the vehicle.

Each check is computed here from the data (CSV columns, the model's natural frequencies, the
bump's geometry), not with the helpers the figures use; visibility is measured on the
rendered pixels (a curve whose removal changes no pixel of its panel is hidden).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexride_ros.config import load_preset
from flexride_ros.solver.frequencies import natural_frequencies
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import Wheel, Wheels
from flexride_ros.solver.roadio import read_table
from flexride_ros.studies.compare import compare_study
from flexride_ros.studies.support import pyplot
from flexride_ros.studies.toolkit import frf_study

pytestmark = pytest.mark.filterwarnings("ignore:model.basis = :RuntimeWarning")
TIME_KINDS = ("time", "paper", "road")


def paper(modes: int = 4, **wheels):
    p = load_preset("paper")
    p = dataclasses.replace(p, model=dataclasses.replace(p.model, flexible_modes=modes))
    if wheels:
        w = Wheel(wheels["mass"], wheels["tyre"])
        p = dataclasses.replace(p, wheels=Wheels(w, w))
    return p


def natural_hz(params) -> np.ndarray:
    return np.asarray(natural_frequencies(build_model(params))) / (2 * np.pi)


def _axes(fig, label):
    return next(ax for ax in fig.axes if ax.get_label() == label)


def _line(ax, gid):
    return next(ln for ln in ax.get_lines() if ln.get_gid() == gid)


def time_axes(fig) -> list:
    return [ax for ax in fig.axes if ax.get_label().split(":")[0] in TIME_KINDS]


def assert_one_labelled_time_axis(fig) -> None:
    """Every panel on one shared x axis and of one width; tick labels and a "time" label on
    the bottom row only."""
    axes = time_axes(fig)
    assert len(axes) >= 3
    ref = axes[0]
    assert all(ref.get_shared_x_axes().joined(ref, ax) for ax in axes)
    fig.canvas.draw()
    widths = [ax.get_position().width for ax in axes]
    assert max(widths) - min(widths) < 1e-3 * max(widths), widths
    bottom = min(ax.get_position().y0 for ax in axes)
    for ax in axes:
        is_bottom = abs(ax.get_position().y0 - bottom) < 1e-6
        labelled = any(t.get_visible() and t.get_text() for t in ax.get_xticklabels())
        assert labelled == is_bottom, ax.get_label()
        assert ("time" in ax.get_xlabel()) == is_bottom, ax.get_label()


def _render(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def hidden_lines(fig, ax, min_pixels: int = 25) -> list[str]:
    """The named lines of ``ax`` (a legend label or a gid) whose removal changes fewer than
    ``min_pixels`` pixels of the panel: hidden under the others."""
    base = _render(fig)
    h = base.shape[0]
    bb = ax.get_window_extent()
    rows = slice(max(int(h - bb.y1), 0), int(h - bb.y0))
    cols = slice(max(int(bb.x0), 0), int(bb.x1))
    hidden = []
    for ln in ax.get_lines():
        name = ln.get_gid() or ("" if ln.get_label().startswith("_") else ln.get_label())
        if not name:
            continue
        ln.set_visible(False)
        img = _render(fig)
        ln.set_visible(True)
        changed = int(np.count_nonzero(np.any(img[rows, cols] != base[rows, cols], axis=-1)))
        if changed < min_pixels:
            hidden.append(name)
    return hidden


def test_hidden_line_check_can_fail():
    """The visibility check finds a thin line drawn under a thick one of the same data."""
    plt = pyplot()
    fig, ax = plt.subplots()
    x = np.linspace(0, 1, 50)
    ax.plot(x, x**2, lw=1.0, gid="under", zorder=1)
    ax.plot(x, x**2, lw=6.0, gid="over", zorder=2)
    ax.plot(x, 1 - x, lw=1.0, gid="alone", zorder=1)
    assert hidden_lines(fig, ax) == ["under"]
    plt.close(fig)


# ------------------------------------------------------------------------------ time figures


@pytest.fixture(scope="module")
def bump_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("bump3")
    st = compare_study(paper(4), "bump", d, paper=True, fem_elements=16, keep_figures=True)
    yield d, st, st.figures["time"]
    pyplot().close(st.figures["time"])


@pytest.fixture(scope="module")
def sine_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("sine")
    st = compare_study(paper(2), "sine", d, dt=2e-3, keep_figures=True)
    yield d, st, st.figures["time"]
    pyplot().close(st.figures["time"])


@pytest.fixture(scope="module")
def impulse_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("impulse")
    st = compare_study(paper(2), "impulse", d, paper=True, keep_figures=True)
    yield d, st, st.figures["time"]
    pyplot().close(st.figures["time"])


@pytest.fixture(scope="module")
def iso_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("iso_env")
    st = compare_study(paper(2), "iso8608", d, duration=30.0, dt=2e-3, keep_figures=True)
    yield d, st
    for f in st.figures.values():
        pyplot().close(f)


@pytest.mark.parametrize("run", ["bump_run", "sine_run", "impulse_run"])
def test_time_figures_share_one_labelled_time_axis(run, request):
    _d, _st, fig = request.getfixturevalue(run)
    assert_one_labelled_time_axis(fig)


def test_iso_time_figure_shares_one_labelled_time_axis(iso_run):
    assert_one_labelled_time_axis(iso_run[1].figures["time"])


def test_road_input_is_drawn_under_every_column(bump_run):
    _d, _st, fig = bump_run
    roads = [ax for ax in time_axes(fig) if ax.get_label().startswith("road")]
    assert len(roads) == 2  # under the correct models and under the paper's method
    fig.canvas.draw()
    for ax in roads:
        assert ax.get_position().y0 == pytest.approx(min(a.get_position().y0 for a in fig.axes))


def test_bump_x_range_holds_the_action_and_not_the_idle_run(bump_run):
    d, st, fig = bump_run
    cols = read_table(d / "compare_bump.csv")
    t = cols["time"]
    V, L = st.summary["speed_mps"], build_model(paper(4)).wheelbase
    first = st.summary["bump_start_m"] / V  # the front wheel reaches the bump
    rear_off = (st.summary["bump_start_m"] + st.summary["bump_length_m"] + L) / V
    # the last time any shown response is above 10 % of its peak (a looser test than the
    # figure's own), and the time after which all stay within 1 % (the end of any motion)
    shown = [
        c
        for k, c in cols.items()
        if k.endswith(("_bounce", "_pitch", "_deflection_mid")) and np.any(c != 0)
    ]
    late10 = max(t[np.flatnonzero(np.abs(c) > 0.1 * np.max(np.abs(c)))[-1]] for c in shown)
    late1 = max(t[np.flatnonzero(np.abs(c) > 0.01 * np.max(np.abs(c)))[-1]] for c in shown)
    lo, hi = _axes(fig, "time:bounce").get_xlim()
    assert lo <= first and hi >= max(rear_off, late10)
    assert hi <= late1 + 0.1 * (late1 - first) and hi < 0.8 * t[-1]  # no idle tail
    assert first - lo < 0.1 * (hi - lo)  # no idle start either


def test_sine_x_range_runs_to_the_end_and_shows_the_rear_input(sine_run):
    d, st, fig = sine_run
    t = read_table(d / "compare_sine.csv")["time"]
    lo, hi = _axes(fig, "road").get_xlim()
    assert lo <= 0.0 and hi == pytest.approx(t[-1])  # a sine never settles
    assert lo < st.summary["rear_delay_s"] < hi


def test_impulse_x_range_starts_at_the_impulse_and_holds_the_body_motion(impulse_run):
    d, st, fig = impulse_run
    cols = read_table(d / "compare_impulse.csv")
    t = cols["time"]
    body = t >= 0.3  # the bending modes have rung out
    late = max(
        t[body][np.flatnonzero(np.abs(c[body]) > 0.1 * np.max(np.abs(c[body])))[-1]]
        for k, c in cols.items()
        if k.endswith(("_bounce", "_pitch"))
    )
    lo, hi = _axes(fig, "time:pitch").get_xlim()
    assert lo == pytest.approx(0.0, abs=1e-12) and late <= hi < t[-1]


def test_every_named_time_curve_is_visible(bump_run):
    _d, _st, fig = bump_run
    for label in ("time:bounce", "time:pitch", "time:deflection_mid", "time:accel_cg"):
        assert not hidden_lines(fig, _axes(fig, label)), label
    for label in ("paper:bounce", "paper:pitch", "paper:accel_cg", "road"):
        assert not hidden_lines(fig, _axes(fig, label)), label


def test_legend_names_only_curves_that_are_drawn(bump_run):
    _d, _st, fig = bump_run
    names = {t.get_text() for lg in fig.legends for t in lg.get_texts()}
    drawn = {ln.get_label() for ax in fig.axes for ln in ax.get_lines()}
    assert names <= drawn


def test_random_road_is_drawn_as_windowed_rms_and_peak(iso_run):
    d, st = iso_run
    fig = st.figures["time"]
    cols = read_table(d / "compare_iso8608.csv")
    t = cols["time"]
    dt = t[1] - t[0]
    f1 = natural_hz(paper(2))[0]
    n = int(round(2.0 / f1 / dt))  # windows of two periods of the lowest mode
    k = t.size // n
    for o in ("bounce", "accel_cg"):
        ax = _axes(fig, f"time:{o}")
        for ln in ax.get_lines():  # no solid band: a few points per curve, not every sample
            assert len(ln.get_xdata()) <= t.size / n + 1, (o, ln.get_gid())
        y = cols[f"flexible_{o}"][: k * n].reshape(k, n)
        scale = 1e3 if o == "bounce" else 1.0
        rms = np.sqrt(np.mean(y**2, axis=1)) * scale
        np.testing.assert_allclose(_line(ax, "flexible").get_ydata(), rms, rtol=1e-12)
        peak = np.max(np.abs(y), axis=1) * scale
        np.testing.assert_allclose(_line(ax, "flexible:peak").get_ydata(), peak, rtol=1e-12)
        assert not hidden_lines(fig, ax), o
    assert _axes(fig, "road").get_xlim() == pytest.approx((t[0], t[-1]))


# ------------------------------------------------------------------------------ FRF range


def _first_mode_above(f: np.ndarray, band: float = 80.0) -> float:
    above = f[f > band]
    return float(above[0] if above.size else f[-1])


@pytest.mark.parametrize(
    "params",
    [paper(4), load_preset("rig")],
    ids=["paper", "rig"],
)
def test_frf_range_and_markers_come_from_the_modes(params, tmp_path):
    from flexride_ros.studies.figures import NATURAL_FREQUENCY_COLOR

    st = frf_study(params, tmp_path, points=200, keep_figures=True)
    fig = st.figures["frf"]
    f = natural_hz(params)
    top = 1.5 * _first_mode_above(f)
    ax = _axes(fig, "mag:bounce")
    assert ax.get_xlim()[1] == pytest.approx(top, rel=1e-9)
    marks = next(ln for ln in ax.get_lines() if ln.get_color() == NATURAL_FREQUENCY_COLOR)
    np.testing.assert_allclose(marks.get_xdata(), f[f <= top], rtol=1e-12)
    assert len(marks.get_xdata()) <= 8  # a marker per mode in range, not a crowd
    pyplot().close(fig)


def test_two_models_with_different_modes_get_different_frf_ranges(tmp_path):
    stiff = paper(4)
    stiff = dataclasses.replace(
        stiff,
        vehicle=dataclasses.replace(stiff.vehicle, area_moment=4 * stiff.vehicle.area_moment),
    )
    tops = []
    for i, p in enumerate((paper(4), stiff)):
        st = frf_study(p, tmp_path / str(i), points=100, keep_figures=True)
        tops.append(_axes(st.figures["frf"], "mag:bounce").get_xlim()[1])
        pyplot().close(st.figures["frf"])
    assert tops[1] > 1.5 * tops[0]  # 4x the bending stiffness: bending modes 2x higher


# ------------------------------------------------------------------------------ PSD resolution


def test_psd_resolves_the_lowest_mode(iso_run):
    d, st = iso_run
    f = read_table(d / "compare_iso8608_psd.csv")["frequency_hz"]
    f1 = natural_hz(paper(2))[0]
    assert f[1] - f[0] <= f1 / 8 * (1 + 1e-9)  # 8 bins per lowest natural frequency
    assert st.summary["psd_segments"] >= 8  # and still averaged


# ------------------------------------------------------------------------------ titles


def test_titles_name_the_vehicle_with_or_without_wheels(bump_run, iso_run, tmp_path):
    _d, _st, fig = bump_run
    assert "preset paper" in fig._suptitle.get_text()
    assert "no wheels" in fig._suptitle.get_text()
    assert "preset paper" in iso_run[1].figures["psd"]._suptitle.get_text()
    wheeled = paper(2, mass=40.0, tyre=200000.0)
    st = compare_study(wheeled, "bump", tmp_path / "b", duration=1.0, keep_figures=True)
    title = st.figures["time"]._suptitle.get_text()
    assert "preset paper" in title and "40 kg wheels on 200 kN/m tyres" in title
    pyplot().close(st.figures["time"])
    st = frf_study(load_preset("rig"), tmp_path / "f", points=60, keep_figures=True)
    assert "preset rig, no wheels" in st.figures["frf"]._suptitle.get_text()
    pyplot().close(st.figures["frf"])
    other = dataclasses.replace(
        paper(2), vehicle=dataclasses.replace(paper(2).vehicle, mass=700.0)
    )
    st = frf_study(other, tmp_path / "o", points=60, keep_figures=True)
    assert "m = 700 kg" in st.figures["frf"]._suptitle.get_text()
    pyplot().close(st.figures["frf"])
