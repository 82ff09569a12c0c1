"""TERMINATION: reported after a flight termination (motors off until armed again); only a
failsafe or DO_FLIGHTTERMINATION gets here, never a mode request."""

from __future__ import annotations

from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks.base import Task
from autopilot.guidance.types import Rejected


class Termination(Task):
    mode = Mode.TERMINATION

    def can_enter(self, ctx) -> None:
        raise Rejected("Mode TERMINATION denied: only a failsafe terminates")

    def uses_position(self, ctx) -> bool:
        return False
