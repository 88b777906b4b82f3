"""Results of deterministic solver computations, kept between processes.

The automatic bending-mode count and the truncation-error estimate of a model
(:mod:`.accuracy`) take about a second per parameter set, and every node start and CLI
command that builds the default model needs them.  They depend only on the parameters and
on the code, so they are kept as small JSON files:

* directory: ``$FLEXRIDE_CACHE_DIR``, else ``$XDG_CACHE_HOME/flexride_ros``, else
  ``~/.cache/flexride_ros``; ``FLEXRIDE_CACHE_DIR=off`` (or empty) keeps nothing on disk;
* one subdirectory per code version: a hash of every ``flexride_ros/solver/*.py`` file and
  the numpy and scipy versions, so that any change of the solver recomputes (when a new
  one is made, older ones beyond the :data:`KEEP_VERSIONS` newest are removed: only
  directories named ``v-<16 hex digits>`` that hold nothing but this module's files, so a
  ``FLEXRIDE_CACHE_DIR`` shared with other things loses nothing of theirs);
* one file per result: ``<kind>-<sha256 of the key's repr>.json``, written to a temporary
  file and renamed (concurrent processes never see a partial file).

JSON only (never pickle); a file that does not parse or holds the wrong type is ignored and
recomputed; a cache that cannot be read or written (read-only home, full disk) only costs
the time.  At most :data:`MAX_ENTRIES` files per version (then nothing more is written).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

MAX_ENTRIES = 20_000
#: code versions kept side by side (two checkouts or venvs sharing a cache do not evict
#: each other's results on every write)
KEEP_VERSIONS = 4
_VERSION_DIR = re.compile(r"v-[0-9a-f]{16}")
_OWN_FILE = re.compile(r"(?:[a-z0-9_-]+-[0-9a-f]{32}|\.tmp-[^/]*)\.json")
_VERSION: list[str] = []


_SKIPPED: contextvars.ContextVar[bool] = contextvars.ContextVar(
    "flexride_disk_memo_skipped", default=False
)


@contextlib.contextmanager
def skipped():
    """Inside, :func:`remembered` neither reads nor writes the disk (it computes).

    For runs over many one-off parameter sets, such as a sweep's cases: their results would
    fill the cache (:data:`MAX_ENTRIES`) with entries no later run reads, and every write
    costs a directory listing."""
    token = _SKIPPED.set(True)
    try:
        yield
    finally:
        _SKIPPED.reset(token)


def cache_dir() -> Path | None:
    """The cache directory for this code version, or None when disabled."""
    if _SKIPPED.get():
        return None
    env = os.environ.get("FLEXRIDE_CACHE_DIR")
    if env is not None and env.strip().lower() in ("", "off", "0", "none"):
        return None
    if env is not None:
        root = Path(env).expanduser()
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = (Path(xdg) if xdg else Path.home() / ".cache") / "flexride_ros"
    return root / f"v-{code_version()}"


def code_version() -> str:
    """16 hex digits: every solver source file, numpy's and scipy's versions."""
    if not _VERSION:
        import scipy

        h = hashlib.sha256(f"numpy {np.__version__} scipy {scipy.__version__}\n".encode())
        for p in sorted(Path(__file__).resolve().parent.glob("*.py")):
            h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
        _VERSION.append(h.hexdigest()[:16])
    return _VERSION[0]


def _path(kind: str, key: Any) -> Path | None:
    d = cache_dir()
    if d is None:
        return None
    return d / f"{kind}-{hashlib.sha256(repr(key).encode()).hexdigest()[:32]}.json"


def remembered(
    kind: str, key: Any, compute: Callable[[], Any], valid: Callable[[Any], bool]
) -> Any:
    """``compute()``, or what an earlier process stored for ``(kind, repr(key))`` if
    ``valid`` accepts it.  ``key``'s ``repr`` must determine the result (a frozen dataclass
    of parameters); the result must be JSON (an int, a dict of floats)."""
    path = _path(kind, key)
    if path is not None:
        try:
            data = json.loads(path.read_text())
            if data.get("key") == repr(key) and valid(data.get("value")):
                return data["value"]
        except (OSError, ValueError, AttributeError, TypeError):
            pass
    value = compute()
    if path is not None:
        _store(path, {"key": repr(key), "value": value})
    return value


def _store(path: Path, data: dict) -> None:
    d = path.parent
    try:
        if not d.is_dir():
            d.mkdir(parents=True, exist_ok=True)
            _remove_old_versions(d)
        if sum(1 for _ in d.iterdir()) >= MAX_ENTRIES:
            return
        fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump(data, fh)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except (OSError, TypeError, ValueError):
        pass  # the cache only saves time


def _remove_old_versions(current: Path) -> None:
    """Remove version directories beside ``current`` beyond the :data:`KEEP_VERSIONS`
    newest (by modification time), only those that are this module's (name and content)."""
    ours = []
    for old in current.parent.iterdir():
        if (
            old == current
            or not _VERSION_DIR.fullmatch(old.name)
            or old.is_symlink()
            or not old.is_dir()
        ):
            continue
        try:
            if all(
                _OWN_FILE.fullmatch(f.name) and f.is_file() and not f.is_symlink()
                for f in old.iterdir()
            ):
                ours.append((old.stat().st_mtime, old))
        except OSError:
            continue
    ours.sort(reverse=True)
    for _, old in ours[KEEP_VERSIONS - 1 :]:  # current is the newest
        shutil.rmtree(old, ignore_errors=True)
