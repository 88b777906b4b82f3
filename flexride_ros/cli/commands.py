"""``flexride``: the command-line interface of the solver, the analyses and the node.

Every subcommand reports bad input as one line on stderr and exits with code 2.
ROS is imported only by the subcommands that run nodes (``sim``, ``run``, ``skyhook``).
The node benchmark and the soak are measurement tools, not product: ``make bench-node``,
``make soak`` (top-level ``bench/``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from flexride_ros.cli.checks import (
    EXIT_USAGE,
    CliError,
    OneLineParser,
    guarded,
    reject_passthrough_extras,
    split_global_options,
)
from flexride_ros.cli.params import REPLACE_HELP, add_params_args, load_params_from_args
from flexride_ros.cli.spectral import register as register_spectral
from flexride_ros.cli.studies import register as register_studies
from flexride_ros.cli.sweep import register as register_sweep
from flexride_ros.recording.bag_reader import (
    differing_parameters,
    is_bag,
    read_bag,
    recorded_ride_params,
)
from flexride_ros.recording.paths import NewOutput
from flexride_ros.recording.table_stream import SUFFIXES
from flexride_ros.solver.checks import ROAD_MAX_ABS_M, ValidationError, check_road_values
from flexride_ros.solver.discrete import discretize
from flexride_ros.solver.frequencies import natural_frequencies as solver_frequencies
from flexride_ros.solver.limits import check_disk
from flexride_ros.solver.model import build_model
from flexride_ros.solver.params import params_from_mapping, params_to_flat
from flexride_ros.solver.road import RoadConfigError, TableSource, band_note, make_road_source
from flexride_ros.solver.roadio import RoadFileError, read_road_file
from flexride_ros.solver.statespace import export_state_space
from flexride_ros.solver.streaming import road_steps, simulate_chunked
from flexride_ros.studies.simulate_file import select_columns, simulate_to_file
from flexride_ros.studies.toolkit import plot_modes

from ..config.rcl_yaml import rcl_scalar

# ------------------------------------------------------------------------------- helpers


def _progress(total: int, desc: str):
    """A tqdm progress bar on stderr (silent for short runs and when stderr is not a tty)."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit="step",
        unit_scale=True,
        file=sys.stderr,
        disable=None if total > 200_000 else True,
        leave=False,
    )


# ------------------------------------------------------------------------------- modes


def natural_frequencies(
    params, count: int, method: str = "analytical", elements: int = 400
) -> np.ndarray:
    """Natural frequencies (rad/s, ascending) of ``params`` by ``method``:
    :func:`flexride_ros.solver.frequencies.natural_frequencies` with the options' names in its
    errors."""
    if count < 1:
        raise CliError(f"--count must be >= 1, got {count}")
    if elements < 2:
        raise CliError(f"--elements must be >= 2, got {elements}")
    try:
        return solver_frequencies(params, method, count, elements=elements)
    except ValueError as exc:
        raise CliError(f"--method {method}: {exc}") from None


def cmd_modes(args: argparse.Namespace) -> int:
    params = load_params_from_args(args, flexible_modes=args.flexible_modes)
    omega = natural_frequencies(params, args.count, args.method, args.elements)
    freq = omega / (2 * np.pi)
    if args.json:
        print(json.dumps({"omega_rad_s": omega.tolist(), "frequency_hz": freq.tolist()}))
    else:
        print(f"natural frequencies ({args.method}, model {params.model.type}):")
        print(f"{'mode':>4}  {'omega (rad/s)':>14}  {'f (Hz)':>10}")
        for i, (w, f) in enumerate(zip(omega, freq), 1):
            print(f"{i:>4}  {w:>14.6f}  {f:>10.5f}")
    if getattr(args, "plot", None):
        for path in plot_modes(
            params,
            out_dir=Path(args.plot),
            count=args.count,
            elements=args.elements,
            replace=args.replace,
        ):
            print(f"wrote {path}", file=sys.stderr)
    return 0


# ------------------------------------------------------------------------------- simulate


def simulate_road(params, t: np.ndarray, u: np.ndarray, rate_hz: float, chunk: int = 500_000):
    """Simulate ``params`` on the road ``u`` (N, 2) sampled at ``rate_hz``, ``chunk`` samples at
    a time.

    Returns ``(names, units, y)`` (all outputs in memory: for short runs; ``flexride simulate``
    streams instead, :mod:`flexride_ros.studies.simulate_file`).
    """
    model = build_model(params)
    dm = discretize(model, 1.0 / rate_hz)
    if dm.n_inputs > u.shape[1]:
        # actuator force inputs (actuators.enabled): a road file carries none -> passive (0 N)
        u = np.hstack([u, np.zeros((len(u), dm.n_inputs - u.shape[1]))])
    res = simulate_chunked(dm, u, chunk)
    return dm.output_names, dm.output_units, res.outputs


