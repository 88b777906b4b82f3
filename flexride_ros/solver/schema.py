"""The one parameter schema: :class:`Param`, the spec of every solver key, program parameter
and command-line option, and its one conversion and check.

A value read from a file goes through :meth:`Param.coerce` (converted to the kind, or
:class:`ParamsError` ``FILE:LINE: NAME: reason``); a value that arrives typed (a program's
parameter, an option) through :meth:`Param.check` (``None``, or the reason ``NAME: reason``).
Both are the same conversion, so a value means the same, and is refused with the same words,
wherever it comes from.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from .number_text import is_number_text

#: the kinds of value a parameter holds
KINDS = ("bool", "int", "float", "str", "floats", "strs")
#: the longest string value taken (characters): a path (PATH_MAX), a URL, a frame name are all
#: far shorter
MAX_STR_CHARS = 4096
#: bounds of a positive and of a non-negative number (``Param(..., **POSITIVE)``)
POSITIVE = dict(minimum=0.0, exclusive_min=True)
NONNEGATIVE = dict(minimum=0.0)


class ParamsError(ValueError):
    """A parameter value, file or mapping is invalid; the message names the file and the key."""


class _Refused(ValueError):
    """A value a :class:`Param` does not take; the message is the reason, without the name."""


@dataclass(frozen=True)
class Param:
    """One parameter: name, kind, default, unit, description and what values it takes.

    ``kind`` is one of :data:`KINDS`: ``floats`` and ``strs`` are lists.  ``minimum`` /
    ``maximum`` bound a number (None: unbounded; ``minimum`` is exclusive with
    ``exclusive_min``); ``choices`` lists the values a ``str`` (or every item of a ``strs``)
    may take (empty: any); ``absolute_ok``: an item of a ``strs`` may also be any name that
    starts with ``/`` (checked later by its user against the names it has).
    ``read_only``: the value is fixed once a program has started; ``scope``: the programs that
    take the parameter (empty: not restricted).
    """

    name: str
    kind: str
    default: object
    unit: str = ""
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None
    exclusive_min: bool = False
    choices: tuple[str, ...] = ()
    read_only: bool = False
    scope: tuple[str, ...] = ()
    absolute_ok: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: unknown kind {self.kind!r} (kinds: {KINDS})")

    def coerce(self, value: object, where: str = "") -> object:
        """``value`` converted to the kind (``int``, ``float``, a list of floats, ...), else
        :class:`ParamsError` ``WHERE: NAME: reason`` (``NAME: reason`` without ``where``)."""
        try:
            return _convert(self, value)
        except _Refused as exc:
            where = f"{where}: " if where else ""
            raise ParamsError(f"{where}{self.name}: {exc}") from None

    def check(self, value: object) -> str | None:
        """The reason ``NAME: reason`` why ``value`` is refused, or None if it is taken."""
        try:
            self.coerce(value)
        except ParamsError as exc:
            return str(exc)
        return None

    def bounds(self) -> str:
        """The range as words: ``>= 1 and <= 40``, ``> 0``, ``<= 38`` ('' if unbounded)."""
        lo, hi = self.minimum, _finite_or_none(self.maximum)
        parts = []
        if lo is not None:
            parts.append(f"{'>' if self.exclusive_min else '>='} {bound_text(lo)}")
        if hi is not None:
            parts.append(f"<= {bound_text(hi)}")
        return " and ".join(parts)


def bound_text(x: float) -> str:
    """``x`` as the messages and tables show a bound: an integer in full, else ``:g``."""
    if isinstance(x, numbers.Integral):
        return str(int(x))
    return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:g}"


def shorten(v: object, n: int = 60) -> str:
    """``repr(v)``, cut to about ``n`` characters (an error line stays one readable line)."""
    r = repr(v)
    if len(r) <= n:
        return r
    size = (
        f"{len(v)} characters"
        if isinstance(v, str)
        else (f"{len(v)} items" if isinstance(v, (list, tuple, dict)) else f"{len(r)} characters")
    )
    return f"{r[:n]}... ({size})"


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or x == math.inf else x


def _looks_numeric(v: str) -> bool:
    """A string Python would read as a number ('600', '1_200.0'): quoted, or in YAML 1.1's
    spelling, which C's strtod does not read as a number."""
    try:
        float(v.replace(":", ""))
    except ValueError:
        return False
    return True


