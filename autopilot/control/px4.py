"""Baseline: PX4's multicopter controller, structure and default gains, on this airframe.

    position P -> velocity PID -> acceleration -> thrust vector (tilt limit, vertical first)
    -> attitude quaternion -> attitude P (yaw weighted) -> body-rate PID (D on the filtered
    measured angular acceleration, integrator with anti-windup) -> normalised torques
    -> allocation with airmode desaturation -> thrust curve -> rotor speeds

What users of PX4 would fly instead of the paper's cascade, with PX4's parameter names and
defaults (``mc_pos_control``, ``mc_att_control``, ``mc_rate_control``, ``control_allocator``,
``mc_hover_thrust_estimator``; the laws are in :mod:`autopilot.control.px4_laws`). No model
terms: no drag, friction or gyroscopic compensation; the acceleration maps to thrust through
the hover thrust only (estimated in flight, starting at MPC_THR_HOVER, the nominal model's
m g / full thrust), and the integrators take the rest. docs/controllers.md explains it all.

**Scaling to this airframe.** PX4's rate loop outputs *normalised* torques: one unit is what
the allocator's normalised effectiveness delivers, i.e. for roll/pitch the two rotors of the
axis at +-1 of one rotor's full thrust T (T = b w_max^2 = 3.41 N on os4): 2 l T = 1.57 N m;
for yaw every rotor at +-1: 4 d w_max^2 = 0.327 N m; collective 1 = full thrust 4 T = 13.6 N.
The allocator here is built from this airframe's geometry the same way, so PX4's gains keep
their meaning (a fraction of this vehicle's authority per rad/s). On os4 a normalised gain K
is the angular-acceleration gain K u_max / I:

| PX4 default | normalised | x u_max / I | physical |
|---|---|---|---|
| MC_ROLLRATE_P, _PITCHRATE_P | 0.15 /(rad/s) | 209 /s^2 | 31.4 /s |
| MC_ROLLRATE_I | 0.2 /rad | 209 | 41.8 /s^2 |
| MC_ROLLRATE_D | 0.003 s | 209 | 0.63 (of the angular acceleration) |
| MC_RR_INT_LIM | 0.3 | 209 | 63 rad/s^2 |
| MC_YAWRATE_P, _I | 0.2, 0.1 | 25.1 | 5.0 /s, 2.5 /s^2 |
| MC_ROLL_P, MC_YAW_P | 6.5, 2.8 /s | (rad/s per rad) | the same |

The rate loop crosses over near 31.4/(1 + 0.63) = 19 rad/s, the attitude loop near 6.5
rad/s: the inner loops keep PX4's defaults. The outer gains are accelerations per error, the
same on any airframe, and were retuned within PX4's ranges because this airframe's drag
(0.38 /s of its mass, which PX4 does not model) left 0.17 m on the calm helix: MPC_XY_P
0.95 -> 1.5, MPC_XY_VEL_P_ACC 1.8 -> 4, _I_ACC 0.4 -> 3, MPC_Z_P 1 -> 1.5, MPC_Z_VEL_P_ACC
4 -> 6, _I_ACC 2 -> 3 (measurements in docs/controllers.md). Two more differences from PX4's
shipped defaults: THR_MDL_FAC = 1 (this vehicle's ESCs command rotor speed and thrust is
b w^2: the thrust curve is exactly quadratic) and MC_AIRMODE = 1 (roll/pitch airmode, the
saturation policy the other controllers' mixer has too).

Frames are the paper's (NWU, FLU); rates are body rates p, q, r from the state's Euler rates.
Pure: time only through ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from autopilot.control import px4_laws as law
from autopilot.control.cascade import Limits
from autopilot.control.interface import ControlOutput
from autopilot.control.reference import References
from autopilot.params.spec import param
from sil_contract.airframe import Airframe
from sil_contract.frames import euler_rates_to_body_rates
from sil_contract.state import State

_deg = math.radians


@dataclass(frozen=True)
class Px4Gains:
    """PX4's multicopter gains and filters, under PX4's names, with PX4's defaults (two
    deviations, see the module doc). MPC_TILTMAX_AIR and the climb/descent speeds are the
    shared :class:`~autopilot.control.cascade.Limits`; MPC_THR_MAX is the manual modes'
    (``thr_max`` is filled from it by the parameter table)."""

    xy_p: float = param("MPC_XY_P", 1.5, 0.0, 2.0, "1/s", "PX4 baseline: horizontal position P")
    z_p: float = param("MPC_Z_P", 1.5, 0.0, 1.5, "1/s", "PX4 baseline: vertical position P")
    xy_vel_p: float = param("MPC_XY_VEL_P_ACC", 4.0, 1.2, 5.0, "1/s", "PX4 baseline: horizontal velocity P")
    xy_vel_i: float = param("MPC_XY_VEL_I_ACC", 3.0, 0.0, 60.0, "1/s^2", "PX4 baseline: horizontal velocity I")
    xy_vel_d: float = param("MPC_XY_VEL_D_ACC", 0.2, 0.1, 2.0, "", "PX4 baseline: horizontal velocity D")
    z_vel_p: float = param("MPC_Z_VEL_P_ACC", 6.0, 2.0, 15.0, "1/s", "PX4 baseline: vertical velocity P")
    z_vel_i: float = param("MPC_Z_VEL_I_ACC", 3.0, 0.2, 3.0, "1/s^2", "PX4 baseline: vertical velocity I")
    z_vel_d: float = param("MPC_Z_VEL_D_ACC", 0.0, 0.0, 2.0, "", "PX4 baseline: vertical velocity D")
    veld_lp: float = param("MPC_VELD_LP", 5.0, 0.0, 10.0, "Hz",
                           "PX4 baseline: low-pass on the velocity derivative (D term)")
    thr_min: float = param("MPC_THR_MIN", 0.12, 0.05, 1.0, "",
                           "PX4 baseline: least collective thrust in the position modes")
    thr_xy_marg: float = param("MPC_THR_XY_MARG", 0.3, 0.0, 0.5, "",
                               "PX4 baseline: horizontal thrust kept when vertical has priority")
    roll_p: float = param("MC_ROLL_P", 6.5, 0.0, 12.0, "1/s", "PX4 baseline: roll attitude P")
    pitch_p: float = param("MC_PITCH_P", 6.5, 0.0, 12.0, "1/s", "PX4 baseline: pitch attitude P")
    yaw_p: float = param("MC_YAW_P", 2.8, 0.0, 5.0, "1/s", "PX4 baseline: yaw attitude P")
    yaw_weight: float = param("MC_YAW_WEIGHT", 0.4, 0.0, 1.0, "",
                              "PX4 baseline: yaw's share of the attitude error (roll/pitch first)")
    roll_rate_max: float = param("MC_ROLLRATE_MAX", 220.0, 0.0, 1800.0, "deg/s",
                                 "PX4 baseline: roll rate setpoint limit", to_field=_deg)
    pitch_rate_max: float = param("MC_PITCHRATE_MAX", 220.0, 0.0, 1800.0, "deg/s",
                                  "PX4 baseline: pitch rate setpoint limit", to_field=_deg)
    yaw_rate_max: float = param("MC_YAWRATE_MAX", 200.0, 0.0, 1800.0, "deg/s",
                                "PX4 baseline: yaw rate setpoint limit", to_field=_deg)
    rr_p: float = param("MC_ROLLRATE_P", 0.15, 0.01, 0.5, "", "PX4 baseline: roll rate P (normalised)")
    rr_i: float = param("MC_ROLLRATE_I", 0.2, 0.0, 10.0, "", "PX4 baseline: roll rate I (normalised)")
    rr_d: float = param("MC_ROLLRATE_D", 0.003, 0.0, 0.01, "", "PX4 baseline: roll rate D (normalised)")
    rr_ff: float = param("MC_ROLLRATE_FF", 0.0, 0.0, 1.0, "", "PX4 baseline: roll rate feedforward")
    rr_k: float = param("MC_ROLLRATE_K", 1.0, 0.01, 5.0, "", "PX4 baseline: roll rate gain factor")
    rr_int_lim: float = param("MC_RR_INT_LIM", 0.3, 0.0, 1.0, "", "PX4 baseline: roll rate integrator limit")
    pr_p: float = param("MC_PITCHRATE_P", 0.15, 0.01, 0.6, "", "PX4 baseline: pitch rate P (normalised)")
    pr_i: float = param("MC_PITCHRATE_I", 0.2, 0.0, 10.0, "", "PX4 baseline: pitch rate I (normalised)")
    pr_d: float = param("MC_PITCHRATE_D", 0.003, 0.0, 0.01, "", "PX4 baseline: pitch rate D (normalised)")
    pr_ff: float = param("MC_PITCHRATE_FF", 0.0, 0.0, 1.0, "", "PX4 baseline: pitch rate feedforward")
    pr_k: float = param("MC_PITCHRATE_K", 1.0, 0.01, 5.0, "", "PX4 baseline: pitch rate gain factor")
    pr_int_lim: float = param("MC_PR_INT_LIM", 0.3, 0.0, 1.0, "", "PX4 baseline: pitch rate integrator limit")
    yr_p: float = param("MC_YAWRATE_P", 0.2, 0.0, 0.6, "", "PX4 baseline: yaw rate P (normalised)")
    yr_i: float = param("MC_YAWRATE_I", 0.1, 0.0, 10.0, "", "PX4 baseline: yaw rate I (normalised)")
    yr_d: float = param("MC_YAWRATE_D", 0.0, 0.0, 0.01, "", "PX4 baseline: yaw rate D (normalised)")
    yr_ff: float = param("MC_YAWRATE_FF", 0.0, 0.0, 1.0, "", "PX4 baseline: yaw rate feedforward")
    yr_k: float = param("MC_YAWRATE_K", 1.0, 0.01, 5.0, "", "PX4 baseline: yaw rate gain factor")
    yr_int_lim: float = param("MC_YR_INT_LIM", 0.3, 0.0, 1.0, "", "PX4 baseline: yaw rate integrator limit")
    gyro_cutoff: float = param("IMU_GYRO_CUTOFF", 40.0, 0.0, 1000.0, "Hz",
                               "PX4 baseline: low-pass on the body rates (0 = off)")
    dgyro_cutoff: float = param("IMU_DGYRO_CUTOFF", 30.0, 0.0, 1000.0, "Hz",
                                "PX4 baseline: low-pass on the angular acceleration, D term (0 = off)")
    thr_mdl_fac: float = param("THR_MDL_FAC", 1.0, 0.0, 1.0, "",
                               "PX4 baseline: thrust curve t = f u^2 + (1 - f) u (1: thrust ~ w^2)")
    use_hte: int = param("MPC_USE_HTE", 1, 0, 1, "", "PX4 baseline: estimate the hover thrust in "
                         "flight (0: the nominal model's MPC_THR_HOVER)", integer=True)
    hte_noise: float = param("HTE_HT_NOISE", 0.0036, 0.0001, 1.0, "1/s",
                             "PX4 baseline: hover thrust estimate's process noise")
    hte_err_init: float = param("HTE_HT_ERR_INIT", 0.1, 0.0, 1.0, "",
                                "PX4 baseline: hover thrust estimate's initial standard deviation")
    hte_acc_gate: float = param("HTE_ACC_GATE", 3.0, 1.0, 10.0, "",
                                "PX4 baseline: hover thrust estimator's innovation gate [sigma]")
    hte_vz_thr: float = param("HTE_VZ_THR", 2.0, 0.0, 10.0, "m/s",
                              "PX4 baseline: hover thrust estimated only below this climb/sink speed")
    airmode: int = param("MC_AIRMODE", 1, 0, 1, "", "PX4 baseline: 1 = collective shifts to keep "
                         "roll/pitch at saturation, 0 = collective only cut", integer=True)
    thr_max: float = field(default=1.0)  # MPC_THR_MAX (declared by the manual modes' settings)

    @property
    def rate(self) -> tuple:
        """Per axis (roll, pitch, yaw): (P, I, D, FF, K, integrator limit)."""
        return ((self.rr_p, self.rr_i, self.rr_d, self.rr_ff, self.rr_k, self.rr_int_lim),
                (self.pr_p, self.pr_i, self.pr_d, self.pr_ff, self.pr_k, self.pr_int_lim),
                (self.yr_p, self.yr_i, self.yr_d, self.yr_ff, self.yr_k, self.yr_int_lim))


class Px4Baseline:
    """PX4's cascade with the common :class:`~autopilot.control.reference.References`
    (reference model, heading filter) composed, nothing inherited."""

    name = "px4"
    tuning_gains = "px4"  # the parameter table's Tuning field that configure(gains=...) gets

    def __init__(self, airframe: Airframe, limits: Limits | None = None, gains: Px4Gains | None = None):
        self.airframe = airframe
        self.limits = limits or Limits()
        self.gains = gains or Px4Gains()
        self.refs = References(self.limits)
        self._zero()

    def configure(self, *, gains=None, limits: Limits | None = None,
                  model: Airframe | None = None) -> None:
        """New :class:`Px4Gains` (other controllers' gains do not apply and are ignored),
        limits and nominal model; integrators and filter states carry over."""
        if isinstance(gains, Px4Gains):
            self.gains = gains
            for f, cut in ((self.f_gyro, gains.gyro_cutoff), (self.f_dgyro, gains.dgyro_cutoff),
                           (self.f_veld, gains.veld_lp)):
                for lp in f:
                    lp.cutoff, lp.dt = cut, 0.0  # coefficients again at the next step
        if model is not None:
            self.airframe = model
        if limits is not None:
            self.limits = limits
            self.refs.configure(limits)

    def _zero(self) -> None:
        g = self.gains
        self.i_vel = [0.0, 0.0, 0.0]  # velocity integrator [m/s^2]
        self.i_rate = [0.0, 0.0, 0.0]  # rate integrator [normalised torque]
        self.f_gyro = [law.LowPass2(g.gyro_cutoff) for _ in range(3)]
        self.f_dgyro = [law.LowPass2(g.dgyro_cutoff) for _ in range(3)]
        self.f_veld = [law.LowPass2(g.veld_lp) for _ in range(3)]
        self.prev_rates: tuple | None = None  # body rates of the last step (unfiltered)
        self.prev_vel: tuple | None = None
        self.sat_pos = self.sat_neg = (False, False, False)  # the allocator's last verdict per axis
        self.hover = self._nominal_hover()  # the hover thrust estimate (MPC_USE_HTE)
        self.hover_var = g.hte_err_init ** 2
        self.thrust_z: float | None = None  # vertical thrust of the last step (normalised)

    def reset(self, X: State) -> None:
        self.refs.reset(X)
        self._zero()
        self.prev_vel = X.vel
        self.prev_rates = euler_rates_to_body_rates(X.phi, X.theta, X.dphi, X.dtheta, X.dpsi)
        for i in range(3):
            self.f_gyro[i].reset(self.prev_rates[i])
            self.f_dgyro[i].reset(0.0)
            self.f_veld[i].reset(0.0)

    # --- the loops ---------------------------------------------------------------------------

    def _nominal_hover(self) -> float:
        af = self.airframe
        return af.m * af.g / af.thrust_max  # MPC_THR_HOVER

    def _hover(self) -> float:
        return self.hover if self.gains.use_hte else self._nominal_hover()

    def _measure(self, X: State, dt: float) -> list:
        """The filtered velocity derivative (the D terms' and the hover thrust estimator's
        acceleration), and one step of the estimator: in the air (z > 0.1 m: this world's
        ground is z = 0, the stand-in for PX4's land detector), below HTE_VZ_THR. A new
        estimate moves the vertical integrator so that the thrust it asks stays the same."""
        g, af = self.gains, self.airframe
        prev = self.prev_vel if self.prev_vel is not None else X.vel
        self.prev_vel = X.vel
        vdot = [self.f_veld[i].apply((X.vel[i] - prev[i]) / dt, dt) for i in range(3)]
        if g.use_hte and self.thrust_z is not None and X.z > 0.1 and abs(X.dz) < g.hte_vz_thr:
            old = self.hover
            self.hover, self.hover_var = law.hover_thrust_update(
                old, self.hover_var, self.thrust_z, vdot[2], af.g, dt, g.hte_noise, 1.0, g.hte_acc_gate)
            self.i_vel[2] = af.g * (old / self.hover * (1.0 + self.i_vel[2] / af.g) - 1.0)
        return vdot

    def _velocity(self, vel_sp: list, vel: tuple, vdot: list, ra: tuple, dt: float) -> tuple:
        """Velocity PID -> acceleration -> limited thrust vector; updates the integrator with
        PX4's anti-windup (vertical: frozen at the thrust limits; horizontal: tracking, the
        error reduced by 2/P times the acceleration the limits took away)."""
        g, af, lim = self.gains, self.airframe, self.limits
        kp = (g.xy_vel_p, g.xy_vel_p, g.z_vel_p)
        ki = (g.xy_vel_i, g.xy_vel_i, g.z_vel_i)
        kd = (g.xy_vel_d, g.xy_vel_d, g.z_vel_d)
        ev = [vel_sp[i] - vel[i] for i in range(3)]
        acc = [ra[i] + kp[i] * ev[i] + self.i_vel[i] - kd[i] * vdot[i] for i in range(3)]
        hover = self._hover()
        thr = law.thrust_vector(acc, af.g, hover, lim.max_tilt, g.thr_min)
        if (thr[2] <= g.thr_min and ev[2] <= 0.0) or (thr[2] >= g.thr_max and ev[2] >= 0.0):
            ev[2] = 0.0
        thr = law.thrust_limits(thr, g.thr_max, g.thr_xy_marg)
        produced = (thr[0] * af.g / hover, thr[1] * af.g / hover)
        if acc[0] ** 2 + acc[1] ** 2 > produced[0] ** 2 + produced[1] ** 2:
            arw = 2.0 / g.xy_vel_p
            ev[0] -= arw * (acc[0] - produced[0])
            ev[1] -= arw * (acc[1] - produced[1])
        for i in range(3):
            self.i_vel[i] += ki[i] * ev[i] * dt
        self.i_vel[2] = max(-af.g, min(af.g, self.i_vel[2]))
        return thr

    def _position_setpoint(self, rp: tuple, rv: tuple, pos: tuple) -> list:
        g, lim = self.gains, self.limits
        kp = (g.xy_p, g.xy_p, g.z_p)
        v = [rv[i] + kp[i] * (rp[i] - pos[i]) for i in range(3)]
        v[2] = max(-lim.v_down_max, min(lim.v_up_max, v[2]))
        return v

    def _inner(self, X: State, qd: tuple, collective: float, ff_euler: tuple, dt: float) -> tuple:
        """Attitude P, rate PID and allocation -> (rotor speeds, (u1..u4) demanded [N, N m],
        saturated)."""
        g, af = self.gains, self.airframe
        q = law.q_from_euler(X.phi, X.theta, X.psi)
        ff = euler_rates_to_body_rates(X.phi, X.theta, ff_euler[0], ff_euler[1], ff_euler[2])
        rates_sp = law.attitude_rates(q, qd, (g.roll_p, g.pitch_p, g.yaw_p), g.yaw_weight, ff,
                                      (g.roll_rate_max, g.pitch_rate_max, g.yaw_rate_max))
        raw = euler_rates_to_body_rates(X.phi, X.theta, X.dphi, X.dtheta, X.dpsi)
        prev = self.prev_rates if self.prev_rates is not None else raw
        self.prev_rates = raw
        torque = [0.0, 0.0, 0.0]
        for i, (p, ki, d, kff, k, ilim) in enumerate(g.rate):
            omega = self.f_gyro[i].apply(raw[i], dt)
            accel = self.f_dgyro[i].apply((raw[i] - prev[i]) / dt, dt)
            torque[i] = law.rate_torque(omega, rates_sp[i], accel, self.i_rate[i], p, d, kff, k)
            self.i_rate[i] = law.rate_integral(self.i_rate[i], rates_sp[i] - omega, ki, k, ilim,
                                               self.sat_pos[i], self.sat_neg[i], dt)
        lo = law.output_to_thrust(af.w_min / af.w_max, g.thr_mdl_fac)
        t, got = law.allocate_airmode(collective, torque[0], torque[1], torque[2], lo, 1.0,
                                      bool(g.airmode))
        miss = [torque[i] - got[i] for i in range(3)]
        self.sat_pos = tuple(m > 1e-6 for m in miss)
        self.sat_neg = tuple(m < -1e-6 for m in miss)
        self.thrust_z = sum(t) / 4.0 * math.cos(X.phi) * math.cos(X.theta)  # what the estimator sees next
        saturated = any(self.sat_pos) or any(self.sat_neg) or abs(sum(t) / 4.0 - collective) > 1e-6
        w = tuple(min(max(law.thrust_to_output(ti, g.thr_mdl_fac) * af.w_max, af.w_min), af.w_max)
                  for ti in t)
        rotor = af.b * af.w_max ** 2  # one rotor's full thrust [N]
        u = (collective * 4.0 * rotor, torque[0] * 2.0 * af.l * rotor, torque[1] * 2.0 * af.l * rotor,
             torque[2] * 4.0 * af.d * af.w_max ** 2)
        return w, u, saturated

    # --- the Controller interface ------------------------------------------------------------

    def update(self, X: State, w_meas: tuple, target: tuple, yaw: float | None,
               dt: float, vel_ff: tuple | None = None, acc_ff: tuple | None = None,
               acc_bias: tuple | None = None, speed: float | None = None,
               yaw_rate: float | None = None) -> ControlOutput:
        """As the cascade's; ``acc_bias`` and ``w_meas`` are ignored (PX4 has neither a
        disturbance observer nor rotor-speed feedback: its integrators reject disturbances)."""
        vdot = self._measure(X, dt)
        rp, rv, ra = self.refs.position(target, dt, vel_ff, acc_ff, speed)
        psi_r = self.refs.heading(X, target, yaw, dt, yaw_rate)
        vel_sp = self._position_setpoint(rp, rv, X.pos)
        thr = self._velocity(vel_sp, X.vel, vdot, ra, dt)
        qd = law.attitude_from_thrust(thr, psi_r[0])
        collective = math.sqrt(thr[0] ** 2 + thr[1] ** 2 + thr[2] ** 2)
        w, u, sat = self._inner(X, qd, collective, (0.0, 0.0, psi_r[1]), dt)
        phi_d, theta_d, _ = law.q_to_euler(qd)
        return ControlOutput(w, u, rp, rv, (phi_d, theta_d, psi_r[0]), sat)

    def update_attitude(self, X: State, w_meas: tuple, att: tuple, dt: float,
                        rates_ff: tuple | None = None, thrust: float | None = None,
                        z_ref: tuple | None = None) -> ControlOutput:
        """As the cascade's: ``att`` (its yaw through the heading filter) by the attitude and
        rate loops, ``rates_ff`` (Euler rates) fed forward in the body frame; the collective
        is ``thrust`` or PX4's vertical velocity PID toward ``z_ref`` over the setpoint's
        cos(tilt) (capped like the cascade's, BS_TILT_FAC)."""
        g, af, lim = self.gains, self.airframe, self.limits
        ff = rates_ff or (0.0, 0.0, 0.0)
        vdot = self._measure(X, dt)
        psi_r = self.refs.yaw.update(att[2], dt, ff[2])
        self.refs.psi_hold = att[2]
        self.refs.model.reset(X.pos, X.vel)
        qd = law.q_from_euler(att[0], att[1], psi_r[0])
        if thrust is not None:
            collective = min(max(thrust, 0.0), 1.0)
        else:
            vz_sp = max(-lim.v_down_max, min(lim.v_up_max, z_ref[1] + g.z_p * (z_ref[0] - X.z)))
            ev = vz_sp - X.dz
            az = z_ref[2] + g.z_vel_p * ev + self.i_vel[2] - g.z_vel_d * vdot[2]
            cos_tilt = max(math.cos(att[0]) * math.cos(att[1]), 1.0 / lim.max_tilt_factor)
            collective = self._hover() * (1.0 + az / af.g) / cos_tilt
            if (collective <= g.thr_min and ev <= 0.0) or (collective >= g.thr_max and ev >= 0.0):
                ev = 0.0  # PX4's vertical anti-windup
            collective = min(max(collective, g.thr_min), g.thr_max)
            self.i_vel[2] = max(-af.g, min(af.g, self.i_vel[2] + g.z_vel_i * ev * dt))
        w, u, sat = self._inner(X, qd, collective, (ff[0], ff[1], psi_r[1]), dt)
        return ControlOutput(w, u, X.pos, X.vel, (att[0], att[1], psi_r[0]), sat)


def with_thr_max(gains: Px4Gains, thr_max: float) -> Px4Gains:
    """``gains`` with MPC_THR_MAX (declared by the manual modes' settings) filled in."""
    return replace(gains, thr_max=float(thr_max))
