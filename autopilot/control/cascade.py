"""The paper's control cascade (Fig. 2), assembled from the pure pieces.

    waypoint -> reference model -> altitude loop (u1) and x/y loops (ux, uy)
             -> decoupling (phi_d, theta_d) -> command filters -> attitude loops (u2..u4)
             -> mixer -> rotor speeds

Everything is in the paper's frames (NWU world, ZYX Euler). Pure: state in, rotor speeds
out, time only through ``dt``; the autopilot process wires it to Zenoh and MAVLink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from autopilot.control import backstepping as bs
from autopilot.control.decoupling import desired_attitude
from autopilot.control.mixer import MixerResult, allocate
from autopilot.control.reference import CommandFilter, ReferenceModel
from sil_contract.airframe import Airframe
from sil_contract.frames import wrap_pi


@dataclass(frozen=True)
class Limits:
    """Limits and filter settings of the cascade (they become MAVLink parameters later)."""

    max_tilt: float = math.radians(35.0)  # roll/pitch reference limit [rad]
    min_thrust_ratio: float = 0.1  # u1 floor as a fraction of m g (keeps m/u1 finite)
    max_tilt_factor: float = 2.0  # cap of 1/(c(theta)c(phi)) in the altitude law
    wn_xy: float = 1.2  # reference model natural frequency, x/y [rad/s]
    wn_z: float = 2.0  # reference model natural frequency, z [rad/s]
    v_xy_max: float = 2.0  # horizontal reference speed limit [m/s]
    v_up_max: float = 1.5  # climb reference speed limit [m/s]
    v_down_max: float = 1.0  # descent reference speed limit [m/s]
    a_xy_max: float = 3.0  # horizontal reference acceleration limit [m/s^2]
    a_z_max: float = 3.0  # vertical reference acceleration limit [m/s^2]
    wn_att_filter: float = 50.0  # command filter on phi_d, theta_d [rad/s]
    wn_yaw_filter: float = 3.0  # command filter on psi_d [rad/s]
    yaw_rate_max: float = math.radians(90.0)  # yaw reference rate limit [rad/s]
    yaw_hold_radius: float = 0.5  # eq. 42 is not used closer than this to the target [m]


@dataclass
class ControlOutput:
    """One step's result, with the intermediate signals for logs and tests."""

    w: tuple  # rotor speed commands [rad/s]
    u: tuple  # (u1, u2, u3, u4) before saturation [N, N m, N m, N m]
    ref_pos: tuple  # reference position (x, y, z) NWU [m]
    ref_vel: tuple  # reference velocity [m/s]
    att_ref: tuple  # (phi*, theta*, psi*) after the command filters [rad]
    saturated: bool = False  # the mixer had to reduce the demand


