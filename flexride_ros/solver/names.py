"""Name -> column lookup shared by every solver type with named columns, and short reprs.

:class:`NamedIndex` gives ``index(name)`` and ``name in obj`` over ``column_names``;
:class:`NamedColumns` adds ``get(name)`` and ``obj[name]``, the column of the values.
An unknown name raises ``KeyError`` listing the known ones. The lookup scans the name tuple
(a few dozen names: well under a microsecond); nothing is cached, so frozen dataclasses can
use the mixins as they are.
"""

from __future__ import annotations

import re
from typing import ClassVar, Sequence

__all__ = ["NamedIndex", "NamedColumns", "unknown_name", "names_summary", "state_joint_names"]


def unknown_name(name, names: Sequence[str], kind: str = "output") -> KeyError:
    """The ``KeyError`` for a name not in ``names`` (the message lists the known ones)."""
    return KeyError(f"unknown {kind} {name!r}; known: {', '.join(names)}")


def names_summary(names: Sequence[str], head: int = 3, tail: int = 1) -> str:
    """``"27 [bounce, pitch, bounce_velocity, ..., accel_cg]"``: a count and a few names."""
    names = tuple(names)
    if len(names) <= head + tail + 1:
        shown = ", ".join(names)
    else:
        shown = ", ".join(names[:head]) + ", ..., " + ", ".join(names[len(names) - tail :])
    return f"{len(names)} [{shown}]"


class NamedIndex:
    """Mixin: ``index(name)`` and ``name in obj`` over the names in ``column_names``.

    Subclasses set the class attribute ``_names_field`` (the attribute that holds the tuple
    of names, default ``"names"``) and ``_name_kind`` (used in the error message).
    """

    _names_field: ClassVar[str] = "names"
    _name_kind: ClassVar[str] = "output"

    @property
    def column_names(self) -> tuple[str, ...]:
        return tuple(getattr(self, self._names_field))

    def index(self, name: str) -> int:
        """Position of ``name``; ``KeyError`` listing the known names if absent."""
        names = getattr(self, self._names_field)
        try:
            return names.index(name)
        except ValueError:
            raise unknown_name(name, names, self._name_kind) from None

    def __contains__(self, name) -> bool:
        return name in getattr(self, self._names_field)


class NamedColumns(NamedIndex):
    """Mixin: :class:`NamedIndex` plus ``get(name)`` / ``obj[name]``, the column of ``name``.

    Subclasses set ``_values_field``, the attribute holding the array whose LAST axis the
    names label (``(N, ny)`` time series, ``(n_omega, ny)`` responses, ``(ny,)`` vectors), or
    override :meth:`_column`.
    """

    _values_field: ClassVar[str] = "outputs"

    def _column(self, i: int):
        return getattr(self, self._values_field)[..., i]

    def get(self, name: str):
        """The values of ``name`` (a view of the last-axis column)."""
        return self._column(self.index(name))

    def __getitem__(self, name: str):
        return self.get(name)


def state_joint_names(output_names) -> tuple[str, ...]:
    """Outputs that together describe the generalized displacements one to one.

    ``bounce, pitch, eta_1 .. eta_n`` and, with wheels, ``wheel_front, wheel_rear``: the
    names of the ``state`` JointState (each has a ``<name>_velocity`` output too).
    """
    names = list(output_names)
    eta = sorted((n for n in names if re.fullmatch(r"eta_\d+", n)), key=lambda n: int(n[4:]))
    wheels = [n for n in ("wheel_front", "wheel_rear") if n in names]
    return ("bounce", "pitch", *eta, *wheels)
