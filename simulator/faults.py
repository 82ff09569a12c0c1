"""Rotor faults: efficiency loss per rotor and a rotor failing at a given time.

A damaged or weak propeller loses thrust and reaction torque together (C_T and C_Q drop
alike), so rotor i with efficiency k_i gives

    T_i = k_i b w_i^2        Q_i = k_i d w_i^2

and the plant's inputs become u1 = sum T_i, u2 = l (T4 - T2), u3 = l (T3 - T1),
u4 = Q1 - Q2 + Q3 - Q4 (:func:`simulator.plant.inputs`); Omega_r is unchanged. A fault
multiplies one rotor's efficiency by ``1 - loss`` from the first physics step n with
n dt >= ``time`` on, so its onset is exact and repeatable. Efficiency 1 everywhere is
today's plant, bit for bit (x * 1.0 == x).

Physical limit: the hover trim needs T_i = m g / 4 on every rotor, so a rotor with
efficiency k must spin at w_h / sqrt(k); hover exists only while k >= (w_h / w_max)^2
(0.468 for the os4 airframe: one rotor may lose up to 53 %).

**Injected at run time** (MAV_CMD_INJECT_FAILURE on the autopilot, sent over the bus as a
:class:`~sil_contract.bus.wire.FaultCommand`): :meth:`RotorHealth.inject` multiplies the configured
efficiencies by the injected ones (OFF = 0, WRONG = a factor) and marks rotors STUCK (their
speed frozen); :class:`SensorFaults` corrupts the sample the autopilot gets (GPS off / stuck /
offset, gyro / mag / baro stuck or garbage) and the battery (off = empty). The truth stream
stays exact. One fault model: the dispersions of a campaign and the injected faults compose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sil_contract.bus import wire

HEALTHY = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class RotorFault:
    """Rotor ``rotor`` (1..4, the paper's numbering) loses ``loss`` of its efficiency at ``time``."""

    rotor: int  # 1 front, 2 right, 3 rear, 4 left (eq. 17)
    time: float  # sim time of the failure [s]
    loss: float  # fraction of the rotor's efficiency lost: 1 = the rotor is gone

    def __post_init__(self) -> None:
        if self.rotor not in (1, 2, 3, 4):
            raise ValueError(f"fault rotor must be 1..4, got {self.rotor!r}")
        if not (math.isfinite(self.time) and self.time >= 0.0):
            raise ValueError(f"fault time must be >= 0 s, got {self.time!r}")
        if not (0.0 <= self.loss <= 1.0):
            raise ValueError(f"fault loss must be 0..1, got {self.loss!r}")


def check_efficiency(k: tuple) -> tuple:
    """Four efficiencies 0..1, as floats; raises ValueError otherwise."""
    if len(k) != 4 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                              and 0.0 <= v <= 1.0 for v in k):
        raise ValueError(f"rotor efficiency must be 4 numbers in 0..1, got {k!r}")
    return tuple(float(v) for v in k)


class RotorHealth:
    """Efficiency of each rotor at physics step n: the plain 4-tuple the plant takes."""

    def __init__(self, efficiency: tuple = HEALTHY, fault: RotorFault | None = None,
                 dt: float = 0.001):
        self.base = check_efficiency(efficiency)
        self.fault = fault
        self.injected = HEALTHY  # run-time efficiency factors (MAV_CMD_INJECT_FAILURE)
        self.stuck = (False,) * 4  # run-time stuck rotors: their speed is frozen
        self.faulted = self.base
        self.onset = None  # first physics step of the fault
        if fault is not None:
            k = list(self.base)
            k[fault.rotor - 1] = k[fault.rotor - 1] * (1.0 - fault.loss)
            self.faulted = tuple(k)
            self.onset = math.ceil(fault.time / dt - 1e-9)  # first n with n dt >= time

    def at(self, n: int) -> tuple:
        """Efficiencies (k1, k2, k3, k4) acting during physics step ``n``."""
        k = self.faulted if self.onset is not None and n >= self.onset else self.base
        if self.injected is not HEALTHY:
            k = tuple(a * b for a, b in zip(k, self.injected))
        return k

    def inject(self, motors: tuple) -> None:
        """The motor part of a :class:`~sil_contract.bus.wire.FaultCommand`: per rotor (mode, value)."""
        k, stuck = [], []
        for mode, value in motors:
            k.append(0.0 if mode == wire.FAULT_OFF else min(max(value, 0.0), 1.0)
                     if mode == wire.FAULT_WRONG else 1.0)
            stuck.append(mode == wire.FAULT_STUCK)
        self.injected = tuple(k) if any(x != 1.0 for x in k) else HEALTHY
        self.stuck = tuple(stuck)

    @property
    def plain(self) -> bool:
        """No fault of any kind: the paper's fast loop applies."""
        return (self.fault is None and self.base == HEALTHY and self.injected is HEALTHY
                and not any(self.stuck))