def _road_options(items: Sequence[str]) -> dict:
    """``--road-opt KEY=VALUE[,KEY=VALUE]`` (repeatable), each value typed as ROS 2 types a
    ``-p`` value or a params-file scalar (:func:`~flexride_ros.config.rcl_yaml.rcl_scalar`:
    ``20`` an int, ``4e-06`` a float, ``1_0`` and ``'20'`` strings), so the road settings
    mean the same here as in a params file.  A key may carry the node's ``road.`` prefix
    (``road.speed=10``), as the errors name the settings."""
    opts = {}
    for item in items or ():
        for part in item.split(","):
            key, sep, value = part.partition("=")
            if not sep or not key.strip():
                raise CliError(
                    f"--road-opt {part!r}: expected KEY=VALUE (e.g. road_class=C,speed=20)"
                )
            value = value.strip()
            if not value:
                raise CliError(f"--road-opt {part!r}: no value (e.g. {key.strip()}=20)")
            quoted = len(value) >= 2 and value[0] == value[-1] and value[0] in "'\""
            key = key.strip()
            opts[key[len("road.") :] if key.startswith("road.") else key] = (
                value[1:-1] if quoted else rcl_scalar(value)
            )
    return opts


def _simulate_params(args: argparse.Namespace, run, notes: list[str]):
    """Simulate's RideParams: for a recorded run (``run`` from read_bag) the recorded ones
    unless --params/--preset is given (then the keys that differ are printed); else as
    every command (--preset/--params, then --model/--flexible-modes). What it has to say goes to
    ``notes``, printed once the run succeeded (an error stays the only line on stderr)."""
    model_kw = {
        k: v
        for k, v in (("type", args.model), ("flexible_modes", args.flexible_modes))
        if v is not None
    }
    if run is None:
        return load_params_from_args(args, **model_kw)
    recorded = recorded_ride_params(run, source=args.road)
    rate = run.parameters.get("rate_hz")
    if args.rate is None:
        args.rate = 1000.0 if rate is None else float(rate)  # replay at the recorded step rate
    elif rate is not None and float(rate) != float(args.rate):
        notes.append(
            f"flexride simulate: {args.road} was recorded at rate_hz {rate}; "
            f"replaying at --rate {args.rate:g}"
        )
    if recorded is None or args.params or args.preset:
        params = load_params_from_args(args, **model_kw)
        given = f"--params {args.params}" if args.params else f"--preset {args.preset or 'paper'}"
        if recorded is None:
            notes.append(
                f"flexride simulate: {args.road} holds no recorded parameters; using {given}"
            )
            return params
        diff = differing_parameters(recorded, params)
        if diff:
            notes.append(
                f"flexride simulate: {given} differs from the parameters recorded in "
                f"{args.road} in "
                f"{len(diff)} keys: "
                + ", ".join(f"{k} (recorded {a!r}, given {b!r})" for k, (a, b) in diff.items())
            )
        else:
            notes.append(
                f"flexride simulate: {given} equals the parameters recorded in {args.road}"
            )
        return params
    notes.append(f"flexride simulate: using the parameters recorded in {args.road}")
    if model_kw:
        recorded = params_from_mapping(
            params_to_flat(replace(recorded, model=replace(recorded.model, **model_kw))),
            source="command line",
        )
    return recorded


def _recorded_run(args: argparse.Namespace):
    """The recorded run --road names (a bag directory, .mcap, .db3), or None for a road file or
    a generated road."""
    run = None
    if args.road and not args.road_opt:
        if is_bag(args.road):
            try:
                run = read_bag(args.road, front_topic=args.front_topic, rear_topic=args.rear_topic)
            except RoadFileError:
                if Path(args.road).suffix.lower() != ".mcap":
                    raise
                # a single MCAP that rosbags cannot open (torn, not ros2): the project's own MCAP
                # reader reads what it can, or names what is wrong with the file
    return run


