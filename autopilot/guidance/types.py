"""What guidance hands on and how it refuses: the types the commander, its tasks, the
controller's caller (:mod:`autopilot.flight`) and telemetry share.

A task (:mod:`autopilot.guidance.tasks`) answers every control step with a :class:`Guidance`
(where to be, or which attitude to hold); a refusal is an exception whose message is the
STATUSTEXT sent to the ground, its class the MAV_RESULT (:mod:`autopilot.mavlink.commands`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum


class Motors(Enum):
    OFF = 0  # disarmed: rotors stopped
    IDLE = 1  # armed on the ground, nothing to fly yet: rotors at w_min
    FLY = 2  # the controller flies


@dataclass(frozen=True)
class Guidance:
    """What to fly this control step."""

    pos: tuple  # target position (x, y, z) NWU [m]
    yaw: float | None  # heading psi [rad]; None = face the target (eq. 42)
    motors: Motors
    vel: tuple | None = None  # velocity feedforward NWU [m/s]; None = reference model
    acc: tuple | None = None  # acceleration feedforward NWU [m/s^2]; None = reference model
    speed: float | None = None  # horizontal reference speed cap [m/s] (set by the commander)
    yaw_rate: float | None = None  # the heading's rate [rad/s], fed forward (an orbit's turn)
    # the inner loop only (attitude offboard, manual modes): attitude (phi, theta, psi) [rad]
    # with Euler-rate feedforward, and a collective thrust (fraction of full thrust) or, when
    # thrust is None, the altitude loop toward z_ref = (z, z', z'') [m, m/s, m/s^2]
    att: tuple | None = None
    rates: tuple | None = None
    thrust: float | None = None
    z_ref: tuple | None = None


@dataclass
class Events:
    """What happened since the last :meth:`Commander.drain <autopilot.guidance.commander.Commander.drain>`, for the ground."""

    texts: list[str] = field(default_factory=list)  # STATUSTEXT
    reached: list[int] = field(default_factory=list)  # MISSION_ITEM_REACHED seqs
    mission_changed: bool = False  # MISSION_CURRENT is due (current item or state changed)


class Rejected(Exception):
    """A request refused now (MAV_RESULT_DENIED); the message is the STATUSTEXT sent to the ground."""


class Unsupported(Rejected):
    """Not something this vehicle does (MAV_RESULT_UNSUPPORTED), with the reason."""


class NotNow(Rejected):
    """Refused for now, possible later (MAV_RESULT_TEMPORARILY_REJECTED): e.g. a manual mode
    requested before any MANUAL_CONTROL arrived (PX4's mode requirements)."""
