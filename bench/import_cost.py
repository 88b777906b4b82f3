"""Import cost of modules and of the CLI's start (a command, not a test).

    .venv/bin/python -m bench.import_cost [--runs N] [--modules M ...] [--base M,...]
                                          [--trees TREE ...] [--no-modules | --no-commands]

``modules``: for each module, what ``import module`` adds (ms) to ``python -X importtime -c
"import BASE; import module"``: the modules imported after BASE (the module's packages,
itself and all they import).  BASE defaults to numpy: every command imports numpy first, so
numpy's own cost is no module's.

``commands``: for each source tree (default: this one; give an older checkout, e.g. ``git
archive COMMIT | tar -x -C /tmp/old``, to compare in the same run), what ``python -m
flexride_ros.cli ARGS`` started in that tree imports (ms, the modules from the package's
on; the interpreter's own start-up before it is every tree's), for ``--help`` and a few
subcommands' ``--help``, the trees taking turns run by run; with more than one tree, each
line after the first tree's also gives the modules that tree imports and the first does not
(and the other way round) with their time, the part of the difference that is not noise.

Each figure is the sum over the modules imported of each one's least self time over ``N``
runs (other jobs on the machine only add time, and a spike in one run then costs nothing),
after one uncounted run that writes the bytecode cache (an installed package has it).
These are the figures behind the lazy-import list of docs/architecture.md ("Layers and
import rules").
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Sequence

from bench.options import positive_int

#: the candidates for an import inside a function: third-party modules, the standard-library
#: modules that functions imported, and our modules that load a listed one at their top
MODULES = (
    "dask",
    "distributed",
    "foxglove",
    "foxglove.websocket",
    "matplotlib",
    "matplotlib.pyplot",
    "mcap.reader",
    "mcap.writer",
    "mcap_ros2.decoder",
    "pandas",
    "psutil",
    "pyarrow",
    "pyarrow.parquet",
    "rerun",
    "rosbags.typesys",
    "rosbags.highlevel",
    "scipy",
    "scipy.linalg",
    "scipy.optimize",
    "scipy.integrate",
    "scipy.signal",
    "scipy.stats",
    "tqdm",
    "yaml",
    "rclpy",
    "rclpy.node",
    "std_msgs.msg",
    "sensor_msgs.msg",
    "diagnostic_msgs.msg",
    "visualization_msgs.msg",
    "ctypes",
    "dataclasses",
    "difflib",
    "fcntl",
    "hashlib",
    "inspect",
    "ipaddress",
    "json",
    "logging",
    "multiprocessing",
    "resource",
    "socket",
    "subprocess",
    "threading",
    "warnings",
    "flexride_ros.solver.model",
    "flexride_ros.config.params_file",
    "flexride_ros.studies.simulate_file",
    "flexride_ros.sweep.spec",
    "flexride_ros.ros.sim_node",
)

COMMANDS = {
    "--help": ["--help"],
    "modes --help": ["modes", "--help"],
    "simulate --help": ["simulate", "--help"],
    "spectral --help": ["spectral", "--help"],
    "frf --help": ["frf", "--help"],
    "sweep --help": ["sweep", "--help"],
}

#: bytecode cached, as an installed package has it (a first, uncounted run writes it)
_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

_LINE = re.compile(r"^import time:\s+(\d+) \|\s+(\d+) \| (\s*)(\S+)\s*$")


def _entries(stderr: str) -> list[tuple[int, int, str]]:
    """``(self us, indent, module)`` of every ``-X importtime`` line of ``stderr``, in its
    order (a module's line comes after those of the modules it imported)."""
    out = []
    for line in stderr.splitlines():
        m = _LINE.match(line)
        if m:
            out.append((int(m.group(1)), len(m.group(3)), m.group(4)))
    return out


def _least(runs: list[dict[str, int]]) -> dict[str, float]:
    """``{module: least self time (ms) over runs}`` (a load spike in one run costs nothing)."""
    names = set().union(*runs)
    return {n: min(r[n] for r in runs if n in r) / 1000 for n in names}


def _least_sum(runs: list[dict[str, int]]) -> float:
    """Sum (ms) over the modules of each one's least self time over ``runs``."""
    return sum(_least(runs).values())


def _self_times(entries: list[tuple[int, int, str]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for us, _, name in entries:
        out[name] = out.get(name, 0) + us
    return out


def module_ms(module: str, runs: int, base: str = "numpy") -> float:
    """Import time (ms) that ``module`` adds to a process that imported ``base`` (a
    comma-separated list of modules, numpy first)."""
    times = []
    for _ in range(runs + 1):
        r = subprocess.run(
            [
                sys.executable,
                "-X",
                "importtime",
                "-c",
                f"import {base}; import sys; print('@', file=sys.stderr); import {module}",
            ],
            capture_output=True,
            text=True,
            env=_ENV,
            check=False,
        )
        if r.returncode != 0:
            raise SystemExit(f"import {module} failed: {r.stderr.strip().splitlines()[-1]}")
        # everything ``import module`` added after base: its packages, itself, their imports
        times.append(_self_times(_entries(r.stderr.split("\n@\n", 1)[1])))
    return _least_sum(times[1:])


def command_ms(trees: Sequence[Path], args: list[str], runs: int) -> list[dict[str, float]]:
    """``{module: ms}`` that ``python -m flexride_ros.cli ARGS`` imports in each of
    ``trees``: the modules imported from the package's on (the interpreter's own start-up
    before it is the same for every tree).  The trees take turns, run by run."""
    times: list[list[dict[str, int]]] = [[] for _ in trees]
    for _ in range(runs + 1):
        for i, tree in enumerate(trees):
            r = subprocess.run(
                [sys.executable, "-X", "importtime", "-m", "flexride_ros.cli", *args],
                cwd=tree,
                env={**_ENV, "PYTHONPATH": str(tree)},
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                check=False,
            )
            entries = _entries(r.stderr)
            ours = next(j for j, e in enumerate(entries) if e[1] == 0 and e[2] == "flexride_ros")
            before = max((j for j in range(ours) if entries[j][1] == 0), default=-1)
            times[i].append(_self_times(entries[before + 1 :]))
    return [_least(t[1:]) for t in times]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m bench.import_cost", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--runs", type=positive_int, default=5, help="runs per figure (default 5)")
    ap.add_argument("--modules", nargs="*", default=None, help="modules (default: the list)")
    ap.add_argument(
        "--base", default="numpy", help="modules imported before each one measured (numpy)"
    )
    ap.add_argument("--trees", nargs="*", type=Path, default=None, help="source trees")
    ap.add_argument("--no-modules", action="store_true", help="only the commands")
    ap.add_argument("--no-commands", action="store_true", help="only the modules")
    a = ap.parse_args(argv)
    trees = a.trees or [Path(__file__).resolve().parents[1]]
    for tree in trees:
        if not (tree / "flexride_ros" / "cli" / "__main__.py").is_file():
            ap.error(f"{tree}: not a flexride_ros source tree (no flexride_ros/cli/__main__.py)")
    if not a.no_modules:
        for module in a.modules or MODULES:
            print(f"module  {module:40s} {module_ms(module, a.runs, a.base):8.1f} ms", flush=True)
    if not a.no_commands:
        for name, args in COMMANDS.items():
            loaded = command_ms(trees, args, a.runs)
            for tree, mods in zip(trees, loaded):
                ms = sum(mods.values())
                line = f"command {str(tree):24s} {name:18s} {ms:8.1f} ms"
                if mods is not loaded[0]:
                    # what this tree imports and the first does not, and the other way round
                    more = sorted(set(mods) - set(loaded[0]))
                    less = sorted(set(loaded[0]) - set(mods))
                    line += (
                        f"  (+{len(more)} modules {sum(mods[m] for m in more):.1f} ms,"
                        f" -{len(less)} modules {sum(loaded[0][m] for m in less):.1f} ms)"
                    )
                print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
