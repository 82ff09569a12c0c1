"""The paper's quadrotor plant (eqs. 7, 13, 14: docs/model.md "Plant", with its corrections 1-5).

Pure functions over plain floats and tuples, compiled on the hot path (sil_runtime.jit):
the kernels (``_inputs``, ``_dynamics``, ``rk4``, ``ground``, ``motor_step``,
``clamp_rotors``, :func:`advance_period`) take the airframe as ``Airframe.vector`` (``P``)
and the friction form as a flag; the public functions below (:func:`inputs`,
:func:`derivatives`, :func:`rk4_step`, :func:`ground_contact`) take an
:class:`~sil_contract.airframe.Airframe` and call the same kernels, so the tests check what
flies. The state is paper eq. 15, world NWU, ZYX Euler (:class:`~sil_contract.state.State`);
any 12 floats in that order are accepted.
"""

from __future__ import annotations

import math

from sil_contract.airframe import (B, CAX, CAY, CAZ, CDX, CDY, CDZ, COM_X, COM_Y, D, G, IX, IY, IZ, JR, L, M,
                                   VECTOR_TYPE, W_MAX, Airframe)
from sil_runtime.jit import hot
from sil_contract.state import State
from simulator.faults import HEALTHY
from simulator.friction import Friction

Rotors = tuple  # 4 rotor speeds w1..w4 [rad/s]
NEVER = 2 ** 62  # a physics step no run reaches (no fault onset)

_T3, _T4, _T12 = "UniTuple(float64, 3)", "UniTuple(float64, 4)", "UniTuple(float64, 12)"
_P = VECTOR_TYPE


# --- kernels ----------------------------------------------------------------------------------

@hot
def _inputs(w: tuple, P: tuple, k: tuple) -> tuple:
    """Rotor speeds -> (u1, u2, u3, u4, Omega_r) of eq. 17 and eq. 12 (see :func:`inputs`)."""
    w1, w2, w3, w4 = w
    k1, k2, k3, k4 = k
    s1, s2, s3, s4 = k1 * (w1 * w1), k2 * (w2 * w2), k3 * (w3 * w3), k4 * (w4 * w4)
    u1 = P[B] * (s1 + s2 + s3 + s4)
    u2 = P[L] * P[B] * (s4 - s2) - P[COM_Y] * u1
    u3 = P[L] * P[B] * (s3 - s1) + P[COM_X] * u1
    u4 = P[D] * (s1 - s2 + s3 - s4)
    omega_r = w1 - w2 + w3 - w4
    return u1, u2, u3, u4, omega_r


@hot
def _dynamics(X: tuple, u: tuple, P: tuple, quadratic: bool, wind: tuple) -> tuple:
    """dX/dt of eq. 14 for inputs ``u = (u1, u2, u3, u4, Omega_r)``."""
    _, dx, _, dy, _, dz, phi, dphi, theta, dtheta, psi, dpsi = X
    u1, u2, u3, u4, omega_r = u
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    ux = cpsi * sth * cphi + spsi * sphi
    uy = spsi * sth * cphi - cpsi * sphi
    m = P[M]
    a = u1 / m
    # correction 3: drag acts on the air-relative velocity
    ddx = a * ux - (P[CDX] / m) * (dx - wind[0])
    ddy = a * uy - (P[CDY] / m) * (dy - wind[1])
    ddz = a * cth * cphi - (P[CDZ] / m) * (dz - wind[2]) - P[G]
    if quadratic:
        fx, fy, fz = dphi * abs(dphi), dtheta * abs(dtheta), dpsi * abs(dpsi)
    else:
        fx, fy, fz = dphi * dphi, dtheta * dtheta, dpsi * dpsi
    Ix, Iy, Iz, Jr = P[IX], P[IY], P[IZ], P[JR]
    # correction 1: roll coupling is -(Iz - Iy)/Ix (Euler's equation)
    ddphi = (u2 - P[CAX] * fx - Jr * omega_r * dtheta - (Iz - Iy) * dtheta * dpsi) / Ix
    ddtheta = (u3 - P[CAY] * fy + Jr * omega_r * dphi - (Ix - Iz) * dphi * dpsi) / Iy
    ddpsi = (u4 - P[CAZ] * fz - (Iy - Ix) * dphi * dtheta) / Iz
    return (dx, ddx, dy, ddy, dz, ddz, dphi, ddphi, dtheta, ddtheta, dpsi, ddpsi)


@hot
def _axpy(X: tuple, h: float, d: tuple) -> tuple:
    """X + h d, element by element (an RK4 stage's state)."""
    return (X[0] + h * d[0], X[1] + h * d[1], X[2] + h * d[2], X[3] + h * d[3],
            X[4] + h * d[4], X[5] + h * d[5], X[6] + h * d[6], X[7] + h * d[7],
            X[8] + h * d[8], X[9] + h * d[9], X[10] + h * d[10], X[11] + h * d[11])


