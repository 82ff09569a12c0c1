"""The GNSS receiver: fixes at its rate, late by its latency, with white and correlated error.

At each epoch t_k (``rate``, default 10 Hz) the receiver measures, NED:

    pos = p(t_k) + e_k + sigma_h n (north, east), sigma_v n (down)
    e_k = a e_{k-1} + sqrt(1 - a^2) s n,  a = exp(-dt_k / drift_tau)   (Gauss-Markov, per axis;
                                                                       s = drift_h or drift_v)
    vel = v(t_k) + vel_noise n

and delivers it ``latency`` later (a delay line: the first control period at or after
t_k + latency), as lat/lon/alt around the home (:func:`sil_contract.frames.ned_to_geodetic`)
with fix 3D, ``satellites`` and the accuracies it would report (eph = max(eph_floor,
sqrt(sigma_h^2 + drift_h^2)), epv and sacc alike). Injected OFF: fixes keep coming with no
fix (GPS_FIX_TYPE NONE, no satellites, position 0), as a receiver without signal reports.

A scheduled glitch (ArduPilot SITL's ``SIM_GPS_GLITCH_X/Y/Z``): the fixes measured at an
epoch in [glitch_time, glitch_time + glitch_duration) (duration 0: to the end) are off by
(glitch_north, glitch_east, glitch_down) m, velocity untouched, delivered ``latency`` later
like every fix; off (no offset) by default, and then not a float of the fixes changes.
Pure, seeded by the generator given; sources of the defaults in docs/sensors.md.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sil_contract.frames import ned_to_geodetic
from sil_contract.sensing import GPS_FIX_3D, GPS_FIX_NONE, GpsSample
from simulator.sensorfault import OFF, EpochFault, Epochs
from simulator.sensorparams import spec


@dataclass(frozen=True)
class GpsParams:
    """The [gps] section of a world file (defaults: an ideal receiver at 10 Hz, 110 ms late)."""

    rate: float = spec(10.0, 1.0, 50.0, "Hz", "fixes per second")
    latency: float = spec(0.11, 0.0, 1.0, "s", "age of a fix when it is delivered")
    noise_h: float = spec(0.0, 0.0, 100.0, "m", "white horizontal position noise, 1 sigma per axis")
    noise_v: float = spec(0.0, 0.0, 100.0, "m", "white vertical position noise, 1 sigma")
    drift_h: float = spec(0.0, 0.0, 100.0, "m", "correlated horizontal error (Gauss-Markov), 1 sigma per axis")
    drift_v: float = spec(0.0, 0.0, 100.0, "m", "correlated vertical error (Gauss-Markov), 1 sigma")
    drift_tau: float = spec(60.0, 0.1, 3600.0, "s", "correlation time of the correlated error")
    vel_noise_h: float = spec(0.0, 0.0, 10.0, "m/s", "horizontal velocity noise, 1 sigma per axis")
    vel_noise_v: float = spec(0.0, 0.0, 10.0, "m/s", "vertical velocity noise, 1 sigma")
    satellites: int = spec(10, 0, 64, "", "satellites used")
    eph_floor: float = spec(0.5, 0.0, 100.0, "m", "lowest horizontal accuracy the receiver reports")
    epv_floor: float = spec(0.8, 0.0, 100.0, "m", "lowest vertical accuracy the receiver reports")
    sacc_floor: float = spec(0.1, 0.0, 10.0, "m/s", "lowest speed accuracy the receiver reports")
    glitch_north: float = spec(0.0, -1000.0, 1000.0, "m", "scheduled glitch: position offset north")
    glitch_east: float = spec(0.0, -1000.0, 1000.0, "m", "scheduled glitch: position offset east")
    glitch_down: float = spec(0.0, -1000.0, 1000.0, "m", "scheduled glitch: position offset down")
    glitch_time: float = spec(0.0, 0.0, 1e6, "s", "sim time the glitch starts (fixes measured from then on)")
    glitch_duration: float = spec(0.0, 0.0, 1e6, "s", "how long the glitch lasts; 0 = to the end")

    @property
    def glitch(self) -> tuple | None:
        """The glitch's NED offset [m], None when there is none."""
        g = (self.glitch_north, self.glitch_east, self.glitch_down)
        return g if any(g) else None

    def glitched(self, t: float) -> bool:
        """Whether the fix measured at the epoch ``t`` carries the glitch."""
        start, d = self.glitch_time, self.glitch_duration
        return self.glitch is not None and t >= start - 1e-9 and (d == 0.0 or t < start + d - 1e-9)


