"""The IMU: gyroscope and accelerometer at the physics rate, integrated over the control period.

What the plant gives (:func:`advance_period_imu`, compiled, the same RK4 steps as
:func:`simulator.plant.advance_period`, bit for bit): at each physics step k (1 kHz) the
true body rate ``w_k`` at the end of the step and the mean specific force over the step,
``f_k = R_k^T ((v_k - v_{k-1}) / dt + g e_up)`` (the ground's reaction included: at rest the
accelerometer reads -g on its z axis, FRD), both FRD, plus the rotors' vibration
(:func:`_vibration`: each rotor's imbalance, a force and a torque rotating at its speed and
in its direction, with an amplitude proportional to w_i^2, from a seeded initial angle).
The kernel sums them over the period, keeps the last step's, and counts the accelerometer
samples at the sensor's range (clipping).

What the sensor adds (:class:`Imu`, per control period of T = n dt), per axis, for the gyro
(the accelerometer alike with its own parameters):

    gyro_k = S M w_k + b + n_k,  n_k ~ N(0, N^2 / dt)    (N: noise density [rad/s/sqrt(Hz)])
    b      = b0 + random walk, b0 ~ N(0, sigma_b0^2) at turn-on; over one period
             b += K sqrt(T) N(0, 1)                       (K: bias random walk [rad/s^2/sqrt(Hz)])
    dang   = sum_k gyro_k dt = S M (sum_k w_k dt) + b T + sum_k n_k dt

with S = diag(1 + scale) and M the misalignment (a small rotation of the sensor axes by
``misalign_deg``, the same for both: one chip). The sum of the n white samples is drawn in
closed form, exactly as distributed (the last sample's noise on its own, the other n - 1
as one normal of variance (n - 1) N^2 / dt), so the period costs 18 normal draws, not 6 n.
The bias moves once per period (its change within 4 ms is below the noise by orders of
magnitude). Sources of the defaults: docs/sensors.md and ``simulator/worlds/moderate.toml``.
Pure: numbers in, numbers out; the random draws come from the generator it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sil_contract.airframe import VECTOR_TYPE, G, W_MAX
from sil_contract.sensing import ImuSample
from sil_runtime.jit import hot
from simulator.plant import clamp_rotors, physics_step
from simulator.sensorfault import PartFault
from simulator.sensorparams import spec

_T3, _T4, _T12 = "UniTuple(float64, 3)", "UniTuple(float64, 4)", "UniTuple(float64, 12)"
_TWO_PI = 2.0 * math.pi
NAN3 = (math.nan,) * 3


@dataclass(frozen=True)
class ImuParams:
    """The [imu] section of a world file (defaults: an ideal IMU at the physics rate)."""

    gyro_noise_density: float = spec(0.0, 0.0, 1.0, "rad/s/sqrt(Hz)", "gyro white noise")
    gyro_bias_walk: float = spec(0.0, 0.0, 1.0, "rad/s^2/sqrt(Hz)", "gyro bias random walk")
    gyro_turn_on_bias: float = spec(0.0, 0.0, 1.0, "rad/s", "gyro bias at power-up, 1 sigma per axis")
    gyro_scale: tuple = spec((0.0, 0.0, 0.0), -0.1, 0.1, "", "gyro scale factor error per axis")
    accel_noise_density: float = spec(0.0, 0.0, 10.0, "m/s^2/sqrt(Hz)", "accelerometer white noise")
    accel_bias_walk: float = spec(0.0, 0.0, 10.0, "m/s^3/sqrt(Hz)", "accelerometer bias random walk")
    accel_turn_on_bias: float = spec(0.0, 0.0, 10.0, "m/s^2", "accelerometer bias at power-up, 1 sigma")
    accel_scale: tuple = spec((0.0, 0.0, 0.0), -0.1, 0.1, "", "accelerometer scale factor error per axis")
    misalign_deg: tuple = spec((0.0, 0.0, 0.0), -10.0, 10.0, "deg",
                               "IMU axes rotated (roll, pitch, yaw) from the body's")
    vibration_accel: float = spec(0.0, 0.0, 100.0, "m/s^2", "rotor vibration amplitude per rotor at hover speed")
    vibration_gyro: float = spec(0.0, 0.0, 10.0, "rad/s", "rotor vibration rate amplitude per rotor at hover speed")
    accel_range: float = spec(156.9, 1.0, 1000.0, "m/s^2", "accelerometer range (clipping), +-16 g")
    temperature: float = spec(25.0, -40.0, 85.0, "degC", "sensor temperature")


# --- kernels ----------------------------------------------------------------------------------

@hot
def _body_rate_frd(X: tuple) -> tuple:
    """Body rates FRD from the paper state's Euler angles and rates (frames.py's relation)."""
    sphi, cphi = math.sin(X[6]), math.cos(X[6])
    sth, cth = math.sin(X[8]), math.cos(X[8])
    dphi, dtheta, dpsi = X[7], X[9], X[11]
    p = dphi - dpsi * sth
    q = dtheta * cphi + dpsi * cth * sphi
    r = -dtheta * sphi + dpsi * cth * cphi
    return (p, -q, -r)


@hot
def _specific_force_frd(Xa: tuple, Xb: tuple, dt: float, g: float) -> tuple:
    """Mean specific force over a step, FRD: R^T (dv/dt + g up), R at the step's end."""
    fx, fy, fz = (Xb[1] - Xa[1]) / dt, (Xb[3] - Xa[3]) / dt, (Xb[5] - Xa[5]) / dt + g
    sphi, cphi = math.sin(Xb[6]), math.cos(Xb[6])
    sth, cth = math.sin(Xb[8]), math.cos(Xb[8])
    spsi, cpsi = math.sin(Xb[10]), math.cos(Xb[10])
    bx = cpsi * cth * fx + spsi * cth * fy - sth * fz
    by = (cpsi * sth * sphi - spsi * cphi) * fx + (spsi * sth * sphi + cpsi * cphi) * fy + cth * sphi * fz
    bz = (cpsi * sth * cphi + spsi * sphi) * fx + (spsi * sth * cphi - cpsi * sphi) * fy + cth * cphi * fz
    return (bx, -by, -bz)


