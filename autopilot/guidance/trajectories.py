"""The lab's reference scenarios as pure functions of sim time (paper section 5).

Every scenario starts with a takeoff to ``HOVER`` (a step target through the reference
model, as AUTO.TAKEOFF would fly it) and settles there until ``t0`` (``T0`` unless the
scenario was made with another, e.g. for a run that starts airborne); then:

- ``step-x``/``step-y``/``step-z``: the target jumps 1 m along one axis (no feedforward:
  the step passes through the reference model, as a user's position setpoint would);
- ``helix``: radius 2 m, 1 m/s along the path, climbing 0.2 m/s (Figs. 5-6), 1.5 turns;
- ``line``: 6 m straight, diagonal and climbing, at 1 m/s (Fig. 9);
- ``hover-hold``: hold ``HOVER`` for 15 s (the world brings the gust);
- ``square``: a 4 m square mission at ``HOVER``'s altitude flown by the commander's
  navigator (AUTO.MISSION, cruise speed), from ``HOVER`` back to it
  (:class:`~autopilot.guidance.scripted.MissionPilot` uploads and starts it at ``t0``).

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
    duration = 20.0  # sim seconds after t0 that are judged
    feedforward = True
    mission = False  # flown as an AUTO.MISSION (MissionPilot) rather than offboard setpoints
    t0 = T0  # sim time the scenario proper starts [s]

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration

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
        if t >= self.t0:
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
        t0 = self.t0
        if t < t0:
            return Reference(HOVER, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) if t >= t0 - 1.0 \
                else Reference(HOVER, None, None)
        tau = t - t0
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


class Hold(Scenario):
    """Hold ``HOVER`` (a position target, no feedforward); disturbances come from the world."""

    name = "hover-hold"
    feedforward = False
    duration = 15.0

    def at(self, t: float) -> Reference:
        return Reference(HOVER, None, None)


class Square(Scenario):
    """A square mission at ``HOVER``'s altitude: corners ``side`` m apart, back to the start."""

    name = "square"
    mission = True
    duration = 20.0

    def __init__(self, side: float = 4.0):
        x, y, z = HOVER
        self.corners = ((x + side, y, z), (x + side, y + side, z), (x, y + side, z), (x, y, z))

    @property
    def path(self) -> tuple:
        """The polyline flown: HOVER, then each corner [m, NWU]."""
        return (HOVER, *self.corners)

    def at(self, t: float) -> Reference:
        # the hold before the mission; afterwards the navigator decides (the figure's
        # reference is the start and end point)
        return Reference(HOVER, None, None)


SCENARIOS = ("step-x", "step-y", "step-z", "helix", "line", "hover-hold", "square")


def scenario(name: str, t0: float | None = None) -> Scenario:
    """The scenario ``name``; ``t0``: when it proper starts (default ``T0``, after takeoff)."""
    if name.startswith("step-") and name[5:] in ("x", "y", "z") and len(name) == 6:
        s = Step("xyz".index(name[5]))
    elif name == "helix":
        s = Helix()
    elif name == "line":
        s = Line()
    elif name == "hover-hold":
        s = Hold()
    elif name == "square":
        s = Square()
    else:
        raise ValueError(f"unknown scenario {name!r} (one of {', '.join(SCENARIOS)})")
    if t0 is not None:
        if not (math.isfinite(t0) and 1.0 <= t0 <= 60.0):
            raise ValueError(f"scenario start t0 must be 1..60 s, got {t0!r}")
        s.t0 = float(t0)
    return s
