"""The paper's control cascade (Fig. 2), assembled from the pure pieces.

    waypoint -> reference model -> altitude loop (u1) and x/y loops (ux, uy)
             -> decoupling (phi_d, theta_d) -> command filters -> attitude loops (u2..u4)
             -> mixer -> rotor speeds

Everything is in the paper's frames (NWU world, ZYX Euler). Pure: state in, rotor speeds
out, time only through ``dt``; the autopilot process wires it to Zenoh and MAVLink.
:class:`Limits` (shared with the PID baseline) are MAVLink parameters, declared here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.control import backstepping as bs
from autopilot.control.decoupling import desired_attitude
from autopilot.control.interface import ControlOutput
from autopilot.control.mixer import MixerResult, allocate
from autopilot.control.reference import CommandFilter, References
from autopilot.params.spec import param
from sil_contract.airframe import Airframe
from sil_contract.frames import wrap_pi
from sil_contract.state import State


@dataclass(frozen=True)
class Limits:
    """Limits and filter settings of the cascade (and of the PID baseline), as parameters.

    The horizontal reference speed is not here: it is the commander's per mode (cruise,
    DO_CHANGE_SPEED, capped by ``MPC_XY_VEL_MAX``) and reaches the controller every step.
    """

    max_tilt: float = param("MPC_TILTMAX_AIR", 35.0, 1.0, 80.0, "deg", "roll/pitch reference limit",
                            to_field=math.radians)
    min_thrust_ratio: float = param("BS_THR_MIN", 0.1, 0.0, 0.9, "",
                                    "thrust floor as a fraction of m g (keeps m/u1 finite)")
    max_tilt_factor: float = param("BS_TILT_FAC", 2.0, 1.0, 10.0, "",
                                   "cap of 1/(cos theta cos phi) in the altitude law")
    wn_xy: float = param("BS_WN_XY", 1.2, 0.05, 20.0, "rad/s", "reference model natural frequency x/y")
    wn_z: float = param("BS_WN_Z", 2.0, 0.05, 20.0, "rad/s", "reference model natural frequency z")
    v_up_max: float = param("MPC_Z_VEL_MAX_UP", 1.5, 0.1, 10.0, "m/s", "climb reference speed limit")
    v_down_max: float = param("MPC_Z_VEL_MAX_DN", 1.0, 0.1, 10.0, "m/s", "descent reference speed limit")
    a_xy_max: float = param("MPC_ACC_HOR_MAX", 3.0, 0.1, 20.0, "m/s^2",
                            "horizontal reference acceleration limit")
    a_z_max: float = param("MPC_ACC_UP_MAX", 3.0, 0.1, 20.0, "m/s^2",
                           "vertical reference acceleration limit")
    wn_att_filter: float = param("BS_WN_ATT", 50.0, 1.0, 500.0, "rad/s",
                                 "command filter on phi_d, theta_d")
    wn_yaw_filter: float = param("BS_WN_YAW", 3.0, 0.1, 100.0, "rad/s", "command filter on psi_d")
    yaw_rate_max: float = param("MPC_YAWRAUTO_MAX", 90.0, 1.0, 720.0, "deg/s", "yaw reference rate limit",
                                to_field=math.radians)
    yaw_hold_radius: float = param("BS_YAW_HOLD_R", 0.5, 0.0, 100.0, "m",
                                   "no face-the-target yaw (eq. 42) closer than this")


class BacksteppingCascade:
    """Backstepping cascade with nonlinear decoupling (paper section 3)."""

    name = "backstepping"

    def __init__(self, airframe: Airframe, gains: bs.Gains | None = None, limits: Limits | None = None,
                 quadratic_friction: bool = True):
        self.airframe = airframe  # the nominal model the laws invert
        self.gains = gains or bs.Gains()
        self.limits = limits or Limits()
        self.quadratic_friction = quadratic_friction  # model -Ca w|w| (PAPER.md correction 2) like the plant
        self.refs = References(self.limits)
        self.f_phi = CommandFilter(self.limits.wn_att_filter)
        self.f_theta = CommandFilter(self.limits.wn_att_filter)

    def configure(self, *, gains: bs.Gains | None = None, limits: Limits | None = None,
                  model: Airframe | None = None) -> None:
        """Change gains, limits and/or the nominal model live (MAVLink parameters); filter
        states carry over."""
        if gains is not None:
            self.gains = gains
        if model is not None:
            self.airframe = model
        if limits is not None:
            self.limits = limits
            self.refs.configure(limits)
            phi, theta = self.f_phi.s, self.f_theta.s
            self.f_phi = CommandFilter(limits.wn_att_filter)
            self.f_theta = CommandFilter(limits.wn_att_filter)
            self.f_phi.s, self.f_theta.s = phi, theta

    def reset(self, X: State) -> None:
        """Start every reference and filter at the vehicle's current state."""
        self.refs.reset(X)
        self.f_phi.reset(X.phi, X.dphi)
        self.f_theta.reset(X.theta, X.dtheta)

    def update(self, X: State, w_meas: tuple, target: tuple, yaw: float | None,
               dt: float, vel_ff: tuple | None = None, acc_ff: tuple | None = None,
               acc_bias: tuple | None = None, speed: float | None = None,
               yaw_rate: float | None = None) -> ControlOutput:
        """One control step toward ``target`` (x, y, z NWU [m]) with heading ``yaw`` [rad]
        (turning at ``yaw_rate`` [rad/s], fed forward, when given).

        ``acc_bias`` [m/s^2] is the unmodelled acceleration the state filter estimated
        (:mod:`autopilot.control.estimator`: mostly wind drag): the translational laws cancel
        it like they cancel the modelled drag, which gives the cascade the disturbance
        rejection the paper's laws lack (without it a 5 m/s wind leaves a ~0.35 m offset).

        Without feedforward, a step ``target`` passes through the reference model (at most
        ``speed`` [m/s] horizontally). With ``vel_ff`` [m/s] and/or ``acc_ff`` [m/s^2] (NWU;
        a trajectory streamer's setpoint), ``target`` and its derivatives are the backstepping
        references directly, and the reference model follows them.
        """
        af, g, lim = self.airframe, self.gains, self.limits
        x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
        rp, rv, ra = self.refs.position(target, dt, vel_ff, acc_ff, speed)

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
        psi_r = self.refs.heading(X, target, yaw, dt, yaw_rate)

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

    def update_attitude(self, X: State, w_meas: tuple, att: tuple, dt: float,
                        rates_ff: tuple | None = None, thrust: float | None = None,
                        z_ref: tuple | None = None) -> ControlOutput:
        """The paper's attitude loop (eqs. 34-37) exposed: ``att`` through the command
        filters (with ``rates_ff`` fed forward) into the torques; u1 = ``thrust`` times the
        nominal full thrust (rotor thrust is b w^2: linear in the commanded force), or the
        altitude law (eq. 31) toward ``z_ref``. No tilt limit (PX4 applies none in offboard
        attitude); the reference model follows the state."""
        af, g, lim = self.airframe, self.gains, self.limits
        x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
        ff = rates_ff or (0.0, 0.0, 0.0)
        if thrust is not None:
            u1 = min(max(thrust, 0.0), 1.0) * af.thrust_max
        else:
            rz, rvz, raz = z_ref
            vz = bs.virtual_accel(z, dz, rz, rvz, raz, g.Cz1, g.Cz2)
            u1 = bs.altitude_thrust(vz, dz, phi, theta, af, lim.max_tilt_factor)
            u1 = min(max(u1, lim.min_thrust_ratio * af.m * af.g), af.thrust_max)
        phi_r = self.f_phi.update(att[0], dt, ff[0])
        th_r = self.f_theta.update(att[1], dt, ff[1])
        psi_r = self.refs.yaw.update(att[2], dt, ff[2])
        self.refs.psi_hold = att[2]
        self.refs.model.reset(X.pos, X.vel)
        v_att = (
            bs.virtual_accel(phi, dphi, *phi_r, g.Cphi1, g.Cphi2),
            bs.virtual_accel(theta, dtheta, *th_r, g.Cth1, g.Cth2),
            bs.virtual_accel(psi, dpsi, *psi_r, g.Cpsi1, g.Cpsi2, e1=wrap_pi(psi - psi_r[0])),
        )
        omega_r = w_meas[0] - w_meas[1] + w_meas[2] - w_meas[3]
        u2, u3, u4 = bs.attitude_torques(v_att, X, omega_r, af, self.quadratic_friction)
        mix: MixerResult = allocate(u1, u2, u3, u4, af)
        return ControlOutput(mix.w, (u1, u2, u3, u4), X.pos, X.vel,
                             (phi_r[0], th_r[0], psi_r[0]), mix.saturated)
