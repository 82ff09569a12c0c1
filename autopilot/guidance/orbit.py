"""Orbit (PX4's Orbit mode, ``MAV_CMD_DO_ORBIT``): circle a centre at a radius and speed.

What QGC's Fly View "Orbit" and MAVSDK's ``action.do_orbit`` send. Direction: a positive
radius (times a positive velocity) orbits **clockwise seen from above**, negative
counter-clockwise, as MAVLink and PX4's ``FlightTaskOrbit`` define it. The vehicle first
approaches the circle (the nearest point, through the controller's reference model), then
flies it: position on the circle with the tangential velocity and the centripetal
acceleration fed forward, the speed ramped up at ``MPC_ACC_HOR_MAX`` / 2 and capped so the
centripetal acceleration stays below 2 m/s^2 (PX4's bound) and by ``MPC_XY_VEL_MAX``.

Yaw (ORBIT_YAW_BEHAVIOUR): 0 front to the centre, 1 the heading at the start, 2
uncontrolled (held), 3 front tangent to the circle, 4 RC controlled (no sticks during an
orbit here: held). Pure; NWU positions, paper headings, sim seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

YAW_TO_CENTRE, YAW_INITIAL, YAW_UNCONTROLLED, YAW_TANGENT, YAW_RC, YAW_UNCHANGED = 0, 1, 2, 3, 4, 5
MAX_CENTRIPETAL = 2.0  # [m/s^2] v^2 / r bound (PX4 FlightTaskOrbit)
APPROACH_TOLERANCE = 0.3  # [m] from the circle: the approach is done


@dataclass
class Orbit:
    centre: tuple  # (x, y) NWU [m]
    z: float  # altitude NWU [m]
    radius: float  # [m] > 0
    speed: float  # tangential speed [m/s] > 0
    clockwise: bool  # seen from above
    yaw_mode: int
    start_yaw: float  # paper psi at the start [rad]
    angle: float = 0.0  # the vehicle's angle about the centre, NED (from north, clockwise) [rad]
    approaching: bool = True
    v_now: float = 0.0  # ramped tangential speed [m/s]

    @staticmethod
    def start(centre: tuple, z: float, radius: float, speed: float, yaw_mode: int, pos: tuple,
              psi: float) -> "Orbit":
        """``radius`` and ``speed`` signed as MAVLink gives them (their product's sign is the
        direction); the orbit starts at the vehicle's angle about the centre."""
        o = Orbit(centre, z, abs(radius), abs(speed) or 1.0, radius * (speed or 1.0) > 0, yaw_mode, psi)
        o.angle = o._angle_of(pos)
        return o

    def _angle_of(self, pos: tuple) -> float:
        n, e = pos[0] - self.centre[0], -(pos[1] - self.centre[1])
        return math.atan2(e, n) if math.hypot(n, e) > 1e-6 else 0.0

    def point(self, angle: float) -> tuple:
        """The circle's point at NED angle ``angle``, NWU (x, y)."""
        return (self.centre[0] + self.radius * math.cos(angle),
                self.centre[1] - self.radius * math.sin(angle))

    @property
    def signed_radius(self) -> float:
        """ORBIT_EXECUTION_STATUS.radius: > 0 clockwise."""
        return self.radius if self.clockwise else -self.radius

    def step(self, pos: tuple, dt: float, v_max: float, a_max: float):
        """(target, vel_ff, acc_ff, yaw) for this step; vel/acc None while approaching."""
        yaw = self._yaw(pos)
        if self.approaching:
            self.angle = self._angle_of(pos)
            x, y = self.point(self.angle)
            if math.hypot(pos[0] - x, pos[1] - y) < APPROACH_TOLERANCE and abs(pos[2] - self.z) < 0.5:
                self.approaching = False
            return (x, y, self.z), None, None, yaw
        v_target = min(self.speed, v_max, math.sqrt(MAX_CENTRIPETAL * self.radius))
        self.v_now = min(v_target, self.v_now + 0.5 * a_max * dt)
        w = self.v_now / self.radius * (1.0 if self.clockwise else -1.0)  # NED angle rate
        self.angle = math.remainder(self.angle + w * dt, 2 * math.pi)
        x, y = self.point(self.angle)
        # d/dt of the circle point, NED -> NWU: (-r sin a, r cos a) w in NED
        vn, ve = -self.radius * math.sin(self.angle) * w, self.radius * math.cos(self.angle) * w
        an, ae = -self.radius * math.cos(self.angle) * w * w, -self.radius * math.sin(self.angle) * w * w
        return (x, y, self.z), (vn, -ve, 0.0), (an, -ae, 0.0), yaw

    @property
    def yaw_rate(self) -> float | None:
        """The heading's rate [rad/s paper psi] while circling with a turning yaw, else None."""
        if self.approaching or self.yaw_mode not in (YAW_TO_CENTRE, YAW_TANGENT):
            return None
        return -self.v_now / self.radius * (1.0 if self.clockwise else -1.0)  # NED rate -> psi

    def _yaw(self, pos: tuple) -> float:
        m = self.yaw_mode
        if m == YAW_TO_CENTRE:
            dx, dy = self.centre[0] - pos[0], self.centre[1] - pos[1]
            if math.hypot(dx, dy) > 0.2:
                return math.atan2(dy, dx)
        if m == YAW_TANGENT:
            # direction of motion at the vehicle's angle, NED heading -> paper psi
            ned = self.angle + (math.pi / 2 if self.clockwise else -math.pi / 2)
            return -math.remainder(ned, 2 * math.pi)
        return self.start_yaw
