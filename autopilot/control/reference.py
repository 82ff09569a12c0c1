"""Reference generation: what the paper calls "a reference model" and the command filter.

- :class:`ReferenceModel` turns a step waypoint into a smooth position reference with its
  first two derivatives (q1*, q1*', q1*'' of the backstepping laws): a critically damped
  second-order filter per axis with velocity and acceleration limits.
- :class:`References` is what every controller starts from: the position references (the
  reference model, or a streamer's setpoint with its feedforward) and the heading reference
  (the setpoint's yaw, else eq. 42, through a rate-limited command filter);
- :class:`CommandFilter` gives the inner loop phi_d', phi_d'' (and theta's, psi's): the
  decoupling outputs angles only, and differentiating them analytically explodes, so each
  passes through a second-order filter whose states are the derivatives
  (command-filtered backstepping, docs/model.md "Choices the paper leaves open").

Both are integrated exactly enough with a semi-implicit Euler step at the control period
(w dt <= 0.2 at the defaults). Pure, no I/O; time only through ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sil_contract.frames import hypot2, wrap_pi
from sil_runtime.jit import hot


@hot
def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


# --- the laws (compiled on the hot path; the classes below hold their state) -----------------

@hot
def ref_model_step(s: tuple, target: tuple, dt: float, wx: float, wz: float, vmax: float,
                   v_up: float, v_down: float, a_xy: float, a_z: float) -> tuple:
    """One step of the reference model; ``s`` = (p, v, a) of x, y, z (9 floats) -> the new ``s``."""
    px, vx, ax, py, vy, ay, pz, vz, az = s
    acc_x = wx * wx * (target[0] - px) - 2.0 * wx * vx
    acc_y = wx * wx * (target[1] - py) - 2.0 * wx * vy
    acc_z = wz * wz * (target[2] - pz) - 2.0 * wz * vz
    ax = _clamp(acc_x, -a_xy, a_xy)
    vx = vx + ax * dt
    ay = _clamp(acc_y, -a_xy, a_xy)
    vy = vy + ay * dt
    az = _clamp(acc_z, -a_z, a_z)
    vz = vz + az * dt
    # speed limits: horizontal as a vector, vertical per direction
    h = hypot2(vx, vy)
    if h > vmax:
        k = vmax / h
        vx, vy = vx * k, vy * k
        ax = ay = 0.0  # cruising at the speed limit
    if vz > v_up or vz < -v_down:
        vz = _clamp(vz, -v_down, v_up)
        az = 0.0
    px = px + vx * dt
    py = py + vy * dt
    pz = pz + vz * dt
    return (px, vx, ax, py, vy, ay, pz, vz, az)


@hot
def cmd_filter_step(p: float, v: float, u: float, dt: float, wn: float, zeta: float,
                    rate_max: float, angular: bool, rate_ff: float) -> tuple:
    """One step of a command filter from (p, v) toward ``u`` (whose own rate is ``rate_ff``)
    -> (p, v, a)."""
    err = wrap_pi(u - p) if angular else u - p
    a = wn * wn * err + 2.0 * zeta * wn * (rate_ff - v)
    v = v + a * dt
    if abs(v) > rate_max:
        v = math.copysign(rate_max, v)
        a = 0.0
    p = p + v * dt
    if angular:
        p = wrap_pi(p)
    return (p, v, a)


@hot
def heading_target(x: float, y: float, target: tuple, has_yaw: bool, yaw: float,
                   psi_hold: float, hold_radius: float) -> float:
    """The setpoint's yaw, else eq. 42 (face the target), else the heading held."""
    if has_yaw:
        return yaw
    if hypot2(target[0] - x, target[1] - y) > hold_radius:
        return math.atan2(target[1] - y, target[0] - x)  # eq. 42
    return psi_hold


# --- state holders ---------------------------------------------------------------------------

@dataclass
class Axis2:
    """State of one second-order filter: value, rate, acceleration."""

    p: float = 0.0
    v: float = 0.0
    a: float = 0.0


class ReferenceModel:
    """Per-axis critically damped reference p'' = wn^2 (target - p) - 2 wn p', limited.

    Limits (horizontal speed as a vector, climb and descent speed separately, acceleration
    per axis) keep references flyable. With v clamped at v_max the linear phase starts
    with v0 / (wn e0) = 1/2 < 1, so a critically damped approach has no overshoot as long
    as deceleration wn * v_max stays below ``a_max`` (true at the defaults).
    """

    def __init__(self, wn_xy: float = 1.2, wn_z: float = 2.0, v_xy_max: float = 2.0,
                 v_up_max: float = 1.5, v_down_max: float = 1.0, a_xy_max: float = 3.0,
                 a_z_max: float = 3.0):
        self.wn_xy, self.wn_z = wn_xy, wn_z  # [rad/s]
        self.v_xy_max, self.v_up_max, self.v_down_max = v_xy_max, v_up_max, v_down_max  # [m/s]
        self.a_xy_max, self.a_z_max = a_xy_max, a_z_max  # [m/s^2]
        self.s = (0.0,) * 9  # (p, v, a) of x, y, z (NWU)

    @property
    def axes(self) -> list[Axis2]:
        """x, y, z as (p, v, a) (a copy: the model's state is :attr:`s`)."""
        s = self.s
        return [Axis2(s[0], s[1], s[2]), Axis2(s[3], s[4], s[5]), Axis2(s[6], s[7], s[8])]

    def reset(self, pos: tuple, vel: tuple = (0.0, 0.0, 0.0)) -> None:
        """Start the references at the vehicle's current position and velocity."""
        self.s = (pos[0], vel[0], 0.0, pos[1], vel[1], 0.0, pos[2], vel[2], 0.0)

    def update(self, target: tuple, dt: float, v_xy_max: float | None = None) -> tuple[tuple, tuple, tuple]:
        """Advance by ``dt`` toward ``target`` (x, y, z NWU); returns (pos, vel, acc).

        ``v_xy_max`` [m/s] caps the horizontal speed of this step (the commander's speed for
        the mode: cruise, DO_CHANGE_SPEED, MPC_XY_VEL_MAX); None = the constructor's.
        """
        vmax = self.v_xy_max if v_xy_max is None else v_xy_max
        s = self.s = ref_model_step(self.s, tuple(target), dt, self.wn_xy, self.wn_z, vmax,
                                    self.v_up_max, self.v_down_max, self.a_xy_max, self.a_z_max)
        return (s[0], s[3], s[6]), (s[1], s[4], s[7]), (s[2], s[5], s[8])


