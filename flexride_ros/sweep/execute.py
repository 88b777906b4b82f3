"""Run a sweep: skip the cases already in the output, evaluate the rest on Dask, write parts.

``workers=0`` evaluates in this process (no Dask); otherwise a
``dask.distributed.LocalCluster`` (worker processes, one thread each, no dashboard,
bound to 127.0.0.1) is started, or ``scheduler="tcp://HOST:PORT"`` connects to an
existing cluster whose workers can import ``flexride_ros``. Cases are sent in tasks of
consecutive cases (which share their model), with a bounded number of tasks in flight
(``as_completed``); finished rows are written as Parquet parts about every
``flush_s`` seconds. A case's result depends only on the case (the road seed is part of
it), so every way of running gives the same numbers.
"""

from __future__ import annotations

import logging
import math
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from . import store
from .metrics import evaluate_cases


class SweepRunError(RuntimeError):
    """The sweep cannot run (no scheduler, workers cannot import the package)."""


@dataclass
class SweepSummary:
    total: int  # cases in the spec
    skipped: int  # already in the output
    ran: int  # evaluated now
    failed: int  # of those, with an error
    elapsed_s: float
    workers: int
    rows: int  # rows in the output at the end


def _batches(tasks: list, size: int) -> list[list]:
    """Consecutive runs of about ``size`` tasks, cut only where the parameters change (the
    cases of one design point share their model, and their spectral roads one computation)."""
    out: list[list] = []
    start = 0
    for i in range(1, len(tasks) + 1):
        if i == len(tasks) or (i - start >= size and tasks[i]["flat"] != tasks[i - 1]["flat"]):
            out.append(tasks[start:i])
            start = i
    return out


def _progress(total: int, quiet: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc="sweep",
        unit="case",
        file=sys.stderr,
        disable=True if quiet else None,
        leave=False,
        dynamic_ncols=True,
    )


#: cases per batch in this process (``workers=0``): progress and parts are written between
#: batches, and the cases of one design point are evaluated together
IN_PROCESS_BATCH = 16

#: how long a --scheduler address may take to answer as a Dask scheduler (s)
CONNECT_TIMEOUT_S = 15.0


def _connect(client_type, scheduler: str):
    """A client of the Dask scheduler at ``scheduler``, or SweepRunError within
    :data:`CONNECT_TIMEOUT_S`: distributed bounds the TCP connect but not the handshake, so a
    listener that is no Dask scheduler (an HTTP server, a silent port) would hold it for good."""
    box: dict = {}

    def connect() -> None:
        try:
            box["client"] = client_type(scheduler, timeout=f"{CONNECT_TIMEOUT_S:g}s")
        except Exception as exc:  # noqa: BLE001 - reported below in one line
            box["error"] = exc

    t = threading.Thread(target=connect, daemon=True, name="flexride-sweep-connect")
    t.start()
    t.join(CONNECT_TIMEOUT_S + 1.0)
    if "client" in box:
        return box["client"]
    exc = box.get("error")
    if exc is None:
        raise SweepRunError(
            f"--scheduler {scheduler}: no answer as a Dask scheduler within "
            f"{CONNECT_TIMEOUT_S:g} s (is it one?)"
        )
    kind = (
        "the reply is no Dask scheduler's" if isinstance(exc, MemoryError) else type(exc).__name__
    )
    raise SweepRunError(
        f"--scheduler {scheduler}: cannot connect ({kind}: {' '.join(str(exc).split())[:200]})"
    ) from None


def cluster_config() -> dict:
    """Dask settings of the local cluster (``dask.config.set``).

    No statistical profiler (there is no dashboard to show it; a sampling thread per worker).
    The workers' glibc malloc keeps its own, dynamic thresholds: Dask's default
    ``MALLOC_TRIM_THRESHOLD_`` (64 KiB, set before the workers start) also freezes the mmap
    threshold at 128 KiB, so every numpy temporary above it is mapped and unmapped again;
    the page faults cost a sweep's spectral case about as much system time as its own CPU
    (docs/measurements.md, "Sweep measurements")."""
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    return {
        "distributed.worker.profile.enabled": False,
        "distributed.nanny.pre-spawn-environ": env,
    }


def _client(scheduler: str | None, workers: int):
    """(client, cluster or None, number of workers)."""
    from distributed import Client, LocalCluster

    if scheduler:
        client = _connect(Client, scheduler)
        n = len(client.scheduler_info().get("workers", {}))
        if n == 0:
            try:
                client.wait_for_workers(1, timeout=30)
            except (TimeoutError, OSError):
                client.close()
                raise SweepRunError(
                    f"--scheduler {scheduler}: no workers joined within 30 s"
                ) from None
            n = len(client.scheduler_info().get("workers", {}))
        return client, None, n
    import dask

    with dask.config.set(cluster_config()):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    return Client(cluster), cluster, workers