@hot
def _vibration(w: tuple, ph: tuple, vib: tuple) -> tuple:
    """Rotor imbalance: per rotor a force and a torque rotating at its speed (phase ``ph``),
    amplitudes vib[0] [m/s^2] and vib[1] [rad/s] at hover speed, times (w_i / w_hover)^2."""
    ax = ay = az = gx = gy = gz = 0.0
    for i in range(4):
        s = (w[i] * w[i]) * vib[2]
        c, sn = math.cos(ph[i]), math.sin(ph[i])
        if i % 2 == 1:  # rotors 2 and 4 turn the other way (eq. 12's Omega_r = w1 - w2 + w3 - w4)
            sn = -sn
        ax += vib[0] * s * c
        ay += vib[0] * s * sn
        az += 0.5 * vib[0] * s * sn
        gx += vib[1] * s * sn
        gy += vib[1] * s * c
    return (ax, ay, az, gx, gy, gz)


@hot
def _clip(a: float, lim: float) -> float:
    return 1.0 if abs(a) >= lim else 0.0


@hot(f"Tuple(({_T12}, {_T4}, boolean, {_T4}, {_T3}, {_T3}, {_T3}, {_T3}, {_T3}))({_T12}, {_T4}, boolean,"
     f" {_T4}, int64, int64, float64, float64, {VECTOR_TYPE}, boolean, {_T3}, {_T4}, {_T4}, int64, {_T4},"
     f" UniTuple(boolean, 4), {_T4}, {_T4})")