@hot
def _stage(a: float, s: float, b1: float, b2: float, b3: float, b4: float) -> float:
    return a + s * (b1 + 2.0 * b2 + 2.0 * b3 + b4)


@hot
def rk4(X: tuple, w: tuple, dt: float, P: tuple, quadratic: bool, wind: tuple, k: tuple) -> tuple:
    """One classical Runge-Kutta step of ``dt`` seconds with rotor speeds held (ZOH)."""
    u = _inputs(w, P, k)  # constant over the step
    k1 = _dynamics(X, u, P, quadratic, wind)
    h = 0.5 * dt
    k2 = _dynamics(_axpy(X, h, k1), u, P, quadratic, wind)
    k3 = _dynamics(_axpy(X, h, k2), u, P, quadratic, wind)
    k4 = _dynamics(_axpy(X, dt, k3), u, P, quadratic, wind)
    s = dt / 6.0
    return (_stage(X[0], s, k1[0], k2[0], k3[0], k4[0]), _stage(X[1], s, k1[1], k2[1], k3[1], k4[1]),
            _stage(X[2], s, k1[2], k2[2], k3[2], k4[2]), _stage(X[3], s, k1[3], k2[3], k3[3], k4[3]),
            _stage(X[4], s, k1[4], k2[4], k3[4], k4[4]), _stage(X[5], s, k1[5], k2[5], k3[5], k4[5]),
            _stage(X[6], s, k1[6], k2[6], k3[6], k4[6]), _stage(X[7], s, k1[7], k2[7], k3[7], k4[7]),
            _stage(X[8], s, k1[8], k2[8], k3[8], k4[8]), _stage(X[9], s, k1[9], k2[9], k3[9], k4[9]),
            _stage(X[10], s, k1[10], k2[10], k3[10], k4[10]),
            _stage(X[11], s, k1[11], k2[11], k3[11], k4[11]))


@hot
def ground(X: tuple, w: tuple, P: tuple, k: tuple) -> tuple:
    """Correction 5, the ground at z = 0 (see :func:`ground_contact`) -> (state, landed)."""
    x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
    if z > 0.0:
        return X, False
    u1 = P[B] * (k[0] * (w[0] * w[0]) + k[1] * (w[1] * w[1]) + k[2] * (w[2] * w[2])
                 + k[3] * (w[3] * w[3]))  # the thrust the rotors really give
    lifting = u1 * math.cos(phi) * math.cos(theta) > P[M] * P[G]
    if lifting and dz >= 0.0:
        return (x, dx, y, dy, 0.0, dz, phi, dphi, theta, dtheta, psi, dpsi), False
    return (x, 0.0, y, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, psi, 0.0), True


@hot
def _lag(a: float, c: float, k: float) -> float:
    return a + (c - a) * k


@hot(f"{_T4}({_T4}, {_T4}, float64)")
def motor_step(w: tuple, cmd: tuple, k: float) -> tuple:
    """Each rotor's first-order lag over one physics step (:mod:`simulator.motors`); k = 1:
    instantaneous motors (w = cmd)."""
    if k == 1.0:
        return cmd
    return (_lag(w[0], cmd[0], k), _lag(w[1], cmd[1], k), _lag(w[2], cmd[2], k), _lag(w[3], cmd[3], k))


@hot
def _clamp_rotor(wi: float, hi: float) -> float:
    return 0.0 if not (wi > 0.0) else (hi if wi > hi else wi)


@hot(f"{_T4}({_T4}, float64)")
def clamp_rotors(cmd: tuple, w_max: float) -> tuple:
    """The motors' physical range: 0 (stopped) .. w_max; NaN stops the rotor."""
    return (_clamp_rotor(cmd[0], w_max), _clamp_rotor(cmd[1], w_max), _clamp_rotor(cmd[2], w_max),
            _clamp_rotor(cmd[3], w_max))


@hot
def _hold(stuck: bool, old: float, new: float) -> float:
    return old if stuck else new


