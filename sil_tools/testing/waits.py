"""Waits in sim time, each with a wall-clock safety net that fails with a clear message.

A test's budgets are sim seconds: they mean the same at ``--speed 0`` on a loaded CI
machine and at real time. The wall clock only guards against hangs, in two ways:

- **stall**: sim time has not moved for ``STALL_S`` wall seconds (the simulator stopped, the
  autopilot died and nothing answers, the lockstep is paused);
- **too slow**: the wait has taken ``WALL_BASE_S + 2 x sim_timeout / speed`` wall seconds
  (``speed`` 0 counts as real time), i.e. the stack runs at less than half the speed asked.

``--sil-wall-factor`` scales both (a slow machine, a debugger).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

WALL_BASE_S = 30.0  # wall seconds every wait may take on top of its sim budget
STALL_S = 20.0  # wall seconds without any sim-time progress = stalled


class SilTimeout(AssertionError):
    """A sim-time budget ran out: the awaited condition did not happen in time."""


class SilHang(AssertionError):
    """A wall-clock safety net tripped: the stack stalled or runs far slower than asked."""


class FlightFailed(AssertionError):
    """A flight step failed (command refused, vehicle disarmed, link lost ...)."""


@dataclass(frozen=True)
class Timing:
    """How sim-time budgets translate to wall-clock safety nets."""

    speed: float = 0.0  # the stack's --speed (0 = as fast as possible)
    wall_factor: float = 1.0  # --sil-wall-factor

    def wall_limit(self, sim_timeout: float) -> float:
        if not math.isfinite(sim_timeout):
            sim_timeout = 600.0
        return self.wall_factor * (WALL_BASE_S + 2.0 * sim_timeout / (self.speed or 1.0))

    @property
    def stall_s(self) -> float:
        return self.wall_factor * STALL_S


class SafetyNet:
    """The wall-clock guard of one wait; ``check(sim_now)`` raises SilHang when it trips."""

    def __init__(self, timing: Timing, what: str, sim_timeout: float, sim_now: float | None):
        self.what, self.sim_timeout = what, sim_timeout
        self.start_wall = time.monotonic()
        self.hard = self.start_wall + timing.wall_limit(sim_timeout)
        self.stall_s = timing.stall_s
        self.sim_start = sim_now
        self.sim_last = sim_now
        self.progress_wall = self.start_wall

    def note(self, sim_now: float | None) -> None:
        """Record sim progress (call whenever a newer sim time is seen)."""
        if sim_now is not None and (self.sim_last is None or sim_now > self.sim_last):
            if self.sim_start is None:
                self.sim_start = sim_now
            self.sim_last = sim_now
            self.progress_wall = time.monotonic()

    def deadline(self) -> float:
        """The wall time (monotonic) at which the net trips, as things stand."""
        return min(self.hard, self.progress_wall + self.stall_s)

    def check(self, sim_now: float | None = None) -> None:
        self.note(sim_now)
        if time.monotonic() >= self.deadline():
            raise SilHang(self.reason())

    def reason(self) -> str:
        now = time.monotonic()
        if now < self.hard:
            at = "before any sim time was seen" if self.sim_last is None else \
                f"at sim t={self.sim_last:.2f} s"
            return (f"{self.what}: sim time stopped {at} for {now - self.progress_wall:.0f} s of "
                    "wall time (the simulator stopped or paused, or nothing answers: see the "
                    "processes' output in the report)")
        done = 0.0 if self.sim_last is None or self.sim_start is None else self.sim_last - self.sim_start
        budget = "no sim budget" if not math.isfinite(self.sim_timeout) else f"a {self.sim_timeout:g} s budget"
        return (f"{self.what}: wall-clock safety net tripped after {now - self.start_wall:.0f} s "
                f"with {done:.1f} s of sim time done of {budget} (the stack runs far slower "
                "than asked: a loaded machine? --sil-wall-factor scales the net)")

    def __str__(self) -> str:  # mavclient formats its deadline reason lazily through this
        return self.reason()
