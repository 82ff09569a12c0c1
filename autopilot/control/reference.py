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
  (command-filtered backstepping, PAPER.md "What the paper leaves open").

Both are integrated exactly enough with a semi-implicit Euler step at the control period
(w dt <= 0.2 at the defaults). Pure, no I/O; time only through ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sil_contract.frames import wrap_pi


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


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
        self.axes = [Axis2(), Axis2(), Axis2()]  # x, y, z (NWU)

    def reset(self, pos: tuple, vel: tuple = (0.0, 0.0, 0.0)) -> None:
        """Start the references at the vehicle's current position and velocity."""
        self.axes = [Axis2(pos[i], vel[i], 0.0) for i in range(3)]

    def update(self, target: tuple, dt: float, v_xy_max: float | None = None) -> tuple[tuple, tuple, tuple]:
        """Advance by ``dt`` toward ``target`` (x, y, z NWU); returns (pos, vel, acc).

        ``v_xy_max`` [m/s] caps the horizontal speed of this step (the commander's speed for
        the mode: cruise, DO_CHANGE_SPEED, MPC_XY_VEL_MAX); None = the constructor's.
        """
        ax, ay, az = self.axes
        wx, wz = self.wn_xy, self.wn_z
        accs = [
            wx * wx * (target[0] - ax.p) - 2.0 * wx * ax.v,
            wx * wx * (target[1] - ay.p) - 2.0 * wx * ay.v,
            wz * wz * (target[2] - az.p) - 2.0 * wz * az.v,
        ]
        limits = (self.a_xy_max, self.a_xy_max, self.a_z_max)
        for i, axis in enumerate(self.axes):
            axis.a = _clamp(accs[i], -limits[i], limits[i])
            axis.v += axis.a * dt
        # speed limits: horizontal as a vector, vertical per direction
        vmax = self.v_xy_max if v_xy_max is None else v_xy_max
        h = math.hypot(ax.v, ay.v)
        if h > vmax:
            k = vmax / h
            ax.v, ay.v = ax.v * k, ay.v * k
            ax.a = ay.a = 0.0  # cruising at the speed limit
        if az.v > self.v_up_max or az.v < -self.v_down_max:
            az.v = _clamp(az.v, -self.v_down_max, self.v_up_max)
            az.a = 0.0
        for axis in self.axes:
            axis.p += axis.v * dt
        return (tuple(a.p for a in self.axes), tuple(a.v for a in self.axes),
                tuple(a.a for a in self.axes))


class CommandFilter:
    """Second-order filter x'' = wn^2 (u - x) - 2 zeta wn x' with rate limit.

    Its states (x, x', x'') are the filtered command and its derivatives. ``angular``
    wraps the input error to [-pi, pi] (yaw).
    """

    def __init__(self, wn: float, zeta: float = 1.0, rate_max: float = math.inf,
                 angular: bool = False):
        self.wn, self.zeta, self.rate_max, self.angular = wn, zeta, rate_max, angular
        self.s = Axis2()

    def reset(self, value: float, rate: float = 0.0) -> None:
        self.s = Axis2(value, rate, 0.0)

    def update(self, u: float, dt: float, rate_ff: float = 0.0) -> tuple[float, float, float]:
        """Advance toward ``u``; ``rate_ff``: the input's known rate u' (a ramp is then
        tracked without the 2 zeta u' / wn lag)."""
        s, wn = self.s, self.wn
        err = wrap_pi(u - s.p) if self.angular else u - s.p
        s.a = wn * wn * err + 2.0 * self.zeta * wn * (rate_ff - s.v)
        s.v += s.a * dt
        if abs(s.v) > self.rate_max:
            s.v = math.copysign(self.rate_max, s.v)
            s.a = 0.0
        s.p += s.v * dt
        if self.angular:
            s.p = wrap_pi(s.p)
        return s.p, s.v, s.a


class References:
    """Position and heading references for a controller (shared by every controller).

    Built from the :class:`~autopilot.control.cascade.Limits` fields it uses (``wn_xy``,
    ``wn_z``, climb/descent speeds, accelerations, ``wn_yaw_filter``, ``yaw_rate_max``,
    ``yaw_hold_radius``); :meth:`configure` swaps them keeping the filter states.
    """

    def __init__(self, limits) -> None:
        self.limits = limits
        self.model = self._model(limits)
        self.yaw = CommandFilter(limits.wn_yaw_filter, rate_max=limits.yaw_rate_max, angular=True)
        self.psi_hold = 0.0  # heading held when no yaw is given and eq. 42 is undefined

    @staticmethod
    def _model(lim) -> ReferenceModel:
        return ReferenceModel(lim.wn_xy, lim.wn_z, 2.0, lim.v_up_max, lim.v_down_max,
                              lim.a_xy_max, lim.a_z_max)

    def configure(self, limits) -> None:
        axes, yaw = self.model.axes, self.yaw.s
        self.limits = limits
        self.model = self._model(limits)
        self.yaw = CommandFilter(limits.wn_yaw_filter, rate_max=limits.yaw_rate_max, angular=True)
        self.model.axes, self.yaw.s = axes, yaw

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
        if yaw is not None:
            self.psi_hold = yaw
        elif math.hypot(target[0] - X.x, target[1] - X.y) > self.limits.yaw_hold_radius:
            self.psi_hold = math.atan2(target[1] - X.y, target[0] - X.x)  # eq. 42
        return self.psi_hold

    def heading(self, X, target: tuple, yaw: float | None, dt: float,
                yaw_rate: float | None = None) -> tuple[float, float, float]:
        """(psi*, psi*', psi*'') through the yaw command filter; ``yaw_rate`` [rad/s]: the
        heading's own rate when it turns steadily (an orbit), fed forward."""
        return self.yaw.update(self.heading_target(X, target, yaw), dt, yaw_rate or 0.0)
