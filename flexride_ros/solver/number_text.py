"""Numbers spelled in full text as C's ``strtol`` (base 0) and ``strtod`` read them, with
their range limits.

``c_number`` is the value of a text that one of them reads whole: an integer in int64
(``0x1f``, ``017`` octal, ``-12``), else a double (``1e5``, ``.5``, ``inf``, ``nan``, hex
floats) that neither overflows nor underflows inexactly; ``None`` otherwise.
``is_number_text`` tells a text spelled as a number but out of range (``1e400``) from one that
is no number at all.  Leading white space is not skipped here.
"""

from __future__ import annotations

import math
import re
import sys
from fractions import Fraction

#: what strtol(base 0) reads in full: hex, octal (a leading 0), decimal
_INT = re.compile(r"[-+]?(?:0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
#: what strtod reads in full: decimal, hex, inf/infinity, nan(...)
_FLOAT = re.compile(
    r"[-+]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
    r"|0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][-+]?[0-9]+)?"
    r"|(?i:inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?))"
)
_INT64 = (-(2**63), 2**63 - 1)


def c_number(text: str) -> int | float | None:
    """The value ``strtol(text, base 0)`` reads from the whole of ``text`` within int64, else
    the one ``strtod`` reads from the whole of it without over- or underflow, else None."""
    if _INT.fullmatch(text):
        sign, digits = (text[0], text[1:]) if text[0] in "+-" else ("", text)
        if digits[:2] in ("0x", "0X"):
            v = int(digits, 16)
        elif digits.startswith("0") and len(digits) > 1:
            v = int(digits, 8)
        else:
            v = int(digits)
        v = -v if sign == "-" else v
        if _INT64[0] <= v <= _INT64[1]:
            return v
        # out of int64 (strtol: ERANGE): strtod reads it next
    if not _FLOAT.fullmatch(text):
        return None
    body = text.lstrip("+-")
    word = body[:3].lower()
    if word in ("inf", "nan"):
        if word == "nan":
            return math.nan
        return math.copysign(math.inf, -1.0 if text[0] == "-" else 1.0)
    hexa = body[:2] in ("0x", "0X")
    try:
        v = float.fromhex(text) if hexa else float(text)
    except OverflowError:
        return None  # overflow: strtod's ERANGE
    if math.isinf(v):
        return None
    if (v == 0 or abs(v) < sys.float_info.min) and Fraction(v) != _exact(text, hexa):
        return None  # underflow (tiny and inexact): ERANGE
    return v


def _exact(text: str, hexa: bool) -> Fraction:
    """The exact rational value of a decimal or hex float literal."""
    if not hexa:
        return Fraction(text)
    sign = -1 if text[0] == "-" else 1
    m = re.fullmatch(
        r"([0-9a-fA-F]*)(?:\.([0-9a-fA-F]*))?(?:[pP]([-+]?[0-9]+))?", text.lstrip("+-")[2:]
    )
    assert m is not None, text  # _FLOAT matched it
    whole, frac, exp = m.group(1), m.group(2) or "", m.group(3) or "0"
    return sign * Fraction(int(whole + frac or "0", 16), 16 ** len(frac)) * Fraction(2) ** int(exp)


def is_number_text(text: str) -> bool:
    """Whether ``text`` is spelled as a number that :func:`c_number` refuses only for being
    out of range (``1e400``, 400 nines)."""
    return bool(_INT.fullmatch(text) or _FLOAT.fullmatch(text)) and c_number(text) is None