def _simulate_source(args: argparse.Namespace, model, dm, run, notes: list[str]):
    """The road source of ``simulate`` and its start time: the recorded run, the road file
    or the generated road (--road-kind, --road-opt)."""
    try:
        if args.road:
            if args.road_opt:
                raise CliError("--road-opt applies to --road-kind, not to a road file")
            if run is not None:
                table = (
                    run.road
                )  # the same bound as every road file (roadio) and the node's topics
                check_road_values(
                    str(args.road),
                    {"front": table.front, "rear": table.rear},
                    ROAD_MAX_ABS_M,
                    where=lambda i: f"sample {i} (t = {table.time[i]:.9g} s)",
                )
            else:
                table = read_road_file(
                    args.road,
                    front_topic=args.front_topic,
                    rear_topic=args.rear_topic,
                    max_abs_m=ROAD_MAX_ABS_M,
                )
            forces = None
            if run is not None and run.forces is not None:
                if dm.n_inputs == 4:
                    f = (
                        run.forces
                    )  # the forces the node used: replayed as the model's force inputs
                    forces = (f.time, f.front, f.rear)  # on the road table's time axis
                    notes.append(
                        f"flexride simulate: replaying the actuator forces recorded in {args.road}"
                    )
                else:
                    notes.append(
                        f"flexride simulate: {args.road} holds actuator forces but the model "
                        "has no actuator inputs (actuators.enabled false): they are not applied"
                    )
            elif dm.n_inputs == 4:
                notes.append(
                    f"flexride simulate: {args.road} holds no actuator forces; replaying with 0 N"
                )
            source, t0 = (
                TableSource(table.time, table.front, table.rear, forces),
                float(table.time[0]),
            )
        else:
            opts = _road_options(args.road_opt)
            opts.setdefault("wheelbase", model.wheelbase)
            source, t0 = make_road_source(args.road_kind, duration=args.duration, **opts), 0.0
            why = band_note(source, args.rate)
            if why is not None:
                notes.append(f"flexride simulate: note: {why}")
    except RoadConfigError as exc:
        raise CliError(f"{args.road or '--road-opt'}: {exc}") from None
    return source, t0


def cmd_simulate(args: argparse.Namespace) -> int:
    """Stream the model over a road file or a generated road into --out
    (:mod:`flexride_ros.studies.simulate_file`)."""
    run, notes = _recorded_run(args), []
    params = _simulate_params(args, run, notes)
    if args.rate is None:
        args.rate = 1000.0
    if not (math.isfinite(args.rate) and 0 < args.rate <= 1e7):
        raise CliError(f"--rate must be a finite number in (0, 1e7] Hz, got {args.rate:g}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be a finite number of seconds > 0, got {args.duration:g}")
    if Path(args.out).suffix.lower() not in SUFFIXES:
        raise CliError(f"--out {args.out}: unsupported suffix (expected {', '.join(SUFFIXES)})")
    model = build_model(params)
    dm = discretize(model, 1.0 / args.rate)
    try:
        columns = select_columns(dm, args.outputs)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    source, t0 = _simulate_source(args, model, dm, run, notes)
    try:
        n = road_steps(source, dm.dt, args.duration)
    except ValueError as exc:  # an unbounded road without --duration, or too many samples
        raise CliError(f"--duration: {exc}") from None
    # before writing: a road spanning 1e6 s is 1e9 rows
    per_value = 17 if Path(args.out).suffix.lower() == ".csv" else 8
    check_disk(
        float(n) * (len(columns) + 1) * per_value,
        args.out,
        f"{n:.4g} steps x {len(columns) + 1} columns ({n / args.rate:.4g} s at {args.rate:g} Hz)",
    )
    try:
        with _progress(n, "simulate") as bar:
            summary = simulate_to_file(
                dm, source, n, args.out, columns, t0=t0, progress=bar.update
            )
    except OSError as exc:
        raise CliError(f"cannot write {args.out}: {exc}") from None
    for note in notes:
        print(note, file=sys.stderr)
    peaks = summary.peaks
    print(
        f"simulated {summary.n_steps} steps ({summary.duration_s:.3f} s at {args.rate:g} Hz, "
        f"model {params.model.type}); "
        f"peak |bounce| {peaks.get('bounce', math.nan) * 1e3:.3f} mm, peak |pitch| "
        f"{peaks.get('pitch', math.nan) * 1e3:.3f} mrad; {len(columns)} columns -> {args.out}",
        file=sys.stderr,
    )
    return 0


# ------------------------------------------------------------------------------- state space


