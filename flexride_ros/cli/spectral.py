"""``flexride spectral``: random-road response of a vehicle from its frequency response.

``register(subparsers)`` adds the subcommand (called by :func:`flexride_ros.cli.build_parser`).
Prints a table of the weighted a_w and every output's RMS, or with ``--json`` one object
(:meth:`flexride_ros.solver.spectral.SpectralResult.to_dict`: at least ``a_w`` and ``rms``).
Bad input: one line on stderr naming the option, exit code 2.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

EXIT_USAGE = 2

__all__ = ["register", "cmd_spectral"]


class _SpectralError(Exception):
    """A user error of ``flexride spectral``: one line, exit 2."""


def _load_params(args: argparse.Namespace):
    from dataclasses import replace

    from flexride_ros.config.node_params import node_parameter_names
    from flexride_ros.solver.params import params_from_mapping, params_to_flat
    from flexride_ros.config.params_file import load_params, load_preset

    extra = tuple(node_parameter_names())
    if args.params:
        params = load_params(args.params, allowed_extra=extra)
    else:
        params = load_preset(args.preset or "paper", allowed_extra=extra)
    if args.flexible_modes is not None:
        params = replace(params, model=replace(params.model, flexible_modes=args.flexible_modes))
        params = params_from_mapping(params_to_flat(params), source="command line")
    return params


def _check(args: argparse.Namespace) -> None:
    from flexride_ros.solver.comfort import weighting_names
    from flexride_ros.solver.road import ISO8608_GD0

    if args.road_class.upper() not in ISO8608_GD0:
        raise _SpectralError(f"--road-class must be one of {', '.join(ISO8608_GD0)}, got {args.road_class!r}")
    for opt, v in (("--speed", args.speed), ("--n-min", args.n_min), ("--n-max", args.n_max)):
        if not (math.isfinite(v) and v > 0):
            raise _SpectralError(f"{opt} must be a finite number > 0, got {v:g}")
    if not args.n_min < args.n_max:
        raise _SpectralError(f"--n-min ({args.n_min:g}) must be < --n-max ({args.n_max:g}) cycles/m")
    if args.weighting.lower() not in {w.lower() for w in weighting_names()}:
        raise _SpectralError(f"--weighting must be one of {', '.join(weighting_names())}, got {args.weighting!r}")


def cmd_spectral(args: argparse.Namespace) -> int:
    """Spectral RMS / a_w of the vehicle on an ISO 8608 road at a speed."""
    from flexride_ros.solver.model import build_model
    from flexride_ros.solver.params import ParamsError
    from flexride_ros.solver.roadio import RoadFileError
    from flexride_ros.solver.spectral import spectral_response, spectral_table

    try:
        _check(args)
        params = _load_params(args)
        model = build_model(params)
        outputs = None if args.outputs is None else [o.strip() for o in args.outputs.split(",") if o.strip()]
        try:
            res = spectral_response(model, args.road_class, args.speed, n_min=args.n_min, n_max=args.n_max,
                                    outputs=outputs, weighting=args.weighting)
        except ValueError as exc:
            raise _SpectralError(f"--{exc}" if str(exc).startswith("outputs") else str(exc)) from None
    except (_SpectralError, ParamsError, RoadFileError, ValueError) as exc:
        print(f"flexride spectral: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USAGE
    if args.json:
        print(json.dumps(res.to_dict()))
    else:
        print("\n".join(spectral_table(res)))
    return 0


def register(sub) -> None:
    """Add ``spectral`` to the ``flexride`` subparsers."""
    p = sub.add_parser("spectral", help="random-road RMS and ISO 2631 a_w from H(jw) (ISO 8608 class, speed)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", help="built-in vehicle: paper (default), paper_rigid, rig")
    g.add_argument("--params", metavar="FILE", help="YAML parameters file (ROS 2 params file or plain mapping)")
    p.add_argument("--road-class", default="C", help="ISO 8608 class A..H (default C)")
    p.add_argument("--speed", type=float, default=20.0, help="vehicle speed in m/s (default 20)")
    p.add_argument("--n-min", type=float, default=0.01, help="lowest spatial frequency, cycles/m (default 0.01)")
    p.add_argument("--n-max", type=float, default=10.0, help="highest spatial frequency, cycles/m (default 10)")
    p.add_argument("--weighting", default="Wk", help="ISO 2631-1 weighting of a_w: Wk (default), Wd, Wf, We")
    p.add_argument("--outputs", metavar="NAME,...", help="outputs in the RMS table (default all)")
    p.add_argument("--flexible-modes", type=int, help="override model.flexible_modes")
    p.add_argument("--json", action="store_true", help="print one JSON object (a_w, rms, ...) on stdout")
    p.set_defaults(func=cmd_spectral)
