"""The inner loop's augmentations: what makes the paper's attitude laws fly with delay,
motor lag and constant torque disturbances (docs/model.md "The robust inner loop").

- :func:`model_accel`: the Euler-angle accelerations the *measured* rotor speeds produce
  with the nominal model (the rotational rows of eq. 13 forward, eq. 17 for the torques);
- :func:`dob_step`: a disturbance observer per attitude axis. It predicts the measured rate
  from that acceleration and integrates the prediction error into ``d``, the angular
  acceleration the model does not explain (centre-of-mass offset, rotor efficiency loss,
  inertia error); the laws then ask for ``v - d``: integral action on the inner loop.
  Anti-windup by construction: the prediction uses what the rotors *did* (``w_meas``), not
  what was asked, so a saturated mixer or a slow motor never winds the estimate up; ``d``
  is also bounded;
- :func:`predict`: the attitude and its rate propagated over the nominal latency with the
  estimated acceleration (measured torque + disturbance), so the laws act on where the
  vehicle is when their command lands;
- :func:`delay_margin` / :func:`schedule`: the phase budget of one backstepping pair and
  the gain scale that gives a wanted delay margin.

Pure; the ``@hot`` functions are on the compiled path (sil_runtime.jit).
"""

from __future__ import annotations

import math

from sil_contract.airframe import B, CAX, CAY, CAZ, D, IX, IY, IZ, JR, L
from sil_runtime.jit import hot


@hot
def _friction(rate: float, quadratic: bool) -> float:
    return rate * abs(rate) if quadratic else rate * rate


@hot
def model_accel(X: tuple, w: tuple, P: tuple, quadratic: bool) -> tuple:
    """(phi'', theta'', psi'') the nominal model gives for state ``X`` and rotor speeds ``w``."""
    dphi, dtheta, dpsi = X[7], X[9], X[11]
    Ix, Iy, Iz, Jr = P[IX], P[IY], P[IZ], P[JR]
    s0, s1, s2, s3 = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
    u2 = P[L] * P[B] * (s3 - s1)
    u3 = P[L] * P[B] * (s2 - s0)
    u4 = P[D] * (s0 - s1 + s2 - s3)
    omega_r = w[0] - w[1] + w[2] - w[3]
    a_phi = (u2 - P[CAX] * _friction(dphi, quadratic) - Jr * omega_r * dtheta - (Iz - Iy) * dtheta * dpsi) / Ix
    a_th = (u3 - P[CAY] * _friction(dtheta, quadratic) + Jr * omega_r * dphi - (Ix - Iz) * dphi * dpsi) / Iy
    a_psi = (u4 - P[CAZ] * _friction(dpsi, quadratic) - (Iy - Ix) * dphi * dtheta) / Iz
    return a_phi, a_th, a_psi


@hot
def dob_step(r_hat: float, d: float, a_prev: float, a_now: float, rate: float, dt: float,
             wn: float, d_max: float) -> tuple:
    """One step of the observer r^' = a + d + L1 (r - r^), d' = L2 (r - r^) -> (r^, d).

    ``a_prev``/``a_now``: the model acceleration at the last and this sample (trapezoid over
    the period); ``rate``: the measured rate; L1 = 2 wn, L2 = wn^2 (error poles at -wn,
    twice); ``d`` stays within +-``d_max``. ``wn`` = 0 is off: (rate, 0)."""
    if wn <= 0.0:
        return rate, 0.0
    r_pred = r_hat + (0.5 * (a_prev + a_now) + d) * dt
    e = rate - r_pred
    d = d + wn * wn * dt * e
    d = min(max(d, -d_max), d_max)
    return r_pred + 2.0 * wn * dt * e, d


@hot
def predict(q: float, dq: float, a: float, T: float) -> tuple:
    """(q, q') propagated over ``T`` [s] at the constant acceleration ``a``."""
    return q + T * dq + 0.5 * T * T * a, dq + T * a


def delay_margin(C1: float, C2: float) -> tuple[float, float, float]:
    """(crossover [rad/s], phase margin [rad], delay margin [s]) of one backstepping pair.

    With the plant row inverted the loop is a double integrator under the PD law
    v = -(C1 + C2) e1' - (1 + C1 C2) e1: L(s) = (Kd s + Kp)/s^2, Kd = C1 + C2,
    Kp = 1 + C1 C2. |L(j wc)| = 1 gives wc^2 = (Kd^2 + sqrt(Kd^4 + 4 Kp^2))/2; the phase is
    -pi + atan(Kd wc / Kp), so the margin is atan(Kd wc / Kp) and a pure delay tau costs
    wc tau of it: the loop stays stable for delays below PM / wc."""
    kd, kp = C1 + C2, 1.0 + C1 * C2
    wc = math.sqrt((kd * kd + math.sqrt(kd ** 4 + 4.0 * kp * kp)) / 2.0)
    pm = math.atan2(kd * wc, kp)
    return wc, pm, pm / wc


def schedule(C1: float, C2: float, margin: float) -> float:
    """The factor k <= 1 on (C1, C2) whose pair has a delay margin of at least ``margin`` [s]
    (1 when the pair has it already, or ``margin`` is 0). The margin grows as k falls
    (wc ~ k), so bisection on [1e-3, 1] finds it."""
    if margin <= 0.0 or delay_margin(C1, C2)[2] >= margin:
        return 1.0
    lo, hi = 1e-3, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if delay_margin(mid * C1, mid * C2)[2] >= margin:
            lo = mid
        else:
            hi = mid
    return lo
