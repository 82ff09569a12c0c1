"""The flight tasks, one module per mode (:mod:`.base` says what a task is).

Adding a mode: write its module here with a :class:`~.base.Task` subclass and add one line
to :data:`TASKS` (docs/architecture.md, "How to add ... A flight mode").
"""

from __future__ import annotations

from autopilot.guidance.modes import Mode
from autopilot.guidance.tasks import hold, land, manual, mission, offboard, orbit, rtl, takeoff, termination
from autopilot.guidance.tasks.base import Task

TASKS: dict[Mode, type[Task]] = {
    Mode.TAKEOFF: takeoff.Takeoff,
    Mode.LOITER: hold.Hold,
    Mode.LAND: land.Land,
    Mode.RTL: rtl.Rtl,
    Mode.MISSION: mission.Mission,
    Mode.OFFBOARD: offboard.OffboardTask,
    Mode.ORBIT: orbit.OrbitTask,
    Mode.POSCTL: manual.Posctl,
    Mode.ALTCTL: manual.Altctl,
    Mode.STABILIZED: manual.Stabilized,
    Mode.TERMINATION: termination.Termination,
}


def build() -> dict[Mode, Task]:
    """One task object per mode (each keeps its own state across entries)."""
    return {mode: make() for mode, make in TASKS.items()}
