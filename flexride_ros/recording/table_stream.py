"""Streaming writers of named float columns: ``.csv``, ``.npz`` and ``.parquet``, block by block.

``open_table_writer(path, names, units)`` returns a writer whose ``write(block)`` appends rows
(``block`` (n, len(names)) float64) and whose ``close()`` finishes the file; memory is one
block whatever the number of rows.

* ``.csv``: one header line of the names, then rows; values rounded to ``digits`` significant
  digits (9 by default, ``%.9g``-like; the time column 12) and written by
  ``pyarrow.csv`` (C++, shortest round-trip text of the rounded value, so at most that many
  digits); read back by ``roadio.read_table``.
* ``.npz``: one ``<name>.npy`` member per column, as ``numpy.savez`` (uncompressed, ``np.load``
  reads it); columns are spooled to temporary files next to the output, then stored.
* ``.parquet``: ``pyarrow.parquet`` (snappy, no dictionary encoding) with one row group per
  block, the units in the schema metadata (``units`` JSON) and the column order kept.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import BinaryIO, Sequence

import numpy as np

from flexride_ros.recording.paths import REPLACE_HINT, create_partial, remove_stale_partials

__all__ = ["SUFFIXES", "open_table_writer", "round_significant"]

SUFFIXES = (".csv", ".npz", ".parquet")
_POW10 = 10.0 ** np.arange(-300, 301, dtype=float)  # exact for |k| <= 22
_LOG10_2 = 0.30102999566398120


def round_significant(a: np.ndarray, digits: int = 9) -> np.ndarray:
    """``a`` rounded to ``digits`` (sometimes ``digits + 1``) significant decimal digits, a new
    array.

    The decimal exponent comes from the binary one (``frexp``), which may under-estimate it by
    one: then one more digit is kept. Zeros and non-finite values pass through.
    """
    a = np.asarray(a, dtype=float)
    _, be = np.frexp(a)
    k = (digits - 1) - np.floor((be - 1) * _LOG10_2).astype(np.int64)  # decimals to keep
    np.clip(k, -300, 300, out=k)
    scale = _POW10[k + 300]
    # k >= 0: round(a * 10^k) / 10^k is the correctly rounded quotient of an exact integer by an
    # exact power (k <= 22): the nearest double to the decimal, printed with <= digits digits
    out = np.round(a * scale) / scale
    bad = ~np.isfinite(out) | (a == 0)
    if bad.any():
        out[bad] = a[bad]
    return out


class _CsvWriter:
    def __init__(self, fh: BinaryIO, names: Sequence[str], digits: Sequence[int]) -> None:
        import pyarrow as pa
        import pyarrow.csv as pacsv

        self._pa, self._names, self._digits = pa, list(names), list(digits)
        self._fh = fh
        self._fh.write((",".join(names) + "\n").encode())
        schema = pa.schema([(n, pa.float64()) for n in names])
        self._writer = pacsv.CSVWriter(
            self._fh,
            schema,
            write_options=pacsv.WriteOptions(
                include_header=False, quoting_style="none", batch_size=1 << 16
            ),
        )

    def write(self, block: np.ndarray) -> None:
        arrays = [
            self._pa.array(round_significant(block[:, i], d)) for i, d in enumerate(self._digits)
        ]
        self._writer.write_batch(self._pa.record_batch(arrays, names=self._names))

    def close(self) -> None:
        self._writer.close()


class _ParquetWriter:
    def __init__(self, fh: BinaryIO, names: Sequence[str], units: Sequence[str] | None) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        meta = {"units": json.dumps(dict(zip(names, units)))} if units is not None else None
        schema = pa.schema([(n, pa.float64()) for n in names], metadata=meta)
        self._pa, self._names = pa, list(names)
        # no dictionary encoding: float signals have no repeated values (7x faster, smaller file)
        self._writer = pq.ParquetWriter(fh, schema, use_dictionary=False)
        self._schema = schema

    def write(self, block: np.ndarray) -> None:
        arrays = [self._pa.array(np.ascontiguousarray(block[:, i])) for i in range(block.shape[1])]
        self._writer.write_table(self._pa.Table.from_arrays(arrays, schema=self._schema))

    def close(self) -> None:
        self._writer.close()


class _NpzWriter:
    def __init__(self, fh: BinaryIO, partial: Path, names: Sequence[str]) -> None:
        self._fh, self._names, self._rows = fh, list(names), 0
        # the columns' scratch directory beside the partial file, removed with it
        self._tmp = tempfile.mkdtemp(prefix=f"{partial.name}.npz-", dir=partial.parent)
        self._files = [open(os.path.join(self._tmp, f"{i}.raw"), "wb") for i in range(len(names))]

    def write(self, block: np.ndarray) -> None:
        for i, fh in enumerate(self._files):
            fh.write(np.ascontiguousarray(block[:, i], dtype="<f8").tobytes())
        self._rows += len(block)

    def close(self) -> None:
        try:
            for fh in self._files:
                fh.close()
            header = {"descr": "<f8", "fortran_order": False, "shape": (self._rows,)}
            with zipfile.ZipFile(
                self._fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True
            ) as zf:
                for i, name in enumerate(self._names):
                    with (
                        zf.open(f"{name}.npy", "w", force_zip64=True) as out,
                        open(os.path.join(self._tmp, f"{i}.raw"), "rb") as src,
                    ):
                        np.lib.format.write_array_header_1_0(out, header)
                        shutil.copyfileobj(src, out, 1 << 22)
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)

    def abort(self) -> None:
        for fh in self._files:
            fh.close()
        shutil.rmtree(self._tmp, ignore_errors=True)


class TableWriter:
    """Context manager around one format writer, writing to ``.<name>.partial-<pid>-<random>``
    beside ``path`` (:func:`~flexride_ros.recording.paths.create_partial`: created
    exclusively, an unpredictable name, written through the descriptor it opened) and
    publishing it at ``path`` when closed (:meth:`~flexride_ros.recording.paths.Partial.publish`:
    with ``replace``, the default, a rename over a regular file there; without, a file that
    appeared meanwhile is refused, ``hint`` says how to replace it): an interrupted or failed
    run (an exception, SIGINT / SIGTERM turned into one by the CLI) removes the partial file
    and never leaves anything under the final name; a file already there stays untouched
    until the rename.  What a SIGKILLed writer of the same path left (its process gone) is
    removed on open (:func:`~flexride_ros.recording.paths.remove_stale_partials`)."""

    def __init__(
        self,
        path,
        names: Sequence[str],
        units: Sequence[str] | None = None,
        digits: int = 9,
        time_digits: int = 12,
        *,
        replace: bool = True,
        hint: str = REPLACE_HINT["cli"],
    ) -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in SUFFIXES:
            raise ValueError(
                f"{self.path}: unsupported suffix {self.path.suffix!r} (expected "
                f"{', '.join(SUFFIXES)})"
            )
        self.names = tuple(names)
        self.replace, self.hint = bool(replace), hint
        remove_stale_partials(self.path)
        # a missing folder is the user's mistake in --out (a typo): refused, not made
        self._partial = create_partial(self.path, pid=True, make_folders=False)
        self.partial = Path(self._partial.path)
        self._fh = os.fdopen(self._partial.fd, "wb")
        try:
            if suffix == ".csv":
                self._w = _CsvWriter(
                    self._fh,
                    self.names,
                    [time_digits if n == "time" else digits for n in self.names],
                )
            elif suffix == ".parquet":
                self._w = _ParquetWriter(self._fh, self.names, units)
            else:
                self._w = _NpzWriter(self._fh, self.partial, self.names)
        except BaseException:
            self._fh.close()
            self._partial.discard()
            raise
        self.rows = 0

    def write(self, block: np.ndarray) -> None:
        block = np.asarray(block, dtype=float)
        if block.ndim != 2 or block.shape[1] != len(self.names):
            raise ValueError(f"block must have shape (n, {len(self.names)}), got {block.shape}")
        self._w.write(block)
        self.rows += len(block)

    def close(self) -> None:
        try:
            self._w.close()
            self._fh.close()
            self._partial.publish(replace=self.replace, hint=self.hint)
        finally:
            self._fh.close()
            self._partial.discard()

    def __enter__(self) -> "TableWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
            return
        try:
            if isinstance(self._w, _NpzWriter):
                self._w.abort()
            else:
                self._w.close()
        finally:
            self._fh.close()
            self._partial.discard()


def open_table_writer(
    path, names: Sequence[str], units: Sequence[str] | None = None, **kwargs
) -> TableWriter:
    """A :class:`TableWriter` for ``path`` (format by suffix: ``.csv``, ``.npz``, ``.parquet``)."""
    return TableWriter(path, names, units, **kwargs)