def advance_period_imu(X: tuple, w: tuple, landed: bool, cmd: tuple, step0: int, n: int, dt: float,
                       k_motor: float, P: tuple, quadratic: bool, wind: tuple, k_base: tuple,
                       k_fault: tuple, onset: int, k_injected: tuple, stuck: tuple, phase: tuple,
                       vib: tuple) -> tuple:
    """:func:`simulator.plant.advance_period` (the same steps, the same X bit for bit) plus
    the IMU's truth: ``vib`` = (accel amplitude, gyro amplitude, 1 / w_hover^2, accel range).
    Returns (X, w, landed, rotor phases, sum of body rates * dt, sum of specific forces * dt,
    last body rate, last specific force, clipped samples per axis), all FRD."""
    cmd = clamp_rotors(cmd, P[W_MAX])
    sgx = sgy = sgz = sax = say = saz = 0.0
    cx = cy = cz = 0.0
    gyro = accel = (0.0, 0.0, 0.0)
    for i in range(n):
        X0 = X
        X, w, landed = physics_step(X, w, cmd, step0 + i, dt, k_motor, P, quadratic, wind, k_base, k_fault,
                                    onset, k_injected, stuck)
        phase = ((phase[0] + w[0] * dt) % _TWO_PI, (phase[1] + w[1] * dt) % _TWO_PI,
                 (phase[2] + w[2] * dt) % _TWO_PI, (phase[3] + w[3] * dt) % _TWO_PI)
        v = _vibration(w, phase, vib)
        om = _body_rate_frd(X)
        f = _specific_force_frd(X0, X, dt, P[G])
        gyro = (om[0] + v[3], om[1] + v[4], om[2] + v[5])
        accel = (f[0] + v[0], f[1] + v[1], f[2] + v[2])
        sgx += gyro[0] * dt
        sgy += gyro[1] * dt
        sgz += gyro[2] * dt
        sax += accel[0] * dt
        say += accel[1] * dt
        saz += accel[2] * dt
        cx += _clip(accel[0], vib[3])
        cy += _clip(accel[1], vib[3])
        cz += _clip(accel[2], vib[3])
    return X, w, landed, phase, (sgx, sgy, sgz), (sax, say, saz), gyro, accel, (cx, cy, cz)


@hot
def imu_step_truth(X0: tuple, X: tuple, w: tuple, phase: tuple, vib: tuple, dt: float, g: float) -> tuple:
    """One physics step's IMU truth (the delay-line path of World.advance): (phase, gyro, accel)."""
    phase = ((phase[0] + w[0] * dt) % _TWO_PI, (phase[1] + w[1] * dt) % _TWO_PI,
             (phase[2] + w[2] * dt) % _TWO_PI, (phase[3] + w[3] * dt) % _TWO_PI)
    v = _vibration(w, phase, vib)
    om = _body_rate_frd(X)
    f = _specific_force_frd(X0, X, dt, g)
    return phase, (om[0] + v[3], om[1] + v[4], om[2] + v[5]), (f[0] + v[0], f[1] + v[1], f[2] + v[2])


# --- the sensor -------------------------------------------------------------------------------

def misalignment(deg: tuple) -> tuple:
    """Rows of the rotation body -> sensor axes for small angles (roll, pitch, yaw) [deg]."""
    a, b, c = (math.radians(x) for x in deg)
    sa, ca, sb, cb, sc, cc = math.sin(a), math.cos(a), math.sin(b), math.cos(b), math.sin(c), math.cos(c)
    R = ((cc * cb, cc * sb * sa - sc * ca, cc * sb * ca + sc * sa),
         (sc * cb, sc * sb * sa + cc * ca, sc * sb * ca - cc * sa),
         (-sb, cb * sa, cb * ca))
    return tuple(tuple(R[j][i] for j in range(3)) for i in range(3))  # transpose: body -> sensor


@hot
def _apply(A: tuple, v: tuple) -> tuple:
    """A 3x3 matrix given as 9 floats, row-major, times a vector."""
    return (A[0] * v[0] + A[1] * v[1] + A[2] * v[2],
            A[3] * v[0] + A[4] * v[1] + A[5] * v[2],
            A[6] * v[0] + A[7] * v[1] + A[8] * v[2])


_T9, _T18 = "UniTuple(float64, 9)", "UniTuple(float64, 18)"


@hot(f"Tuple(({_T3}, {_T3}, {_T3}, {_T3}, {_T3}, {_T3}))({_T3}, {_T3}, {_T3}, {_T3}, {_T9}, {_T9}, {_T3},"
     f" {_T3}, {_T18}, float64, float64)")
def imu_measure(sum_g: tuple, sum_a: tuple, last_g: tuple, last_a: tuple, Mg: tuple, Ma: tuple,
                bg: tuple, ba: tuple, e: tuple, T: float, dt: float) -> tuple:
    """The period's readings from its truth (module docstring): (gyro, accel, dang, dvel,
    next gyro bias, next accel bias); ``e``: the period's 18 scaled normal draws."""
    g, a = _apply(Mg, sum_g), _apply(Ma, sum_a)
    lg, la = _apply(Mg, last_g), _apply(Ma, last_a)
    gyro = (lg[0] + bg[0] + e[0], lg[1] + bg[1] + e[1], lg[2] + bg[2] + e[2])
    accel = (la[0] + ba[0] + e[3], la[1] + ba[1] + e[4], la[2] + ba[2] + e[5])
    dang = (g[0] + bg[0] * T + e[0] * dt + e[6], g[1] + bg[1] * T + e[1] * dt + e[7],
            g[2] + bg[2] * T + e[2] * dt + e[8])
    dvel = (a[0] + ba[0] * T + e[3] * dt + e[9], a[1] + ba[1] * T + e[4] * dt + e[10],
            a[2] + ba[2] * T + e[5] * dt + e[11])
    return (gyro, accel, dang, dvel, (bg[0] + e[12], bg[1] + e[13], bg[2] + e[14]),
            (ba[0] + e[15], ba[1] + e[16], ba[2] + e[17]))


