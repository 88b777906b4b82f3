"""Sweep results in Parquet: one row per case, written in parts so that a kill keeps the work.

Layout: the results file ``OUT.parquet`` and, while a sweep runs, a folder
``OUT.parquet.parts/`` of part files (each written as a new file through
:class:`~flexride_ros.recording.paths.NewOutput`, so a part is either complete or absent).
At the end of a run (and at the start of a resumed one) the file and the parts are merged
into a new file that replaces ``OUT.parquet`` atomically; only then are the merged parts
deleted. A reader (:func:`read_results`) takes the file and any parts, keeping the first row
of each ``case_id``, so every state a kill can leave reads as the cases done so far.

Columns: ``case_id`` (string, a hash of everything that determines the case's result), the
swept keys (their solver names), ``method``, ``road_class``, ``speed_mps``, ``seed`` (null
for spectral), one float64 column per metric (NaN when the case failed), ``error`` (null or
one line), ``elapsed_s`` (wall time of the case on its worker), ``worker`` (``host:pid`` of
the process that evaluated it), ``warning`` (null or the solver's warnings for the case in
one line) and ``run_id`` (the invocation that computed the row). Schema metadata:
``flexride.sweep.spec`` (the spec's YAML text), ``flexride.sweep.versions`` (JSON:
flexride_ros, numpy, scipy, dask, distributed, pyarrow), ``flexride.sweep.metrics`` and
``flexride.sweep.method``.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import uuid
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

import flexride_ros
from flexride_ros.recording.paths import NOFOLLOW, NewOutput

META_SPEC = b"flexride.sweep.spec"
META_VERSIONS = b"flexride.sweep.versions"
META_METRICS = b"flexride.sweep.metrics"
META_METHOD = b"flexride.sweep.method"
META_SPEC_HASH = b"flexride.sweep.spec_hash"
_ARROW = {"float": "float64", "int": "int64", "str": "string", "bool": "bool"}


class StoreError(ValueError):
    """The results file cannot be used (not a sweep file, other metrics, unreadable)."""


def parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def versions() -> dict[str, str]:
    import dask
    import distributed
    import pyarrow
    import scipy

    return {
        "flexride_ros": flexride_ros.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "dask": dask.__version__,
        "distributed": distributed.__version__,
        "pyarrow": pyarrow.__version__,
    }


def schema(spec, metadata: Mapping[bytes, bytes] | None = None):
    import pyarrow as pa

    fields = [pa.field("case_id", pa.string(), nullable=False)]
    fields += [pa.field(k, pa.type_for_alias(_ARROW[spec.key_kinds[k]])) for k in spec.keys]
    fields += [
        pa.field("method", pa.string()),
        pa.field("road_class", pa.string()),
        pa.field("speed_mps", pa.float64()),
        pa.field("seed", pa.int64()),
    ]
    fields += [pa.field(m, pa.float64()) for m in spec.metrics]
    fields += [
        pa.field("error", pa.string()),
        pa.field("warning", pa.string()),
        pa.field("elapsed_s", pa.float64()),
        pa.field("worker", pa.string()),
        pa.field("run_id", pa.string()),
    ]
    return pa.schema(fields, metadata=metadata)


def spec_hash(spec) -> str:
    """What makes two specs the same sweep: the set of their cases (each ``case_id`` a hash of
    everything that determines its result), the metrics and the method; comments, key order
    and formatting of the YAML do not count.  SHA-256, hex."""
    ident = {"cases": sorted(spec.case_ids), "metrics": list(spec.metrics), "method": spec.method}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def metadata(spec) -> dict[bytes, bytes]:
    return {
        META_SPEC: spec.text.encode(),
        META_VERSIONS: json.dumps(versions()).encode(),
        META_METRICS: json.dumps(list(spec.metrics)).encode(),
        META_METHOD: spec.method.encode(),
        META_SPEC_HASH: spec_hash(spec).encode(),
    }


def _part_files(out: Path) -> list[Path]:
    d = parts_dir(out)
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def _read_one(path: Path):
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path)
    except (
        OSError,
        ValueError,
    ) as exc:  # pyarrow raises ArrowInvalid (a ValueError) for a bad file
        raise StoreError(
            f"{path}: cannot read the results: {' '.join(str(exc).split())}"
        ) from None


def check_compatible(out: Path, spec) -> None:
    """Raise :class:`StoreError` unless ``out`` (if present) and its parts hold results of this
    spec only: a results file belongs to one spec and never mixes the rows of two.  The same
    spec (:func:`spec_hash` in the metadata) resumes; a spec with the same metrics and method
    whose cases include every case stored (an extended grid, more seeds) extends the file,
    which then belongs to it; any other is refused."""
    import pyarrow.parquet as pq

    want = spec_hash(spec)
    for path in ([out] if out.exists() else []) + _part_files(out):
        try:
            meta = pq.read_schema(path).metadata or {}
        except (OSError, ValueError) as exc:
            raise StoreError(
                f"{path}: exists and is not a readable Parquet file "
                f"({' '.join(str(exc).split())}); "
                f"refusing to overwrite it: choose another --out"
            ) from None
        if META_METRICS not in meta:
            raise StoreError(
                f"{path}: exists and is not a flexride sweep results file; refusing to overwrite "
                f"it: choose another --out"
            )
        metrics = json.loads(meta[META_METRICS])
        method = meta.get(META_METHOD, b"").decode()
        if metrics != list(spec.metrics) or method != spec.method:
            raise StoreError(
                f"{path}: holds method {method} with metrics {', '.join(metrics)}; "
                f"the spec asks for "
                f"method {spec.method} with {', '.join(spec.metrics)}: choose another --out"
            )
        if meta.get(META_SPEC_HASH, b"").decode() == want:
            continue
        ids = set(pq.read_table(path, columns=["case_id"]).column("case_id").to_pylist())
        foreign = ids - set(spec.case_ids)
        if foreign:
            raise StoreError(
                f"{path}: holds {len(foreign)} of its {len(ids)} cases from another sweep spec, "
                "cases this spec does not have; resume it with the spec it was started with "
                "(or one that extends it), or choose another --out"
            )


class OutLock:
    """An exclusive lock on the results file ``out`` for one sweep run (``flock`` on a hidden
    ``.NAME.lock`` beside it, never through a link): a second run on the same ``out`` is
    refused at once (:class:`StoreError`) instead of both writing.  Creating the lock file
    also proves the folder writable before any case runs.  The lock goes with the process
    (a killed run holds nothing); the lock file is removed on release."""

    def __init__(self, out: Path) -> None:
        self.path = out.with_name(f".{out.name}.lock")
        self.out = out
        self._fd: int | None = None

    def acquire(self) -> "OutLock":
        flags = os.O_RDWR | os.O_CREAT | NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
        for _ in range(10):
            try:
                fd = os.open(self.path, flags, 0o644)
            except OSError as exc:
                raise StoreError(
                    f"--out {self.out}: cannot create {self.path.name} in its folder "
                    f"({exc.strerror or exc}): is the folder writable?"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise StoreError(
                    f"--out {self.out}: another flexride sweep is writing it (lock "
                    f"{self.path.name}); wait for it to end, or choose another --out"
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path, follow_symlinks=False).st_ino
            except OSError:
                same = False
            if same:  # not a lock file its holder removed while we opened it
                self._fd = fd
                return self
            os.close(fd)
        raise StoreError(f"--out {self.out}: could not lock it (its lock file keeps changing)")

    def release(self) -> None:
        if self._fd is not None:
            try:
                os.unlink(self.path)
            except OSError:
                pass
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "OutLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


def read_results(out: str | os.PathLike):
    """The results so far (file + parts), one row per case_id (first wins), or None."""
    import pyarrow as pa

    out = Path(out)
    tables = ([_read_one(out)] if out.exists() else []) + [_read_one(p) for p in _part_files(out)]
    if not tables:
        return None
    meta = tables[0].schema.metadata
    table = pa.concat_tables(
        [t.replace_schema_metadata(None) for t in tables], promote_options="default"
    )
    ids = table.column("case_id").to_pylist()
    seen: set[str] = set()
    keep = [not (i in seen or seen.add(i)) for i in ids]
    if not all(keep):
        table = table.filter(pa.array(keep))
    return table.replace_schema_metadata(meta) if meta else table


def done_ids(out: Path) -> set[str]:
    table = read_results(out)
    return set() if table is None else set(table.column("case_id").to_pylist())


class PartWriter:
    """Writes result rows as numbered part files of ``out`` (atomic per part)."""

    def __init__(self, out: Path, spec, run_id: str | None = None) -> None:
        self.out, self.spec = out, spec
        self.run_id = run_id or uuid.uuid4().hex[:12]
        self.schema = schema(spec, metadata(spec))
        self.dir = parts_dir(out)
        self.count = 0
        self._cases = {c.case_id: c for c in spec.cases}

    def _table(self, rows: Sequence[Mapping[str, Any]]):
        import pyarrow as pa

        cols: dict[str, list] = {f.name: [] for f in self.schema}
        for r in rows:
            case = self._cases[r["case_id"]]
            full = {
                "case_id": case.case_id,
                **case.point,
                "method": case.method,
                "road_class": case.road_class,
                "speed_mps": case.speed_mps,
                "seed": case.seed,
                "run_id": self.run_id,
                **r,
            }
            for name in cols:
                cols[name].append(full.get(name))
        return pa.Table.from_pydict(cols, schema=self.schema)

    def write(self, rows: Sequence[Mapping[str, Any]]) -> Path | None:
        import pyarrow.parquet as pq

        if not rows:
            return None
        self.count += 1
        path = self.dir / f"part-{self.run_id}-{self.count:06d}.parquet"
        with NewOutput(path, "--out (part)") as fh:
            pq.write_table(self._table(rows), fh)
        return path


def consolidate(out: Path, spec) -> int:
    """Merge ``out`` and its parts into ``out`` (atomic replace), in the spec's case order.

    Rows of cases no longer in the spec are kept after the spec's cases. Returns the
    number of rows written (0 and no file when there is nothing).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = _part_files(out)
    table = read_results(out)
    if table is None or not parts:
        _remove_parts_dir(out, [])
        return 0 if table is None else table.num_rows
    order = {cid: i for i, cid in enumerate(spec.case_ids)}
    ids = table.column("case_id").to_pylist()
    idx = sorted(range(len(ids)), key=lambda i: (order.get(ids[i], len(order)), i))
    table = table.take(pa.array(idx, type=pa.int64()))
    table = table.replace_schema_metadata(metadata(spec))
    with NewOutput(out, "--out", replace=True) as fh:  # the results of this spec, merged
        pq.write_table(table, fh)
    _remove_parts_dir(out, parts)
    return table.num_rows


def _remove_parts_dir(out: Path, parts: list[Path]) -> None:
    """Delete merged parts, the temporaries of an interrupted part write, and the empty folder."""
    d = parts_dir(out)
    if not d.is_dir():
        return
    for p in [*parts, *d.glob(".*.partial")]:
        p.unlink(missing_ok=True)
    try:
        d.rmdir()
    except OSError:
        pass
