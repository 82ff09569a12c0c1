"""The barometer: ISA static pressure at the true altitude, noise, drift, ground effect.

At each of its epochs (``rate``, default 50 Hz) it reads, with h the true altitude AMSL
(the home's altitude plus the height above it) and h_g the height above the ground:

    h_m = h + offset + d + sigma n,          d += drift_walk sqrt(1 / rate) n'  (a random walk)
    p   = p_ISA(h_m) + dp_ge (1 - h_g / h_ge) load   for h_g < h_ge, load = mean(w_i^2) / w_hover^2
    T   = 15 degC - 6.5 K/km h + temperature_offset

``p_ISA(h) = 101325 Pa (1 - 0.0065 h / 288.15)^5.25588`` (the ISA troposphere, as PX4 and
ArduPilot convert), and the reported altitude is its inverse of the measured pressure: the
ground effect (rotor downwash raising the static pressure under a hovering vehicle, what
ArduPilot's GND_EFFECT_COMP compensates) reads as a lower altitude near the ground. Pure,
seeded by the generator given; sources of the defaults in docs/sensors.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sil_contract.sensing import BaroSample
from simulator.sensorfault import EpochFault, Epochs
from simulator.sensorparams import spec

P0, T0, LAPSE, EXP = 101325.0, 288.15, 0.0065, 5.25588  # ISA sea level [Pa], [K], [K/m], g M / (R L)


def isa_pressure(h: float) -> float:
    """ISA static pressure [Pa] at altitude ``h`` [m AMSL] (troposphere)."""
    return P0 * (1.0 - LAPSE * h / T0) ** EXP


def isa_altitude(p: float) -> float:
    """Pressure altitude [m AMSL] of a static pressure ``p`` [Pa] (inverse of :func:`isa_pressure`)."""
    return T0 / LAPSE * (1.0 - (max(p, 1.0) / P0) ** (1.0 / EXP))


@dataclass(frozen=True)
class BaroParams:
    """The [baro] section of a world file (defaults: an ideal barometer at 50 Hz)."""

    rate: float = spec(50.0, 1.0, 1000.0, "Hz", "readings per second")
    noise: float = spec(0.0, 0.0, 100.0, "m", "white noise on the pressure altitude, 1 sigma")
    drift_walk: float = spec(0.0, 0.0, 10.0, "m/sqrt(s)", "random walk of the altitude offset (drift)")
    offset: float = spec(0.0, -1000.0, 1000.0, "m", "constant altitude offset")
    ground_effect_pa: float = spec(0.0, 0.0, 1000.0, "Pa", "static pressure rise at the ground in hover downwash")
    ground_effect_height: float = spec(1.0, 0.01, 10.0, "m", "height where the ground effect has faded out")
    temperature_offset: float = spec(0.0, -50.0, 50.0, "degC", "sensor temperature above the ISA air temperature")


class Baro:
    def __init__(self, p: BaroParams, rng: np.random.Generator, home_alt: float, w_hover: float,
                 fault_rng: np.random.Generator):
        self.p, self.rng, self.home_alt = p, rng, home_alt
        self.inv_wh2 = 1.0 / (w_hover * w_hover)
        self.epochs = Epochs(p.rate)
        self.drift = 0.0
        self._walk = p.drift_walk * math.sqrt(1.0 / p.rate)
        self._noisy = p.noise > 0.0 or self._walk > 0.0
        self.fault = EpochFault(fault_rng, garbage=10.0, wrong=10.0)

    def read(self, h: float, h_ground: float, w: tuple) -> BaroSample:
        """A reading at true altitude ``h`` [m AMSL], ``h_ground`` [m] above the ground."""
        p = self.p
        hm = h + p.offset + self.drift
        if self._noisy:
            n = self.rng.standard_normal(2)
            hm += p.noise * float(n[0])
            self.drift += self._walk * float(n[1])
        pressure = isa_pressure(hm)
        if p.ground_effect_pa > 0.0 and h_ground < p.ground_effect_height:
            load = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + w[3] * w[3]) * 0.25 * self.inv_wh2
            pressure += p.ground_effect_pa * (1.0 - max(h_ground, 0.0) / p.ground_effect_height) * load
        temp = 15.0 - LAPSE * h + p.temperature_offset
        return BaroSample(pressure, temp, isa_altitude(pressure))

    def sample(self, t: float, h: float, h_ground: float, w: tuple) -> BaroSample | None:
        """The reading this control period delivers (None: no new one)."""
        reading = self.read(h, h_ground, w) if self.epochs.due(t) else None
        if self.fault.mode == 0:
            return reading
        return self.fault.filter(t, reading, self._garble, self._offset)

    def _garble(self, s: BaroSample, sigma: float) -> BaroSample:
        return _at_altitude(s, s.alt + sigma * float(self.fault.rng.standard_normal()))

    @staticmethod
    def _offset(s: BaroSample, dh: float) -> BaroSample:
        return _at_altitude(s, s.alt + dh)


def _at_altitude(s: BaroSample, alt: float) -> BaroSample:
    p = isa_pressure(alt)
    return BaroSample(p, s.temperature, isa_altitude(p))