NO_FIX = GpsSample(GPS_FIX_NONE, 0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), 99.99, 99.99, 99.99)


class Gps:
    def __init__(self, p: GpsParams, rng: np.random.Generator, home: tuple, fault_rng: np.random.Generator):
        self.p, self.rng, self.home = p, rng, tuple(home)
        self.epochs = Epochs(p.rate)
        self.err = (0.0, 0.0, 0.0)  # the correlated error, NED [m]
        a = math.exp(-1.0 / (p.rate * p.drift_tau))
        self._a, self._b = a, math.sqrt(1.0 - a * a)
        self._noisy = any(x > 0.0 for x in (p.noise_h, p.noise_v, p.drift_h, p.drift_v, p.vel_noise_h,
                                             p.vel_noise_v))
        if p.drift_h > 0.0 or p.drift_v > 0.0:  # the correlated error starts in its stationary spread
            n = rng.standard_normal(3)
            self.err = (p.drift_h * float(n[0]), p.drift_h * float(n[1]), p.drift_v * float(n[2]))
        self.eph = max(p.eph_floor, math.sqrt(p.noise_h ** 2 + p.drift_h ** 2))
        self.epv = max(p.epv_floor, math.sqrt(p.noise_v ** 2 + p.drift_v ** 2))
        self.sacc = max(p.sacc_floor, p.vel_noise_h)
        self.line: deque = deque()  # (due time, fix): the receiver's latency
        self.fault = EpochFault(fault_rng, garbage=100.0, wrong=5.0)
        self._glitch = p.glitch is not None

    def read(self, pos_ned: tuple, vel_ned: tuple, offset: tuple | None = None) -> GpsSample:
        """One fix at ``pos_ned``, ``vel_ned`` (NED) with the receiver's errors; ``offset``: a
        glitch's NED offset [m] on the position."""
        p = self.p
        pos, vel = list(pos_ned), list(vel_ned)
        if self._noisy:
            n = self.rng.standard_normal(9)
            a, b, e = self._a, self._b, self.err
            self.err = e = (a * e[0] + b * p.drift_h * float(n[0]), a * e[1] + b * p.drift_h * float(n[1]),
                            a * e[2] + b * p.drift_v * float(n[2]))
            pos = [pos[0] + e[0] + p.noise_h * float(n[3]), pos[1] + e[1] + p.noise_h * float(n[4]),
                   pos[2] + e[2] + p.noise_v * float(n[5])]
            vel = [vel[0] + p.vel_noise_h * float(n[6]), vel[1] + p.vel_noise_h * float(n[7]),
                   vel[2] + p.vel_noise_v * float(n[8])]
        if offset is not None:
            pos = [pos[0] + offset[0], pos[1] + offset[1], pos[2] + offset[2]]
        lat, lon, alt = ned_to_geodetic(self.home, (pos[0], pos[1], pos[2]))
        return GpsSample(GPS_FIX_3D, p.satellites, lat, lon, alt, (vel[0], vel[1], vel[2]),
                         self.eph, self.epv, self.sacc)

    def sample(self, t: float, X: tuple) -> GpsSample | None:
        """The fix this control period delivers (None: no new one), for the paper state ``X``."""
        if self.epochs.due(t):
            p = self.p
            offset = p.glitch if self._glitch and p.glitched(t) else None
            self.line.append((t + p.latency, self.read((X[0], -X[2], -X[4]), (X[1], -X[3], -X[5]), offset)))
        out = None
        line = self.line
        while line and line[0][0] <= t + 1e-9:
            out = line.popleft()[1]
        if self.fault.mode == 0:
            return out
        if self.fault.mode == OFF:
            return None if out is None else NO_FIX
        return self.fault.filter(t, out, self._garble, self._offset)

    def _garble(self, s: GpsSample, sigma: float) -> GpsSample:
        n = self.fault.rng.standard_normal(6)
        lat, lon, alt = ned_to_geodetic((s.lat, s.lon, s.alt), tuple(sigma * float(x) for x in n[:3]))
        return s._replace(lat=lat, lon=lon, alt=alt, vel=tuple(v + 0.1 * sigma * float(x)
                                                               for v, x in zip(s.vel, n[3:])))

    @staticmethod
    def _offset(s: GpsSample, north: float) -> GpsSample:
        lat, lon, alt = ned_to_geodetic((s.lat, s.lon, s.alt), (north, 0.0, 0.0))
        return s._replace(lat=lat, lon=lon, alt=alt)
