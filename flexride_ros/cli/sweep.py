"""``flexride sweep SPEC.yaml --out results.parquet``: a design study on Dask.

``register(subparsers)`` adds the subcommand (called from
:func:`flexride_ros.cli.commands.build_parser`).
Bad input (spec, options, an incompatible output file, an unreachable scheduler) is one
line on stderr and exit code 2; the spec is fully checked before any case runs.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from flexride_ros.cli.checks import CliError
from flexride_ros.recording.paths import OutputRefused


def _check_args(args: argparse.Namespace, out: Path) -> None:
    """The sweep's options that the option table cannot check: CliError naming the option."""
    if out.suffix.lower() != ".parquet":
        raise CliError(f"--out {args.out}: expected a .parquet file")
    if args.scheduler and args.workers is not None:
        raise CliError(
            "--workers applies to the local cluster; an existing cluster (--scheduler) has its own"
        )
    if args.scheduler and args.scheduler.startswith("tls://"):
        raise CliError(
            f"--scheduler {args.scheduler}: a TLS scheduler needs certificates (a Dask security "
            "configuration) that flexride sweep does not take; use tcp:// (e.g. through an SSH "
            "tunnel)"
        )
    if args.scheduler and not args.scheduler.startswith(("tcp://", "inproc://", "ucx://")):
        raise CliError(f"--scheduler {args.scheduler}: expected an address like tcp://HOST:PORT")
    if not 0 <= args.flush_every <= 3600:
        raise CliError(f"--flush-every must be between 0 and 3600 s, got {args.flush_every:g}")
    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise CliError(f"--plot {args.plot}: expected a .png, .pdf or .svg file")
    spec_path = Path(args.spec).resolve()
    for what, path in (("--out", out), ("--plot", Path(args.plot) if args.plot else None)):
        if path is not None and path.resolve() == spec_path:
            raise CliError(f"{what} {path} is the spec file itself")
    if out.exists() and out.is_dir():
        raise CliError(f"--out {args.out}: is a directory")
    if not out.resolve().parent.is_dir():
        raise CliError(f"--out {args.out}: the folder {out.resolve().parent} does not exist")


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run the spec's cases not yet in ``--out`` (on this process, a local cluster or
    ``--scheduler``), then merge the results and plot them with ``--plot``."""
    from flexride_ros.sweep import plot as sweep_plot
    from flexride_ros.sweep.execute import run_sweep
    from flexride_ros.sweep.spec import load_spec
    from flexride_ros.sweep.store import StoreError

    out = Path(args.out)
    _check_args(args, out)
    spec = load_spec(args.spec)
    if args.plot:
        try:
            sweep_plot.plot_kind(spec)
        except ValueError as exc:
            raise CliError(f"--plot {args.plot}: {spec.path}: {exc}") from None
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    where = args.scheduler or (
        "this process" if workers == 0 else f"a local Dask cluster of {workers} workers"
    )

    def banner() -> None:  # once --out is locked and found to hold this spec's results
        print(
            f"flexride sweep: {len(spec.cases)} cases ({spec.method}, {spec.design} over "
            f"{', '.join(spec.keys) or 'no keys'}) on {where} -> {out}",
            file=sys.stderr,
        )

    summary = run_sweep(
        spec,
        out,
        workers=workers,
        scheduler=args.scheduler,
        quiet=args.quiet,
        flush_s=args.flush_every,
        on_start=banner,
    )
    rate = summary.ran / summary.elapsed_s if summary.elapsed_s > 0 else float("nan")
    print(
        f"flexride sweep: ran {summary.ran} cases ({summary.failed} failed), "
        f"skipped {summary.skipped}, "
        f"in {summary.elapsed_s:.1f} s ({rate:.1f} cases/s); {summary.rows} rows in {out}",
        file=sys.stderr,
    )
    if args.plot:
        try:
            path = sweep_plot.plot_results(out, args.plot, spec, replace=args.replace)
        except OutputRefused:  # a ValueError whose message names --plot already
            raise
        except (StoreError, ValueError) as exc:
            raise CliError(f"--plot {args.plot}: {exc}") from None
        print(f"wrote {path}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add ``sweep`` to the ``flexride`` subparsers."""
    p = sub.add_parser(
        "sweep",
        help="parameter sweep (grid / Latin hypercube) on Dask -> Parquet",
        description="Evaluate every case of a sweep spec (see config/sweep.yaml) on a Dask "
        "cluster; "
        "cases already in --out are skipped.",
    )
    p.add_argument("spec", metavar="SPEC.yaml", help="sweep spec (YAML)")
    p.add_argument(
        "--out", required=True, metavar="FILE.parquet", help="results (appended to when it exists)"
    )
    p.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster"
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes of the local cluster (default: the number of CPUs; "
        "0 = in this process)",
    )
    p.add_argument(
        "--plot", metavar="FILE.png", help="also plot the results (Pareto front or heat map)"
    )
    p.add_argument(
        "--replace",
        action="store_true",
        help="replace an existing --plot file (a link, FIFO, device "
        "or folder never is; --out is resumed, never replaced)",
    )
    p.add_argument(
        "--flush-every",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="write finished rows to the output at most this often (default 1 s; 0 = every batch)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
