"""A simple LiPo battery: capacity, open-circuit voltage by charge, sag under load.

The current comes from the rotors' mechanical power: each rotor absorbs its reaction
torque d w^2 times its speed w (eq. 11's drag torque), P = d sum(w^3), divided by a motor +
ESC efficiency and the terminal voltage. For the OS4 airframe in hover (226 rad/s) that is
~35 W mechanical, ~58 W electric, ~5 A at 11.5 V: a 2200 mAh pack hovers ~25 minutes.

Terminal voltage = cells * OCV(state of charge) - current * internal resistance. Pure; the
simulator steps it once per control period and sends it to the autopilot over Zenoh.
"""

from __future__ import annotations

from dataclasses import dataclass

from sil_contract.airframe import Airframe

# LiPo cell open-circuit voltage [V] at state of charge 0, 0.1, ..., 1.0 (typical curve)
_OCV = (3.50, 3.68, 3.74, 3.77, 3.79, 3.82, 3.87, 3.92, 3.98, 4.06, 4.20)


@dataclass
class Battery:
    capacity_mah: float = 2200.0  # rated capacity [mAh]
    cells: int = 3  # cells in series
    r_internal: float = 0.03  # pack internal resistance [ohm]
    efficiency: float = 0.6  # motor + ESC: electric power -> rotor mechanical power
    idle_current: float = 0.3  # avionics draw [A]
    consumed_mah: float = 0.0  # charge drawn so far [mAh]
    current: float = 0.0  # latest draw [A]

    @property
    def remaining(self) -> float:
        """State of charge, 0 (empty) .. 1 (full)."""
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    def open_circuit_voltage(self) -> float:
        soc = self.remaining * 10.0
        i = min(int(soc), 9)
        frac = soc - i
        return self.cells * (_OCV[i] + (_OCV[i + 1] - _OCV[i]) * frac)

    @property
    def voltage(self) -> float:
        """Terminal voltage under the latest load [V]."""
        return max(0.0, self.open_circuit_voltage() - self.current * self.r_internal)

    def step(self, w: tuple, dt: float, af: Airframe) -> None:
        """Draw for ``dt`` seconds with rotor speeds ``w`` [rad/s]."""
        p_mech = af.d * sum(abs(wi) ** 3 for wi in w)
        v_oc = max(self.open_circuit_voltage(), 1e-3)
        self.current = self.idle_current + p_mech / self.efficiency / v_oc
        self.consumed_mah += self.current * dt / 3.6  # A s -> mAh

    def sample(self) -> tuple:
        """(voltage V, current A, consumed mAh, remaining 0..1), the Zenoh state fields."""
        return (self.voltage, self.current, self.consumed_mah, self.remaining)
