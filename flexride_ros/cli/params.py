"""The CLI's one way to get vehicle parameters: ``--preset`` / ``--params``, then overrides.

Shared by every ``flexride`` command that builds a model (:mod:`.commands`, :mod:`.studies`), so a
file or preset is read, checked and overridden the same way everywhere.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from flexride_ros.config.node_params import node_parameter_names
from flexride_ros.solver.params import params_from_mapping, params_to_flat

__all__ = ["node_keys", "add_params_args", "load_params_from_args"]


def node_keys() -> tuple[str, ...]:
    """Node parameter names a params file may also hold (ignored by the solver)."""
    # lazy, as the params files below: ~20 ms of start-up for the commands that read no file
    # (measured with -X importtime)

    return tuple(node_parameter_names())


#: help of ``--replace`` (every command that writes output files)
REPLACE_HELP = (
    "replace existing output files; without it an existing file is refused (a link, FIFO, "
    "device or folder never is replaced)"
)


def add_params_args(p: argparse.ArgumentParser) -> None:
    """``--preset NAME`` or ``--params FILE`` (mutually exclusive)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", help="built-in vehicle: paper (default), paper_rigid, rig")
    g.add_argument(
        "--params",
        metavar="FILE",
        help="YAML parameters file (ROS 2 params file or plain mapping)",
    )


def load_params_from_args(args: argparse.Namespace, **overrides):
    """RideParams from --preset/--params, then the ``model`` overrides given (None = not given),
    re-validated through the mapping path so overrides get the same checks as a file."""
    # lazy: the YAML reader adds ~30 ms to the start-up of every command, also of those that
    # read no parameters (--help; measured with -X importtime)
    from flexride_ros.config.params_file import load_params, load_preset

    if getattr(args, "params", None):
        params = load_params(args.params, allowed_extra=node_keys())
    else:
        params = load_preset(getattr(args, "preset", None) or "paper", allowed_extra=node_keys())
    model_kw = {k: v for k, v in overrides.items() if v is not None}
    if model_kw:
        params = replace(params, model=replace(params.model, **model_kw))
        params = params_from_mapping(params_to_flat(params), source="command line")
    return params
