"""Sensor noise on the state sample the autopilot receives (the truth stream stays exact).

Gaussian, independent per quantity and sample, from a seeded ``numpy`` generator. The sample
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


class Sensors:
    """Adds noise to a paper state; identity (and no random draws) when every sigma is 0."""

    def __init__(self, sigma: NoiseSigma, rng: np.random.Generator | None = None):
        self.sigma = sigma
        self._s = sigma.per_state()
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def measure(self, X: tuple) -> tuple:
        if not self.sigma.enabled:
            return X
        n = self.rng.standard_normal(12) * self._s
        return tuple(float(x + e) for x, e in zip(X, n))
