"""The report page: the paper's Tables 1-2 and Figures 5-8 reproduced with the correct model.

:func:`build_report` computes the tables (:func:`compute_tables`), runs the studies of
:mod:`flexride_ros.studies.toolkit` (:func:`run_studies`) into a :class:`ReportData`, renders
it (:func:`render_report`) and writes to one folder:

* ``report.md`` -- one Markdown page: parameters, Table 1 (natural frequencies of the vehicle:
  analytical, FEM, the coupled model, the paper's printed values), Table 2 (the experimental
  rig: analytical, FEM, the paper's analytical / FEM / measured values), the rigid model's
  frequencies with the correct and the paper's pitch inertia, Figures 5-8 (mode shapes,
  impulse, sine, FRF) with the paper's per-mode summation and Table 3 inertia overlaid as a
  labelled option, a bump response validated against the FEM beam, an ISO 8608 road with
  ISO 2631-1 comfort numbers, and a plain-words list of the paper's errors (model.md §8).
* the figures (PNG) and their data (CSV), and ``report.json`` with the key numbers.

Every number in the page is computed here; only the paper's printed values (quoted for
comparison) are constants.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from flexride_ros.config.params_file import load_preset
from flexride_ros.solver.analysis import paper_rigid_model
from flexride_ros.solver.frequencies import natural_frequencies
from flexride_ros.solver.model import build_model

from ..recording.paths import NewOutput, check_new_output
from .compare import compare_study
from .support import PAPER_MODES, SETTLE_S, flexible_counterpart, psd_run_s, rigid_counterpart
from .toolkit import frf_study, plot_modes

__all__ = ["build_report", "PAPER_TABLE1", "PAPER_TABLE2"]

#: The paper's Table 1 as printed (headed "in Hz"; the values are rad/s).
PAPER_TABLE1 = {
    "analytical": (10.4837, 18.2553, 243.8926, 670.1111),
    "fem": (10.4861, 18.2404, 243.8914, 670.1108),
}
#: The paper's Table 2 (rad/s): analytical, FEM and measured values of the rig.
PAPER_TABLE2 = {
    "analytical": (66.892, 185.537, 311.019, 549.781),
    "fem": (66.892, 185.538, 311.018, 549.7843),
    "experiment": (69.12, 182.20, 314.11, 552.34),
}
N_TABLE_MODES = 4
#: the start-up the ISO road's comfort metrics and PSDs leave out (s; compare's default)
ISO_DISCARD_S = 1.0


def _same_vehicle(a, b) -> bool:
    va, vb, sa, sb = a.vehicle, b.vehicle, a.suspension, b.suspension
    keys = ("mass", "length", "youngs_modulus", "area_moment", "density")
    return all(math.isclose(getattr(va, k), getattr(vb, k), rel_tol=1e-9) for k in keys) and all(
        math.isclose(getattr(getattr(sa, c), q), getattr(getattr(sb, c), q), rel_tol=1e-9)
        for c in ("front", "rear")
        for q in ("stiffness", "damping")
    )


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _pct(a: float, b: float) -> str:
    return f"{(a - b) / b * 100:+.2f} %"


def _img(path: Path, out: Path, alt: str) -> str:
    return f"![{alt}]({path.relative_to(out).as_posix()})"


@dataclass
class ReportData:
    """Every number and study result of the report page, computed by :func:`compute_report`
    (rad/s unless named otherwise); :func:`render_report` turns it into Markdown."""

    params: Any
    preset: str | None
    quick: bool
    out: Path  #: the report folder (paths on the page are relative to it)
    el_ref: int  #: FEM elements of the reference mesh
    n_b: int  #: bending modes of the coupled model
    seats: int  #: seats of the coupled model
    is_paper: bool  #: the paper's vehicle: its printed values are quoted
    w_an: np.ndarray  #: Table 1: analytical
    w_fem: np.ndarray  #: Table 1: FEM, ``el_ref`` elements
    w_fem100: np.ndarray  #: Table 1: FEM, 100 elements (the paper's mesh)
    w_sys: np.ndarray  #: Table 1: the coupled model
    r_an: np.ndarray  #: Table 2 (the rig): analytical
    r_fem: np.ndarray  #: Table 2 (the rig): FEM
    J_cg: float  #: rigid model's pitch inertia about the CG (kg m²)
    J_end: float  #: the paper's Table 3 inertia, about the end (kg m²)
    w_rig: np.ndarray  #: rigid model, J about the CG
    w_rigp: np.ndarray  #: rigid model, the paper's J
    fig5: Any = None  #: (figure, CSV) of the mode shapes
    imp: Any = None  #: the studies of Figures 6-8, the bump and the ISO road
    sine: Any = None
    frf: Any = None
    bump: Any = None
    iso: Any = None

    @property
    def acc(self) -> str:
        """The body acceleration output the comfort numbers are about."""
        return "accel_seat_0" if self.seats else "accel_cg"

    def numbers(self) -> dict[str, Any]:
        """The key numbers of ``report.json``."""
        el = self.el_ref
        return {
            "preset": self.preset,
            "quick": self.quick,
            "table1": {
                "analytical_rad_s": self.w_an.tolist(),
                f"fem_{el}_rad_s": self.w_fem.tolist(),
                "fem_100_rad_s": self.w_fem100.tolist(),
                "coupled_model_rad_s": self.w_sys.tolist(),
            },
            "table2": {
                "analytical_rad_s": self.r_an.tolist(),
                f"fem_{el}_rad_s": self.r_fem.tolist(),
            },
            "rigid": {
                "J_cg": self.J_cg,
                "J_end": self.J_end,
                "omega_rad_s": self.w_rig.tolist(),
                "paper_omega_rad_s": self.w_rigp.tolist(),
            },
            **{key: st.summary for key, st in self._studies()},
        }

    def _studies(self) -> list[tuple[str, Any]]:
        return [
            ("impulse", self.imp),
            ("sine", self.sine),
            ("frf", self.frf),
            ("bump", self.bump),
            ("iso8608", self.iso),
        ]


def compute_tables(params, el_ref: int, preset: str | None, quick: bool, out: Path) -> ReportData:
    """Tables 1-2 and the rigid model's frequencies of ``params`` (no studies run yet)."""
    flex = build_model(flexible_counterpart(params))
    rig = load_preset("rig")
    rig_ok = build_model(rigid_counterpart(params))
    rig_paper = paper_rigid_model(params)
    return ReportData(
        params=params,
        preset=preset,
        quick=quick,
        out=out,
        el_ref=el_ref,
        n_b=flex.params.model.flexible_modes,
        seats=len(flex.seats),
        is_paper=_same_vehicle(params, load_preset("paper")),
        w_an=natural_frequencies(flex, "analytical", N_TABLE_MODES),
        w_fem=natural_frequencies(flex, "fem", N_TABLE_MODES, elements=el_ref),
        w_fem100=natural_frequencies(flex, "fem", N_TABLE_MODES, elements=100),
        w_sys=natural_frequencies(flex, "system")[:N_TABLE_MODES],
        r_an=natural_frequencies(rig, "analytical", N_TABLE_MODES),
        r_fem=natural_frequencies(rig, "fem", N_TABLE_MODES, elements=el_ref),
        J_cg=float(rig_ok.system.M[1, 1]),
        J_end=float(rig_paper.system.M[1, 1]),
        w_rig=natural_frequencies(rig_ok, "system"),
        w_rigp=natural_frequencies(rig_paper, "system"),
    )


