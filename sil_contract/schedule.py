"""Periodic events on a clock that may pause or restart (sim time)."""

from __future__ import annotations

import math


class Periodic:
    """``due(t)`` is True once per ``period`` seconds of ``t``; tolerant of clock jumps.

    A period of ``inf`` (rate 0) is never due. If ``t`` goes backwards (a restarted
    simulator) or leaps ahead, the schedule restarts from ``t`` instead of bursting.
    """

    __slots__ = ("period", "_next")

    def __init__(self, period: float):
        self.period = period
        self._next = -math.inf

    @classmethod
    def from_rate(cls, rate_hz: float) -> "Periodic":
        return cls(1.0 / rate_hz if rate_hz > 0 else math.inf)

    def restart(self) -> None:
        """Due at the next ``due(t)``, whatever ``t`` was before (a clock that starts over)."""
        self._next = -math.inf

    def due(self, t: float) -> bool:
        if self.period == math.inf:
            return False
        nxt = self._next
        if t + 1e-9 < nxt - self.period or t - nxt > self.period:  # jumped: restart here
            nxt = t
        if t + 1e-9 < nxt:
            self._next = nxt
            return False
        self._next = nxt + self.period
        return True


class Schedules:
    """Named :class:`Periodic` schedules asked together: :meth:`due` lists those due at ``t``.

    Asked every control period while most periods have nothing due, so it remembers the
    window in which none would fire or restart (``t`` at or after every schedule's previous
    slot and before every next one) and answers ``[]`` there without asking each schedule;
    their states are then exactly what asking each would have left.
    """

    def __init__(self, schedules: dict) -> None:
        self._items = dict(schedules)
        self._lo, self._hi = math.inf, -math.inf  # the quiet window [lo, hi): none yet

    def __getitem__(self, key) -> Periodic:
        return self._items[key]

    def __setitem__(self, key, sched: Periodic) -> None:
        self._items[key] = sched
        self._lo, self._hi = math.inf, -math.inf

    def items(self):
        return self._items.items()

    def clear(self) -> None:
        self._items.clear()
        self._lo, self._hi = math.inf, -math.inf

    def restart(self) -> None:
        """Every schedule due at the next ``due(t)`` (see :meth:`Periodic.restart`)."""
        for sched in self._items.values():
            sched.restart()
        self._lo, self._hi = math.inf, -math.inf

    def next_due(self) -> float:
        """The earliest time any schedule is due next (``-inf``: at the next ``due``; ``inf``:
        never), without changing any of them."""
        return min((s._next for s in self._items.values() if s.period != math.inf), default=math.inf)

    def due(self, t: float) -> list:
        tt = t + 1e-9
        if self._lo <= tt < self._hi:
            return []
        out = []
        lo, hi, inf = -math.inf, math.inf, math.inf
        for key, s in self._items.items():
            if s.due(t):
                out.append(key)
            p = s.period
            if p != inf:
                n = s._next
                if n - p > lo:
                    lo = n - p
                if n < hi:
                    hi = n
        self._lo, self._hi = lo, hi
        return out
