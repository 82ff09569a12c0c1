"""Manual control: MANUAL_CONTROL sticks, PX4's stick shaping, and the manual modes.

**Sticks** (:func:`decode`, as PX4's ``handle_message_manual_control``): ``x`` pitch (+ forward),
``y`` roll (+ right), ``r`` yaw (+ clockwise), each -1000..1000 -> -1..1; ``z`` throttle
0..1000 with **500 the centre** (``z / 500 - 1``: what QGC's joystick and MAVSDK's
``set_manual_control_input`` send). An axis out of range (or INT16_MAX, "invalid") is taken
as centred, never an error, and reported (the caller sends a STATUSTEXT: MANUAL_CONTROL has
no reply). Messages for another system are ignored by the caller.

**Shaping** (PX4 1.15 ``Sticks.cpp`` / ``Functions.hpp``): ``expo(deadzone(v, MPC_HOLD_DZ),
e)`` with ``deadzone(v, dz) = (v - sign(v) dz) / (1 - dz)`` beyond dz, ``expo(v, e) =
(1 - e) v + e v^3``; xy MPC_XY_MAN_EXPO, z MPC_Z_MAN_EXPO, yaw MPC_YAW_EXPO.

**Modes** (:class:`ManualFlight`, one step per control period; NWU, paper angles):

- POSCTL (MPC_POS_MODE 0, direct velocity): the xy sticks are a velocity in the heading frame
  (unit-circle limited, times MPC_VEL_MANUAL); the velocity reference slews toward it at
  MPC_ACC_HOR and is integrated into the position reference, both fed forward, so centred
  sticks brake and then hold the point where the reference stopped. MPC_POS_MODE 4
  (acceleration based): the sticks are an acceleration (times MPC_ACC_HOR) against a drag
  that makes MPC_VEL_MANUAL the full-stick speed.
- Z (POSCTL, ALTCTL): throttle above/below centre climbs/descends up to MPC_Z_VEL_MAX_UP /
  _DN (the controller's limits), slewed, integrated; centred holds the altitude.
- Yaw (every manual mode): the yaw stick is a yaw rate (times MPC_MAN_Y_MAX) through a
  first-order filter MPC_MAN_Y_TAU, integrated into the heading reference and fed forward.
- ALTCTL: z and yaw as POSCTL, roll/pitch angles from the sticks (unit-circle limited, times
  MPC_MAN_TILT_MAX): no position hold, the vehicle drifts with the wind.
- STABILIZED: roll/pitch as ALTCTL without deadzone or expo; collective thrust from the
  throttle (0..1) on PX4's curve: [0, 0.5] -> [MPC_MANTHR_MIN, hover], [0.5, 1] -> [hover,
  MPC_THR_MAX].

Pure and on sim time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.params.spec import param
from sil_contract.runconfig import CONTROL_PERIOD_S

INT16_MAX = 32767


@dataclass(frozen=True)
class Sticks:
    """Normalised sticks (PX4's manual_control_setpoint)."""

    pitch: float = 0.0  # -1..1, + forward
    roll: float = 0.0  # -1..1, + right
    throttle: float = 0.0  # -1..1, 0 = centre (z = 500)
    yaw: float = 0.0  # -1..1, + clockwise
    buttons: int = 0


def decode(x: int, y: int, z: int, r: int, buttons: int = 0) -> tuple[Sticks, str | None]:
    """The sticks of one MANUAL_CONTROL, and the text naming any axis taken as centred."""
    bad = []

    def axis(name: str, v: int, lo: int, hi: int, scale: float, offset: float) -> float:
        if isinstance(v, int) and lo <= v <= hi:
            return v * scale + offset
        bad.append(f"{name}={v}")
        return 0.0

    s = Sticks(axis("x", x, -1000, 1000, 1e-3, 0.0), axis("y", y, -1000, 1000, 1e-3, 0.0),
               axis("z", z, 0, 1000, 1.0 / 500.0, -1.0), axis("r", r, -1000, 1000, 1e-3, 0.0), buttons)
    return s, (f"MANUAL_CONTROL {' '.join(bad)} invalid: centred" if bad else None)


def deadzone(v: float, dz: float) -> float:
    if abs(v) <= dz or dz >= 1.0:
        return 0.0
    return (v - math.copysign(dz, v)) / (1.0 - dz)


def expo(v: float, e: float) -> float:
    v = max(-1.0, min(1.0, v))
    return (1.0 - e) * v + e * v * v * v


def expo_deadzone(v: float, e: float, dz: float) -> float:
    return expo(deadzone(v, dz), e)


def unit_circle(a: float, b: float) -> tuple[float, float]:
    n = math.hypot(a, b)
    return (a / n, b / n) if n > 1.0 else (a, b)


@dataclass(frozen=True)
class ManualSettings:
    """PX4's stick and manual-mode parameters (1.14/1.15 names)."""

    pos_mode: int = param("MPC_POS_MODE", 0, 0, 4, "", "POSCTL stick mapping: 0 direct velocity, "
                          "4 acceleration based (PX4 default 4)", integer=True, values=(0, 4))
    vel_manual: float = param("MPC_VEL_MANUAL", 2.0, 0.5, 20.0, "m/s", "POSCTL full-stick horizontal "
                              "speed (PX4: 10), capped by MPC_XY_VEL_MAX")
    acc_hor: float = param("MPC_ACC_HOR", 2.0, 0.5, 15.0, "m/s^2", "POSCTL horizontal acceleration "
                           "(velocity slew, full-stick acceleration)")
    hold_dz: float = param("MPC_HOLD_DZ", 0.1, 0.0, 1.0, "", "stick deadzone (around centre)")
    xy_expo: float = param("MPC_XY_MAN_EXPO", 0.6, 0.0, 1.0, "", "xy stick expo (0 linear, 1 cubic)")
    z_expo: float = param("MPC_Z_MAN_EXPO", 0.6, 0.0, 1.0, "", "throttle stick expo")
    yaw_expo: float = param("MPC_YAW_EXPO", 0.6, 0.0, 1.0, "", "yaw stick expo")
    tilt_max: float = param("MPC_MAN_TILT_MAX", 35.0, 1.0, 80.0, "deg", "ALTCTL/STABILIZED full-stick "
                            "tilt", to_field=math.radians)
    yaw_max: float = param("MPC_MAN_Y_MAX", 90.0, 1.0, 400.0, "deg/s", "full-stick yaw rate (PX4: 150)",
                           to_field=math.radians)
    yaw_tau: float = param("MPC_MAN_Y_TAU", 0.08, 0.0, 5.0, "s", "yaw stick time constant")
    thr_min: float = param("MPC_MANTHR_MIN", 0.08, 0.0, 1.0, "", "STABILIZED thrust at zero throttle")
    thr_max: float = param("MPC_THR_MAX", 1.0, 0.0, 1.0, "", "STABILIZED thrust at full throttle")


class ManualFlight:
    """The references a manual mode flies, integrated from the sticks each step."""

    def __init__(self) -> None:
        self.pos = [0.0, 0.0, 0.0]  # position reference NWU [m]
        self.vel = [0.0, 0.0, 0.0]  # velocity reference [m/s]
        self.yaw = 0.0  # heading reference psi [rad]
        self.yaw_rate = 0.0  # filtered yaw-rate reference [rad/s]

    def reset(self, pos: tuple, psi: float) -> None:
        """Entering a manual mode: hold where the vehicle is."""
        self.pos, self.vel, self.yaw, self.yaw_rate = list(pos), [0.0, 0.0, 0.0], psi, 0.0

    def _yaw_step(self, sticks: Sticks, s: ManualSettings, dt: float) -> None:
        want = -expo_deadzone(sticks.yaw, s.yaw_expo, s.hold_dz) * s.yaw_max  # + clockwise = psi down
        k = 1.0 if s.yaw_tau <= 0 else 1.0 - math.exp(-dt / s.yaw_tau)
        self.yaw_rate += k * (want - self.yaw_rate)
        self.yaw = math.remainder(self.yaw + self.yaw_rate * dt, 2 * math.pi)

    def _z_step(self, sticks: Sticks, s: ManualSettings, dt: float, climb: tuple) -> float:
        """Integrate the z references; returns the z acceleration reference."""
        v = expo_deadzone(sticks.throttle, s.z_expo, s.hold_dz)
        want = v * (climb[0] if v > 0 else climb[1])
        dv = max(-s.acc_hor * dt, min(s.acc_hor * dt, want - self.vel[2]))
        self.vel[2] += dv
        self.pos[2] += self.vel[2] * dt
        return dv / dt if dt > 0 else 0.0

    def posctl(self, sticks: Sticks, s: ManualSettings, dt: float, climb: tuple, v_max: float):
        """(pos, vel, acc, yaw, yaw_rate) for POSCTL."""
        self._yaw_step(sticks, s, dt)
        az = self._z_step(sticks, s, dt, climb)
        fwd, right = unit_circle(expo_deadzone(sticks.pitch, s.xy_expo, s.hold_dz),
                                 expo_deadzone(sticks.roll, s.xy_expo, s.hold_dz))
        c, sn = math.cos(self.yaw), math.sin(self.yaw)
        # heading frame -> NWU: forward = (c, s), right = (s, -c)
        ax = ay = 0.0
        vmax = min(s.vel_manual, v_max)
        if s.pos_mode == 4:  # acceleration based: stick acceleration against a linear drag
            drag = s.acc_hor / vmax
            ax = s.acc_hor * (fwd * c + right * sn) - drag * self.vel[0]
            ay = s.acc_hor * (fwd * sn - right * c) - drag * self.vel[1]
            if fwd == 0.0 and right == 0.0:  # centred: brake at MPC_ACC_HOR, then hold
                ax, ay = self._brake(s.acc_hor)
            self.vel[0] += ax * dt
            self.vel[1] += ay * dt
        else:
            wx, wy = vmax * (fwd * c + right * sn), vmax * (fwd * sn - right * c)
            ex, ey = wx - self.vel[0], wy - self.vel[1]
            n = math.hypot(ex, ey)
            step = min(n, s.acc_hor * dt)
            if n > 0:
                ax, ay = ex / n * step / dt, ey / n * step / dt
                self.vel[0] += ex / n * step
                self.vel[1] += ey / n * step
        self.pos[0] += self.vel[0] * dt
        self.pos[1] += self.vel[1] * dt
        return tuple(self.pos), tuple(self.vel), (ax, ay, az), self.yaw, self.yaw_rate

    def _brake(self, a: float) -> tuple[float, float]:
        n = math.hypot(self.vel[0], self.vel[1])
        if n < 1e-9:
            self.vel[0] = self.vel[1] = 0.0
            return 0.0, 0.0
        return -self.vel[0] / n * min(a, n / CONTROL_PERIOD_S), -self.vel[1] / n * min(a, n / CONTROL_PERIOD_S)

    def tilt(self, sticks: Sticks, s: ManualSettings, shaped: bool) -> tuple[float, float]:
        """(phi, theta) [rad] from the roll/pitch sticks: forward stick = nose down."""
        f = (lambda v, e: expo_deadzone(v, e, s.hold_dz)) if shaped else (lambda v, e: v)
        pitch, roll = unit_circle(f(sticks.pitch, s.xy_expo), f(sticks.roll, s.xy_expo))
        # NED pitch = -pitch stick * tilt (nose down forward), paper theta = -NED pitch
        return roll * s.tilt_max, pitch * s.tilt_max

    def altctl(self, sticks: Sticks, s: ManualSettings, dt: float, climb: tuple):
        """(att, rates_ff, z_ref) for ALTCTL."""
        self._yaw_step(sticks, s, dt)
        az = self._z_step(sticks, s, dt, climb)
        phi, theta = self.tilt(sticks, s, True)
        return (phi, theta, self.yaw), (0.0, 0.0, self.yaw_rate), (self.pos[2], self.vel[2], az)

    def stabilized(self, sticks: Sticks, s: ManualSettings, dt: float, hover: float):
        """(att, rates_ff, thrust) for STABILIZED."""
        self._yaw_step(sticks, s, dt)
        phi, theta = self.tilt(sticks, s, False)
        t = max(0.0, min(1.0, (sticks.throttle + 1.0) / 2.0))  # z / 1000
        if t <= 0.5:
            thrust = s.thr_min + (hover - s.thr_min) * t / 0.5
        else:
            thrust = hover + (s.thr_max - hover) * (t - 0.5) / 0.5
        return (phi, theta, self.yaw), (0.0, 0.0, self.yaw_rate), thrust
