"""The vehicle state both processes speak: paper eq. 15, world NWU, ZYX Euler angles.

A :class:`State` is a tuple (so the plant and the laws unpack it as fast as a plain tuple:
``x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X``) whose fields have names,
so nothing reads ``X[10]`` for the heading. Build one from any 12 floats with
:meth:`State.of` (the cheap constructor for the hot path).
"""

from __future__ import annotations

from typing import NamedTuple

_new = tuple.__new__


class State(NamedTuple):
    """Paper eq. 15: positions [m] and velocities [m/s] in NWU, Euler angles [rad] and
    Euler-angle rates [rad/s] (ZYX: yaw psi, pitch theta, roll phi)."""

    x: float  # North [m]
    dx: float  # North velocity [m/s]
    y: float  # West [m]
    dy: float
    z: float  # Up [m] (0 = the ground)
    dz: float
    phi: float  # roll [rad]
    dphi: float  # roll rate phi' [rad/s]
    theta: float  # pitch [rad] (nose down positive in FLU: MAVLink pitch is -theta)
    dtheta: float
    psi: float  # heading [rad], counter-clockwise from North seen from above
    dpsi: float

    @classmethod
    def of(cls, values) -> "State":
        """The state from 12 floats in eq. 15 order (no checks: the hot path's constructor)."""
        return _new(cls, values)

    @property
    def pos(self) -> tuple[float, float, float]:
        """(x, y, z) NWU [m]."""
        return (self[0], self[2], self[4])

    @property
    def vel(self) -> tuple[float, float, float]:
        """(x', y', z') NWU [m/s]."""
        return (self[1], self[3], self[5])

    @property
    def att(self) -> tuple[float, float, float]:
        """(phi, theta, psi) [rad]."""
        return (self[6], self[8], self[10])

    @property
    def rates(self) -> tuple[float, float, float]:
        """(phi', theta', psi') [rad/s]: Euler-angle rates, not body rates."""
        return (self[7], self[9], self[11])


REST = State.of((0.0,) * 12)  # level, still, at the origin: on the ground before take-off
