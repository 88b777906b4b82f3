"""Start-up time of the CLI (a command, not a test).

    .venv/bin/python -m bench.startup [--runs N] [TREE ...]

For each source tree (default: this one; give an older checkout, e.g. ``git worktree add
/tmp/old COMMIT``, to compare in the same run), prints the median wall time of ``N`` runs of
``python -m flexride_ros.cli ARGS`` started in that tree (``-m`` puts the tree first on
``sys.path``), for: an error found before any model is built, ``--help``, and ``modes`` on
the paper preset.  The interpreter is this one (the project's venv).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from flexride_ros.cli.checks import OneLineParser

CASES = {
    "modes --params /nonexistent (an error)": ["modes", "--params", "/nonexistent"],
    "--help": ["--help"],
    "modes (builds the paper model)": ["modes"],
}


def median_start_s(tree: Path, args: list[str], runs: int) -> float:
    """Median wall time (s) of ``runs`` runs of the CLI with ``args`` from ``tree``."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "flexride_ros.cli", *args],
            cwd=tree,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            check=False,
        )
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog="python -m bench.startup", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="runs per command and tree (default 7)")
    ap.add_argument("trees", nargs="*", type=Path, help="source trees (default: this one)")
    a = ap.parse_args(argv)
    if a.runs < 1:
        ap.error("--runs must be >= 1")
    trees = a.trees or [Path(__file__).resolve().parents[1]]
    for tree in trees:
        if not any((tree / "flexride_ros" / f).is_file() for f in ("cli.py", "cli/__main__.py")):
            ap.error(
                f"{tree}: not a flexride_ros source tree "
                "(no flexride_ros/cli.py nor cli/__main__.py)"
            )
    for tree in trees:
        for name, args in CASES.items():
            print(
                f"{str(tree):24s} {name:40s} median {median_start_s(tree, args, a.runs):.3f} s "
                f"of {a.runs}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