@dataclass
class Controller:
    """Backstepping cascade with nonlinear decoupling (paper section 3)."""

    airframe: Airframe
    gains: bs.Gains = field(default_factory=bs.Gains)
    limits: Limits = field(default_factory=Limits)
    quadratic_friction: bool = True  # model -Ca w|w| (PAPER.md correction 2) like the plant

    def __post_init__(self) -> None:
        self._build_filters()
        self.psi_hold = 0.0  # heading held when no yaw is given and eq. 42 is undefined

    def _build_filters(self) -> None:
        lim = self.limits
        self.ref = ReferenceModel(lim.wn_xy, lim.wn_z, lim.v_xy_max, lim.v_up_max,
                                  lim.v_down_max, lim.a_xy_max, lim.a_z_max)
        self.f_phi = CommandFilter(lim.wn_att_filter)
        self.f_theta = CommandFilter(lim.wn_att_filter)
        self.f_psi = CommandFilter(lim.wn_yaw_filter, rate_max=lim.yaw_rate_max, angular=True)

    def configure(self, gains: bs.Gains | None = None, limits: Limits | None = None) -> None:
        """Change gains and/or limits live (MAVLink parameters); filter states carry over."""
        if gains is not None:
            self.gains = gains
        if limits is not None:
            states = (self.ref.axes, self.f_phi.s, self.f_theta.s, self.f_psi.s)
            self.limits = limits
            self._build_filters()
            self.ref.axes, self.f_phi.s, self.f_theta.s, self.f_psi.s = states

    def reset(self, X: tuple) -> None:
        """Start every reference and filter at the vehicle's current state."""
        self.ref.reset((X[0], X[2], X[4]), (X[1], X[3], X[5]))
        self.f_phi.reset(X[6], X[7])
        self.f_theta.reset(X[8], X[9])
        self.f_psi.reset(X[10], 0.0)
        self.psi_hold = X[10]

    def yaw_target(self, X: tuple, target: tuple, yaw: float | None) -> float:
        """Heading reference: the setpoint's yaw, else eq. 42 (face the target), else hold."""
        if yaw is not None:
            self.psi_hold = yaw
        elif math.hypot(target[0] - X[0], target[1] - X[2]) > self.limits.yaw_hold_radius:
            self.psi_hold = math.atan2(target[1] - X[2], target[0] - X[0])  # eq. 42
        return self.psi_hold

    def references(self, target: tuple, dt: float, vel_ff: tuple | None,
                   acc_ff: tuple | None) -> tuple[tuple, tuple, tuple]:
        """(q1*, q1*', q1*'') per axis: a step through the reference model, or a streamer's
        setpoint with its feedforward directly (the reference model then follows it)."""
        if vel_ff is None and acc_ff is None:
            return self.ref.update(target, dt)
        rp = tuple(target)
        rv = tuple(vel_ff) if vel_ff is not None else (0.0, 0.0, 0.0)
        ra = tuple(acc_ff) if acc_ff is not None else (0.0, 0.0, 0.0)
        self.ref.reset(rp, rv)
        return rp, rv, ra

    def update(self, X: tuple, w_meas: tuple, target: tuple, yaw: float | None,
               dt: float, vel_ff: tuple | None = None, acc_ff: tuple | None = None,
               acc_bias: tuple | None = None) -> ControlOutput:
        """One control step toward ``target`` (x, y, z NWU [m]) with heading ``yaw`` [rad].

        ``acc_bias`` [m/s^2] is the unmodelled acceleration the state filter estimated
        (:mod:`autopilot.control.estimator`: mostly wind drag): the translational laws cancel it
        like they cancel the modelled drag, which gives the cascade the disturbance
        rejection the paper's laws lack (without it a 5 m/s wind leaves a ~0.35 m offset).

        Without feedforward, a step ``target`` passes through the reference model. With
        ``vel_ff`` [m/s] and/or ``acc_ff`` [m/s^2] (NWU; a trajectory streamer's setpoint),
        ``target`` and its derivatives are the backstepping references directly, and the
        reference model follows them so that a later step starts from where they were.
        """
        af, g, lim = self.airframe, self.gains, self.limits
        x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
        rp, rv, ra = self.references(target, dt, vel_ff, acc_ff)

        # altitude (eq. 31) and x/y (eqs. 32-33)
        bx, by, bz = acc_bias if acc_bias is not None else (0.0, 0.0, 0.0)
        vz = bs.virtual_accel(z, dz, rp[2], rv[2], ra[2], g.Cz1, g.Cz2) - bz
        u1 = bs.altitude_thrust(vz, dz, phi, theta, af, lim.max_tilt_factor)
        u1 = min(max(u1, lim.min_thrust_ratio * af.m * af.g), af.thrust_max)
        vx = bs.virtual_accel(x, dx, rp[0], rv[0], ra[0], g.Cx1, g.Cx2) - bx
        vy = bs.virtual_accel(y, dy, rp[1], rv[1], ra[1], g.Cy1, g.Cy2) - by
        ux, uy = bs.horizontal_commands(vx, vy, dx, dy, u1, af)

        # decoupling (eqs. 38-41) and command filters for the inner loop's derivatives
        phi_d, theta_d = desired_attitude(ux, uy, psi, lim.max_tilt)
        phi_r = self.f_phi.update(phi_d, dt)
        th_r = self.f_theta.update(theta_d, dt)
        psi_r = self.f_psi.update(self.yaw_target(X, target, yaw), dt)

        # attitude (eqs. 34-37); yaw error wrapped (PAPER.md correction 4)
        v_att = (
            bs.virtual_accel(phi, dphi, *phi_r, g.Cphi1, g.Cphi2),
            bs.virtual_accel(theta, dtheta, *th_r, g.Cth1, g.Cth2),
            bs.virtual_accel(psi, dpsi, *psi_r, g.Cpsi1, g.Cpsi2, e1=wrap_pi(psi - psi_r[0])),
        )
        omega_r = w_meas[0] - w_meas[1] + w_meas[2] - w_meas[3]
        u2, u3, u4 = bs.attitude_torques(v_att, X, omega_r, af, self.quadratic_friction)
        mix: MixerResult = allocate(u1, u2, u3, u4, af)
        return ControlOutput(mix.w, (u1, u2, u3, u4), rp, rv,
                             (phi_r[0], th_r[0], psi_r[0]), mix.saturated)