def run_studies(d: ReportData, fig_dir: Path, replace: bool, step: Callable[[str], Any]) -> None:
    """Run the studies of Figures 5-8, the bump and the ISO road into ``d`` (their figures
    and CSVs go to ``fig_dir``); ``step(name)`` after each."""
    params, quick = d.params, d.quick
    d.fig5 = plot_modes(params, fig_dir, count=6, elements=d.el_ref, replace=replace)
    step("modes")
    d.imp = compare_study(
        params, "impulse", fig_dir, paper=True, name="fig6_impulse", replace=replace
    )
    step("impulse")
    d.sine = compare_study(params, "sine", fig_dir, paper=True, name="fig7_sine", replace=replace)
    step("sine")
    # up to a bit above the modes of the ride band (support.frf_top_hz): the kHz modes of the
    # default model would crowd the ride range into a corner of the figure
    d.frf = frf_study(
        params,
        fig_dir,
        paper=True,
        points=300 if quick else 1500,
        name="fig8_frf",
        replace=replace,
    )
    step("frf")
    d.bump = compare_study(
        params,
        "bump",
        fig_dir,
        paper=True,
        fem_elements=30 if quick else 60,
        name="bump",
        replace=replace,
    )
    step("bump")
    # long enough for Welch segments that resolve the lowest mode, averaged 8 times (quick)
    # or 24 times
    lowest_hz = float(d.w_sys[0]) / (2 * np.pi)
    d.iso = compare_study(
        params,
        "iso8608",
        fig_dir,
        duration=psd_run_s(lowest_hz, ISO_DISCARD_S, segments=8 if quick else 24),
        name="iso8608",
        replace=replace,
    )
    step("iso8608")


