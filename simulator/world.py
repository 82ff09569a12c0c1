"""The simulated world for one vehicle: plant state, clock, motor limits, ground.

Pure (no I/O): the lockstep shell in ``simulator.__main__`` feeds it rotor commands once per
control period and publishes what it returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sil.airframe import Airframe
from simulator.plant import HOVER_STATE, Friction, State, ground_contact, rk4_step


@dataclass
class World:
    """Plant + clock. ``physics_rate`` RK4 steps per second, ``substeps`` per control period."""

    airframe: Airframe
    physics_rate: float = 1000.0  # RK4 steps per sim second [Hz]
    control_rate: float = 250.0  # state samples (and actuator answers) per sim second [Hz]
    friction: Friction = Friction.QUADRATIC
    X: State = HOVER_STATE  # paper state, eq. 15 (starts resting on the ground at the origin)
    w: tuple = (0.0, 0.0, 0.0, 0.0)  # rotor speeds acting now [rad/s]
    landed: bool = True  # ground contact
    step_count: int = 0  # physics steps since start
    substeps: int = field(init=False)  # physics steps per control period

    def __post_init__(self) -> None:
        ratio = self.physics_rate / self.control_rate
        self.substeps = round(ratio)
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-9:
            raise ValueError(f"physics rate {self.physics_rate:g} Hz must be a whole multiple "
                             f"of the control rate {self.control_rate:g} Hz")
        self.dt = 1.0 / self.physics_rate

    @property
    def t(self) -> float:
        """Sim time [s], exact multiple of the physics step (no accumulated rounding)."""
        return self.step_count * self.dt

    def clamp_rotors(self, w_cmd: tuple) -> tuple:
        """The motors' physical range: 0 (stopped) .. w_max. The autopilot owns idle speed."""
        hi = self.airframe.w_max
        return tuple(0.0 if not (wi > 0.0) else (hi if wi > hi else wi) for wi in w_cmd)

    def advance(self, w_cmd: tuple, wind: tuple = (0.0, 0.0, 0.0)) -> None:
        """Integrate one control period with ``w_cmd`` held (zero-order hold)."""
        self.w = self.clamp_rotors(w_cmd)
        af, X, w, dt, fr = self.airframe, self.X, self.w, self.dt, self.friction
        landed = self.landed
        for _ in range(self.substeps):
            X = rk4_step(X, w, dt, af, fr, wind)
            X, landed = ground_contact(X, w, af)
        self.X, self.landed = X, landed
        self.step_count += self.substeps
