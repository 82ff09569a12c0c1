"""The paper's control cascade (Fig. 2), assembled from the pure pieces.

    waypoint -> reference model -> altitude loop (u1) and x/y loops (ux, uy)
             -> decoupling (phi_d, theta_d) -> command filters -> attitude loops (u2..u4)
             -> mixer -> rotor speeds

Everything is in the paper's frames (NWU world, ZYX Euler). Pure: state in, rotor speeds
out, time only through ``dt``; the autopilot process wires it to Zenoh and MAVLink. One
step is one call of the compiled :func:`cascade_step` (sil_runtime.jit), which calls the
same laws the unit tests check (backstepping, decoupling, mixer, reference).
:class:`Limits` (shared with the PID baseline) are MAVLink parameters, declared here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.control import backstepping as bs
from autopilot.control import robust
from autopilot.control.decoupling import desired_attitude
from autopilot.control.interface import ControlOutput
from autopilot.control.mixer import allocate
from autopilot.control.reference import References, cmd_filter_step, heading_target, ref_model_step
from autopilot.params.spec import param
from sil_contract.airframe import VECTOR_TYPE, B, G, M, THRUST_MAX, Airframe
from sil_contract.frames import wrap_pi
from sil_runtime.jit import hot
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


# Limits as the compiled cascade reads them (limits_vector order)
(MAX_TILT, MIN_THRUST_RATIO, MAX_TILT_FACTOR, WN_XY, WN_Z, V_UP_MAX, V_DOWN_MAX, A_XY_MAX, A_Z_MAX,
 WN_ATT_FILTER, WN_YAW_FILTER, YAW_RATE_MAX, YAW_HOLD_RADIUS) = range(13)


def limits_vector(lim: Limits) -> tuple:
    return tuple(float(v) for v in (
        lim.max_tilt, lim.min_thrust_ratio, lim.max_tilt_factor, lim.wn_xy, lim.wn_z, lim.v_up_max,
        lim.v_down_max, lim.a_xy_max, lim.a_z_max, lim.wn_att_filter, lim.wn_yaw_filter,
        lim.yaw_rate_max, lim.yaw_hold_radius))


# The cascade's state S (cascade_step), by name: the reference model's x, y, z as (p, v, a) at
# S[S_REF + 3 i + (0, 1, 2)]; the roll, pitch and yaw command filters as (p, v, a) from S_PHI,
# S_THETA, S_PSI; the heading held at S_PSI_HOLD; the inner loop's disturbance observer per
# axis (roll, pitch, yaw) as (rate estimate, disturbance, last model acceleration) from S_DOB.
S_REF, S_PHI, S_THETA, S_PSI, S_PSI_HOLD, S_DOB = 0, 9, 12, 15, 18, 19
S_LEN = 28

# Below this fraction of the nominal weight (rotor thrust from w_meas) the observer is reset:
# on the ground the contact holds the attitude, and what the observer would learn there (the
# whole commanded acceleration as "disturbance") would be released as a kick at lift-off.
DOB_MIN_THRUST = 0.5

_T3, _T4 = "UniTuple(float64, 3)", "UniTuple(float64, 4)"
_S = f"UniTuple(float64, {S_LEN})"


@hot
def _inner_loop(X: tuple, w_meas: tuple, u1: float, phi_r: tuple, th_r: tuple, psi_r: tuple,
                S: tuple, dt: float, P: tuple, K: tuple, quadratic: bool) -> tuple:
    """Attitude (eqs. 34-37) with the robust augmentations, and the mixer, for the filtered
    attitude references -> (u, w, saturated, the observer's new states (S_DOB layout)).

    The observer (:func:`robust.dob_step`) estimates per axis the angular acceleration the
    model does not explain from the measured rates and rotor speeds; the predictor
    (:func:`robust.predict`) carries attitude and rates over ``K[PRED_T]``; the laws act on
    the predicted state and ask for ``v - d``. With both off this is the paper's loop, bit
    for bit."""
    a = robust.model_accel(X, w_meas, P, quadratic)
    wn, dmax, T = K[bs.DOB_WN], K[bs.DOB_MAX], K[bs.PRED_T]
    thrust = P[B] * (w_meas[0] * w_meas[0] + w_meas[1] * w_meas[1] + w_meas[2] * w_meas[2]
                     + w_meas[3] * w_meas[3])
    if thrust < DOB_MIN_THRUST * P[M] * P[G]:  # on the ground (it holds the attitude) or falling
        wn = 0.0  # the observer restarts from zero
    o = S_DOB
    r0, d0 = robust.dob_step(S[o], S[o + 1], S[o + 2], a[0], X[7], dt, wn, dmax)
    r1, d1 = robust.dob_step(S[o + 3], S[o + 4], S[o + 5], a[1], X[9], dt, wn, dmax)
    r2, d2 = robust.dob_step(S[o + 6], S[o + 7], S[o + 8], a[2], X[11], dt, wn, dmax)
    if T > 0.0:
        phi, dphi = robust.predict(X[6], X[7], a[0] + d0, T)
        theta, dtheta = robust.predict(X[8], X[9], a[1] + d1, T)
        psi, dpsi = robust.predict(X[10], X[11], a[2] + d2, T)
        X = (X[0], X[1], X[2], X[3], X[4], X[5], phi, dphi, theta, dtheta, psi, dpsi)
    else:
        phi, dphi, theta, dtheta, psi, dpsi = X[6], X[7], X[8], X[9], X[10], X[11]
    # attitude (eqs. 34-37); yaw error wrapped (docs/model.md "Correction 4 (yaw range)")
    v_att = (
        bs.virtual_accel(phi, dphi, phi_r[0], phi_r[1], phi_r[2], K[bs.CPHI1], K[bs.CPHI2]) - d0,
        bs.virtual_accel(theta, dtheta, th_r[0], th_r[1], th_r[2], K[bs.CTH1], K[bs.CTH2]) - d1,
        bs.virtual_accel(psi, dpsi, psi_r[0], psi_r[1], psi_r[2], K[bs.CPSI1], K[bs.CPSI2],
                         wrap_pi(psi - psi_r[0])) - d2,
    )
    omega_r = w_meas[0] - w_meas[1] + w_meas[2] - w_meas[3]
    u2, u3, u4 = bs.attitude_torques(v_att, X, omega_r, P, quadratic)
    mix = allocate(u1, u2, u3, u4, P)
    return (u1, u2, u3, u4), mix.w, mix.saturated, (r0, d0, a[0], r1, d1, a[1], r2, d2, a[2])


@hot(f"Tuple(({_S}, {_T4}, {_T4}, {_T3}, {_T3}, {_T3}, boolean))"
     f"({_S}, UniTuple(float64, 12), {_T4}, {_T3}, boolean, float64, float64, boolean, {_T3}, {_T3},"
     f" {_T3}, float64, float64, {VECTOR_TYPE}, UniTuple(float64, {bs.N_GAINS}), UniTuple(float64, 13), boolean)")
def cascade_step(S: tuple, X: tuple, w_meas: tuple, target: tuple, has_yaw: bool, yaw: float,
                 dt: float, ff: bool, vel_ff: tuple, acc_ff: tuple, bias: tuple, speed: float,
                 yaw_rate: float, P: tuple, K: tuple, Lm: tuple, quadratic: bool) -> tuple:
    """One step of the cascade (Fig. 2): the compiled core of :meth:`BacksteppingCascade.update`.

    ``S``: the cascade's state (its layout: the ``S_*`` index constants); ``X`` the
    (filtered) state; ``P`` = Airframe.vector, ``K`` = gains_vector, ``Lm`` = limits_vector.
    Returns (new S, rotor speeds, (u1..u4), reference pos, vel, attitude reference, saturated).
    """
    x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
    if ff:  # a streamer's setpoint with feedforward: the references directly, the model follows
        rp = (target[0], target[1], target[2])
        rv, ra = vel_ff, acc_ff
        ref = (rp[0], rv[0], 0.0, rp[1], rv[1], 0.0, rp[2], rv[2], 0.0)
    else:  # a step through the reference model
        ref = ref_model_step((S[S_REF], S[S_REF + 1], S[S_REF + 2], S[S_REF + 3], S[S_REF + 4],
                              S[S_REF + 5], S[S_REF + 6], S[S_REF + 7], S[S_REF + 8]), target, dt,
                             Lm[WN_XY], Lm[WN_Z], speed, Lm[V_UP_MAX], Lm[V_DOWN_MAX],
                             Lm[A_XY_MAX], Lm[A_Z_MAX])
        rp, rv, ra = (ref[0], ref[3], ref[6]), (ref[1], ref[4], ref[7]), (ref[2], ref[5], ref[8])

    # altitude (eq. 31) and x/y (eqs. 32-33)
    bx, by, bz = bias
    vz = bs.virtual_accel(z, dz, rp[2], rv[2], ra[2], K[bs.CZ1], K[bs.CZ2]) - bz
    u1 = bs.altitude_thrust(vz, dz, phi, theta, P, Lm[MAX_TILT_FACTOR])
    u1 = min(max(u1, Lm[MIN_THRUST_RATIO] * P[M] * P[G]), P[THRUST_MAX])
    vx = bs.virtual_accel(x, dx, rp[0], rv[0], ra[0], K[bs.CX1], K[bs.CX2]) - bx
    vy = bs.virtual_accel(y, dy, rp[1], rv[1], ra[1], K[bs.CY1], K[bs.CY2]) - by
    ux, uy = bs.horizontal_commands(vx, vy, dx, dy, u1, P)

    # decoupling (eqs. 38-41) and command filters for the inner loop's derivatives
    phi_d, theta_d = desired_attitude(ux, uy, psi, Lm[MAX_TILT])
    phi_r = cmd_filter_step(S[S_PHI], S[S_PHI + 1], phi_d, dt, Lm[WN_ATT_FILTER], 1.0, math.inf, False, 0.0)
    th_r = cmd_filter_step(S[S_THETA], S[S_THETA + 1], theta_d, dt, Lm[WN_ATT_FILTER], 1.0, math.inf, False, 0.0)
    psi_hold = heading_target(x, y, target, has_yaw, yaw, S[S_PSI_HOLD], Lm[YAW_HOLD_RADIUS])
    psi_r = cmd_filter_step(S[S_PSI], S[S_PSI + 1], psi_hold, dt, Lm[WN_YAW_FILTER], 1.0, Lm[YAW_RATE_MAX], True,
                            yaw_rate)
    u, w, sat, ob = _inner_loop(X, w_meas, u1, phi_r, th_r, psi_r, S, dt, P, K, quadratic)
    S = (ref[0], ref[1], ref[2], ref[3], ref[4], ref[5], ref[6], ref[7], ref[8],
         phi_r[0], phi_r[1], phi_r[2], th_r[0], th_r[1], th_r[2], psi_r[0], psi_r[1], psi_r[2], psi_hold,
         ob[0], ob[1], ob[2], ob[3], ob[4], ob[5], ob[6], ob[7], ob[8])
    return S, w, u, rp, rv, (phi_r[0], th_r[0], psi_r[0]), sat


@hot(f"Tuple(({_S}, {_T4}, {_T4}, {_T3}, boolean))"
     f"({_S}, UniTuple(float64, 12), {_T4}, {_T3}, float64, {_T3}, boolean, float64, {_T3},"
     f" {VECTOR_TYPE}, UniTuple(float64, {bs.N_GAINS}), UniTuple(float64, 13), boolean)")
def attitude_step(S: tuple, X: tuple, w_meas: tuple, att: tuple, dt: float, rates_ff: tuple,
                  has_thrust: bool, thrust: float, z_ref: tuple, P: tuple, K: tuple, Lm: tuple,
                  quadratic: bool) -> tuple:
    """The attitude loop alone (:meth:`BacksteppingCascade.update_attitude`): ``att`` through
    the command filters with ``rates_ff`` fed forward; u1 from ``thrust`` (a fraction of full
    thrust) or the altitude law toward ``z_ref``; the reference model follows the state.
    Returns (new S, rotor speeds, (u1..u4), attitude reference, saturated)."""
    x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
    if has_thrust:
        u1 = min(max(thrust, 0.0), 1.0) * P[THRUST_MAX]
    else:
        vz = bs.virtual_accel(z, dz, z_ref[0], z_ref[1], z_ref[2], K[bs.CZ1], K[bs.CZ2])
        u1 = bs.altitude_thrust(vz, dz, phi, theta, P, Lm[MAX_TILT_FACTOR])
        u1 = min(max(u1, Lm[MIN_THRUST_RATIO] * P[M] * P[G]), P[THRUST_MAX])
    phi_r = cmd_filter_step(S[S_PHI], S[S_PHI + 1], att[0], dt, Lm[WN_ATT_FILTER], 1.0, math.inf, False, rates_ff[0])
    th_r = cmd_filter_step(S[S_THETA], S[S_THETA + 1], att[1], dt, Lm[WN_ATT_FILTER], 1.0, math.inf, False, rates_ff[1])
    psi_r = cmd_filter_step(S[S_PSI], S[S_PSI + 1], att[2], dt, Lm[WN_YAW_FILTER], 1.0, Lm[YAW_RATE_MAX], True,
                            rates_ff[2])
    u, w, sat, ob = _inner_loop(X, w_meas, u1, phi_r, th_r, psi_r, S, dt, P, K, quadratic)
    S = (x, dx, 0.0, y, dy, 0.0, z, dz, 0.0,
         phi_r[0], phi_r[1], phi_r[2], th_r[0], th_r[1], th_r[2], psi_r[0], psi_r[1], psi_r[2], att[2],
         ob[0], ob[1], ob[2], ob[3], ob[4], ob[5], ob[6], ob[7], ob[8])
    return S, w, u, (phi_r[0], th_r[0], psi_r[0]), sat


_ZERO3 = (0.0, 0.0, 0.0)
_new = tuple.__new__


class BacksteppingCascade:
    """Backstepping cascade with nonlinear decoupling (paper section 3).

    A holder: the laws are :func:`cascade_step` (compiled), the state is the tuple
    :attr:`S`, the parameters are float tuples rebuilt by :meth:`configure`.
    """

    name = "backstepping"

    def __init__(self, airframe: Airframe, gains: bs.Gains | None = None, limits: Limits | None = None,
                 quadratic_friction: bool = True):
        self.airframe = airframe  # the nominal model the laws invert
        self.gains = gains or bs.Gains()
        self.limits = limits or Limits()
        # model -Ca w|w| like the plant (docs/model.md "Correction 2 (friction torque)")
        self.quadratic_friction = quadratic_friction
        self.S = (0.0,) * S_LEN  # see cascade_step and the S_* indices
        self._vectors()

    def _vectors(self) -> None:
        self._K, self._L = bs.gains_vector(self.gains), limits_vector(self.limits)

    @property
    def refs(self) -> References:
        """The position and heading references now (a snapshot of :attr:`S`)."""
        r = References(self.limits)
        S = self.S
        r.model.s, r.yaw.s, r.psi_hold = S[S_REF:S_REF + 9], S[S_PSI:S_PSI + 3], S[S_PSI_HOLD]
        return r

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
        self._vectors()

    def reset(self, X: State) -> None:
        """Start every reference and filter at the vehicle's current state."""
        x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
        self.S = (x, dx, 0.0, y, dy, 0.0, z, dz, 0.0, phi, dphi, 0.0, theta, dtheta, 0.0,
                  psi, 0.0, 0.0, psi, dphi, 0.0, 0.0, dtheta, 0.0, 0.0, dpsi, 0.0, 0.0)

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
        ff = vel_ff is not None or acc_ff is not None
        self.S, w, u, rp, rv, att, sat = cascade_step(
            self.S, tuple(X), tuple(w_meas), tuple(target), yaw is not None,
            0.0 if yaw is None else yaw, dt, ff, _ZERO3 if vel_ff is None else tuple(vel_ff),
            _ZERO3 if acc_ff is None else tuple(acc_ff), _ZERO3 if acc_bias is None else tuple(acc_bias),
            References.V_XY_MAX if speed is None else speed, yaw_rate or 0.0, self.airframe.vector,
            self._K, self._L, self.quadratic_friction)
        return _new(ControlOutput, (w, u, rp, rv, att, sat))

    def update_attitude(self, X: State, w_meas: tuple, att: tuple, dt: float,
                        rates_ff: tuple | None = None, thrust: float | None = None,
                        z_ref: tuple | None = None) -> ControlOutput:
        """The paper's attitude loop (eqs. 34-37) exposed: ``att`` through the command
        filters (with ``rates_ff`` fed forward) into the torques; u1 = ``thrust`` times the
        nominal full thrust (rotor thrust is b w^2: linear in the commanded force), or the
        altitude law (eq. 31) toward ``z_ref``. No tilt limit (PX4 applies none in offboard
        attitude); the reference model follows the state."""
        self.S, w, u, att_ref, sat = attitude_step(
            self.S, tuple(X), tuple(w_meas), tuple(att), dt, tuple(rates_ff or _ZERO3), thrust is not None,
            0.0 if thrust is None else thrust, _ZERO3 if z_ref is None else tuple(z_ref), self.airframe.vector,
            self._K, self._L, self.quadratic_friction)
        return _new(ControlOutput, (w, u, X.pos, X.vel, att_ref, sat))


class PaperCascade(BacksteppingCascade):
    """The paper's laws, pure: :class:`BacksteppingCascade` with every inner-loop augmentation
    off whatever the parameters say (``Gains.pure``): the reproduction tables fly it beside
    the robust default (``--controller backstepping-paper``)."""

    name = "backstepping-paper"

    def _vectors(self) -> None:
        self._K, self._L = bs.gains_vector(self.gains.pure()), limits_vector(self.limits)
