"""Wind: constant mean vector + Dryden turbulence (MIL-F-8785C low altitude) + optional gust.

The air velocity returned acts through the plant's air-relative drag (docs/model.md
"Correction 3 (air-relative drag)").
All vectors NWU [m/s]. Pure apart from the seeded ``numpy`` generator it owns.

Dryden, MIL-F-8785C low-altitude forms (h in feet, 10 ft <= h <= 1000 ft):

    sigma_w = 0.1 W20,   sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
    L_w = h,             L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    Phi_u(w) = sigma_u^2 (2 L_u / pi V) / (1 + (L_u w / V)^2)
    Phi_v(w) = sigma_v^2 (L_v / pi V) (1 + 3 (L_v w / V)^2) / (1 + (L_v w / V)^2)^2   (w alike)

W20 is the wind speed at 20 ft: 15 kt light, 30 kt moderate, 45 kt severe (the standard's
intensity levels). u is along the mean wind, v lateral, w vertical; V is the speed at which
the frozen turbulence field passes the vehicle (Taylor's hypothesis): the mean wind speed,
floored at 1 m/s for a hovering vehicle in calm air.

Discretisation at the control period (turbulence is held over it, like the rotor command):
u is a first-order Gauss-Markov process, exact; v and w realise
(1 + sqrt(3) T s) / (1 + T s)^2 = sqrt(3)/(1 + T s) + (1 - sqrt(3))/(1 + T s)^2 with two
cascaded discrete first-order lags, scaled so the stationary deviation is exactly sigma
(discrete Lyapunov equation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FT = 0.3048  # m per foot
KT = 0.514444  # m/s per knot
W20 = {"none": 0.0, "light": 15 * KT, "moderate": 30 * KT, "severe": 45 * KT}  # MIL-F-8785C


@dataclass(frozen=True)
class Gust:
    """A "1 - cosine" discrete gust: v = A/2 (1 - cos(2 pi (t - start)/duration)) in its window."""

    start: float  # sim time the gust begins [s]
    duration: float  # its length [s]
    amplitude: tuple  # peak air velocity added, NWU [m/s]

    def at(self, t: float) -> tuple:
        if not (self.start <= t <= self.start + self.duration) or self.duration <= 0:
            return (0.0, 0.0, 0.0)
        k = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - self.start) / self.duration))
        return tuple(k * a for a in self.amplitude)


def dryden_scales(altitude: float, w20: float) -> tuple[tuple, tuple]:
    """(sigma_u, sigma_v, sigma_w) [m/s] and (L_u, L_v, L_w) [m] at ``altitude`` [m]."""
    h = min(max(altitude / FT, 10.0), 1000.0)  # the low-altitude forms' range [ft]
    k = 0.177 + 0.000823 * h
    sw = 0.1 * w20
    su = sw / k ** 0.4
    lu = h / k ** 1.2 * FT
    return (su, su, sw), (lu, lu, h * FT)


class _Lag2:
    """sigma-scaled discrete realisation of (1 + sqrt(3) T s)/(1 + T s)^2 driven by N(0, 1)."""

    def __init__(self, T: float, dt: float, sigma: float):
        a = math.exp(-dt / T)
        self.a, self.b = a, 1.0 - a
        r3 = math.sqrt(3.0)
        self.c = (r3, 1.0 - r3)
        A = np.array([[a, 0.0], [1.0 - a, a]])
        B = np.array([[1.0 - a], [0.0]])
        P = np.linalg.solve(np.eye(4) - np.kron(A, A), (B @ B.T).reshape(4)).reshape(2, 2)
        C = np.array(self.c)
        std = math.sqrt(float(C @ P @ C))
        self.gain = sigma / std if std > 0 else 0.0
        self.x1 = self.x2 = 0.0

    def step(self, n: float) -> float:
        self.x2 = self.a * self.x2 + self.b * self.x1
        self.x1 = self.a * self.x1 + self.b * n
        return self.gain * (self.c[0] * self.x1 + self.c[1] * self.x2)


class Wind:
    """Air velocity at sim time t: mean + turbulence + gust, NWU [m/s]."""

    def __init__(self, mean: tuple = (0.0, 0.0, 0.0), w20: float = 0.0, altitude: float = 3.0,
                 gust: Gust | None = None, dt: float = 0.004,
                 rng: np.random.Generator | None = None):
        self.mean = tuple(float(v) for v in mean)
        self.gust = gust
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.turbulent = w20 > 0.0
        sig, L = dryden_scales(altitude, w20)
        self.sigma, self.scale = sig, L
        V = max(math.hypot(self.mean[0], self.mean[1]), 1.0)
        h = math.hypot(self.mean[0], self.mean[1])
        # turbulence axes: u along the mean wind (x when calm), v to its left, w up
        self.along = (self.mean[0] / h, self.mean[1] / h) if h > 1e-9 else (1.0, 0.0)
        a = math.exp(-dt / (L[0] / V))
        self._au, self._bu = a, sig[0] * math.sqrt(1.0 - a * a)
        self._u = 0.0
        self._v = _Lag2(L[1] / V, dt, sig[1])
        self._w = _Lag2(L[2] / V, dt, sig[2])
        if self.turbulent:  # start in the stationary distribution, not at zero
            self._u = sig[0] * float(self.rng.standard_normal())
        self._draws: list = []  # N(0, 1) triples of the periods to come (see sample)

    def sample(self, t: float) -> tuple:
        """Advance the turbulence by one period and return the air velocity for it."""
        vx, vy, vz = self.mean
        if self.turbulent:
            if not self._draws:  # 256 periods' draws at once: the same numbers in the same order
                self._draws = self.rng.standard_normal((256, 3)).tolist()[::-1]
            n = self._draws.pop()
            self._u = self._au * self._u + self._bu * n[0]
            v = self._v.step(n[1])
            w = self._w.step(n[2])
            cx, cy = self.along
            vx += self._u * cx - v * cy
            vy += self._u * cy + v * cx
            vz += w
        if self.gust is not None:
            g = self.gust.at(t)
            vx, vy, vz = vx + g[0], vy + g[1], vz + g[2]
        return (vx, vy, vz)
