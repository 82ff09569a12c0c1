"""Baseline: a PX4-style cascaded PID (what users would otherwise run), for comparison.

    position P -> velocity PID -> acceleration -> thrust vector -> attitude P -> rate PID
               -> torques -> the same mixer and limits as the backstepping cascade

Structure as PX4's mc_pos_control / mc_att_control / mc_rate_control: P on position (plus
velocity feedforward), PID on velocity (plus acceleration feedforward; D on the filtered
derivative of the measured velocity, MPC_VELD_LP-style), thrust vector -> (phi_d, theta_d)
through the same decoupling and tilt limit, P on attitude (rate setpoints limited like
MC_ROLLRATE_MAX), PID on rates (D on the measured rate through a 30 Hz low-pass, PX4's
MC_DTERM_CUTOFF). Unlike PX4 the outputs are physical (torque = I x angular acceleration),
and rates are the paper's Euler-angle rates. No model terms: no drag, friction or gyroscopic
compensation (PX4 has none); the integrators take what the model would have cancelled.
Anti-windup: integrators freeze while the mixer saturates and are clamped.

Tuning, "comparable bandwidth": each cascade's linear closed loop matches the backstepping
one of the same axis (docs/model.md table): a P-P cascade gives e'' + Kv e' + Kv Kp e = 0,
so Kv = C1 + C2 and Kp = (1 + C1 C2)/(C1 + C2):

| axis | backstepping wn, zeta | PID (Kp outer, Kv inner) |
|---|---|---|
| x, y | 2.35, 0.96 | 1.22, 4.5 |
| z | 4.0, 1.0 | 2.0, 8.0 |
| roll, pitch | 15.5, 1.03 | 7.5, 32 |
| yaw | 5.0, 1.0 | 2.5, 10 |

Integral gains (velocity I 1.5 /s^2 horizontal, above PX4's 0.4 so wind and drag are caught
in seconds as the backstepping disturbance estimate does; 2 /s^2 vertical as MPC_Z_VEL_I_ACC; rate I
5 /s^2) are small against these so the damping stays near 1. Pure: time only through ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.control.cascade import Limits
from autopilot.control.decoupling import desired_attitude
from autopilot.control.interface import ControlOutput
from autopilot.control.mixer import allocate
from autopilot.control.reference import References
from sil_contract.airframe import Airframe
from sil_contract.frames import wrap_pi
from sil_contract.state import State


def _clamp(v: float, lim: float) -> float:
    return -lim if v < -lim else lim if v > lim else v


@dataclass(frozen=True)
class PidGains:
    pos_p: tuple = (1.22, 1.22, 2.0)  # position P, x y z [1/s]
    vel_p: tuple = (4.5, 4.5, 8.0)  # velocity P [1/s]
    vel_i: tuple = (1.5, 1.5, 2.0)  # velocity I [1/s^2]
    vel_d: tuple = (0.1, 0.1, 0.0)  # velocity D [-]
    vel_i_max: float = 3.0  # velocity integrator clamp [m/s^2]
    vel_d_cutoff: float = 5.0  # low-pass on the velocity derivative [Hz] (MPC_VELD_LP)
    att_p: tuple = (7.5, 7.5, 2.5)  # attitude P, roll pitch yaw [1/s]
    rate_p: tuple = (32.0, 32.0, 10.0)  # rate P [1/s]
    rate_i: tuple = (5.0, 5.0, 2.0)  # rate I [1/s^2]
    rate_d: tuple = (0.3, 0.3, 0.0)  # rate D [-]
    rate_i_max: float = 20.0  # rate integrator clamp [rad/s^2]
    rate_d_cutoff: float = 30.0  # low-pass on the rate derivative [Hz] (MC_DTERM_CUTOFF)
    rate_max: tuple = (math.radians(220.0), math.radians(220.0), math.radians(200.0))  # [rad/s]


class _LowPass:
    """First-order low-pass of a derivative: y += (1 - e^{-2 pi fc dt}) (du/dt - y)."""

    def __init__(self, cutoff_hz: float):
        self.fc = cutoff_hz
        self.prev: float | None = None
        self.y = 0.0

    def reset(self, u: float) -> None:
        self.prev, self.y = u, 0.0

    def derivative(self, u: float, dt: float) -> float:
        if self.prev is None:
            self.prev = u
        raw = (u - self.prev) / dt
        self.prev = u
        self.y += (1.0 - math.exp(-2.0 * math.pi * self.fc * dt)) * (raw - self.y)
        return self.y


class PidCascade:
    """Cascaded PID with the backstepping cascade's references, limits and mixer (composed:
    the same :class:`~autopilot.control.reference.References`, nothing inherited)."""

    name = "pid"

    def __init__(self, airframe: Airframe, limits: Limits | None = None, pid: PidGains | None = None):
        self.airframe = airframe  # the nominal model (mass, inertia: torque = I x accel)
        self.limits = limits or Limits()
        self.pid = pid or PidGains()
        self.refs = References(self.limits)
        self._zero()

    def configure(self, *, gains=None, limits: Limits | None = None,
                  model: Airframe | None = None) -> None:
        """As the cascade's; ``gains`` (the backstepping gains) do not apply to this controller."""
        if model is not None:
            self.airframe = model
        if limits is not None:
            self.limits = limits
            self.refs.configure(limits)

    def _zero(self) -> None:
        p = self.pid
        self.i_vel = [0.0, 0.0, 0.0]
        self.i_rate = [0.0, 0.0, 0.0]
        self.d_vel = [_LowPass(p.vel_d_cutoff) for _ in range(3)]
        self.d_rate = [_LowPass(p.rate_d_cutoff) for _ in range(3)]
        self._saturated = False

    def reset(self, X: State) -> None:
        self.refs.reset(X)
        self._zero()
        vel, rates = X.vel, X.rates
        for i in range(3):
            self.d_vel[i].reset(vel[i])
            self.d_rate[i].reset(rates[i])

    def update(self, X: State, w_meas: tuple, target: tuple, yaw: float | None,
               dt: float, vel_ff: tuple | None = None, acc_ff: tuple | None = None,
               acc_bias: tuple | None = None, speed: float | None = None,
               yaw_rate: float | None = None) -> ControlOutput:
        """As the cascade's; ``acc_bias`` is ignored: the velocity integrator is this
        cascade's disturbance rejection (PX4 has no disturbance observer)."""
        af, lim, p = self.airframe, self.limits, self.pid
        rp, rv, ra = self.refs.position(target, dt, vel_ff, acc_ff, speed)
        pos, vel = X.pos, X.vel
        frozen = self._saturated

        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            v_sp = rv[i] + p.pos_p[i] * (rp[i] - pos[i])
            ev = v_sp - vel[i]
            if not frozen:
                self.i_vel[i] = _clamp(self.i_vel[i] + p.vel_i[i] * ev * dt, p.vel_i_max)
            acc[i] = (ra[i] + p.vel_p[i] * ev + self.i_vel[i]
                      - p.vel_d[i] * self.d_vel[i].derivative(vel[i], dt))

        # thrust vector: collective along body z, direction from (ux, uy) as the decoupling wants
        phi, theta, psi = X.phi, X.theta, X.psi
        inv = 1.0 / max(math.cos(theta) * math.cos(phi), 1.0 / lim.max_tilt_factor)
        u1 = af.m * inv * (acc[2] + af.g)
        u1 = min(max(u1, lim.min_thrust_ratio * af.m * af.g), af.thrust_max)
        ux, uy = af.m * acc[0] / u1, af.m * acc[1] / u1
        phi_d, theta_d = desired_attitude(ux, uy, psi, lim.max_tilt)
        psi_r = self.refs.heading(X, target, yaw, dt, yaw_rate)

        errs = (phi_d - phi, theta_d - theta, wrap_pi(psi_r[0] - psi))
        inertia = (af.Ix, af.Iy, af.Iz)
        rates = X.rates
        torque = [0.0, 0.0, 0.0]
        for i in range(3):
            rate = rates[i]
            r_sp = _clamp(p.att_p[i] * errs[i] + (psi_r[1] if i == 2 else 0.0), p.rate_max[i])
            er = r_sp - rate
            if not frozen:
                self.i_rate[i] = _clamp(self.i_rate[i] + p.rate_i[i] * er * dt, p.rate_i_max)
            alpha = p.rate_p[i] * er + self.i_rate[i] - p.rate_d[i] * self.d_rate[i].derivative(rate, dt)
            torque[i] = inertia[i] * alpha
        mix = allocate(u1, torque[0], torque[1], torque[2], af.vector)
        self._saturated = mix.saturated
        return ControlOutput(mix.w, (u1, *torque), rp, rv, (phi_d, theta_d, psi_r[0]), mix.saturated)

    def update_attitude(self, X: State, w_meas: tuple, att: tuple, dt: float,
                        rates_ff: tuple | None = None, thrust: float | None = None,
                        z_ref: tuple | None = None) -> ControlOutput:
        """As the cascade's: attitude P + rate PID toward ``att`` (``rates_ff`` added to the
        rate setpoints), u1 from ``thrust`` or the z velocity PID toward ``z_ref``."""
        af, lim, p = self.airframe, self.limits, self.pid
        ff = rates_ff or (0.0, 0.0, 0.0)
        phi, theta = X.phi, X.theta
        if thrust is not None:
            u1 = min(max(thrust, 0.0), 1.0) * af.thrust_max
        else:
            rz, rvz, raz = z_ref
            ev = rvz + p.pos_p[2] * (rz - X.z) - X.dz
            if not self._saturated:
                self.i_vel[2] = _clamp(self.i_vel[2] + p.vel_i[2] * ev * dt, p.vel_i_max)
            az = raz + p.vel_p[2] * ev + self.i_vel[2]
            inv = 1.0 / max(math.cos(theta) * math.cos(phi), 1.0 / lim.max_tilt_factor)
            u1 = min(max(af.m * inv * (az + af.g), lim.min_thrust_ratio * af.m * af.g), af.thrust_max)
        psi_r = self.refs.yaw.update(att[2], dt, ff[2])
        self.refs.psi_hold = att[2]
        self.refs.model.reset(X.pos, X.vel)
        errs = (att[0] - phi, att[1] - theta, wrap_pi(psi_r[0] - X.psi))
        inertia, rates = (af.Ix, af.Iy, af.Iz), X.rates
        torque = [0.0, 0.0, 0.0]
        for i in range(3):
            rff = psi_r[1] if i == 2 else ff[i]
            r_sp = _clamp(p.att_p[i] * errs[i] + rff, p.rate_max[i])
            er = r_sp - rates[i]
            if not self._saturated:
                self.i_rate[i] = _clamp(self.i_rate[i] + p.rate_i[i] * er * dt, p.rate_i_max)
            alpha = p.rate_p[i] * er + self.i_rate[i] - p.rate_d[i] * self.d_rate[i].derivative(rates[i], dt)
            torque[i] = inertia[i] * alpha
        mix = allocate(u1, torque[0], torque[1], torque[2], af.vector)
        self._saturated = mix.saturated
        return ControlOutput(mix.w, (u1, *torque), X.pos, X.vel, (att[0], att[1], psi_r[0]), mix.saturated)
