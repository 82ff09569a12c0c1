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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
        self.faulted = self.base
        self.onset = None  # first physics step of the fault
        if fault is not None:
            k = list(self.base)
            k[fault.rotor - 1] = k[fault.rotor - 1] * (1.0 - fault.loss)
            self.faulted = tuple(k)
            self.onset = math.ceil(fault.time / dt - 1e-9)  # first n with n dt >= time

    def at(self, n: int) -> tuple:
        """Efficiencies (k1, k2, k3, k4) acting during physics step ``n``."""
        if self.onset is not None and n >= self.onset:
            return self.faulted
        return self.base