class CommandFilter:
    """Second-order filter x'' = wn^2 (u - x) - 2 zeta wn x' with rate limit.

    Its states (x, x', x'') are the filtered command and its derivatives. ``angular``
    wraps the input error to [-pi, pi] (yaw).
    """

    def __init__(self, wn: float, zeta: float = 1.0, rate_max: float = math.inf,
                 angular: bool = False):
        self.wn, self.zeta, self.rate_max, self.angular = wn, zeta, rate_max, angular
        self.s = (0.0, 0.0, 0.0)  # (x, x', x'')

    def reset(self, value: float, rate: float = 0.0) -> None:
        self.s = (value, rate, 0.0)

    def update(self, u: float, dt: float, rate_ff: float = 0.0) -> tuple[float, float, float]:
        """Advance toward ``u``; ``rate_ff``: the input's known rate u' (a ramp is then
        tracked without the 2 zeta u' / wn lag)."""
        self.s = cmd_filter_step(self.s[0], self.s[1], u, dt, self.wn, self.zeta, self.rate_max,
                                 self.angular, rate_ff)
        return self.s


class References:
    """Position and heading references for a controller (shared by every controller).

    Built from the :class:`~autopilot.control.cascade.Limits` fields it uses (``wn_xy``,
    ``wn_z``, climb/descent speeds, accelerations, ``wn_yaw_filter``, ``yaw_rate_max``,
    ``yaw_hold_radius``); :meth:`configure` swaps them keeping the filter states.
    """

    V_XY_MAX = 2.0  # horizontal reference speed when the step gives none [m/s]

    def __init__(self, limits) -> None:
        self.limits = limits
        self.model = self._model(limits)
        self.yaw = CommandFilter(limits.wn_yaw_filter, rate_max=limits.yaw_rate_max, angular=True)
        self.psi_hold = 0.0  # heading held when no yaw is given and eq. 42 is undefined

    @classmethod
    def _model(cls, lim) -> ReferenceModel:
        return ReferenceModel(lim.wn_xy, lim.wn_z, cls.V_XY_MAX, lim.v_up_max, lim.v_down_max,
                              lim.a_xy_max, lim.a_z_max)

    def configure(self, limits) -> None:
        s, yaw = self.model.s, self.yaw.s
        self.limits = limits
        self.model = self._model(limits)
        self.yaw = CommandFilter(limits.wn_yaw_filter, rate_max=limits.yaw_rate_max, angular=True)
        self.model.s, self.yaw.s = s, yaw

    def reset(self, X) -> None:
        """Start at the vehicle's state (a :class:`~sil_contract.state.State`)."""
        self.model.reset(X.pos, X.vel)
        self.yaw.reset(X.psi, 0.0)
        self.psi_hold = X.psi

    def position(self, target: tuple, dt: float, vel_ff: tuple | None, acc_ff: tuple | None,
                 speed: float | None = None) -> tuple[tuple, tuple, tuple]:
        """(q1*, q1*', q1*'') per axis: a step through the reference model (at most
        ``speed`` horizontally), or a streamer's setpoint with its feedforward directly (the
        reference model then follows it, so that a later step starts from there)."""
        if vel_ff is None and acc_ff is None:
            return self.model.update(target, dt, speed)
        rp = tuple(target)
        rv = tuple(vel_ff) if vel_ff is not None else (0.0, 0.0, 0.0)
        ra = tuple(acc_ff) if acc_ff is not None else (0.0, 0.0, 0.0)
        self.model.reset(rp, rv)
        return rp, rv, ra

    def heading_target(self, X, target: tuple, yaw: float | None) -> float:
        """The setpoint's yaw, else eq. 42 (face the target), else hold the last heading."""
        self.psi_hold = heading_target(X[0], X[2], tuple(target), yaw is not None,
                                       0.0 if yaw is None else yaw, self.psi_hold,
                                       self.limits.yaw_hold_radius)
        return self.psi_hold

    def heading(self, X, target: tuple, yaw: float | None, dt: float,
                yaw_rate: float | None = None) -> tuple[float, float, float]:
        """(psi*, psi*', psi*'') through the yaw command filter; ``yaw_rate`` [rad/s]: the
        heading's own rate when it turns steadily (an orbit), fed forward."""
        return self.yaw.update(self.heading_target(X, target, yaw), dt, yaw_rate or 0.0)