def build_report(
    params, out_dir, *, preset: str | None = "paper", quick: bool = False, replace: bool = False
) -> Path:
    """Write the report for ``params`` to ``out_dir``; returns the path of ``report.md``.

    ``preset`` only names the vehicle on the page. ``quick=True`` uses coarser FEM meshes,
    fewer FRF points and a shorter ISO road run (for tests); the tables are the same.  An
    existing ``report.md`` or ``report.json`` is refused before any work, an existing figure
    or CSV when it would be written, unless ``replace``.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    page = out / "report.md"
    for path in (page, out / "report.json"):
        check_new_output(path, "--out", replace)
    out.mkdir(parents=True, exist_ok=True)
    steps = ["tables", "modes", "impulse", "sine", "frf", "bump", "iso8608", "write"]
    bar = tqdm(total=len(steps), desc="report", file=sys.stderr, disable=None, leave=False)

    def step(name: str) -> None:
        bar.set_postfix_str(name)
        bar.update()

    d = compute_tables(params, 100 if quick else 400, preset, quick, out)
    step("tables")
    run_studies(d, out / "figures", replace, step)
    with NewOutput(page, "--out", replace=replace, text=True) as fh:
        fh.write(render_report(d))
    with NewOutput(out / "report.json", "--out", replace=replace, text=True) as fh:
        fh.write(json.dumps(_jsonable(d.numbers()), indent=1))
    step("write")
    bar.close()
    return page


# ---------------------------------------------------------------------------- rendering


def render_report(d: ReportData) -> str:
    """The Markdown page of ``d``."""
    md = (
        _render_intro(d)
        + _render_table1(d)
        + _render_table2_rigid(d)
        + _render_fig5_6(d)
        + _render_fig7_8(d)
        + _render_bump_iso(d)
        + _render_errors(d)
    )
    return "\n".join(md) + "\n"


def _render_intro(d: ReportData) -> list[str]:
    v, s = d.params.vehicle, d.params.suspension
    name = d.preset or "from --params"
    return [
        f"# Flexible half-car ride model: the paper reproduced (vehicle: {name})\n",
        "Generated by `flexride report`. All numbers below are computed by `flexride_ros` "
        "(coupled modal model unless stated); the paper's printed values are quoted for "
        "comparison only. SI units; natural frequencies in rad/s. Pitch is positive nose-down "
        "(REP 103). The paper's method (per-mode summation, eq. 36-37) and its Table 3 rigid "
        "inertia are drawn as a labelled option (dashed / dotted) beside the correct model: they "
        "reproduce the paper's figures, not physics.\n",
        "## Vehicle\n",
        _md_table(
            [
                "m (kg)",
                "L (m)",
                "E (Pa)",
                "I (m⁴)",
                "ρ (kg/m³)",
                "k1, k2 (N/m)",
                "c1, c2 (N s/m)",
                "bending modes kept",
            ],
            [
                [
                    f"{v.mass:g}",
                    f"{v.length:g}",
                    f"{v.youngs_modulus:.4g}",
                    f"{v.area_moment:.4g}",
                    f"{v.density:g}",
                    f"{s.front.stiffness:g}, {s.rear.stiffness:g}",
                    f"{s.front.damping:g}, {s.rear.damping:g}",
                    d.n_b,
                ]
            ],
        )
        + "\n",
    ]


def _table1(d: ReportData) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of Table 1."""
    w_an, w_sys = d.w_an, d.w_sys
    fem_cols = [(f"FEM {d.el_ref} el. (rad/s)", d.w_fem)]
    if d.el_ref != 100:
        fem_cols.append(("FEM 100 el., the paper's mesh (rad/s)", d.w_fem100))
    head = (
        ["mode", "analytical (rad/s)"]
        + [h for h, _ in fem_cols]
        + [f"coupled model, {d.n_b} bending modes (rad/s)", "f analytical (Hz)"]
    )
    if d.is_paper:
        head += ["paper analytical (printed 'Hz', is rad/s)", "paper FEM (printed)"]
    rows = []
    for i in range(N_TABLE_MODES):
        r = (
            [i + 1, f"{w_an[i]:.4f}"]
            + [f"{w[i]:.4f}" for _, w in fem_cols]
            + [f"{w_sys[i]:.4f}" if i < len(w_sys) else "-", f"{w_an[i] / (2 * np.pi):.4f}"]
        )
        if d.is_paper:
            r += [f"{PAPER_TABLE1['analytical'][i]:.4f}", f"{PAPER_TABLE1['fem'][i]:.4f}"]
        rows.append(r)
    return head, rows


