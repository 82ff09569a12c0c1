"""Detecting the complete loss of one rotor from the state and the rotor speeds.

The sample says what the rotors do (``w_meas``, the speeds the simulator reports, as ESC
telemetry would), the state says what the airframe does. From the nominal model (eq. 14
with eq. 17) the speeds predict the roll and pitch accelerations; a rotor that turns but
gives no thrust leaves a residual with its own signature, its thrust ``T_i = b w_i^2``
missing from one torque (signs of the inverse mixer):

    rotor 1: pitch +l T / Iy    rotor 2: roll +l T / Ix
    rotor 3: pitch -l T / Iy    rotor 4: roll -l T / Ix

Per step the residual ``rho = alpha_measured - alpha_predicted`` (the measured one by
differencing the Euler rates over the sample period, the predicted one from the rotor
speeds the sample reports, those that acted through the period) is low-passed (``tau``,
the prediction alike), a baseline (``tau_base``; faster in the first second) is subtracted
(what a centre-of-mass offset or a weak rotor leave for good is not a failure), and each
rotor's loss fraction ``f_i`` is the residual along its signature less what an inertia error
could explain (``INERTIA_LIGHT`` / ``INERTIA_HEAVY`` times the prediction), over the
signature's size (a rotor slower than hover is judged against hover thrust: it has little to
lose, and a small signature must not magnify the rest). A rotor is declared lost when its
``f_i`` stays above ``threshold`` for ``hold`` seconds. Thresholds and margins:
docs/model.md, "Flight after losing a rotor". Pure: sim time only through ``dt``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sil_contract.airframe import Airframe

# each rotor's missing-thrust signature: (axis 0 roll / 1 pitch, sign) of + l T / I
_AXIS = ((1, 1.0), (0, 1.0), (1, -1.0), (0, -1.0))
# inertia errors a residual may come from: the plant's inertia down to 0.69 of the nominal
# model (its accelerations up to 1.45 times the prediction) or up to 1.33 times it (0.75)
INERTIA_LIGHT = 0.45
INERTIA_HEAVY = 0.25
CONTACT = 3.0  # a residual this many times a full rotor's torque is a contact, not a rotor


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
        self._res = (0.0, 0.0)  # low-passed roll, pitch residual [rad/s^2]
        self._pred = (0.0, 0.0)  # the prediction, low-passed alike
        self._base = (0.0, 0.0)  # slow baseline of the residual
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
        rates = (X[7], X[9])
        prev, self._prev = self._prev, (rates, tuple(w_meas), X)
        if prev is None:
            return Verdict(0, (0.0,) * 4, math.nan)
        self.elapsed += dt
        rates0 = prev[0]
        # the speeds at the end of the period: what acted through it with instantaneous motors,
        # the end of a lag's short stretch otherwise
        w2 = tuple(a * a for a in w_meas)
        p, q, r = rates0[0], rates0[1], X[11]
        omega_r = w_meas[0] - w_meas[1] + w_meas[2] - w_meas[3]
        s1, s2, s3, s4 = w2
        # eq. 14 with the nominal model (quadratic friction, gyroscopic and Euler terms)
        a_p = (af.l * af.b * (s4 - s2) - af.Cax * p * abs(p) - af.Jr * omega_r * q
               - (af.Iz - af.Iy) * q * r) / af.Ix
        a_q = (af.l * af.b * (s3 - s1) - af.Cay * q * abs(q) + af.Jr * omega_r * p
               - (af.Ix - af.Iz) * p * r) / af.Iy
        meas = ((rates[0] - p) / dt, (rates[1] - q) / dt)
        rho = (meas[0] - a_p, meas[1] - a_q)
        reach = CONTACT * af.l * af.b * af.w_max ** 2 / min(af.Ix, af.Iy)
        if abs(rho[0]) > reach or abs(rho[1]) > reach:
            # no rotor can do that: a contact (the ground stopped it) or a state jump; the
            # residual of this period says nothing about the rotors
            self._res = self._base
            self._above, self._leader = 0.0, 0
            return Verdict(0, (0.0,) * 4, math.nan)
        k = min(dt / self.tau, 1.0)
        # the baseline learns fast at first (a flight may start with a steady residual) and
        # slowly after: a loss is over in far less than its time constant
        kb = min(dt / min(self.tau_base, 0.1 + self.elapsed), 1.0)
        self._res = (self._res[0] + k * (rho[0] - self._res[0]), self._res[1] + k * (rho[1] - self._res[1]))
        self._pred = (self._pred[0] + k * (a_p - self._pred[0]), self._pred[1] + k * (a_q - self._pred[1]))
        self._base = (self._base[0] + kb * (self._res[0] - self._base[0]),
                      self._base[1] + kb * (self._res[1] - self._base[1]))
        e = (self._res[0] - self._base[0], self._res[1] - self._base[1])
        floor = af.w_hover ** 2  # a slow rotor has little to lose: judged against hover thrust
        frac = []
        best, best_f = 0, 0.0
        for i in range(4):
            axis, sgn = _AXIS[i]
            size = af.l * af.b * max(w_meas[i] * w_meas[i], floor) / (af.Ix if axis == 0 else af.Iy)
            x, a = sgn * e[axis], sgn * self._pred[axis]  # along the signature [rad/s^2]
            # what an inertia error could explain: (I_nom / I_true - 1) times the prediction
            explained = INERTIA_LIGHT * a if a > 0.0 else -INERTIA_HEAVY * a
            f = max(0.0, x - explained) / size
            frac.append(f)
            if f > best_f:
                best, best_f = i + 1, f
        if best_f > self.threshold and best == self._leader:
            self._above += dt
        else:
            self._above = dt if best_f > self.threshold else 0.0
            self._leader = best if self._above else 0
        if self._above >= self.hold:
            self.lost = self._leader
            self.t_fired = self.elapsed
        return Verdict(self.lost, tuple(frac), self.t_fired)
