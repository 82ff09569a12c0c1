"""Sensor failure injection as PX4 has it: the MAVLink FAILURE_TYPE of one sensor, acted on.

A fault is ``(mode, value)`` from :class:`sil_contract.bus.wire.FaultCommand` (the autopilot's
MAV_CMD_INJECT_FAILURE). ``value`` 0 takes the sensor's default for that mode (the command
has no value of its own: docs/sensors.md "Failure injection"):

- OFF: no samples (the IMU part NaN; the GPS reports fix NONE);
- STUCK: the reading frozen (at the fault's first reading);
- GARBAGE: the reading replaced by noise of ``value`` sigma (the sensor's unit);
- WRONG: an offset of ``value`` (the sensor's unit) on every axis;
- SLOW: the rate divided by ``value`` (default 5): the readings in between are dropped
  (the IMU holds its last raw sample, a slower sensor's zero-order hold);
- DELAYED: ``value`` seconds (default 0.5) more latency;
- INTERMITTENT: each reading dropped with probability ``value`` (default 0.5), seeded.

:class:`PartFault` acts on an IMU part (every control period), :class:`EpochFault` on a
sensor sampled at its own rate (baro, mag, GPS). Pure, seeded by the generator given.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from sil_contract.bus import wire

OK, OFF, STUCK, GARBAGE, WRONG = wire.FAULT_OK, wire.FAULT_OFF, wire.FAULT_STUCK, wire.FAULT_GARBAGE, wire.FAULT_WRONG
SLOW, DELAYED, INTERMITTENT = wire.FAULT_SLOW, wire.FAULT_DELAYED, wire.FAULT_INTERMITTENT
DEFAULTS = {SLOW: 5.0, DELAYED: 0.5, INTERMITTENT: 0.5}
_NAN3 = (math.nan,) * 3


def value_or_default(mode: int, value: float, garbage: float, wrong: float) -> float:
    """The fault's value, or the sensor's default for that mode when 0."""
    if value != 0.0:
        return abs(value) if mode in (GARBAGE, SLOW, DELAYED) else value
    return {GARBAGE: garbage, WRONG: wrong}.get(mode, DEFAULTS.get(mode, 0.0))


class PartFault:
    """The fault of one IMU part (gyro or accelerometer), applied per control period to its
    raw sample and its integral over the period ``T``."""

    def __init__(self, rng: np.random.Generator, T: float, garbage: float, wrong: float | None = None):
        self.rng, self.T = rng, T
        self.garbage, self.wrong = garbage, garbage if wrong is None else wrong
        self.mode, self.value = OK, 0.0
        self._held = None  # STUCK: the reading of the fault's first period; SLOW: the last kept
        self._count = 0
        self._line: deque = deque()

    def set(self, fault: tuple) -> None:
        mode, value = int(fault[0]), float(fault[1])
        if (mode, value) != (self.mode, self.value):
            self.mode, self.value = mode, value_or_default(mode, value, self.garbage, self.wrong)
            self._held, self._count = None, 0
            self._line.clear()

    def apply(self, raw: tuple, integral: tuple) -> tuple:
        """(raw, integral) as the faulty sensor gives them."""
        m, v, T = self.mode, self.value, self.T
        if m == OFF:
            return _NAN3, _NAN3
        if m == STUCK:
            held = self._held if self._held is not None else (raw, integral)
            self._held = held
            r = held[0]
            return r, (r[0] * T, r[1] * T, r[2] * T)
        if m == GARBAGE:
            r = tuple(float(x) * v for x in self.rng.standard_normal(3))
            return r, (r[0] * T, r[1] * T, r[2] * T)
        if m == WRONG:
            return (raw[0] + v, raw[1] + v, raw[2] + v), (integral[0] + v * T, integral[1] + v * T,
                                                          integral[2] + v * T)
        if m == SLOW:
            k = max(1, int(round(v)))
            if self._count % k == 0 or self._held is None:
                self._held = (raw, integral)
            self._count += 1
            r = self._held[0]
            return r, (r[0] * T, r[1] * T, r[2] * T)
        if m == DELAYED:
            n = max(1, int(round(v / T)))
            self._line.append((raw, integral))
            if len(self._line) <= n:
                return _NAN3, _NAN3  # nothing has come through the delay yet
            return self._line.popleft()
        if m == INTERMITTENT:
            if self.rng.random() < v:
                return _NAN3, _NAN3
        return raw, integral


class EpochFault:
    """The fault of a sensor that reads at its own rate: :meth:`filter` takes the reading of
    this control period (or None) and returns what the sensor delivers (or None)."""

    def __init__(self, rng: np.random.Generator, garbage: float, wrong: float):
        self.rng, self.garbage, self.wrong = rng, garbage, wrong
        self.mode, self.value = OK, 0.0
        self._last = None  # the last delivered reading
        self._held = None
        self._count = 0
        self._queue: deque = deque()  # DELAYED: (due time, reading)

    def set(self, fault: tuple) -> None:
        mode, value = int(fault[0]), float(fault[1])
        if (mode, value) != (self.mode, self.value):
            self.mode, self.value = mode, value_or_default(mode, value, self.garbage, self.wrong)
            self._held, self._count = self._last, 0
            self._queue.clear()

    def filter(self, t: float, reading, garble, offset):
        """``garble(reading, sigma)`` and ``offset(reading, value)`` are the sensor's own
        GARBAGE and WRONG; OFF returns None (the GPS replaces it by a no-fix reading)."""
        m, v = self.mode, self.value
        if m == OK:
            if reading is not None:
                self._last = reading
            return reading
        if m == DELAYED:
            if reading is not None:
                self._queue.append((t + v, reading))
            out = None
            while self._queue and self._queue[0][0] <= t + 1e-9:
                out = self._queue.popleft()[1]
            return out
        if reading is None or m == OFF:
            return None
        if m == STUCK:
            if self._held is None:
                self._held = reading
            return self._held
        if m == GARBAGE:
            return garble(reading, v)
        if m == WRONG:
            return offset(reading, v)
        if m == SLOW:
            k = max(1, int(round(v)))
            keep = self._count % k == 0
            self._count += 1
            return reading if keep else None
        if m == INTERMITTENT:
            return None if self.rng.random() < v else reading
        return reading


class Epochs:
    """A sensor's sampling instants m / rate: :meth:`due` says whether one fell in the
    control period ending at ``t`` (the reading is taken then; one per period at most)."""

    def __init__(self, rate: float):
        self.rate = float(rate)
        self.next = 0.0  # the next epoch's time [s] (less a nanosecond: the grid's rounding)

    def due(self, t: float) -> bool:
        if t < self.next:
            return False
        self.next = (math.floor((t + 1e-9) * self.rate) + 1) / self.rate - 1e-9
        return True