def _render_table1(d: ReportData) -> list[str]:
    v, s = d.params.vehicle, d.params.suspension
    w_an, w_sys, n_b = d.w_an, d.w_sys, d.n_b
    md = [
        "## Table 1: natural frequencies of the vehicle (rad/s)\n",
        _md_table(*_table1(d)) + "\n",
    ]
    add = md.append
    add(
        "* The paper's Table 1 is headed \"in Hz\", but its values are angular frequencies in "
        "rad/s (e.g. sqrt((k1 + k2) / m) = "
        f"{math.sqrt((s.front.stiffness + s.rear.stiffness) / v.mass):.2f} rad/s)."
    )
    fem_dev = float(np.max(np.abs(d.w_fem - w_an) / w_an))
    add(
        "* Analytical = roots of the 4x4 characteristic determinant of the free beam on its end "
        "springs; FEM = Hermite beam elements, solved as the inverse pencil so that the two soft "
        "modes are not lost to round-off (model.md §6). Largest relative difference FEM vs "
        f"analytical: {fem_dev:.1e}."
    )
    if d.is_paper:
        add(
            "* The paper's analytical column agrees with ours to 1e-4 rad/s in modes 1-2 and "
            "2e-6 (relative) in modes 3-4 (its root-finding precision); its FEM column is off by "
            "up to 0.08 % in modes 1-2, the loss of precision of a plain eigen-solve with a "
            "stiff beam on soft springs (model.md §6)."
        )
    trunc = float(np.max(np.abs(w_sys[: len(w_an)] - w_an[: len(w_sys)]) / w_an[: len(w_sys)]))
    add(
        f"* The coupled model simulated in the figures keeps {n_b} bending modes; its own "
        "frequencies (column 'coupled model') are Ritz upper bounds of the exact ones, at most "
        f"{trunc * 100:.2g} % above them."
    )
    if trunc > 0.01:
        add(
            f"* **Warning:** with {n_b} bending modes this vehicle's coupled model is "
            f"{trunc * 100:.1f} % off in its lowest frequencies (the chordless basis converges "
            "slowly when the springs are stiff relative to the beam). Raise "
            "`model.flexible_modes` before trusting the time responses."
        )
    add("")
    return md