def _number(v: object) -> float:
    """``v`` as a finite float; a bool, a string or anything else is refused."""
    if isinstance(v, bool) or v is None:
        raise _Refused(f"expected a number, got {shorten(v)}")
    if isinstance(v, numbers.Real):
        try:
            f = float(v)
        except OverflowError:  # an integer beyond the float range
            raise _Refused(f"must be finite, got an integer of {len(str(v))} digits") from None
    elif isinstance(v, str):
        # file loaders type numbers as C's strtol / strtod read them ('4e-06' too): a string
        # here is quoted, not such a number ('6_00.0'), or beyond the double range
        if is_number_text(v):
            raise _Refused(f"must be finite, got a number beyond the double range ({shorten(v)})")
        hint = (
            " (a string: a number is written without quotes, _ or :)" if _looks_numeric(v) else ""
        )
        raise _Refused(f"expected a number, got {shorten(v)}{hint}")
    else:
        raise _Refused(f"expected a number, got {type(v).__name__} {shorten(v)}")
    if not math.isfinite(f):
        raise _Refused(f"must be finite, got {shorten(v)}")
    return f


def _in_range(spec: Param, x: float, given: object) -> None:
    lo, hi = spec.minimum, _finite_or_none(spec.maximum)
    below = lo is not None and (x <= lo if spec.exclusive_min else x < lo)
    if below or (hi is not None and x > hi):
        unit = f" {spec.unit}" if spec.unit else ""
        raise _Refused(f"must be {spec.bounds()}{unit}, got {shorten(given)}")


def _items(spec: Param, value: object, what: str) -> list:
    """The items of a list value (a list, tuple or any other sequence but a string)."""
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        raise _Refused(f"expected a list of {what}, got {shorten(value)}")
    return list(value)


def _convert(spec: Param, value: object) -> object:
    """The one conversion of a value to ``spec``'s kind, range and choices (:class:`_Refused`
    with the reason)."""
    kind, choices = spec.kind, spec.choices
    if kind == "float":
        f = _number(value)
        _in_range(spec, f, value)
        return f
    if kind == "int":
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            n = int(value)
        else:
            f = _number(value)
            if not f.is_integer():
                raise _Refused(f"expected an integer, got {shorten(value)}")
            n = int(f)
        _in_range(spec, n, value)
        return n
    if kind == "bool":
        if not isinstance(value, bool):
            raise _Refused(f"expected a bool (true or false), got {shorten(value)}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            wanted = f"one of {', '.join(choices)}" if choices else "a string"
            raise _Refused(f"expected {wanted}, got {shorten(value)}")
        if len(value) > MAX_STR_CHARS:
            raise _Refused(f"must be at most {MAX_STR_CHARS} characters, got {len(value)}")
        if choices and value not in choices:
            hint = difflib.get_close_matches(value, choices, n=1)
            more = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise _Refused(f"expected one of {', '.join(choices)}, got {shorten(value)}{more}")
        return value
    if kind == "floats":
        return [_number(x) for x in _items(spec, value, "numbers")]
    # strs
    items = _items(spec, value, "strings")
    if not all(isinstance(x, str) for x in items):
        raise _Refused(f"expected a list of strings, got {shorten(value)}")
    bad = [x for x in items if x not in choices and not (spec.absolute_ok and x.startswith("/"))]
    if choices and bad:
        also = "; or a fully qualified name as resolved, /..." if spec.absolute_ok else ""
        raise _Refused(f"unknown name {bad[0]!r} (valid: {', '.join(choices)}{also})")
    return items


__all__ = [
    "KINDS",
    "MAX_STR_CHARS",
    "NONNEGATIVE",
    "POSITIVE",
    "Param",
    "ParamsError",
    "bound_text",
    "shorten",
]
