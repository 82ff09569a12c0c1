"""The paper's backstepping laws (section 3, eqs. 18-37, read with docs/model.md's Corrections).

One pattern serves all six loops. For a pair (q1, q2 = q1') tracking q1* with derivatives:

    e1   = q1 - q1*
    e2   = q2 - q1*' + C1 e1            (eq. 18 corrected: + C1 e1, from eq. 23)
    q2*' = q1*'' - C1 (q2 - q1*')
    v    = -C2 e2 - e1 + q2*'           the acceleration q1'' the loop asks for

With q1'' = v the Lyapunov function V = (e1^2 + e2^2)/2 has V' = -C1 e1^2 - C2 e2^2.
Each law then inverts its row of the plant (eqs. 31-37) to turn ``v`` into an input.
Pure functions, no state, over plain floats: the hot path compiles them (sil_runtime.jit),
so the airframe comes in as ``Airframe.vector`` and the state as a plain 12-tuple.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from autopilot.control import robust
from autopilot.params.spec import param
from sil_contract.airframe import CAX, CAY, CAZ, CDX, CDY, CDZ, IX, IY, IZ, JR, M, G
from sil_runtime.jit import hot


def _gain(name: str, default: float, what: str):
    return param(name, default, 0.01, 200.0, "1/s", what)


@dataclass(frozen=True)
class Gains:
    """C1 (position-level) and C2 (rate-level) gain of every loop [1/s], all > 0, and the
    inner loop's augmentations.

    Closed loop of one pair: e1'' + (C1 + C2) e1' + (1 + C1 C2) e1 = 0, so
    wn = sqrt(1 + C1 C2) and zeta = (C1 + C2) / (2 wn). Cascade separation: the paper's
    attitude loops (wn ~ 15.5 rad/s) are ~6.6x faster than x/y (wn ~ 2.3 rad/s) and ~4x
    faster than z (wn = 4 rad/s). C1 < C2 keeps zeta >= 0.95 in every loop (no overshoot on
    the tracking error). By default roll and pitch fly scaled to the delay margin
    ``att_dm`` (80 ms: k = 0.511, wn 8.0 rad/s, zeta 1.02; the paper's gains have 41 ms).
    """

    Cz1: float = _gain("BS_CZ1", 3.0, "altitude C1: position-error gain (eqs. 18, 23, 31)")
    Cz2: float = _gain("BS_CZ2", 5.0, "altitude C2: velocity-error gain (eqs. 18-31)")
    Cx1: float = _gain("BS_CX1", 1.5, "x C1: position-error gain (eqs. 32-33)")
    Cx2: float = _gain("BS_CX2", 3.0, "x C2: velocity-error gain (eqs. 32-33)")
    Cy1: float = _gain("BS_CY1", 1.5, "y C1: position-error gain (eqs. 32-33)")
    Cy2: float = _gain("BS_CY2", 3.0, "y C2: velocity-error gain (eqs. 32-33)")
    Cphi1: float = _gain("BS_CPHI1", 12.0, "roll C1: angle-error gain (eqs. 34-37)")
    Cphi2: float = _gain("BS_CPHI2", 20.0, "roll C2: rate-error gain (eqs. 34-37)")
    Cth1: float = _gain("BS_CTH1", 12.0, "pitch C1: angle-error gain (eqs. 34-37)")
    Cth2: float = _gain("BS_CTH2", 20.0, "pitch C2: rate-error gain (eqs. 34-37)")
    Cpsi1: float = _gain("BS_CPSI1", 4.0, "yaw C1: angle-error gain (eqs. 34-37)")
    Cpsi2: float = _gain("BS_CPSI2", 6.0, "yaw C2: rate-error gain (eqs. 34-37)")
    # the inner loop's augmentations (autopilot.control.robust; docs/model.md "The robust
    # inner loop"); each 0 = off, all 0 = the paper's laws (Gains.pure)
    dob_wn: float = param("BS_DOB_WN", 20.0, 0.0, 100.0, "rad/s",
                          "attitude disturbance observer bandwidth: integral action (0 = off)")
    dob_max: float = param("BS_DOB_MAX", 60.0, 0.0, 1000.0, "rad/s^2",
                           "bound of the observer's angular-acceleration disturbance")
    lat_nom: float = param("BS_LAT_NOM", 0.0, 0.0, 0.2, "s",
                           "nominal sensing + actuation latency the attitude predictor spans (0 = off)")
    tau_m: float = param("BS_TAU_M", 0.0, 0.0, 0.5, "s",
                         "nominal motor time constant, added to the predictor's span")
    att_dm: float = param("BS_ATT_DM", 0.08, 0.0, 0.5, "s",
                          "delay margin roll/pitch gains are scaled down to (0 = the C gains as set)")

    def pure(self) -> "Gains":
        """These gains with every augmentation off: the paper's laws."""
        return dataclasses.replace(self, dob_wn=0.0, lat_nom=0.0, tau_m=0.0, att_dm=0.0)


# Gains.vector order (the compiled cascade reads G[CZ1], ...)
(CZ1, CZ2, CX1, CX2, CY1, CY2, CPHI1, CPHI2, CTH1, CTH2, CPSI1, CPSI2,
 DOB_WN, DOB_MAX, PRED_T) = range(15)
N_GAINS = 15


def gains_vector(g: Gains) -> tuple:
    """The gains as the laws read them, in the order of the index constants above: roll and
    pitch (C1, C2) scaled to the delay margin ``att_dm`` (:func:`robust.schedule`), the
    predictor's span ``lat_nom + tau_m``."""
    k_phi = robust.schedule(g.Cphi1, g.Cphi2, g.att_dm)
    k_th = robust.schedule(g.Cth1, g.Cth2, g.att_dm)
    return tuple(float(v) for v in (g.Cz1, g.Cz2, g.Cx1, g.Cx2, g.Cy1, g.Cy2, k_phi * g.Cphi1,
                                    k_phi * g.Cphi2, k_th * g.Cth1, k_th * g.Cth2, g.Cpsi1, g.Cpsi2,
                                    g.dob_wn, g.dob_max, g.lat_nom + g.tau_m))


@hot
def errors(q1: float, q2: float, r: float, dr: float, C1: float) -> tuple[float, float]:
    """(e1, e2) of eq. 18 (corrected) for state (q1, q2) and reference (r, r')."""
    e1 = q1 - r
    return e1, q2 - dr + C1 * e1


@hot
def virtual_accel(q1: float, q2: float, r: float, dr: float, ddr: float,
                  C1: float, C2: float, e1: float | None = None) -> float:
    """The acceleration ``v`` the loop demands (see module docstring).

    ``e1`` may be passed when it needs special treatment (yaw: wrapped to [-pi, pi]).
    """
    if e1 is None:
        e1 = q1 - r
    e2 = q2 - dr + C1 * e1
    q2_star_dot = ddr - C1 * (q2 - dr)
    return -C2 * e2 - e1 + q2_star_dot


@hot
def lyapunov(e1: float, e2: float) -> float:
    """V = e1^2/2 + e2^2/2 (eq. 21 extended with the second error)."""
    return 0.5 * (e1 * e1 + e2 * e2)


@hot
def altitude_thrust(vz: float, dz: float, phi: float, theta: float, P: tuple,
                    max_tilt_factor: float = 2.0) -> float:
    """u1 of eq. 31: m/(c(theta)c(phi)) (vz + (Cdz/m) z' + g) [N]; ``P`` = Airframe.vector.

    ``max_tilt_factor`` caps 1/(c(theta)c(phi)) so u1 stays bounded near large tilts.
    """
    m = P[M]
    inv = 1.0 / max(math.cos(theta) * math.cos(phi), 1.0 / max_tilt_factor)
    return m * inv * (vz + (P[CDZ] / m) * dz + P[G])


@hot
def horizontal_commands(vx: float, vy: float, dx: float, dy: float, u1: float,
                        P: tuple) -> tuple[float, float]:
    """(ux, uy) of eqs. 32-33: (m/u1)(v + (Cd/m) q'); ``P`` = Airframe.vector."""
    m = P[M]
    k = m / u1
    return k * (vx + (P[CDX] / m) * dx), k * (vy + (P[CDY] / m) * dy)


@hot
def _friction(rate: float, quadratic: bool) -> float:
    return rate * abs(rate) if quadratic else rate * rate


@hot
def attitude_torques(v: tuple, X: tuple, omega_r: float, P: tuple,
                     quadratic_friction: bool = True) -> tuple[float, float, float]:
    """(u2, u3, u4) of eqs. 34-37: invert the rotational rows of eq. 13 for accelerations v.

    Compensates aerodynamic friction (w|w| or the paper's w^2, matching the plant),
    the gyroscopic torque of the rotors (eq. 12) and the inertial coupling (correction 1).
    ``X``: the state (paper eq. 15, a plain tuple); ``P`` = Airframe.vector.
    """
    dphi, dtheta, dpsi = X[7], X[9], X[11]
    Ix, Iy, Iz, Jr = P[IX], P[IY], P[IZ], P[JR]
    u2 = Ix * (v[0] + (P[CAX] / Ix) * _friction(dphi, quadratic_friction)
               + (Jr * omega_r / Ix) * dtheta + ((Iz - Iy) / Ix) * dtheta * dpsi)
    u3 = Iy * (v[1] + (P[CAY] / Iy) * _friction(dtheta, quadratic_friction)
               - (Jr * omega_r / Iy) * dphi + ((Ix - Iz) / Iy) * dphi * dpsi)
    u4 = Iz * (v[2] + (P[CAZ] / Iz) * _friction(dpsi, quadratic_friction)
               + ((Iy - Ix) / Iz) * dphi * dtheta)
    return u2, u3, u4
