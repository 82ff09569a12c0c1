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

from sil_contract.airframe import Airframe
from sil_contract.state import State


@dataclass(frozen=True)
class FilterGains:
    Lq: float = 10.0  # position correction [1/s]
    Lv: float = 28.0  # velocity correction [1/s] (2 zeta wn_v)
    Lb: float = 400.0  # acceleration-bias correction [1/s^2] (wn_v^2)
    wn_dist: float = 3.0  # low-pass of the disturbance the controller cancels [rad/s]


class StateFilter:
    def __init__(self, airframe: Airframe, gains: FilterGains | None = None):
        self.af = airframe
        self.gains = gains or FilterGains()
        self.q: list | None = None  # position estimate x, y, z NWU [m]
        self.v = [0.0, 0.0, 0.0]  # velocity estimate [m/s]
        self.b = [0.0, 0.0, 0.0]  # acceleration bias [m/s^2]
        self.disturbance = (0.0, 0.0, 0.0)  # b low-passed at wn_dist: what the laws cancel

    def reset(self, X: State) -> None:
        self.q, self.v, self.b = list(X.pos), list(X.vel), [0.0, 0.0, 0.0]
        self.disturbance = (0.0, 0.0, 0.0)

    def update(self, X: State, w: tuple, dt: float, landed: bool = False) -> State:
        """Filtered state for the measured state ``X`` and rotor speeds ``w``."""
        if self.q is None or landed:
            self.reset(X)
            return X
        af, k = self.af, self.gains
        phi, theta, psi = X.phi, X.theta, X.psi
        u1 = af.b * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + w[3] * w[3])
        sphi, cphi = math.sin(phi), math.cos(phi)
        sth, cth = math.sin(theta), math.cos(theta)
        spsi, cpsi = math.sin(psi), math.cos(psi)
        f = u1 / af.m
        v = self.v
        model = (f * (cpsi * sth * cphi + spsi * sphi) - af.Cdx / af.m * v[0],
                 f * (spsi * sth * cphi - cpsi * sphi) - af.Cdy / af.m * v[1],
                 f * cth * cphi - af.Cdz / af.m * v[2] - af.g)
        out = list(X)
        pos, vel = X.pos, X.vel
        for i in range(3):
            a = model[i] + self.b[i]
            vp = v[i] + a * dt
            qp = self.q[i] + v[i] * dt + 0.5 * a * dt * dt
            ev = vel[i] - vp
            v[i] = vp + k.Lv * dt * ev
            self.b[i] += k.Lb * dt * ev
            self.q[i] = qp + k.Lq * dt * (pos[i] - qp)
            out[2 * i], out[2 * i + 1] = self.q[i], v[i]
        k_d = 1.0 - math.exp(-k.wn_dist * dt)
        self.disturbance = tuple(d + k_d * (bi - d) for d, bi in zip(self.disturbance, self.b))
        return State.of(out)