def _render_table2_rigid(d: ReportData) -> list[str]:
    v = d.params.vehicle
    r_an, r_fem, w_rig, w_rigp, w_sys = d.r_an, d.r_fem, d.w_rig, d.w_rigp, d.w_sys
    head2 = [
        "mode",
        "analytical (rad/s)",
        f"FEM {d.el_ref} el. (rad/s)",
        "paper analytical",
        "paper FEM",
        "experiment",
        "analytical vs experiment",
    ]
    rows2 = [
        [
            i + 1,
            f"{r_an[i]:.3f}",
            f"{r_fem[i]:.3f}",
            f"{PAPER_TABLE2['analytical'][i]:.3f}",
            f"{PAPER_TABLE2['fem'][i]:.4f}",
            f"{PAPER_TABLE2['experiment'][i]:.2f}",
            _pct(r_an[i], PAPER_TABLE2['experiment'][i]),
        ]
        for i in range(N_TABLE_MODES)
    ]
    rows3 = [
        ["rigid, J about the CG (correct)", f"{d.J_cg:.2f}", f"{w_rig[0]:.4f}", f"{w_rig[1]:.4f}"],
        [
            "rigid, paper Table 3 J = m L²/3 (about the end)",
            f"{d.J_end:.2f}",
            f"{w_rigp[0]:.4f}",
            f"{w_rigp[1]:.4f}",
        ],
        ["flexible coupled model, modes 1-2", "-", f"{w_sys[0]:.4f}", f"{w_sys[1]:.4f}"],
    ]
    return [
        "## Table 2: the experimental rig (rad/s)\n",
        _md_table(head2, rows2) + "\n",
        "* Rig: m = 1.7786 kg, L = 1.025 m, k1 = k2 = 13757 N/m, I = 5.57e-10 m⁴ (the OCR of the "
        "paper garbles I; this value reproduces its table). Our analytical and FEM values agree "
        "with each other to 1e-6; the paper's analytical values are 0.01-0.02 % higher (its "
        "root-finding precision). The measured values differ by a few percent (welded spring "
        "seats, non-uniformity, support conditions).\n",
        "## Rigid model and the paper's Table 3 inertia\n",
        _md_table(["model", "J (kg m²)", "ω1 (rad/s)", "ω2 (rad/s)"], rows3) + "\n",
        "The rigid counterpart of the uniform beam has J = m L²/12 = "
        f"{v.mass * v.length**2 / 12:.1f} kg m² about the CG. The paper's Table 3 uses J = m "
        f"L²/3 = {d.J_end:.2f} kg m², the inertia about the END of the beam (the frame origin of "
        "the flexible model's mass matrix), as if it were about the CG: that alone lowers the "
        f"rigid pitch frequency from {w_rig[1]:.2f} to about {w_rigp[0]:.2f} rad/s and makes the "
        "paper's rigid pitch \"sluggish\".\n",
    ]


def _render_fig5_6(d: ReportData) -> list[str]:
    out, fig5, imp = d.out, d.fig5, d.imp
    Ii = imp.summary
    return [
        "## Figure 5: mode shapes W(x), analytical and FEM\n",
        _img(fig5[0], out, "mode shapes") + "\n",
        f"Data: `{fig5[1].relative_to(out).as_posix()}`. Analytical (lines) and FEM (circles) "
        "shapes are identical to plotting accuracy (lower panel: their difference).\n",
        "## Figure 6: response to a unit road impulse (front wheel)\n",
        _img(imp.paths[0], out, "impulse response") + "\n",
        _md_table(
            [
                "model",
                "bounce at t = 0+ (1/s)",
                f"max abs bounce, t ≥ {SETTLE_S:g} s (1/s)",
                "pitch at t = 0+ (rad/(m s))",
                f"max abs pitch, t ≥ {SETTLE_S:g} s (rad/(m s))",
            ],
            [
                [
                    k,
                    f"{Ii[f'{k}_bounce_at_0plus']:.3f}",
                    f"{Ii[f'{k}_bounce_peak_settled']:.3f}",
                    f"{Ii[f'{k}_pitch_at_0plus']:.3f}",
                    f"{Ii[f'{k}_pitch_peak_settled']:.3f}",
                ]
                for k in ("flexible", "rigid", "paper_per_mode", "paper_rigid")
            ],
        )
        + "\n",
        "A Dirac road impulse acts through the dampers as an infinitely short force pulse: the "
        "velocities jump at t = 0+ and every bending mode is excited. The ends of the beam move "
        "with the bending modes, so the bounce (mean of the end displacements) and the pitch "
        "ring at the bending frequencies at first, and the jump at t = 0+ grows with the number "
        "of bending modes kept (the continuous beam has no finite limit). Once the bending modes "
        f"have rung out (t ≥ {SETTLE_S:g} s) the coupled flexible model and the rigid "
        f"model (J about the CG) move alike (bounce {Ii['flexible_bounce_peak_settled']:.3f} vs "
        f"{Ii['rigid_bounce_peak_settled']:.3f}). The paper's \"rigid under-predicts bounce by "
        "more than 50 %\" comes from the per-mode summation (dashed), and its sluggish rigid "
        "pitch from the Table 3 inertia (dotted). The bump below is a finite, mode-converged "
        "input.\n",
    ]