GARBAGE_SIGMA = {"gyro": 0.5, "mag": 0.5, "baro": 2.0}  # rad/s, rad, m per unit of garbage scale
_SENSOR_ENTRIES = {"gyro": (7, 9, 11), "mag": (10,), "baro": (4, 5)}  # paper eq. 15 indices


class SensorFaults:
    """Injected sensor and battery faults on the autopilot's sample (the truth stays exact).

    The ``--estimator truth`` path: the sample is a state, so a sensor fault corrupts the
    entries that sensor would give an estimator (GPS: horizontal position; gyro: Euler rates;
    mag: heading; baro: altitude). Only OFF, STUCK, GARBAGE and WRONG (GPS) act here; the
    sensor models of ``--estimator ekf`` act on every FAILURE_TYPE (:mod:`simulator.sensorfault`)."""

    def __init__(self, rng: np.random.Generator | None = None):
        self.command = wire.FaultCommand(0)
        self.rng = rng if rng is not None else np.random.default_rng(7)
        self._held: dict[str, tuple] = {}  # frozen entries per fault (STUCK / GPS OFF)

    def apply(self, command: wire.FaultCommand) -> None:
        """A newer fault table: what changed starts from the next sample (held values too)."""
        old, self.command = self.command, command
        for name in ("gps", "gyro", "mag", "baro"):
            if getattr(command, name)[0] != getattr(old, name)[0]:
                self._held.pop(name, None)

    @property
    def active(self) -> bool:
        c = self.command
        return c.gps[0] != wire.FAULT_OK or c.gyro[0] != wire.FAULT_OK or c.mag[0] != wire.FAULT_OK \
            or c.baro[0] != wire.FAULT_OK

    def measure(self, X: tuple) -> tuple[tuple, bool]:
        """(the sample's state, horizontal position valid) for the measured state ``X``."""
        c = self.command
        out = list(X)
        pos_valid = True
        gps_mode, offset = c.gps
        if gps_mode in (wire.FAULT_OFF, wire.FAULT_STUCK):
            held = self._held.setdefault("gps", (X[0], X[2]))
            out[0], out[2] = held
            out[1] = out[3] = 0.0  # a position that does not move has no velocity either
            pos_valid = gps_mode != wire.FAULT_OFF
        elif gps_mode == wire.FAULT_WRONG:
            out[0] += offset
        for name in ("gyro", "mag", "baro"):
            mode = getattr(c, name)[0]
            idx = _SENSOR_ENTRIES[name]
            if mode in (wire.FAULT_STUCK, wire.FAULT_OFF):
                held = self._held.setdefault(name, tuple(X[i] for i in idx))
                for i, v in zip(idx, held):
                    out[i] = v
            elif mode == wire.FAULT_GARBAGE:
                sigma = GARBAGE_SIGMA[name] * c.garbage
                for i in idx:
                    out[i] += float(self.rng.standard_normal()) * sigma
        return tuple(out), pos_valid

    def battery(self, sample: tuple) -> tuple:
        """The battery fields of the sample: OFF = empty (remaining 0, cells at 3.0 V)."""
        if self.command.battery == wire.FAULT_OFF and math.isfinite(sample[0]):
            return (min(sample[0], 9.0), sample[1], sample[2], 0.0)
        return sample
