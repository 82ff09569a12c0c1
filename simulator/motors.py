"""Motor dynamics: first-order lag of each rotor speed toward its command.

    w' = (w_cmd - w) / tau_m       exact over a physics step: w += (w_cmd - w)(1 - e^{-dt/tau_m})

``tau_m = 0`` is the paper's instantaneous motor (w = w_cmd). The speed range 0..w_max is
enforced on the command by :class:`~simulator.world.World` as before.
"""

from __future__ import annotations

import math

from simulator.plant import motor_step


class Motors:
    def __init__(self, tau_m: float, dt: float):
        if not (tau_m >= 0.0 and math.isfinite(tau_m)):
            raise ValueError(f"motor time constant tau_m must be >= 0, got {tau_m}")
        self.tau_m = tau_m
        self.k = 1.0 if tau_m == 0.0 else 1.0 - math.exp(-dt / tau_m)  # per physics step

    def step(self, w: tuple, w_cmd: tuple) -> tuple:
        """The rotor speeds one physics step later (the plant's :func:`~simulator.plant.motor_step`)."""
        return motor_step(tuple(w), tuple(w_cmd), self.k)
