"""Sensor noise and bias on the state sample the autopilot receives (the truth stream stays exact).

``measure(X) = X + bias + sigma * N(0, 1)``: Gaussian, independent per quantity and sample,
from a seeded ``numpy`` generator, plus a constant bias per state entry (paper eq. 15 order,
e.g. a position offset of the position source, an attitude offset of a misaligned IMU).
The noise draws do not depend on the bias, so switching a bias on leaves the noise
realisation as it was. The sample
stands for what a PX4-class estimator outputs (EKF2 fusing IMU + position source), so the
sigmas are estimator-output levels, not raw-sensor levels; sources of the defaults are in
``simulator/worlds/moderate.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseSigma:
    pos: float = 0.0  # position [m]
    vel: float = 0.0  # velocity [m/s]
    att: float = 0.0  # Euler angles [rad]
    rate: float = 0.0  # Euler-angle rates [rad/s]

    @property
    def enabled(self) -> bool:
        return any(s > 0.0 for s in (self.pos, self.vel, self.att, self.rate))

    def per_state(self) -> np.ndarray:
        """Sigma of each of the 12 state entries (paper eq. 15 order)."""
        p, v, a, r = self.pos, self.vel, self.att, self.rate
        return np.array([p, v, p, v, p, v, a, r, a, r, a, r])


NO_BIAS = (0.0,) * 12
_BLOCK = 256  # samples of noise drawn per call of the generator


def bias_vector(pos: tuple = (0.0, 0.0, 0.0), att: tuple = (0.0, 0.0, 0.0),
                rate: tuple = (0.0, 0.0, 0.0), vel: tuple = (0.0, 0.0, 0.0)) -> tuple:
    """A 12-entry bias (paper eq. 15 order) from position, velocity, angle and rate parts (NWU)."""
    out = []
    for i in range(3):
        out += [float(pos[i]), float(vel[i])]
    for i in range(3):
        out += [float(att[i]), float(rate[i])]
    return tuple(out)


class Sensors:
    """Adds noise and bias to a paper state; identity (and no random draws) when every sigma
    and every bias is 0."""

    def __init__(self, sigma: NoiseSigma, rng: np.random.Generator | None = None,
                 bias: tuple = NO_BIAS):
        if len(bias) != 12:
            raise ValueError(f"sensor bias must have 12 entries (paper state), got {len(bias)}")
        self.sigma = sigma
        self._s = sigma.per_state()
        self.bias = tuple(float(b) for b in bias)
        self._biased = any(b != 0.0 for b in self.bias)
        self._noisy = sigma.enabled
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._rows: list = []  # noise of the samples to come, drawn in blocks (see measure)

    def measure(self, X: tuple) -> tuple:
        if self._biased:
            X = tuple([x + b for x, b in zip(X, self.bias)])
        if not self._noisy:
            return X
        if not self._rows:
            # 12 draws per sample, drawn for 256 samples at once: the generator gives the same
            # numbers in the same order as one call per sample (and nothing else draws from it)
            self._rows = (self.rng.standard_normal((_BLOCK, 12)) * self._s).tolist()[::-1]
        n = self._rows.pop()
        return tuple([x + e for x, e in zip(X, n)])
