"""Memory estimates made BEFORE allocating (ROS-free; the CLI and the node share them).

A size or duration from the user (``frf --points``, ``output.stations``, a road file's span
at the step rate, ``compare --dt``) is turned into bytes with :func:`check_bytes` /
:func:`check_array`; above the limit :class:`MemoryBudgetError` says how much it would need
and how to raise the limit. The limit, in GB (10^9 bytes): :func:`set_memory_limit_gb`
(the CLI's ``--memory-limit-gb``), else the environment variable ``FLEXRIDE_MEMORY_LIMIT_GB``,
else :data:`DEFAULT_LIMIT_GB`.
"""

from __future__ import annotations

import math
import os
import shutil

from .checks import ValidationError

__all__ = [
    "MemoryBudgetError",
    "DEFAULT_LIMIT_GB",
    "ENV_VAR",
    "memory_limit_bytes",
    "set_memory_limit_gb",
    "check_bytes",
    "check_array",
    "check_disk",
]

#: default budget of one allocation plan: below the RAM of a small laptop
DEFAULT_LIMIT_GB = 4.0
ENV_VAR = "FLEXRIDE_MEMORY_LIMIT_GB"
_override_gb: float | None = None


class MemoryBudgetError(ValidationError):
    """An operation would need more memory than the limit; the message names the cause."""


def _parse_gb(text: object, name: str) -> float:
    try:
        gb = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValidationError(f"{name}: expected a number of GB, got {text!r}") from None
    if not (math.isfinite(gb) and gb > 0):
        raise ValidationError(f"{name}: must be a finite number of GB > 0, got {text!r}")
    return gb


def set_memory_limit_gb(gb: float | None) -> None:
    """Set (or with None clear) the process-wide limit, in GB."""
    global _override_gb
    _override_gb = None if gb is None else _parse_gb(gb, "--memory-limit-gb")


def memory_limit_bytes() -> float:
    """The limit in bytes (see the module docstring for its sources)."""
    if _override_gb is not None:
        return _override_gb * 1e9
    env = os.environ.get(ENV_VAR)
    if env:
        return _parse_gb(env, ENV_VAR) * 1e9
    return DEFAULT_LIMIT_GB * 1e9


def check_bytes(n_bytes: float, what: str) -> None:
    """Raise :class:`MemoryBudgetError` if ``n_bytes`` exceeds the limit; ``what`` names the cause
    (e.g. ``"frf --points 100000000"``)."""
    limit = memory_limit_bytes()
    if not n_bytes <= limit:  # also NaN / inf
        need = f"{n_bytes / 1e9:.3g} GB" if math.isfinite(n_bytes) else "unbounded memory"
        raise MemoryBudgetError(
            f"{what}: this would need {need} (limit {limit / 1e9:g} GB; raise it with "
            f"--memory-limit-gb or {ENV_VAR})"
        )


def check_array(n_items: float, bytes_per_item: float, what: str) -> int:
    """``n_items`` as an int after :func:`check_bytes` of ``n_items * bytes_per_item``."""
    if not (math.isfinite(n_items) and n_items >= 0):
        raise MemoryBudgetError(f"{what}: {n_items!r} items cannot be allocated")
    check_bytes(float(n_items) * float(bytes_per_item), what)
    return int(n_items)


def check_disk(n_bytes: float, path: str | os.PathLike, what: str) -> None:
    """Raise :class:`MemoryBudgetError` if writing ``n_bytes`` to ``path`` would not fit in the
    free space of its file system (the nearest existing parent folder is asked)."""
    probe = os.path.abspath(os.fspath(path))
    while probe and not os.path.isdir(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    try:
        free = shutil.disk_usage(probe).free
    except OSError:
        return  # the writer reports an unreachable path itself
    if not n_bytes <= free:
        need = _size(n_bytes) if math.isfinite(n_bytes) else "unbounded space"
        raise MemoryBudgetError(
            f"{what}: this would write {need} to {os.fspath(path)} ({_size(free)} free there)"
        )


def _size(n_bytes: float) -> str:
    return f"{n_bytes / 1e9:.3g} GB" if n_bytes >= 1e8 else f"{n_bytes / 1e6:.3g} MB"
