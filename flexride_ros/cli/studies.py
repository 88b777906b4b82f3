"""``flexride`` subcommands of the ride analysis toolkit: road, comfort, frf, compare, report.

``register(subparsers)`` adds the five subcommands to the ``flexride`` parser
(:mod:`flexride_ros.cli.commands` calls it in ``build_parser``); each sets ``func`` to a handler
``handler(args) -> int``.  Handlers raise the package's error types; the CLI's guard
(:func:`flexride_ros.cli.checks.guarded`) prints them as one line, exit code 2, and removes
what the failed run created.  Diagnostics go to stderr; stdout carries only the requested
data (``comfort --json`` prints nothing but the JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from flexride_ros.cli.checks import number_list
from flexride_ros.cli.params import REPLACE_HELP, add_params_args, load_params_from_args
from flexride_ros.solver.checks import check_finite_result
from flexride_ros.solver.model import build_model
from flexride_ros.studies.comfort_input import comfort_of_input, recorded_comfort
from flexride_ros.studies.compare import compare_study
from flexride_ros.studies.report import build_report
from flexride_ros.studies.support import EXCITATIONS
from flexride_ros.studies.toolkit import (
    FRF_OMEGA_MIN_RAD_S,
    FRF_POINTS,
    frf_out_paths,
    frf_study,
    write_road,
)

__all__ = ["register", "cmd_road", "cmd_comfort", "cmd_frf", "cmd_compare", "cmd_report"]


# ---------------------------------------------------------------------------- helpers


def _load_params(args: argparse.Namespace):
    """--preset/--params, then --flexible-modes where the command has it: the CLI's one loader
    (:func:`flexride_ros.cli.params.load_params_from_args`, as ``simulate`` and ``ss``)."""
    return load_params_from_args(args, flexible_modes=getattr(args, "flexible_modes", None))


def _add_flexible_modes_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--flexible-modes",
        type=int,
        metavar="N",
        help="override model.flexible_modes (bending modes of the flexible model, 1-38, "
        "0 = automatic)",
    )


def _report_paths(paths) -> None:
    for p in paths:
        print(f"wrote {p}", file=sys.stderr)


def _json_safe(d: dict) -> dict:
    return {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()
    }


# ---------------------------------------------------------------------------- handlers


def cmd_road(args: argparse.Namespace) -> int:
    """Write a seeded ISO 8608 road: ``x,z`` or, with --speed and --rate, ``time,front,rear``."""
    wheelbase = None
    if args.speed is not None or args.rate is not None:
        wheelbase = build_model(_load_params(args)).wheelbase
    path, cols = write_road(
        args.out,
        road_class=args.road_class,
        length=args.length,
        dx=args.dx,
        seed=args.seed,
        speed=args.speed,
        rate=args.rate,
        wheelbase=wheelbase,
        duration=args.duration,
        n_min=args.n_min,
        n_max=args.n_max,
        replace=args.replace,
    )
    if "time" in cols:
        print(
            f"ISO 8608 class {args.road_class.upper()} road, seed {args.seed}: "
            f"{len(cols['time'])} samples, "
            f"{cols['time'][-1]:.3f} s at {args.rate:g} Hz, V = {args.speed:g} m/s, "
            f"rear delayed by "
            f"{wheelbase / args.speed:.6g} s (wheelbase {wheelbase:g} m) -> {path}",
            file=sys.stderr,
        )
    else:
        z = cols["z"]
        print(
            f"ISO 8608 class {args.road_class.upper()} road, seed {args.seed}: {len(z)} samples "
            f"over {args.length:g} m (dx {args.dx:g} m), "
            f"rms {float((z**2).mean()) ** 0.5 * 1e3:.3f} mm -> {path}",
            file=sys.stderr,
        )
    return 0


def cmd_comfort(args: argparse.Namespace) -> int:
    """ISO 2631-1 metrics of one column of a uniformly sampled time table or a recorded run."""
    with np.errstate(
        over="ignore", invalid="ignore"
    ):  # an overflow is reported below, as an error
        m = comfort_of_input(args.input, args.column, args.weighting, discard_s=args.discard)
    # a non-finite metric is an error, never printed
    check_finite_result(
        {k: getattr(m, k) for k in ("a_w", "vdv", "mtvv")},
        f"{args.input}: column {args.column}",
        cause="the values are too large for the metrics (they overflow)",
    )
    if args.json:
        print(json.dumps(_json_safe(m.as_dict())))
        return 0
    unit, vdv_unit = ("rad/s²", "rad/s^1.75") if m.weighting == "We" else ("m/s²", "m/s^1.75")
    print(
        f"{args.input}: column {args.column}, weighting {m.weighting}, fs {m.fs_hz:g} Hz, "
        f"{m.duration_s:.3f} s evaluated"
    )
    print(f"  a_w          {m.a_w:.6g} {unit}  (weighted r.m.s.)")
    print(f"  VDV          {m.vdv:.6g} {vdv_unit}")
    if m.a_w > 0.0:
        print(
            f"  MTVV         {m.mtvv:.6g} {unit}  (max 1 s running r.m.s., "
            f"at {m.mtvv_time_s:.3f} s)"
        )
        print(f"  crest factor {m.crest_factor:.4g}")
    else:  # peak / a_w is 0/0, and a maximum of a zero running r.m.s. has no time
        print(f"  MTVV         {m.mtvv:.6g} {unit}  (max 1 s running r.m.s.)")
        print("  crest factor n/a (the weighted signal is zero)")
    node = recorded_comfort(args.input)  # a recording: the node's own running meter, as published
    if node is not None:
        print(
            f"  node's comfort topic (accel_cg, Wk, from its first step; "
            f"last of {node.messages} messages, "
            f"at {node.time_s:.3f} s): a_w {node.a_w:.6g} m/s², MTVV {node.mtvv:.6g} m/s², "
            f"VDV {node.vdv:.6g} m/s^1.75"
        )
    if m.crest_factor > 9 or m.mtvv_ratio > 1.5 or m.vdv_ratio > 1.75:
        print(
            "  note: ISO 2631-1 6.2.1/6.3.3 thresholds exceeded (crest > 9, MTVV/a_w > 1.5 or "
            "VDV/(a_w T^0.25) > 1.75): report the additional methods (MTVV, VDV)"
        )
    return 0


def cmd_frf(args: argparse.Namespace) -> int:
    """FRFs rigid vs flexible (direct H(jw)); PNG (with --plot) and CSV."""
    params = _load_params(args)
    freqs = number_list(args.frequencies_hz, "--frequencies-hz") if args.frequencies_hz else None
    csv, _png = frf_out_paths(args.out)
    st = frf_study(
        params,
        csv.parent,
        omega_min=args.omega_min or FRF_OMEGA_MIN_RAD_S,
        omega_max=args.omega_max,
        points=args.points or FRF_POINTS,
        frequencies_hz=freqs,
        input=args.input,
        speed=args.speed,
        paper=args.paper_method,
        plot=args.plot,
        name=csv.stem,
        axis="rad_s" if args.rad_s else "hz",
        replace=args.replace,
    )
    # a non-finite result is an error, never printed
    check_finite_result(
        st.summary, "frf", cause="the frequency range or the parameters overflow the response"
    )
    _report_paths(st.paths)
    s = st.summary
    print(
        f"bounce FRF peak: flexible {s['flexible_bounce_peak']:.4g} m/m "
        f"at {s['flexible_bounce_peak_hz']:.4g} Hz "
        f"({s['flexible_bounce_peak_omega_rad_s']:.4g} rad/s), "
        f"rigid {s['rigid_bounce_peak']:.4g} m/m at "
        f"{s['rigid_bounce_peak_hz']:.4g} Hz ({s['rigid_bounce_peak_omega_rad_s']:.4g} rad/s), "
        f"{s['points']} frequencies",
        file=sys.stderr,
    )
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Time responses rigid vs flexible under one excitation; PNG (with --plot) and CSV."""
    params = _load_params(args)
    kw = dict(
        dt=args.dt,
        duration=args.duration,
        speed=args.speed,
        input=args.input,
        road_class=args.road_class,
        seed=args.seed,
        paper=args.paper_method,
        fem_elements=args.fem_elements,
        plot=args.plot,
        replace=args.replace,
    )
    if args.amplitude is not None:
        kw["amplitude"] = args.amplitude
    if args.omega is not None:
        kw["omega"] = args.omega
    st = compare_study(params, args.excitation, args.out, **kw)
    # a non-finite result is an error, never printed
    check_finite_result(
        st.summary, "compare", cause="the excitation or the parameters overflow the response"
    )
    _report_paths(st.paths)
    s = st.summary
    for key in ("flexible", "rigid", "paper_per_mode", "paper_rigid", "fem"):
        if f"{key}_bounce_peak" in s:
            extra = ""
            if f"{key}_bounce_amplitude" in s:
                extra = f", steady bounce amplitude {s[f'{key}_bounce_amplitude'] * 1e3:.4g} mm"
            print(
                f"{key:>15}: peak |bounce| {s[f'{key}_bounce_peak']:.4g}, "
                f"peak |pitch| {s[f'{key}_pitch_peak']:.4g}"
                f"{extra} (SI units)",
                file=sys.stderr,
            )
    if args.json:
        print(json.dumps(_json_safe(s)))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """The report page (Markdown) reproducing the paper's Tables 1-2 and Figures 5-8."""
    params = _load_params(args)
    path = build_report(
        params,
        args.out,
        preset=None if args.params else (args.preset or "paper"),
        quick=args.quick,
        replace=args.replace,
    )
    print(f"wrote {path}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------- parser


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def _add_road_parser(subparsers) -> None:
    """The ``road`` subcommand: a seeded ISO 8608 road file."""
    p = subparsers.add_parser(
        "road", help="write a seeded ISO 8608 road profile (x,z) or road file (time,front,rear)"
    )
    add_params_args(p)
    p.add_argument(
        "--class",
        dest="road_class",
        default="C",
        type=str.upper,
        choices=list("ABCDEFGH"),
        help="ISO 8608 class A-H (default C)",
    )
    p.add_argument(
        "--length",
        type=_positive_float,
        default=1000.0,
        help="road length in m, the period it repeats with (default 1000; 10 .. 1e7; "
        "below 1 / --n-min the band starts at 1 / length)",
    )
    p.add_argument(
        "--dx", type=_positive_float, default=0.05, help="sample spacing in m (default 0.05)"
    )
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument(
        "--n-min",
        type=_positive_float,
        default=0.01,
        help="lowest spatial frequency, cycles/m (default 0.01)",
    )
    p.add_argument(
        "--n-max",
        type=_positive_float,
        default=None,
        help="highest spatial frequency, cycles/m (default min(10, 1/(2 dx)))",
    )
    p.add_argument(
        "--speed", type=_positive_float, help="m/s: write time,front,rear (needs --rate)"
    )
    p.add_argument(
        "--rate",
        type=_positive_float,
        help="Hz: sample rate of the time-domain road (needs --speed)",
    )
    p.add_argument(
        "--duration", type=_positive_float, help="s, time-domain length (default length / speed)"
    )
    p.add_argument("--out", required=True, metavar="FILE", help="output .csv or .npz")
    p.add_argument("--replace", action="store_true", help=REPLACE_HELP)
    p.set_defaults(func=cmd_road)


def _add_comfort_parser(subparsers) -> None:
    """The ``comfort`` subcommand: ISO 2631-1 metrics of a column or a recorded run."""
    p = subparsers.add_parser(
        "comfort", help="ISO 2631-1 comfort metrics of a column of a time table or a recorded run"
    )
    p.add_argument(
        "--in",
        dest="input",
        required=True,
        metavar="FILE",
        help=".csv/.npz/.parquet with a uniformly sampled 'time' column (s), or a recorded run "
        "(bag directory, .mcap, .db3: columns accel_cg, accel_seat_<i> of body_acceleration)",
    )
    p.add_argument("--column", required=True, help="signal column (m/s^2; rad/s^2 for We)")
    p.add_argument(
        "--weighting",
        default="Wk",
        help="Wk (vertical, default), Wd (horizontal), We (rotational), Wf",
    )
    p.add_argument(
        "--discard",
        type=float,
        default=0.0,
        metavar="S",
        help="leave the first S seconds (filter start-up) out of the metrics (default 0)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help='print only {"a_w", "vdv", "mtvv", "crest_factor"} as JSON on stdout '
        '(crest_factor null when the weighted signal is zero: 0/0)',
    )
    p.set_defaults(func=cmd_comfort)


def _add_frf_parser(subparsers) -> None:
    """The ``frf`` subcommand: frequency responses rigid vs flexible."""
    p = subparsers.add_parser(
        "frf", help="frequency responses rigid vs flexible (direct H(jw)), PNG + CSV"
    )
    add_params_args(p)
    _add_flexible_modes_arg(p)
    p.add_argument(
        "--plot",
        action="store_true",
        help="write the PNG figure: magnitude over phase, natural frequencies marked "
        "(the CSV is always written)",
    )
    p.add_argument(
        "--out",
        default="studies",
        metavar="DIR|FILE.csv",
        help="a path ending in .csv that is not an existing folder names the CSV "
        "(the PNG beside it, same name, .png); anything else is a folder for frf.csv and "
        "frf.png (default studies)",
    )
    p.add_argument("--replace", action="store_true", help=REPLACE_HELP)
    p.add_argument(
        "--rad-s",
        action="store_true",
        help="figure frequency axis in rad/s (default Hz; the CSV has both "
        "frequency_hz and omega_rad_s)",
    )
    p.add_argument(
        "--input",
        choices=("front", "rear", "both"),
        default="front",
        help="road input: front wheel (default), rear wheel, or both (rear delayed by L/--speed)",
    )
    p.add_argument(
        "--speed",
        type=_positive_float,
        help="m/s, rear delay for --input both (default: in phase)",
    )
    p.add_argument(
        "--frequencies-hz",
        metavar="F1,F2,...",
        help="compute exactly at these frequencies (Hz, comma-separated, each > 0; "
        "CSV rows in this order, nothing added); excludes --omega-min, --omega-max and "
        "--points",
    )
    p.add_argument(
        "--omega-min", type=_positive_float, help=f"rad/s (default {FRF_OMEGA_MIN_RAD_S:g})"
    )
    p.add_argument(
        "--omega-max",
        type=_positive_float,
        help="rad/s (default 1.5x the first natural frequency above 80 Hz, or the highest)",
    )
    p.add_argument(
        "--points",
        type=int,
        help=f"log-spaced frequencies (default {FRF_POINTS}; plus points around "
        "the resonances and, for --input both with --speed, enough to draw the wheelbase comb)",
    )
    p.add_argument(
        "--paper-method",
        action="store_true",
        help="overlay the paper's per-mode summation and Table 3 rigid inertia (labelled errors)",
    )
    p.set_defaults(func=cmd_frf)


def _add_compare_parser(subparsers) -> None:
    """The ``compare`` subcommand: time responses rigid vs flexible."""
    p = subparsers.add_parser(
        "compare", help="time responses rigid vs flexible (impulse, sine, bump, ISO road)"
    )
    add_params_args(p)
    _add_flexible_modes_arg(p)
    p.add_argument("--excitation", required=True, choices=EXCITATIONS)
    p.add_argument(
        "--plot",
        action="store_true",
        help="write the PNG figure (the CSV is always written); for iso8608 and runs of 60 s "
        "or more also <name>_psd.png, Welch PSDs of the accelerations with the ISO 2631-1 band "
        "(and its CSV)",
    )
    p.add_argument(
        "--out", default="studies", metavar="DIR", help="output folder (default studies)"
    )
    p.add_argument("--replace", action="store_true", help=REPLACE_HELP)
    p.add_argument(
        "--dt", type=_positive_float, default=1e-3, help="time step in s (default 0.001)"
    )
    p.add_argument(
        "--duration",
        type=_positive_float,
        help="s (default impulse 5, sine 30, bump 3, iso8608 10)",
    )
    p.add_argument(
        "--speed",
        type=_positive_float,
        help="m/s (default sine 1, bump 10, iso8608 20; impulse: none, i.e. one wheel)",
    )
    p.add_argument(
        "--input",
        choices=("front", "rear", "both"),
        help="impulse only: front (default), rear, or both (rear delayed by L/--speed)",
    )
    p.add_argument("--amplitude", type=float, help="sine amplitude in m (default 0.01)")
    p.add_argument(
        "--omega", type=_positive_float, help="sine angular frequency in rad/s (default pi/2)"
    )
    p.add_argument(
        "--class",
        dest="road_class",
        default="C",
        type=str.upper,
        choices=list("ABCDEFGH"),
        help="iso8608: road class (default C)",
    )
    p.add_argument("--seed", type=int, default=1, help="iso8608: seed (default 1)")
    p.add_argument(
        "--paper-method",
        action="store_true",
        help="overlay the paper's per-mode summation and Table 3 rigid inertia (labelled errors)",
    )
    p.add_argument(
        "--fem-elements",
        type=int,
        default=0,
        help="also run the full FEM beam with this many elements (validation; default off)",
    )
    p.add_argument("--json", action="store_true", help="print the key numbers as JSON on stdout")
    p.set_defaults(func=cmd_compare)


def _add_report_parser(subparsers) -> None:
    """The ``report`` subcommand: the Markdown report page."""
    p = subparsers.add_parser(
        "report", help="Markdown report reproducing the paper's Tables 1-2 and Figures 5-8"
    )
    add_params_args(p)
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (report.md, figures, CSV)"
    )
    p.add_argument("--replace", action="store_true", help=REPLACE_HELP)
    p.add_argument(
        "--quick", action="store_true", help="coarser grids and shorter runs (for tests)"
    )
    _add_flexible_modes_arg(p)
    p.set_defaults(func=cmd_report)


def register(subparsers) -> None:
    """Add ``road``, ``comfort``, ``frf``, ``compare`` and ``report`` to ``subparsers``."""
    _add_road_parser(subparsers)
    _add_comfort_parser(subparsers)
    _add_frf_parser(subparsers)
    _add_compare_parser(subparsers)
    _add_report_parser(subparsers)