_BLOCK = 256
_ZERO18 = (0.0,) * 18


class Imu:
    """The gyro and accelerometer of one vehicle: :meth:`period` turns the plant's truth
    sums into an :class:`~sil_contract.sensing.ImuSample`."""

    def __init__(self, p: ImuParams, rng: np.random.Generator, physics_dt: float, substeps: int,
                 w_hover: float, fault_rngs: tuple):
        self.p, self.rng, self.dt, self.n = p, rng, physics_dt, substeps
        self.T = physics_dt * substeps
        self.vib = (p.vibration_accel, p.vibration_gyro, 1.0 / (w_hover * w_hover), p.accel_range)
        M = misalignment(p.misalign_deg)
        self.Mg = tuple(M[i][j] * (1.0 + p.gyro_scale[i]) for i in range(3) for j in range(3))
        self.Ma = tuple(M[i][j] * (1.0 + p.accel_scale[i]) for i in range(3) for j in range(3))
        b0 = rng.standard_normal(6)  # turn-on biases: the stream's first draws
        self.bg = tuple(float(x) * p.gyro_turn_on_bias for x in b0[:3])
        self.ba = tuple(float(x) * p.accel_turn_on_bias for x in b0[3:])
        self.phase = tuple(float(x) for x in rng.uniform(0.0, _TWO_PI, 4))  # rotor angles [rad]: the
        #            imbalances of rotors at one speed add up to an amplitude set by these phases
        sg, sa = p.gyro_noise_density / math.sqrt(physics_dt), p.accel_noise_density / math.sqrt(physics_dt)
        rest = math.sqrt(max(substeps - 1, 0)) * physics_dt
        rw = math.sqrt(self.T)
        # per period: last-sample noise (gyro, accel), the rest of the period's noise sum, bias steps
        self._scale = np.array([sg] * 3 + [sa] * 3 + [sg * rest] * 3 + [sa * rest] * 3
                               + [p.gyro_bias_walk * rw] * 3 + [p.accel_bias_walk * rw] * 3)
        self._noisy = bool(self._scale.any())
        self._rows: list = []
        self.gyro_fault = PartFault(fault_rngs[0], self.T, 0.5)  # GARBAGE / WRONG default: rad/s
        self.accel_fault = PartFault(fault_rngs[1], self.T, 5.0)  # m/s^2
        self.truth = None  # the last period's kernel output (sums, last samples, clipping)

    def rest_truth(self, X: tuple, g: float) -> tuple:
        """The truth of a period spent as ``X`` is now, still (the sample before any step)."""
        om = _body_rate_frd(X)
        f = _specific_force_frd(X, X, 1.0, g)
        T = self.T
        return (om[0] * T, om[1] * T, om[2] * T), (f[0] * T, f[1] * T, f[2] * T), om, f, (0.0, 0.0, 0.0)

    def period(self, truth: tuple) -> ImuSample:
        sum_g, sum_a, last_g, last_a, clip = truth
        if self._noisy:
            if not self._rows:
                self._rows = [tuple(r) for r in (self.rng.standard_normal((_BLOCK, 18)) * self._scale).tolist()][::-1]
            e = self._rows.pop()
        else:
            e = _ZERO18
        gyro, accel, dang, dvel, self.bg, self.ba = imu_measure(sum_g, sum_a, last_g, last_a, self.Mg, self.Ma,
                                                               self.bg, self.ba, e, self.T, self.dt)
        if self.gyro_fault.mode:
            gyro, dang = self.gyro_fault.apply(gyro, dang)
        if self.accel_fault.mode:
            accel, dvel = self.accel_fault.apply(accel, dvel)
        return ImuSample(self.T, dang, dvel, gyro, accel, self.p.temperature,
                         (int(clip[0]), int(clip[1]), int(clip[2])))
