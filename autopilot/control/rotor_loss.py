"""Detecting the complete loss of one rotor from the state and the rotor speeds.

The sample says what the rotors do (``w_meas``, the speeds the simulator reports, as ESC
telemetry would), the state says what the airframe does. From the nominal model (eqs.
14, 17) the speeds predict the angular accelerations; a rotor that turns but gives no
thrust leaves a residual with its own signature: rotor i's thrust ``T_i = b w_i^2`` missing
from the roll, pitch and yaw torques (eq. 17, signs of the inverse mixer):

    rotor 1: (0, +l T, -d/b T)    rotor 2: (+l T, 0, +d/b T)
    rotor 3: (0, -l T, -d/b T)    rotor 4: (-l T, 0, +d/b T)

divided by the inertias. Per step the residual ``rho = alpha_measured - alpha_predicted``
(the measured one by differencing the Euler rates over the sample period, the predicted one
from the rotor speeds the sample reports, those that acted through the period) is low-passed (``tau``), a slow baseline
(``tau_base``) is subtracted (what a centre-of-mass offset, a weak rotor or a model error
leave for good is not a failure), and each rotor's loss fraction ``f_i`` is the residual's
projection on its signature (a rotor slower than ``w_hover / sqrt(2)`` is judged against
that speed: it has little thrust to lose, and a small signature must not magnify noise). A rotor is declared lost when its ``f_i`` stays above
``threshold`` for ``hold`` seconds and the residual is that rotor's (what is left after
removing the signature is at most half of it). Pure: sim time only through ``dt``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sil_contract.airframe import Airframe

# each rotor's missing-thrust signature on (roll, pitch) in units of l T and on yaw in d/b T
_SIGN = ((0.0, 1.0, -1.0), (1.0, 0.0, 1.0), (0.0, -1.0, -1.0), (-1.0, 0.0, 1.0))


class Verdict(NamedTuple):
    lost: int  # 0 = none, else the rotor (1..4) declared lost (latched)
    fraction: tuple  # the loss fraction f_i of each rotor this step
    t_fired: float  # time since the detector ran when it fired [s] (nan: not fired)


class RotorLossDetector:
    """Residual detector of a complete rotor loss (see the module doc)."""

    def __init__(self, af: Airframe, threshold: float = 0.6, hold: float = 0.008,
                 tau: float = 0.008, tau_base: float = 1.0):
        self.af = af
        self.threshold = threshold
        self.hold = hold
        self.tau = tau
        self.tau_base = tau_base
        self.reset()

    def reset(self) -> None:
        """Forget everything (on the ground, on disarming): the next sample starts afresh."""
        self._prev: tuple | None = None  # (rates, rotor speeds) of the previous sample
        self._res = (0.0, 0.0, 0.0)  # low-passed residual [rad/s^2]
        self._base = (0.0, 0.0, 0.0)  # slow baseline of it
        self._above = 0.0  # time the leading rotor stayed above threshold [s]
        self._leader = 0
        self.elapsed = 0.0
        self.lost = 0
        self.t_fired = math.nan

    def update(self, X: tuple, w_meas: tuple, dt: float, airborne: bool = True) -> Verdict:
        """One sample: state ``X`` (paper eq. 15), the rotor speeds acting ``w_meas``."""
        if self.lost:
            return Verdict(self.lost, (0.0,) * 4, self.t_fired)
        if not airborne or not (dt > 0.0):
            self.reset()
            return Verdict(0, (0.0,) * 4, math.nan)
        af = self.af
        rates = (X[7], X[9], X[11])
        prev, self._prev = self._prev, (rates, tuple(w_meas), X)
        if prev is None:
            return Verdict(0, (0.0,) * 4, math.nan)
        self.elapsed += dt
        rates0 = prev[0]
        # the speeds at the end of the period: what acted through it with instantaneous motors,
        # the end of a lag's short stretch otherwise
        w2 = tuple(a * a for a in w_meas)
        p, q, r = rates0
        omega_r = w_meas[0] - w_meas[1] + w_meas[2] - w_meas[3]
        s1, s2, s3, s4 = w2
        # eq. 14 with the nominal model (quadratic friction, gyroscopic and Euler terms)
        a_p = (af.l * af.b * (s4 - s2) - af.Cax * p * abs(p) - af.Jr * omega_r * q
               - (af.Iz - af.Iy) * q * r) / af.Ix
        a_q = (af.l * af.b * (s3 - s1) - af.Cay * q * abs(q) + af.Jr * omega_r * p
               - (af.Ix - af.Iz) * p * r) / af.Iy
        a_r = (af.d * (s1 - s2 + s3 - s4) - af.Caz * r * abs(r) - (af.Iy - af.Ix) * p * q) / af.Iz
        meas = tuple((a - b) / dt for a, b in zip(rates, rates0))
        rho = (meas[0] - a_p, meas[1] - a_q, meas[2] - a_r)
        k = min(dt / self.tau, 1.0)
        kb = min(dt / self.tau_base, 1.0)
        self._res = tuple(f + k * (x - f) for f, x in zip(self._res, rho))
        self._base = tuple(b + kb * (f - b) for b, f in zip(self._base, self._res))
        e = tuple(f - b for f, b in zip(self._res, self._base))
        # per-rotor signatures in rad/s^2 for a full loss of that rotor's present thrust
        lT, dT, Ix, Iy, Iz = af.l * af.b, af.d, af.Ix, af.Iy, af.Iz
        floor = 0.5 * af.w_hover ** 2  # a slow rotor has little to lose: judged against half hover
        frac = []
        best, best_f, best_fit = 0, 0.0, False
        for i in range(4):
            sr, sp, sy = _SIGN[i]
            wi = max(w2[i], floor)
            sig = (sr * lT * wi / Ix, sp * lT * wi / Iy, sy * dT * wi / Iz)
            n2 = sig[0] * sig[0] + sig[1] * sig[1] + sig[2] * sig[2]
            f = (e[0] * sig[0] + e[1] * sig[1] + e[2] * sig[2]) / n2 if n2 > 0.0 else 0.0
            frac.append(f)
            if f > best_f:
                rest = math.sqrt(sum((ei - f * si) ** 2 for ei, si in zip(e, sig)))
                best, best_f, best_fit = i + 1, f, rest <= 0.5 * f * math.sqrt(n2)
        if best_f > self.threshold and best_fit and best == self._leader:
            self._above += dt
        else:
            self._above = dt if (best_f > self.threshold and best_fit) else 0.0
            self._leader = best if self._above else 0
        if self._above >= self.hold:
            self.lost = self._leader
            self.t_fired = self.elapsed
        return Verdict(self.lost, tuple(frac), self.t_fired)
