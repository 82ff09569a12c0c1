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

from sil_contract.airframe import D, Airframe
from sil_runtime.jit import hot

# LiPo cell open-circuit voltage [V] at state of charge 0, 0.1, ..., 1.0 (typical curve)
_OCV = (3.50, 3.68, 3.74, 3.77, 3.79, 3.82, 3.87, 3.92, 3.98, 4.06, 4.20)


@hot
def _remaining(consumed: float, capacity: float) -> float:
    return max(0.0, 1.0 - consumed / capacity)


@hot
def _open_circuit(consumed: float, capacity: float, cells: float) -> float:
    soc = _remaining(consumed, capacity) * 10.0
    i = min(int(soc), 9)
    frac = soc - i
    return cells * (_OCV[i] + (_OCV[i + 1] - _OCV[i]) * frac)


@hot("UniTuple(float64, 6)(float64, float64, UniTuple(float64, 4), float64, float64, float64, float64,"
     " float64, float64)")
def battery_period(consumed: float, capacity: float, w: tuple, dt: float, d: float, cells: float,
                   efficiency: float, idle_current: float, r_internal: float) -> tuple:
    """One period's draw -> (current, consumed, voltage, current, consumed, remaining)."""
    p_mech = d * (abs(w[0]) ** 3.0 + abs(w[1]) ** 3.0 + abs(w[2]) ** 3.0 + abs(w[3]) ** 3.0)
    v_oc = max(_open_circuit(consumed, capacity, cells), 1e-3)
    current = idle_current + p_mech / efficiency / v_oc
    consumed = consumed + current * dt / 3.6  # A s -> mAh
    voltage = max(0.0, _open_circuit(consumed, capacity, cells) - current * r_internal)
    return current, consumed, voltage, current, consumed, _remaining(consumed, capacity)


@dataclass
class Battery:
    capacity_mah: float = 2200.0  # rated capacity [mAh]
    cells: int = 3  # cells in series
    r_internal: float = 0.03  # pack internal resistance [ohm]
    efficiency: float = 0.6  # motor + ESC: electric power -> rotor mechanical power
    idle_current: float = 0.3  # avionics draw [A]
    consumed_mah: float = 0.0  # charge drawn so far [mAh]
    current: float = 0.0  # latest draw [A]

    def __post_init__(self) -> None:
        self._sample: tuple | None = None  # (V, A, mAh, remaining) after the last step

    @property
    def remaining(self) -> float:
        """State of charge, 0 (empty) .. 1 (full)."""
        return _remaining(float(self.consumed_mah), float(self.capacity_mah))

    def open_circuit_voltage(self) -> float:
        return _open_circuit(float(self.consumed_mah), float(self.capacity_mah), float(self.cells))

    @property
    def voltage(self) -> float:
        """Terminal voltage under the latest load [V]."""
        return max(0.0, self.open_circuit_voltage() - self.current * self.r_internal)

    def step(self, w: tuple, dt: float, af: Airframe) -> None:
        """Draw for ``dt`` seconds with rotor speeds ``w`` [rad/s] (p = d sum |w|^3)."""
        r = battery_period(float(self.consumed_mah), float(self.capacity_mah), tuple(w), dt, af.vector[D],
                           float(self.cells), float(self.efficiency), float(self.idle_current),
                           float(self.r_internal))
        self.current, self.consumed_mah = r[0], r[1]
        self._sample = r[2:]

    def sample(self) -> tuple:
        """(voltage V, current A, consumed mAh, remaining 0..1), the Zenoh state fields."""
        if self._sample is not None:
            return self._sample
        return (self.voltage, self.current, self.consumed_mah, self.remaining)
