"""``flexride spectral``: random-road response of a vehicle from its frequency response.

``register(subparsers)`` adds the subcommand (called by
:func:`flexride_ros.cli.commands.build_parser`).
Prints a table of the weighted a_w and every output's RMS, or with ``--json`` one object
(:meth:`flexride_ros.solver.spectral.SpectralResult.to_dict`: at least ``a_w`` and ``rms``).
Bad input: one line on stderr naming the option, exit code 2.
"""

from __future__ import annotations

import argparse
import json

from flexride_ros.cli.checks import CliError
from flexride_ros.cli.params import add_params_args, load_params_from_args
from flexride_ros.solver.comfort import weighting_names
from flexride_ros.solver.road import ISO8608_GD0

__all__ = ["register", "cmd_spectral"]


def _check(args: argparse.Namespace) -> None:
    """What the option table (:data:`~flexride_ros.cli.checks.OPTION_RULES`) cannot say."""
    # lazy, as in cmd_spectral: ~30 ms of every command's start-up (scipy.signal; measured
    # with -X importtime)

    if args.road_class.upper() not in ISO8608_GD0:
        raise CliError(
            f"--road-class must be one of {', '.join(ISO8608_GD0)}, got {args.road_class!r}"
        )
    if not args.n_min < args.n_max:
        raise CliError(f"--n-min ({args.n_min:g}) must be < --n-max ({args.n_max:g}) cycles/m")
    if args.weighting.lower() not in {w.lower() for w in weighting_names()}:
        raise CliError(
            f"--weighting must be one of {', '.join(weighting_names())}, got {args.weighting!r}"
        )


def cmd_spectral(args: argparse.Namespace) -> int:
    """Spectral RMS / a_w of the vehicle on an ISO 8608 road at a speed."""
    # lazy: the model and its analyses (scipy.linalg and the rest) add far more than 100 ms to
    # the start-up of every command (measured with -X importtime)
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.spectral import spectral_response, spectral_table

    _check(args)
    model = build_model(load_params_from_args(args, flexible_modes=args.flexible_modes))
    outputs = (
        None if args.outputs is None else [o.strip() for o in args.outputs.split(",") if o.strip()]
    )
    try:
        res = spectral_response(
            model,
            args.road_class,
            args.speed,
            n_min=args.n_min,
            n_max=args.n_max,
            outputs=outputs,
            weighting=args.weighting,
        )
    except ValueError as exc:
        raise CliError(f"--{exc}" if str(exc).startswith("outputs") else str(exc)) from None
    if args.json:
        print(json.dumps(res.to_dict()))
    else:
        print("\n".join(spectral_table(res)))
    return 0


def register(sub) -> None:
    """Add ``spectral`` to the ``flexride`` subparsers."""
    p = sub.add_parser(
        "spectral", help="random-road RMS and ISO 2631 a_w from H(jw) (ISO 8608 class, speed)"
    )
    add_params_args(p)
    p.add_argument("--road-class", default="C", help="ISO 8608 class A..H (default C)")
    p.add_argument("--speed", type=float, default=20.0, help="vehicle speed in m/s (default 20)")
    p.add_argument(
        "--n-min",
        type=float,
        default=0.01,
        help="lowest spatial frequency, cycles/m (default 0.01)",
    )
    p.add_argument(
        "--n-max",
        type=float,
        default=10.0,
        help="highest spatial frequency, cycles/m (default 10)",
    )
    p.add_argument(
        "--weighting", default="Wk", help="ISO 2631-1 weighting of a_w: Wk (default), Wd, Wf, We"
    )
    p.add_argument("--outputs", metavar="NAME,...", help="outputs in the RMS table (default all)")
    p.add_argument("--flexible-modes", type=int, help="override model.flexible_modes")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (a_w, rms, ...) on stdout"
    )
    p.set_defaults(func=cmd_spectral)