def cmd_ss(args: argparse.Namespace) -> int:

    out = Path(args.out)
    if out.suffix.lower() not in (".npz", ".json"):
        raise CliError(f"--out {out}: use a .npz or .json file")
    params = load_params_from_args(args, type=args.model, flexible_modes=args.flexible_modes)
    model = build_model(params)
    try:
        with NewOutput(out, "--out", replace=args.replace) as fh:
            export_state_space(model, out, file=fh)
    except OSError as exc:
        raise CliError(f"{out}: cannot write: {exc.strerror or exc}") from None
    n = 2 * model.system.n_dof
    print(
        f"wrote {out}: {n} states, {model.system.n_inputs} inputs "
        f"({', '.join(model.system.input_names)}), "
        f"{len(model.outputs.names)} outputs; x = z - B1 u, x' = A x + B u, y = C x + D u + E u'",
        file=sys.stderr,
    )
    return 0


# ------------------------------------------------------------------------------- ROS-side commands


def cmd_sim(args: argparse.Namespace, rest: Sequence[str]) -> int:
    from flexride_ros.ros.sim_node import main as sim_main

    return sim_main(["flexride-sim", *rest]) or 0


def cmd_run(args: argparse.Namespace) -> int:
    """`make run`: the sim node on the built-in default road, recording a rosbag2 bag
    directory ``runs/<stamp>/`` (metadata.yaml + <stamp>_0.mcap) and ``runs/<stamp>.rrd``."""
    from flexride_ros.ros.sim_node import main as sim_main

    if args.params:  # the same loader and errors as every CLI command, before the node starts
        load_params_from_args(
            args
        )  # a plain mapping too: the node hands it to rcl as a ROS params file
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    bag_path, rrd_path = out / stamp, out / f"{stamp}.rrd"
    ros_args = [
        "--ros-args",
        "-p",
        f"duration:={args.duration}",
        "-p",
        f"record.path:={bag_path}",
        "-p",
        "rerun.mode:=save",
        "-p",
        f"rerun.path:={rrd_path}",
        "-p",
        "progress:=true",
        "-p",
        "realtime.priority:=10",
        "-p",
        "realtime.lock_memory:=true",
    ]
    if args.params:
        ros_args += ["--params-file", args.params]
    print(
        f"flexride run: {args.duration:g} s of the sim node on its default road "
        f"-> bag {bag_path}/, {rrd_path}",
        file=sys.stderr,
    )
    return sim_main(["flexride-sim", *ros_args]) or 0


def cmd_skyhook(args: argparse.Namespace, rest: Sequence[str]) -> int:
    from flexride_ros.ros.skyhook_node import main as skyhook_main

    return skyhook_main(["flexride-skyhook", *rest]) or 0


# ------------------------------------------------------------------------------- parser


def _add_modes_parser(sub) -> None:
    """The ``modes`` subcommand: natural frequencies."""
    p = sub.add_parser("modes", help="natural frequencies (analytical or FEM)")
    add_params_args(p)
    p.add_argument("--count", type=int, default=6, help="number of modes (default 6)")
    p.add_argument(
        "--method",
        choices=("analytical", "fem", "system"),
        default="analytical",
        help="analytical determinant, FEM beam, or the coupled modal system (default analytical)",
    )
    p.add_argument("--elements", type=int, default=400, help="FEM elements (default 400)")
    p.add_argument(
        "--flexible-modes",
        type=int,
        metavar="N",
        help="override model.flexible_modes (the coupled model of --method system; 1-38, "
        "0 = automatic)",
    )
    p.add_argument("--json", action="store_true", help="print only JSON on stdout")
    p.add_argument("--plot", metavar="DIR", help="also write mode-shape figures to DIR")
    p.add_argument("--replace", action="store_true", help=REPLACE_HELP)
    p.set_defaults(func=cmd_modes)


