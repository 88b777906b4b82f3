"""Actuator commands as the stepping thread reads them, and the loop delay they show (no ROS).

A controller closes the loop over two topics:

- ``body_velocity`` (``sensor_msgs/JointState``, published by the sim every step): header
  stamp = the step's stamp, names ``front, rear``, ``velocity`` = the absolute vertical body
  velocity at the suspension attachment points (m/s), position and effort empty;
- ``actuator/command`` (``sensor_msgs/JointState``, read by the sim): ``effort`` = the
  actuator forces (N, positive pushing the body up), in ``name`` order (names ``front`` and
  ``rear`` in any order, or no names: front, rear); header stamp = the stamp of the
  ``body_velocity`` the command answers, or zero for an unstamped command.

The plain ``actuator/front`` and ``actuator/rear`` (``std_msgs/Float64``, one force each)
are read too; they carry no stamp.

:class:`ActuatorInput` turns the serialized messages into held forces
(:class:`~flexride_ros.runtime.health.InputHealth` validates, holds and times them out) and,
while a stamped command is in force, the *loop delay* of each step: the step minus the step
whose state the command in force answers.  A controller that answers every state within one
period gives 1 step at every step; a command that arrives late, or a step that holds an old
command because no newer one came, counts more.  This is what the forces of a recording
show (each step's force is the control law of the state ``delay`` steps earlier).
:class:`LoopDelay` keeps the delays in a histogram for the run and for each diagnostics
window.
"""

from __future__ import annotations

import math
import struct
from typing import Any, Callable

import numpy as np

from ..recording.cdr import JointStateReader

__all__ = ["LoopDelay", "DelayStats", "ActuatorInput", "MAX_DELAY_STEPS"]

#: delays of this many steps or more share the histogram's last bin (reported as ">=")
MAX_DELAY_STEPS = 1024
_FLOAT64 = struct.Struct("<4sd")


class DelayStats:
    """Median, p99 and max loop delay (steps) over ``count`` steps; None where none.

    ``max_is_lower_bound`` is true when the max lies in the overflow bin (>= MAX_DELAY_STEPS).
    """

    __slots__ = ("count", "p50", "p99", "max", "max_is_lower_bound")

    def __init__(self, hist: np.ndarray) -> None:
        n = int(hist.sum())
        self.count = n
        self.max_is_lower_bound = bool(hist[-1] > 0)
        if n == 0:
            self.p50 = self.p99 = self.max = None
            return
        c = np.cumsum(hist)
        # the smallest delay d with at least the share q of the steps at or below it
        self.p50 = int(np.searchsorted(c, 0.5 * n))
        self.p99 = int(np.searchsorted(c, 0.99 * n))
        self.max = int(np.flatnonzero(hist)[-1])

    def text(self) -> str:
        """``p50 1, p99 2, max 4 steps (9000 steps)`` or ``no stamped command``."""
        if not self.count:
            return "no stamped command"
        mx = f">= {self.max}" if self.max_is_lower_bound else f"{self.max}"
        return f"p50 {self.p50}, p99 {self.p99}, max {mx} steps (over {self.count} steps)"


class LoopDelay:
    """Histogram of loop delays (steps).  :meth:`add` runs on the stepping thread,
    :meth:`window` (the delays since its last call) on the diagnostics thread: it differences
    snapshots of the run's histogram, so neither thread writes what the other writes."""

    def __init__(self) -> None:
        self.hist = np.zeros(MAX_DELAY_STEPS + 1, dtype=np.int64)
        self._seen = self.hist.copy()

    def add(self, delay_steps: int) -> None:
        self.hist[min(delay_steps, MAX_DELAY_STEPS)] += 1

    def run(self) -> DelayStats:
        """The delays of the whole run."""
        return DelayStats(self.hist.copy())

    def window(self) -> DelayStats:
        """The delays added since the previous call."""
        now = self.hist.copy()
        out = DelayStats(now - self._seen)
        self._seen = now
        return out