def run_sweep(
    spec,
    out: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    batch_size: int | None = None,
    flush_s: float = 1.0,
    quiet: bool = False,
    log: Callable[[str], None] | None = None,
    on_start: Callable[[], Any] | None = None,
) -> SweepSummary:
    """Evaluate the cases of ``spec`` missing from ``out``; returns a :class:`SweepSummary`.

    ``out`` is locked for the run (:class:`store.OutLock`); ``on_start()`` is called once it
    is locked and found to hold this spec's results, before any case runs.

    Raises :class:`store.StoreError` when ``out`` is locked by another run or not compatible
    with the spec, and :class:`SweepRunError` when the cluster cannot be used; a failing
    *case* is recorded.
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    out = Path(out)
    with store.OutLock(out):
        return _run_locked(
            spec,
            out,
            workers=workers,
            scheduler=scheduler,
            batch_size=batch_size,
            flush_s=flush_s,
            quiet=quiet,
            log=log,
            on_start=on_start,
        )


def _run_locked(
    spec,
    out: Path,
    *,
    workers: int,
    scheduler: str | None,
    batch_size: int | None,
    flush_s: float,
    quiet: bool,
    log: Callable[[str], None],
    on_start: Callable[[], Any] | None,
) -> SweepSummary:
    t_start = time.perf_counter()
    store.check_compatible(out, spec)
    if on_start is not None:
        on_start()
    store.consolidate(out, spec)  # fold parts left by an interrupted run into the file
    done = store.done_ids(out)
    todo = [c for c in spec.cases if c.case_id not in done]
    skipped = len(spec.cases) - len(todo)
    if skipped:
        log(f"{skipped} of {len(spec.cases)} cases already in {out}; running {len(todo)}")
    writer = store.PartWriter(out, spec)
    tasks = [c.task(spec.metrics) for c in todo]
    failed = 0
    n_workers = max(1, workers)
    buffer: list[dict] = []
    last_flush = time.monotonic()

    def collect(rows, bar) -> None:
        nonlocal failed, last_flush
        buffer.extend(rows)
        failed += sum(1 for r in rows if r.get("error"))
        bar.update(len(rows))
        if time.monotonic() - last_flush >= flush_s:
            writer.write(buffer)
            buffer.clear()
            last_flush = time.monotonic()

    try:
        if tasks and workers == 0 and not scheduler:
            with _progress(len(tasks), quiet) as bar:
                for batch in _batches(tasks, batch_size or IN_PROCESS_BATCH):
                    collect(evaluate_cases(batch), bar)
        elif tasks:
            client, cluster, n_workers = _client(scheduler, workers)
            try:
                _run_dask(client, tasks, n_workers, batch_size, collect, quiet)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
    finally:
        writer.write(buffer)
        buffer.clear()
        rows = store.consolidate(out, spec)
    return SweepSummary(
        total=len(spec.cases),
        skipped=skipped,
        ran=len(tasks),
        failed=failed,
        elapsed_s=time.perf_counter() - t_start,
        workers=0 if workers == 0 and not scheduler else n_workers,
        rows=rows,
    )


def _run_dask(
    client, tasks: list, n_workers: int, batch_size: int | None, collect, quiet: bool
) -> None:
    from distributed import as_completed

    # about eight tasks per worker, at most 32 cases each: small enough to balance and to
    # lose little on a kill, large enough that the per-task overhead (~ms) stays small
    size = batch_size or max(1, min(32, math.ceil(len(tasks) / (8 * n_workers))))
    batches = _batches(tasks, size)
    pending = iter(batches)
    in_flight = 4 * n_workers

    owner: dict = {}

    def submit(batch):
        fut = client.submit(evaluate_cases, batch, pure=False)
        owner[fut.key] = batch
        return fut

    futures = as_completed([submit(b) for _, b in zip(range(in_flight), pending)])
    with _progress(len(tasks), quiet) as bar:
        for fut in futures:
            try:
                rows = fut.result()
            except (ImportError, ModuleNotFoundError) as exc:
                raise SweepRunError(
                    f"the Dask workers cannot import the sweep code ({exc}); start them with the "
                    f"Python environment that has flexride_ros installed"
                ) from None
            except Exception as exc:  # noqa: BLE001 - a worker died: record its cases as failed
                msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:500]
                batch = owner.get(fut.key, [])
                rows = [
                    {
                        "case_id": t["case_id"],
                        **{m: math.nan for m in t["metrics"]},
                        "error": msg,
                        "elapsed_s": math.nan,
                        "worker": None,
                    }
                    for t in batch
                ]
            owner.pop(fut.key, None)
            collect(rows, bar)
            nxt = next(pending, None)
            if nxt is not None:
                futures.add(submit(nxt))
            fut.release()