def _add_simulate_parser(sub) -> None:
    """The ``simulate`` subcommand: the model over a road, streamed to a file."""
    p = sub.add_parser(
        "simulate", help="run the model over a road file or a generated road, streaming to a file"
    )
    add_params_args(p)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument(
        "--road",
        metavar="FILE",
        help="road: .csv/.npz with time,front,rear, or a recording: rosbag2 "
        "bag directory, .mcap or .db3 (its recorded parameters unless --params/--preset)",
    )
    g.add_argument(
        "--road-kind",
        metavar="KIND",
        help="generated road (road.kind: iso8608, bump, sine, ...), "
        "sampled chunk by chunk; settings with --road-opt",
    )
    p.add_argument(
        "--road-opt",
        action="append",
        metavar="KEY=VALUE[,...]",
        help="road.* setting of --road-kind, e.g. road_class=C,speed=20,seed=1 "
        "(wheelbase: the model's); "
        "values typed as in a params file (4e1 a number, 1_0 and '20' strings)",
    )
    p.add_argument(
        "--duration", type=float, help="s to simulate (required for an unbounded generated road)"
    )
    p.add_argument(
        "--outputs",
        metavar="NAME,NAME,...",
        help="columns to write after time (road_front, road_rear, model outputs; default all)",
    )
    p.add_argument(
        "--rate", type=float, help="step rate in Hz (default: a recording's rate_hz, else 1000)"
    )
    p.add_argument("--model", choices=("flexible", "rigid"), help="override model.type")
    p.add_argument("--flexible-modes", type=int, help="override model.flexible_modes")
    p.add_argument(
        "--front-topic",
        default="road/front",
        help="MCAP topic of the front input (default road/front)",
    )
    p.add_argument(
        "--rear-topic",
        default="road/rear",
        help="MCAP topic of the rear input (default road/rear)",
    )
    p.add_argument(
        "--out", required=True, metavar="FILE", help="result file (.csv, .npz or .parquet)"
    )
    p.add_argument("--replace", action="store_true", help=REPLACE_HELP)
    p.set_defaults(func=cmd_simulate)


def _add_ss_parser(sub) -> None:
    """The ``ss`` subcommand: the continuous state space."""
    p = sub.add_parser("ss", help="export the continuous state space (A, B, C, D, E and names)")
    add_params_args(p)
    p.add_argument("--model", choices=("flexible", "rigid"), help="override model.type")
    p.add_argument("--flexible-modes", type=int, help="override model.flexible_modes")
    p.add_argument("--out", required=True, metavar="FILE", help="model.npz or model.json")
    p.add_argument("--replace", action="store_true", help=REPLACE_HELP)
    p.set_defaults(func=cmd_ss)


def _add_node_parsers(sub) -> None:
    """The subcommands of the ROS 2 nodes: ``sim``, ``run`` and ``skyhook``."""
    p = sub.add_parser(
        "sim", help="run the ROS 2 sim node (accepts --ros-args ...)", add_help=False
    )
    p = sub.add_parser(
        "run", help="the default job of `make run`: the node for DURATION s, recording"
    )
    p.add_argument("--duration", type=float, default=30.0, help="sim time in s (default 30)")
    p.add_argument(
        "--out-dir",
        default="runs",
        help="where the bag runs/<stamp>/ and runs/<stamp>.rrd go (default runs)",
    )
    p.add_argument("--params", metavar="FILE", help="ROS 2 params file for the node")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser(
        "skyhook",
        help="run the ROS 2 skyhook controller node (accepts --ros-args ...)",
        add_help=False,
    )


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="flexride",
        description="Flexible half-car ride model: solver, analyses and ROS 2 node.",
    )
    parser.add_argument(
        "--memory-limit-gb",
        type=float,
        metavar="GB",
        help="memory budget of one command (default 4, or FLEXRIDE_MEMORY_LIMIT_GB); "
        "give it before the command",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    _add_modes_parser(sub)
    _add_simulate_parser(sub)
    _add_ss_parser(sub)
    _add_node_parsers(sub)  # sim, run, skyhook

    register_studies(sub)  # road, comfort, frf, compare, report
    register_spectral(sub)  # spectral
    register_sweep(sub)  # sweep
    return parser


def _one_line_warnings(command: str) -> None:
    """Show warnings (e.g. build_model's accuracy estimate) as ``flexride CMD: warning: ...``,
    one line each, instead of Python's two-line form with a source line."""

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"flexride {command}: warning: {message}", file=file or sys.stderr)

    warnings.showwarning = show


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        argv = split_global_options(argv)  # --memory-limit-gb GB
    except ValidationError as exc:
        print(f"flexride: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    parser = build_parser()
    # pass-through commands hand everything after their name to their own parser
    passthrough = {"sim": cmd_sim, "skyhook": cmd_skyhook}
    if argv and argv[0] in passthrough:
        func, rest = passthrough[argv[0]], argv[1:]
        _one_line_warnings(argv[0])

        def call() -> int:
            reject_passthrough_extras(argv[0], rest)
            if argv[0] == "sim":  # its --params-file as the node checks it (its __node remap too)
                from flexride_ros.ros.node_main import check_params_files
                from flexride_ros.ros.sim_node import NODE_NAME

                check_params_files(rest, NODE_NAME)
            return func(argparse.Namespace(), rest)

        return guarded(argv[0], None, call)
    args = parser.parse_args(argv)
    _one_line_warnings(args.command)
    return guarded(args.command, args, lambda: args.func(args))


if __name__ == "__main__":
    sys.exit(main())
