"""The paper's backstepping laws (section 3, eqs. 18-37, with PAPER.md's corrections).

One pattern serves all six loops. For a pair (q1, q2 = q1') tracking q1* with derivatives:

    e1   = q1 - q1*
    e2   = q2 - q1*' + C1 e1            (eq. 18 corrected: + C1 e1, from eq. 23)
    q2*' = q1*'' - C1 (q2 - q1*')
    v    = -C2 e2 - e1 + q2*'           the acceleration q1'' the loop asks for

With q1'' = v the Lyapunov function V = (e1^2 + e2^2)/2 has V' = -C1 e1^2 - C2 e2^2.
Each law then inverts its row of the plant (eqs. 31-37) to turn ``v`` into an input.
Pure functions, no state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.params.spec import param
from sil_contract.airframe import Airframe
from sil_contract.state import State


def _gain(name: str, default: float, what: str):
    return param(name, default, 0.01, 200.0, "1/s", what)


@dataclass(frozen=True)
class Gains:
    """C1 (position-level) and C2 (rate-level) gain of every loop [1/s], all > 0.

    Closed loop of one pair: e1'' + (C1 + C2) e1' + (1 + C1 C2) e1 = 0, so
    wn = sqrt(1 + C1 C2) and zeta = (C1 + C2) / (2 wn). Cascade separation: the attitude
    loops (wn ~ 15.5 rad/s) are ~6.6x faster than x/y (wn ~ 2.3 rad/s) and ~4x faster than
    z (wn = 4 rad/s).
    C1 < C2 keeps zeta >= 0.95 in every loop (no overshoot on the tracking error).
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


def errors(q1: float, q2: float, r: float, dr: float, C1: float) -> tuple[float, float]:
    """(e1, e2) of eq. 18 (corrected) for state (q1, q2) and reference (r, r')."""
    e1 = q1 - r
    return e1, q2 - dr + C1 * e1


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


def lyapunov(e1: float, e2: float) -> float:
    """V = e1^2/2 + e2^2/2 (eq. 21 extended with the second error)."""
    return 0.5 * (e1 * e1 + e2 * e2)


def altitude_thrust(vz: float, dz: float, phi: float, theta: float, af: Airframe,
                    max_tilt_factor: float = 2.0) -> float:
    """u1 of eq. 31: m/(c(theta)c(phi)) (vz + (Cdz/m) z' + g) [N].

    ``max_tilt_factor`` caps 1/(c(theta)c(phi)) so u1 stays bounded near large tilts.
    """
    inv = 1.0 / max(math.cos(theta) * math.cos(phi), 1.0 / max_tilt_factor)
    return af.m * inv * (vz + (af.Cdz / af.m) * dz + af.g)


def horizontal_commands(vx: float, vy: float, dx: float, dy: float, u1: float,
                        af: Airframe) -> tuple[float, float]:
    """(ux, uy) of eqs. 32-33: (m/u1)(v + (Cd/m) q')."""
    k = af.m / u1
    return k * (vx + (af.Cdx / af.m) * dx), k * (vy + (af.Cdy / af.m) * dy)


def _friction(rate: float, quadratic: bool) -> float:
    return rate * abs(rate) if quadratic else rate * rate


def attitude_torques(v: tuple[float, float, float], X: State, omega_r: float, af: Airframe,
                     quadratic_friction: bool = True) -> tuple[float, float, float]:
    """(u2, u3, u4) of eqs. 34-37: invert the rotational rows of eq. 13 for accelerations v.

    Compensates aerodynamic friction (w|w| or the paper's w^2, matching the plant),
    the gyroscopic torque of the rotors (eq. 12) and the inertial coupling (correction 1).
    """
    dphi, dtheta, dpsi = X.dphi, X.dtheta, X.dpsi
    Ix, Iy, Iz, Jr = af.Ix, af.Iy, af.Iz, af.Jr
    u2 = Ix * (v[0] + (af.Cax / Ix) * _friction(dphi, quadratic_friction)
               + (Jr * omega_r / Ix) * dtheta + ((Iz - Iy) / Ix) * dtheta * dpsi)
    u3 = Iy * (v[1] + (af.Cay / Iy) * _friction(dtheta, quadratic_friction)
               - (Jr * omega_r / Iy) * dphi + ((Ix - Iz) / Iy) * dphi * dpsi)
    u4 = Iz * (v[2] + (af.Caz / Iz) * _friction(dpsi, quadratic_friction)
               + ((Iy - Ix) / Iz) * dphi * dtheta)
    return u2, u3, u4