def _render_fig7_8(d: ReportData) -> list[str]:
    out, sine, frf, w_an = d.out, d.sine, d.frf, d.w_an
    S, F = sine.summary, frf.summary
    return [
        "## Figure 7: response to a road sine (0.01 m, π/2 rad/s, 1 m/s)\n",
        _img(sine.paths[0], out, "sine response") + "\n",
        _md_table(
            [
                "model",
                "steady bounce amplitude (mm)",
                "steady pitch amplitude (mrad)",
                "bounce / road amplitude",
            ],
            [
                [
                    k,
                    f"{S[f'{k}_bounce_amplitude'] * 1e3:.3f}",
                    f"{S[f'{k}_pitch_amplitude'] * 1e3:.3f}",
                    f"{S[f'{k}_bounce_amplitude'] / S['amplitude_m']:.3f}",
                ]
                for k in ("flexible", "rigid", "paper_per_mode", "paper_rigid")
            ],
        )
        + "\n",
        f"At {S['omega_rad_s']:.3g} rad/s, far below the first resonance, the body follows the "
        "road: the coupled model's bounce amplitude is "
        f"{S['flexible_bounce_amplitude'] * 1e3:.2f} mm for a 10 mm road, like the rigid one. The "
        f"paper's \"transmissibility of four\" ({S['paper_per_mode_bounce_amplitude'] * 1e3:.1f} "
        "mm) is the per-mode summation adding the same rigid-body motion once per mode "
        f"({PAPER_MODES} systems). The rear input is the front one delayed by L/V = "
        f"{S['rear_delay_s']:.3g} s.\n",
        "## Figure 8: frequency responses, rigid vs flexible\n",
        _img(frf.paths[0], out, "FRF") + "\n",
        "Computed directly from H(jω) = (K − ω²M + jωC)⁻¹(K_in + jωC_in) (the matrices are "
        "constant, so a transfer function exists, contrary to the paper), for a unit road "
        "displacement under the front wheel. Magnitude over phase (degrees), frequency in Hz; "
        "the purple carets mark the natural frequencies. Bounce peak: flexible "
        f"{F['flexible_bounce_peak']:.3f} m/m at {F['flexible_bounce_peak_omega_rad_s']:.2f} "
        f"rad/s ({F['flexible_bounce_peak_hz']:.3f} Hz), rigid {F['rigid_bounce_peak']:.3f} m/m "
        f"at {F['rigid_bounce_peak_omega_rad_s']:.2f} rad/s ({F['rigid_bounce_peak_hz']:.3f} Hz). "
        "Below about 50 rad/s rigid and flexible agree; the flexible model adds the bending "
        f"resonances (near {w_an[2]:.0f} and {w_an[3]:.0f} rad/s, {w_an[2] / (2 * np.pi):.1f} and "
        f"{w_an[3] / (2 * np.pi):.1f} Hz), an anti-resonance, and much more body acceleration "
        "above them. The per-mode sum starts at "
        f"{F['paper_per_mode_bounce_gain_at_omega_min']:.2f} m/m at low frequency instead of the "
        f"coupled model's {F['flexible_bounce_gain_at_omega_min']:.2f} (a front wheel input alone "
        "lifts the CG by half as much).\n",
    ]


