"""The paper's quadrotor plant (PAPER.md "Plant": eqs. 7, 13, 14 with corrections 1-5).

Pure functions over plain floats (an RK4 step of this model costs ~11 us in floats against
~26 us with small numpy arrays, ARCHITECTURE.md). The state is paper eq. 15, world NWU, ZYX
Euler (:class:`~sil_contract.state.State`); any 12 floats in that order are accepted and the
intermediate RK4 states stay plain sequences (the hot path).
"""

from __future__ import annotations

import math
from enum import Enum

from sil_contract.airframe import Airframe
from sil_contract.state import State
from simulator.faults import HEALTHY

Rotors = tuple  # 4 rotor speeds w1..w4 [rad/s]


class Friction(str, Enum):
    """Form of the aerodynamic friction torque (PAPER.md correction 2)."""

    QUADRATIC = "quadratic"  # -Ca w|w|: always opposes the rotation (default)
    PAPER = "paper"  # -Ca w^2: as printed in eq. 11, opposes positive rotation only


def inputs(w: Rotors, af: Airframe, k: tuple = HEALTHY) -> tuple[float, float, float, float, float]:
    """Rotor speeds -> (u1, u2, u3, u4, Omega_r) of eq. 17 and eq. 12.

    ``k``: efficiency of each rotor (thrust and reaction torque alike, :mod:`simulator.faults`).
    The thrusts act at the rotors while the state is at the centre of mass, offset by
    (af.com_x, af.com_y) in the body frame: the torque of the thrusts about it adds
    -com_y u1 to roll and +com_x u1 to pitch. k = 1 and a zero offset are eq. 17 bit for bit.
    """
    w1, w2, w3, w4 = w
    k1, k2, k3, k4 = k
    s1, s2, s3, s4 = k1 * (w1 * w1), k2 * (w2 * w2), k3 * (w3 * w3), k4 * (w4 * w4)
    u1 = af.b * (s1 + s2 + s3 + s4)
    u2 = af.l * af.b * (s4 - s2) - af.com_y * u1
    u3 = af.l * af.b * (s3 - s1) + af.com_x * u1
    u4 = af.d * (s1 - s2 + s3 - s4)
    omega_r = w1 - w2 + w3 - w4
    return u1, u2, u3, u4, omega_r


def derivatives(X: State, w: Rotors, af: Airframe, friction: Friction = Friction.QUADRATIC,
                wind: tuple = (0.0, 0.0, 0.0)) -> tuple:
    """dX/dt of eq. 14 for constant rotor speeds ``w`` and wind ``wind`` (NWU, m/s)."""
    return dynamics(X, inputs(w, af), af, friction is Friction.QUADRATIC, wind)


def dynamics(X: State, u: tuple, af: Airframe, quadratic: bool, wind: tuple) -> tuple:
    """dX/dt of eq. 14 for inputs ``u = (u1, u2, u3, u4, Omega_r)`` (see :func:`inputs`)."""
    _, dx, _, dy, _, dz, phi, dphi, theta, dtheta, psi, dpsi = X
    u1, u2, u3, u4, omega_r = u
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    ux = cpsi * sth * cphi + spsi * sphi
    uy = spsi * sth * cphi - cpsi * sphi
    m = af.m
    a = u1 / m
    # correction 3: drag acts on the air-relative velocity
    ddx = a * ux - (af.Cdx / m) * (dx - wind[0])
    ddy = a * uy - (af.Cdy / m) * (dy - wind[1])
    ddz = a * cth * cphi - (af.Cdz / m) * (dz - wind[2]) - af.g
    if quadratic:
        fx, fy, fz = dphi * abs(dphi), dtheta * abs(dtheta), dpsi * abs(dpsi)
    else:
        fx, fy, fz = dphi * dphi, dtheta * dtheta, dpsi * dpsi
    Ix, Iy, Iz, Jr = af.Ix, af.Iy, af.Iz, af.Jr
    # correction 1: roll coupling is -(Iz - Iy)/Ix (Euler's equation)
    ddphi = (u2 - af.Cax * fx - Jr * omega_r * dtheta - (Iz - Iy) * dtheta * dpsi) / Ix
    ddtheta = (u3 - af.Cay * fy + Jr * omega_r * dphi - (Ix - Iz) * dphi * dpsi) / Iy
    ddpsi = (u4 - af.Caz * fz - (Iy - Ix) * dphi * dtheta) / Iz
    return (dx, ddx, dy, ddy, dz, ddz, dphi, ddphi, dtheta, ddtheta, dpsi, ddpsi)


def rk4_step(X: State, w: Rotors, dt: float, af: Airframe,
             friction: Friction = Friction.QUADRATIC, wind: tuple = (0.0, 0.0, 0.0),
             k: tuple = HEALTHY) -> tuple:
    """One classical Runge-Kutta step of ``dt`` seconds with rotor speeds held (ZOH).

    ``k``: rotor efficiencies during the step (see :func:`inputs`)."""
    u = inputs(w, af, k)  # constant over the step
    q = friction is Friction.QUADRATIC
    k1 = dynamics(X, u, af, q, wind)
    h = 0.5 * dt
    k2 = dynamics([a + h * b for a, b in zip(X, k1)], u, af, q, wind)
    k3 = dynamics([a + h * b for a, b in zip(X, k2)], u, af, q, wind)
    k4 = dynamics([a + dt * b for a, b in zip(X, k3)], u, af, q, wind)
    s = dt / 6.0
    return tuple([a + s * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                  for a, b1, b2, b3, b4 in zip(X, k1, k2, k3, k4)])


def ground_contact(X: State, w: Rotors, af: Airframe, k: tuple = HEALTHY) -> tuple[tuple, bool]:
    """Correction 5: the ground at z = 0. Returns the constrained state and ``landed``.

    The vehicle cannot sink below z = 0. While it touches the ground and its thrust cannot
    lift it (vertical thrust <= weight), it rests: level, no velocity, no rotation, heading
    kept. Once thrust exceeds weight the constraint releases and it lifts off. ``k``: rotor
    efficiencies (see :func:`inputs`).
    """
    x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
    if z > 0.0:
        return X, False
    u1 = af.b * (k[0] * (w[0] * w[0]) + k[1] * (w[1] * w[1]) + k[2] * (w[2] * w[2])
                 + k[3] * (w[3] * w[3]))  # the thrust the rotors really give
    lifting = u1 * math.cos(phi) * math.cos(theta) > af.m * af.g
    if lifting and dz >= 0.0:
        return (x, dx, y, dy, 0.0, dz, phi, dphi, theta, dtheta, psi, dpsi), False
    return (x, 0.0, y, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, psi, 0.0), True
