"""What every flight controller is: the interface the flight stack flies them through.

A controller is one module under :mod:`autopilot.control` with a class that has the
attributes and methods of :class:`Controller` (a ``typing.Protocol``: no base class to
inherit), registered once in :mod:`autopilot.control.registry`. The flight stack calls
:meth:`~Controller.reset` when it engages, :meth:`~Controller.update` every control step,
and :meth:`~Controller.configure` when MAVLink parameters change. Position modes go through
:meth:`~Controller.update` (the whole cascade); attitude offboard (SET_ATTITUDE_TARGET) and
the manual modes go through :meth:`~Controller.update_attitude`, the inner loop alone.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple, Protocol

from sil_contract.airframe import Airframe
from sil_contract.state import State


class ControlOutput(NamedTuple):
    """One step's result, with the intermediate signals for logs and tests (a tuple: cheap
    to build on the hot path)."""

    w: tuple  # rotor speed commands [rad/s]
    u: tuple  # (u1, u2, u3, u4) before saturation [N, N m, N m, N m]
    ref_pos: tuple  # reference position (x, y, z) NWU [m]
    ref_vel: tuple  # reference velocity [m/s]
    att_ref: tuple  # (phi*, theta*, psi*) the attitude loops track [rad]
    saturated: bool = False  # the mixer had to reduce the demand


class Controller(Protocol):
    """A flight controller: state in, rotor speeds out; pure, time only through ``dt``."""

    name: ClassVar[str]  # the registry's name, e.g. "backstepping" (--controller NAME)
    airframe: Airframe  # the nominal model it flies with (MDL_* parameters)

    def configure(self, *, gains=None, limits=None, model: Airframe | None = None) -> None:
        """New parameter values (backstepping gains, :class:`~autopilot.control.cascade.Limits`,
        nominal model); each None = unchanged; filter states carry over."""

    def reset(self, X: State) -> None:
        """Start every reference and filter at the vehicle's state (on engaging)."""

    def update(self, X: State, w_meas: tuple, target: tuple, yaw: float | None, dt: float,
               vel_ff: tuple | None = None, acc_ff: tuple | None = None,
               acc_bias: tuple | None = None, speed: float | None = None,
               yaw_rate: float | None = None) -> ControlOutput:
        """One control step toward ``target`` (x, y, z NWU [m]) at heading ``yaw`` [rad]
        (None: face the target, eq. 42), turning at ``yaw_rate`` [rad/s] when given (fed
        forward through the heading filter). ``w_meas`` [rad/s]: the rotor speeds acting;
        ``vel_ff``/``acc_ff``: a trajectory's feedforward (None: the target is a step through
        the reference model, at most ``speed`` [m/s] horizontally); ``acc_bias`` [m/s^2]: the
        state filter's disturbance estimate (a controller may ignore it)."""
        ...

    def update_attitude(self, X: State, w_meas: tuple, att: tuple, dt: float,
                        rates_ff: tuple | None = None, thrust: float | None = None,
                        z_ref: tuple | None = None) -> ControlOutput:
        """One step of the attitude loop alone: track ``att`` = (phi, theta, psi) [rad]
        (paper frames) with the Euler-angle rates ``rates_ff`` [rad/s] fed forward, and a
        collective ``thrust`` (fraction of full thrust, 0..1) or, with ``thrust`` None, the
        altitude loop toward ``z_ref`` = (z, z', z'') [m, m/s, m/s^2]. The position references
        follow the state, so a later :meth:`update` starts from where the vehicle is."""
        ...