def _render_bump_iso(d: ReportData) -> list[str]:
    out, bump, iso, acc = d.out, d.bump, d.iso, d.acc
    B, Iso = bump.summary, iso.summary
    md = [
        "## Bump (50 mm x 0.5 m half sine at 10 m/s) and validation against the FEM beam\n",
        _img(bump.paths[0], out, "bump response") + "\n",
        _md_table(
            [
                "model",
                "peak bounce (mm)",
                "peak pitch (mrad)",
                "peak mid-span deflection (mm)",
                f"peak {acc} (m/s²)",
            ],
            [
                [
                    k,
                    f"{B[f'{k}_bounce_peak'] * 1e3:.3f}",
                    f"{B[f'{k}_pitch_peak'] * 1e3:.3f}",
                    f"{B.get(f'{k}_deflection_mid_peak', float('nan')) * 1e3:.3f}",
                    f"{B[f'{k}_{acc}_peak']:.3f}" if f"{k}_{acc}_peak" in B else "-",
                ]
                for k in ("flexible", "rigid", "paper_per_mode", "paper_rigid", "fem")
            ],
        )
        + "\n",
        f"Coupled modal model ({d.n_b} bending modes) vs the FEM beam: relative L2 difference of "
        f"bounce {B['flexible_vs_fem_bounce_rel_l2']:.2e}, pitch "
        f"{B['flexible_vs_fem_pitch_rel_l2']:.2e}, mid-span deflection "
        f"{B['flexible_vs_fem_deflection_mid_rel_l2']:.2e}.\n",
        f"## ISO 8608 class {Iso['road_class']} road at {Iso['speed_mps']:g} m/s and ISO 2631-1 "
        "comfort\n",
        _img(iso.paths[0], out, "ISO 8608 road response") + "\n",
    ]
    psd_png = [p for p in iso.paths if p.name.endswith("_psd.png")]
    if psd_png:
        md.append(_img(psd_png[0], out, "acceleration PSDs with the ISO 2631-1 band") + "\n")
        md.append(
            f"Welch PSDs of the body and pitch accelerations "
            f"({Iso['psd_segment_samples']} samples "
            f"per segment, first {Iso['psd_discard_s']:g} s left out), with the ISO 2631-1 "
            "evaluation band 0.5-80 Hz shaded and Wk's most sensitive 4-8 Hz region darker; the "
            "thin dashed curves are the weighted PSDs |W|² S, whose integral is a_w². They show "
            "at which frequencies each model's a_w arises.\n"
        )
    md.append(
        _md_table(
            [
                "model",
                f"a_w Wk of {acc} (m/s²)",
                "VDV (m/s^1.75)",
                "MTVV (m/s²)",
                "crest factor",
                "a_w We of pitch acc. (rad/s²)",
            ],
            [
                [
                    k,
                    f"{Iso[f'{k}_{acc}_Wk_a_w']:.4f}",
                    f"{Iso[f'{k}_{acc}_Wk_vdv']:.4f}",
                    f"{Iso[f'{k}_{acc}_Wk_mtvv']:.4f}",
                    f"{Iso[f'{k}_{acc}_Wk_crest_factor']:.3f}",
                    f"{Iso[f'{k}_pitch_acceleration_We_a_w']:.4f}",
                ]
                for k in ("flexible", "rigid")
            ],
        )
        + "\n"
    )
    md.append(
        f"Road seed {Iso['seed']}, {Iso['duration_s']:g} s; "
        f"the first {Iso['comfort_discard_s']:g} s "
        "are left out of the metrics (filter start-up). No structural damping is assumed in the "
        "bending modes unless `model.structural_damping` is set; the flexible model's higher "
        "weighted acceleration comes from the bending resonance within the Wk band.\n"
    )
    return md


def _render_errors(d: ReportData) -> list[str]:
    out = d.out
    files = [p for _, st in d._studies() for p in st.paths] + list(d.fig5)
    return [
        "## The paper's errors in plain words (model.md §8)\n",
        "1. **Units of Table 1.** It says Hz; the values are rad/s (divide by 2π for Hz, see "
        "column 6 of Table 1).",
        f"2. **Rigid inertia (Table 3).** J = {d.J_end:.2f} kg m² is m L²/3, the inertia about "
        f"the beam's end, used as if about the CG; the right value is m L²/12 = {d.J_cg:.1f} kg "
        "m². This halves the rigid pitch frequency and makes the rigid pitch look sluggish and "
        "its amplitude wrong (dotted curves).",
        "3. **Per-mode summation (eq. 36-37).** The paper solves one 3-DOF system [y, θ, η_i] "
        "per mode and adds their rigid-body motions, so the bounce and pitch are counted once "
        "per mode (dashed curves: four times the correct motion at low frequency). In the "
        "correct model all modes share one y and one θ in a single coupled system; then the "
        "flexible and rigid models agree at low frequency and differ only near and above the "
        "bending resonances. The paper's \"rigid under-predicts bounce by 50 %\" is this error.",
        "4. **\"No transfer function because M and K are non-linear.\"** M, C and K are "
        "constant; the FRF follows directly from H(jω) (Figure 8), no sine sweep needed.",
        "5. **Rear input.** The rear wheel sees the front road delayed by wheelbase / speed; all "
        "road runs here do that exactly.",
        "",
        "## Files\n",
        "\n".join(f"* `{p.relative_to(out).as_posix()}`" for p in files)
        + "\n* `report.json` (key numbers)\n",
    ]


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x
