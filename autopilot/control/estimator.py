"""State filter in front of the controllers: what keeps them flying under sensor noise.

Why: the sample's position and velocity noise goes through the x/y laws into (ux, uy), the
decoupling, and the command filter, whose second state is phi_d'' = wn^2 (phi_d - ...):
at wn = 50 rad/s a 0.01 rad jitter of phi_d becomes ~25 rad/s^2 of torque feedforward,
i.e. the command filter would differentiate raw noise twice. So position and velocity pass
through a model-based observer first (per axis):

    a    = (u1/m) ux(phi, theta, psi) - (Cd/m) v^   (+ g on z)  from the measured rotor speeds
    v^' = a + b + Lv (v - v^)                 velocity, predicted by the airframe's model
    b'   = Lb (v - v^)                         unknown acceleration: wind drag, model error
    q^' = v^ + Lq (q - q^)                   position

With wn_v = 20 rad/s, zeta 0.7 (Lv = 28 /s, Lb = 400 /s^2) and Lq = 10 /s the noise reaching
the laws drops ~5x (velocity) and ~7x (position) while the model prediction keeps the phase
lag small; the bias state removes the steady offset a constant wind's drag would leave.
No derivative of a measurement is taken anywhere. Attitude and rates go through unchanged:
their noise reaches the torques only through proportional terms (~1 % of the authority at
the moderate sigmas), and filtering them would cost phase margin in the fastest loop.
While landed the filter follows the sample (the ground's contact forces are not in the model).
Pure: time only through ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sil_contract.airframe import VECTOR_TYPE, Airframe, B, CDX, CDY, CDZ, G, M
from sil_runtime.jit import hot
from sil_contract.state import State

_T3 = "UniTuple(float64, 3)"
_T4 = "UniTuple(float64, 4)"
_T12 = "UniTuple(float64, 12)"
_P = VECTOR_TYPE


@dataclass(frozen=True)
class FilterGains:
    Lq: float = 10.0  # position correction [1/s]
    Lv: float = 28.0  # velocity correction [1/s] (2 zeta wn_v)
    Lb: float = 400.0  # acceleration-bias correction [1/s^2] (wn_v^2)
    wn_dist: float = 3.0  # low-pass of the disturbance the controller cancels [rad/s]


@hot
def _axis(q: float, v: float, b: float, d: float, model: float, meas_q: float, meas_v: float,
          dt: float, Lq: float, Lv: float, Lb: float, k_d: float) -> tuple:
    """One axis of the observer -> (q, v, b, disturbance)."""
    a = model + b
    vp = v + a * dt
    qp = q + v * dt + 0.5 * a * dt * dt
    ev = meas_v - vp
    v = vp + Lv * dt * ev
    b = b + Lb * dt * ev
    q = qp + Lq * dt * (meas_q - qp)
    return q, v, b, d + k_d * (b - d)


@hot(f"Tuple((UniTuple(float64, 12), UniTuple(float64, 12)))"
     f"({_T12}, {_T12}, {_T4}, float64, {_P}, UniTuple(float64, 4))")
def filter_step(E: tuple, X: tuple, w: tuple, dt: float, P: tuple, K: tuple) -> tuple:
    """One observer step. ``E`` = (q x y z, v x y z, b x y z, disturbance x y z); ``X`` the
    measured state, ``w`` the measured rotor speeds, ``P`` = Airframe.vector, ``K`` = (Lq, Lv,
    Lb, wn_dist). Returns (new ``E``, the filtered state)."""
    Lq, Lv, Lb, wn_dist = K
    phi, theta, psi = X[6], X[8], X[10]
    u1 = P[B] * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + w[3] * w[3])
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    m = P[M]
    f = u1 / m
    mx = f * (cpsi * sth * cphi + spsi * sphi) - P[CDX] / m * E[3]
    my = f * (spsi * sth * cphi - cpsi * sphi) - P[CDY] / m * E[4]
    mz = f * cth * cphi - P[CDZ] / m * E[5] - P[G]
    k_d = 1.0 - math.exp(-wn_dist * dt)
    qx, vx, bx, dx = _axis(E[0], E[3], E[6], E[9], mx, X[0], X[1], dt, Lq, Lv, Lb, k_d)
    qy, vy, by, dy = _axis(E[1], E[4], E[7], E[10], my, X[2], X[3], dt, Lq, Lv, Lb, k_d)
    qz, vz, bz, dz = _axis(E[2], E[5], E[8], E[11], mz, X[4], X[5], dt, Lq, Lv, Lb, k_d)
    return ((qx, qy, qz, vx, vy, vz, bx, by, bz, dx, dy, dz),
            (qx, vx, qy, vy, qz, vz, X[6], X[7], X[8], X[9], X[10], X[11]))


class StateFilter:
    def __init__(self, airframe: Airframe, gains: FilterGains | None = None):
        self.af = airframe
        self.gains = gains or FilterGains()
        self._K = (float(self.gains.Lq), float(self.gains.Lv), float(self.gains.Lb),
                   float(self.gains.wn_dist))
        self.E: tuple | None = None  # (q, v, b, disturbance) x 3 axes; None before the first sample

    @property
    def q(self) -> tuple | None:
        """Position estimate x, y, z NWU [m]."""
        return None if self.E is None else self.E[0:3]

    @property
    def v(self) -> tuple:
        """Velocity estimate [m/s]."""
        return (0.0, 0.0, 0.0) if self.E is None else self.E[3:6]

    @property
    def b(self) -> tuple:
        """Acceleration bias [m/s^2]."""
        return (0.0, 0.0, 0.0) if self.E is None else self.E[6:9]

    @property
    def disturbance(self) -> tuple:
        """b low-passed at wn_dist: what the laws cancel [m/s^2]."""
        return (0.0, 0.0, 0.0) if self.E is None else self.E[9:12]

    def reset(self, X: State) -> None:
        self.E = (X[0], X[2], X[4], X[1], X[3], X[5]) + (0.0,) * 6

    def update(self, X: State, w: tuple, dt: float, landed: bool = False) -> State:
        """Filtered state for the measured state ``X`` and rotor speeds ``w``."""
        if self.E is None or landed:
            self.reset(X)
            return X
        self.E, out = filter_step(self.E, tuple(X), tuple(w), dt, self.af.vector, self._K)
        return State.of(out)
