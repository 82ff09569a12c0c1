"""The magnetometer: the Earth's field at the home location, seen in the body frame.

The field in NED from the home's declination D, inclination I and strength F (world-file
parameters; the defaults are the World Magnetic Model's values near PX4 SITL's default home
in Zurich, docs/sensors.md):

    B_ned = F (cos I cos D, cos I sin D, sin I)

and each reading (``rate``, default 100 Hz), FRD [gauss]:

    m = R^T B_ned + offset + motor_interference load + b + sigma n,    b += bias_walk sqrt(1 / rate) n'

with R the body FRD -> NED attitude (:func:`body_field`, compiled), ``offset`` the
hard-iron offset and ``load = mean(w_i^2) / w_hover^2`` (1 in hover): the field of the motor
currents, proportional to the rotor load as ArduPilot SITL's SIM_MAG_MOT is to the battery
current. Pure, seeded by the generator given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sil_contract.sensing import MagSample
from sil_runtime.jit import hot
from simulator.sensorfault import EpochFault, Epochs
from simulator.sensorparams import spec


@dataclass(frozen=True)
class MagParams:
    """The [mag] section of a world file (defaults: an ideal magnetometer at 100 Hz, Zurich's field)."""

    rate: float = spec(100.0, 1.0, 1000.0, "Hz", "readings per second")
    declination_deg: float = spec(3.2, -180.0, 180.0, "deg", "magnetic declination at home (east positive)")
    inclination_deg: float = spec(63.5, -90.0, 90.0, "deg", "magnetic inclination at home (down positive)")
    strength: float = spec(0.48, 0.0, 1.0, "gauss", "total field strength at home")
    noise: float = spec(0.0, 0.0, 1.0, "gauss", "white noise per reading, 1 sigma per axis")
    bias_walk: float = spec(0.0, 0.0, 1.0, "gauss/sqrt(s)", "random walk of the offset")
    offset: tuple = spec((0.0, 0.0, 0.0), -2.0, 2.0, "gauss", "hard-iron offset, FRD")
    motor_interference: tuple = spec((0.0, 0.0, 0.0), -2.0, 2.0, "gauss",
                                     "field of the motor currents at hover load, FRD")


@hot("UniTuple(float64, 3)(float64, float64, float64, UniTuple(float64, 3))")
def body_field(phi: float, theta: float, psi: float, b: tuple) -> tuple:
    """``R^T b``: a NED vector in the body frame FRD of a vehicle at the paper's angles (roll
    phi, pitch -theta, yaw -psi in NED/FRD; :func:`sil_contract.frames.ned_to_frd`, inlined)."""
    sr, cr = math.sin(phi), math.cos(phi)
    sp, cp = math.sin(-theta), math.cos(-theta)
    sy, cy = math.sin(-psi), math.cos(-psi)
    x = cy * cp * b[0] + sy * cp * b[1] - sp * b[2]
    y = (cy * sp * sr - sy * cr) * b[0] + (sy * sp * sr + cy * cr) * b[1] + cp * sr * b[2]
    z = (cy * sp * cr + sy * sr) * b[0] + (sy * sp * cr - cy * sr) * b[1] + cp * cr * b[2]
    return (x, y, z)


def earth_field(p: MagParams) -> tuple:
    """B_ned [gauss] from declination, inclination and strength."""
    d, i = math.radians(p.declination_deg), math.radians(p.inclination_deg)
    return (p.strength * math.cos(i) * math.cos(d), p.strength * math.cos(i) * math.sin(d),
            p.strength * math.sin(i))


class Mag:
    def __init__(self, p: MagParams, rng: np.random.Generator, w_hover: float, fault_rng: np.random.Generator):
        self.p, self.rng = p, rng
        self.B = earth_field(p)
        self.inv_wh2 = 1.0 / (w_hover * w_hover)
        self.epochs = Epochs(p.rate)
        self.bias = (0.0, 0.0, 0.0)
        self._walk = p.bias_walk * math.sqrt(1.0 / p.rate)
        self._noisy = p.noise > 0.0 or self._walk > 0.0
        self.fault = EpochFault(fault_rng, garbage=0.5, wrong=0.2)

    def read(self, X: tuple, w: tuple) -> MagSample:
        p = self.p
        b = body_field(X[6], X[8], X[10], self.B)
        load = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + w[3] * w[3]) * 0.25 * self.inv_wh2
        mi, off, bias = p.motor_interference, p.offset, self.bias
        m0, m1, m2 = (b[0] + off[0] + mi[0] * load + bias[0], b[1] + off[1] + mi[1] * load + bias[1],
                      b[2] + off[2] + mi[2] * load + bias[2])
        if self._noisy:
            n = self.rng.standard_normal(6).tolist()
            s, k = p.noise, self._walk
            m0, m1, m2 = m0 + s * n[0], m1 + s * n[1], m2 + s * n[2]
            self.bias = (bias[0] + k * n[3], bias[1] + k * n[4], bias[2] + k * n[5])
        return MagSample((m0, m1, m2))

    def sample(self, t: float, X: tuple, w: tuple) -> MagSample | None:
        reading = self.read(X, w) if self.epochs.due(t) else None
        if self.fault.mode == 0:
            return reading
        return self.fault.filter(t, reading, self._garble, self._offset)

    def _garble(self, s: MagSample, sigma: float) -> MagSample:
        n = self.fault.rng.standard_normal(3)
        return MagSample(tuple(sigma * float(x) for x in n))

    @staticmethod
    def _offset(s: MagSample, v: float) -> MagSample:
        return MagSample(tuple(x + v for x in s.field))