class ActuatorInput:
    """The actuator messages of one sim node, read on the stepping thread.

    ``health``: the node's :class:`~flexride_ros.runtime.health.InputHealth` (validation,
    hold, timeout); ``stamp_of(k)``: the stamp (ns) of step ``k``; ``rate_hz``: the step rate;
    ``warn(kind, text)``: a throttled warning.  :meth:`command` and :meth:`plain` take one
    serialized message each, ``k`` being the step about to be computed (the one that applies
    it); :meth:`applied` then records the step's loop delay.  Counters (read by the
    diagnostics thread): ``commands``, ``rejected`` (malformed or bad names), ``unmatched``
    (a stamp that is no earlier step's), ``unstamped``.
    """

    def __init__(
        self,
        health: Any,
        stamp_of: Callable[[int], int],
        rate_hz: int,
        warn: Callable[[str, str], Any],
    ) -> None:
        self._health = health
        self._stamp_of = stamp_of
        self._rate_hz = int(rate_hz)
        self._warn = warn
        self.delay = LoopDelay()
        self.commands = self.rejected = self.unmatched = self.unstamped = 0
        self._names_seen: tuple[str, ...] | None = None
        self._order = (0, 1)
        self._reader = JointStateReader("effort")
        #: the step whose state the command in force answers (None: unstamped or no command)
        self.answered: int | None = None

    def step_of_stamp(self, stamp_ns: int, k_now: int) -> int | None:
        """The step ``k < k_now`` stamped exactly ``stamp_ns``, or None."""
        if k_now <= 0:
            return None
        s0 = self._stamp_of(0)
        k = int(round((stamp_ns - s0) * self._rate_hz / 1e9))
        for cand in (k, k - 1, k + 1):
            if 0 <= cand < k_now and self._stamp_of(cand) == stamp_ns:
                return cand
        return None

    def _order_of(self, names: tuple[str, ...]) -> tuple[int, int] | None:
        if names == self._names_seen:
            return self._order
        if not names:
            order: tuple[int, int] | None = (0, 1)
        elif len(names) == 2 and set(names) == {"front", "rear"}:
            order = (names.index("front"), names.index("rear"))
        else:
            order = None
        self._names_seen, self._order = names, order
        return order

    def command(self, raw: bytes, k: int) -> bool:
        """An ``actuator/command`` JointState: forces held (each validated by the health
        policy) and, when stamped, the loop delay recorded.  False when refused whole."""
        try:
            sec, nanosec, names, effort = self._reader.read(raw)
        except ValueError as e:
            return self._refuse(f"actuator/command: ignoring a malformed JointState ({e})")
        order = self._order_of(names)
        if order is None:
            return self._refuse(
                f"actuator/command: ignoring names {list(names)[:4]!r} "
                "(need 'front' and 'rear', or no names)"
            )
        if len(effort) != 2:
            return self._refuse(
                f"actuator/command: ignoring {len(effort)} effort values (need 2 forces, N)"
            )
        self.commands += 1
        health = self._health
        health.accept_force(0, effort[order[0]])
        health.accept_force(1, effort[order[1]])
        stamp = sec * 1_000_000_000 + nanosec
        if stamp == 0:
            self.unstamped += 1
            self.answered = None
            return True
        self.answered = self.step_of_stamp(stamp, k)
        if self.answered is None:
            self.unmatched += 1
            self._warn(
                "actuator_stamp",
                (
                    f"actuator/command: stamp {sec}.{nanosec:09d} is no earlier step's "
                    f"({self.unmatched} so far); force applied, no loop delay measured"
                ),
            )
        return True

    def applied(self, k: int, in_force: bool) -> None:
        """Step ``k`` used the held forces (``in_force``: they had not timed out): its loop
        delay, when the command in force was stamped."""
        if in_force and self.answered is not None:
            self.delay.add(k - self.answered)

    def plain(self, j: int, raw: bytes) -> None:
        """An ``actuator/front`` (j = 0) or ``actuator/rear`` (j = 1) ``std_msgs/Float64``."""
        if len(raw) < 12:
            self._refuse(f"actuator/{('front', 'rear')[j]}: ignoring a malformed Float64")
            return
        self._health.accept_force(j, _FLOAT64.unpack_from(raw)[1])
        self.answered = None  # an unstamped force is in force now

    def _refuse(self, text: str) -> bool:
        self.rejected += 1
        self._warn("actuator_command", f"{text}; {self.rejected} ignored so far")
        return False

    def report(self, vals: dict[str, Any]) -> DelayStats:
        """Add the command counters and this window's loop delay to the /diagnostics values."""
        vals["actuator_command_messages"] = self.commands
        vals["actuator_command_rejected"] = self.rejected
        vals["actuator_command_unmatched_stamps"] = self.unmatched
        w = self.delay.window()
        vals["loop_delay_samples"] = w.count
        for key, value in (("p50", w.p50), ("p99", w.p99), ("max", w.max)):
            vals[f"loop_delay_steps_{key}"] = value if value is not None else math.nan
        return w
