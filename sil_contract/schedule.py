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
