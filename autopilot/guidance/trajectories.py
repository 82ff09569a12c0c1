"""The lab's reference scenarios as pure functions of sim time (paper section 5).

Every scenario starts with a takeoff to ``HOVER`` (a step target through the reference
model, as AUTO.TAKEOFF would fly it) and settles there until ``T0``; then:

- ``step-x``/``step-y``/``step-z``: the target jumps 1 m along one axis (no feedforward:
  the step passes through the reference model, as a user's position setpoint would);
- ``helix``: radius 2 m, 1 m/s along the path, climbing 0.2 m/s (Figs. 5-6), 1.5 turns;
- ``line``: 6 m straight, diagonal and climbing, at 1 m/s (Fig. 9).

The paths carry velocity and acceleration feedforward and start and stop with a smooth
speed ramp (a C1 smoothstep over ``RAMP`` s), so no reference jumps. Positions NWU [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

HOVER = (0.0, 0.0, 2.0)  # where every scenario starts [m, NWU]
T0 = 8.0  # sim time the scenario proper starts [s] (takeoff + settling before)
RAMP = 2.0  # speed ramp at the start (and end) of a path [s]
STEP = 1.0  # step size [m]


@dataclass(frozen=True)
class Reference:
    pos: tuple  # desired position NWU [m]
    vel: tuple | None  # feedforward velocity [m/s]; None = step through the reference model
    acc: tuple | None  # feedforward acceleration [m/s^2]


def _ramp(tau: float, T: float) -> tuple[float, float, float]:
    """Smoothstep speed factor r, its integral R and derivative dr for 0 <= tau (C1)."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= T:
        return 1.0, tau - T / 2.0, 0.0
    s = tau / T
    r = 3 * s * s - 2 * s ** 3
    R = T * (s ** 3 - 0.5 * s ** 4)
    dr = (6 * s - 6 * s * s) / T
    return r, R, dr


class Scenario:
    name = "scenario"
    duration = 20.0  # sim seconds after T0 that are judged
    feedforward = True

    @property
    def t_end(self) -> float:
        return T0 + self.duration

    def at(self, t: float) -> Reference:  # pragma: no cover - interface
        raise NotImplementedError


class Step(Scenario):
    feedforward = False
    duration = 10.0

    def __init__(self, axis: int):
        self.axis = axis
        self.name = "step-" + "xyz"[axis]

    def at(self, t: float) -> Reference:
        p = list(HOVER)
        if t >= T0:
            p[self.axis] += STEP
        return Reference(tuple(p), None, None)


class _Path(Scenario):
    """A curve c(s) parametrised by arc length s, flown at ``speed`` with ramps."""

    speed = 1.0
    length = 10.0

    @property
    def duration(self) -> float:
        return self.length / self.speed + RAMP + 2.0  # ramp-up/down add RAMP/2 each; 2 s hold

    def curve(self, s: float) -> tuple[tuple, tuple, tuple]:  # c, c', c'' in s
        raise NotImplementedError

    def at(self, t: float) -> Reference:
        if t < T0:
            return Reference(HOVER, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) if t >= T0 - 1.0 \
                else Reference(HOVER, None, None)
        tau = t - T0
        V, T = self.speed, RAMP
        t_cruise_end = self.length / V  # ramp-up loses T/2 of distance, ramp-down regains it
        r, R, dr = _ramp(tau, T)
        if tau > t_cruise_end:  # ramp down: mirror of ramp up
            r2, R2, dr2 = _ramp(tau - t_cruise_end, T)
            r, R, dr = r - r2, R - R2, dr - dr2
        s, ds, dds = V * R, V * r, V * dr
        s = min(s, self.length)
        c, c1, c2 = self.curve(s)
        vel = tuple(ds * a for a in c1)
        acc = tuple(dds * a + ds * ds * b for a, b in zip(c1, c2))
        return Reference(c, vel, acc)


class Helix(_Path):
    name = "helix"

    def __init__(self, radius: float = 2.0, speed: float = 1.0, climb: float = 0.2, turns: float = 1.5):
        self.R, self.speed = radius, speed
        self.k = climb / speed  # dz/ds
        self.kh = math.sqrt(1.0 - self.k ** 2) / radius  # dphi/ds
        self.length = turns * 2 * math.pi / self.kh

    def curve(self, s: float):
        R, kh, k = self.R, self.kh, self.k
        a = kh * s
        x0, y0, z0 = HOVER
        c = (x0 - R + R * math.cos(a), y0 + R * math.sin(a), z0 + k * s)
        c1 = (-R * kh * math.sin(a), R * kh * math.cos(a), k)
        c2 = (-R * kh * kh * math.cos(a), -R * kh * kh * math.sin(a), 0.0)
        return c, c1, c2


class Line(_Path):
    name = "line"

    def __init__(self, direction: tuple = (4.0, 4.0, 2.0), length: float = 6.0, speed: float = 1.0):
        n = math.sqrt(sum(a * a for a in direction))
        self.u = tuple(a / n for a in direction)
        self.length, self.speed = length, speed

    def curve(self, s: float):
        c = tuple(h + s * u for h, u in zip(HOVER, self.u))
        return c, self.u, (0.0, 0.0, 0.0)


SCENARIOS = ("step-x", "step-y", "step-z", "helix", "line")


def scenario(name: str) -> Scenario:
    if name.startswith("step-") and name[5:] in ("x", "y", "z") and len(name) == 6:
        return Step("xyz".index(name[5]))
    if name == "helix":
        return Helix()
    if name == "line":
        return Line()
    raise ValueError(f"unknown scenario {name!r} (one of {', '.join(SCENARIOS)})")