@hot
def physics_step(X: tuple, w: tuple, cmd: tuple, step: int, dt: float, k_motor: float, P: tuple,
                 quadratic: bool, wind: tuple, k_base: tuple, k_fault: tuple, onset: int,
                 k_injected: tuple, stuck: tuple) -> tuple:
    """Physics step number ``step`` of :func:`advance_period` (and of the IMU's twin,
    :func:`simulator.imu.advance_period_imu`): the rotor efficiencies of that step, each
    motor's lag toward the (clamped) ``cmd``, RK4 and ground contact. Returns (X, w, landed)."""
    kk = k_fault if step >= onset else k_base
    k = (kk[0] * k_injected[0], kk[1] * k_injected[1], kk[2] * k_injected[2], kk[3] * k_injected[3])
    w_new = motor_step(w, cmd, k_motor)
    w = (_hold(stuck[0], w[0], w_new[0]), _hold(stuck[1], w[1], w_new[1]),
         _hold(stuck[2], w[2], w_new[2]), _hold(stuck[3], w[3], w_new[3]))
    X = rk4(X, w, dt, P, quadratic, wind, k)
    X, landed = ground(X, w, P, k)
    return X, w, landed


@hot(f"Tuple(({_T12}, {_T4}, boolean))({_T12}, {_T4}, boolean, {_T4}, int64, int64, float64, float64,"
     f" {_P}, boolean, {_T3}, {_T4}, {_T4}, int64, {_T4}, UniTuple(boolean, 4))")
def advance_period(X: tuple, w: tuple, landed: bool, cmd: tuple, step0: int, n: int, dt: float,
                   k_motor: float, P: tuple, quadratic: bool, wind: tuple, k_base: tuple,
                   k_fault: tuple, onset: int, k_injected: tuple, stuck: tuple) -> tuple:
    """One control period: ``n`` physics steps from step ``step0`` with the command ``cmd``
    held, each motor lag, RK4 and ground contact. The rotor efficiencies are ``k_base``
    before physics step ``onset`` and ``k_fault`` from it on, times ``k_injected`` (the
    injected faults, :class:`simulator.faults.RotorHealth`); a ``stuck`` rotor keeps its
    speed. Returns (X, w, landed)."""
    cmd = clamp_rotors(cmd, P[W_MAX])
    for i in range(n):
        X, w, landed = physics_step(X, w, cmd, step0 + i, dt, k_motor, P, quadratic, wind, k_base, k_fault,
                                    onset, k_injected, stuck)
    return X, w, landed


# --- the public functions (an Airframe and a Friction; the same kernels) -----------------------

def inputs(w: Rotors, af: Airframe, k: tuple = HEALTHY) -> tuple[float, float, float, float, float]:
    """Rotor speeds -> (u1, u2, u3, u4, Omega_r) of eq. 17 and eq. 12.

    ``k``: efficiency of each rotor (thrust and reaction torque alike). The thrusts act at
    the rotors while the state is at the centre of mass, offset by (com_x, com_y) in the
    body frame: the torque of the thrusts about it adds -com_y u1 to roll and +com_x u1 to
    pitch. k = 1 and a zero offset are eq. 17 bit for bit.
    """
    return _inputs(tuple(w), af.vector, tuple(k))


def derivatives(X: State, w: Rotors, af: Airframe, friction: Friction = Friction.QUADRATIC,
                wind: tuple = (0.0, 0.0, 0.0)) -> tuple:
    """dX/dt of eq. 14 for constant rotor speeds ``w`` and wind ``wind`` (NWU, m/s)."""
    P = af.vector
    return _dynamics(tuple(X), _inputs(tuple(w), P, HEALTHY), P, friction is Friction.QUADRATIC, tuple(wind))


def dynamics(X: State, u: tuple, af: Airframe, quadratic: bool, wind: tuple) -> tuple:
    """dX/dt of eq. 14 for inputs ``u = (u1, u2, u3, u4, Omega_r)`` (see :func:`inputs`)."""
    return _dynamics(tuple(X), tuple(u), af.vector, quadratic, tuple(wind))


def rk4_step(X: State, w: Rotors, dt: float, af: Airframe,
             friction: Friction = Friction.QUADRATIC, wind: tuple = (0.0, 0.0, 0.0),
             k: tuple = HEALTHY) -> tuple:
    """One classical Runge-Kutta step of ``dt`` seconds with rotor speeds held (ZOH).

    ``k``: rotor efficiencies during the step (see :func:`inputs`)."""
    return rk4(tuple(X), tuple(w), dt, af.vector, friction is Friction.QUADRATIC, tuple(wind), tuple(k))


def ground_contact(X: State, w: Rotors, af: Airframe, k: tuple = HEALTHY) -> tuple[tuple, bool]:
    """Correction 5: the ground at z = 0. Returns the constrained state and ``landed``.

    The vehicle cannot sink below z = 0. While it touches the ground and its thrust cannot
    lift it (vertical thrust <= weight), it rests: level, no velocity, no rotation, heading
    kept. Once thrust exceeds weight the constraint releases and it lifts off. ``k``: rotor
    efficiencies (see :func:`inputs`).
    """
    return ground(tuple(X), tuple(w), af.vector, tuple(k))
