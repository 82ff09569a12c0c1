"""A scripted pilot: feeds a scenario to the commander at fixed sim times (no MAVLink).

Installed as :attr:`autopilot.flight.FlightStack.script`: arms at the first sample, then
every sample streams the scenario's reference as an offboard setpoint and holds OFFBOARD.
Because it acts on sim time only, the same scenario in-process and in the autopilot process
(``sil-autopilot --lab-scenario NAME``) gives the same inputs at the same samples.
"""

from __future__ import annotations

from autopilot.guidance.commander import Commander
from autopilot.guidance.modes import Mode
from autopilot.guidance.trajectories import Scenario


class ScriptedPilot:
    def __init__(self, scenario: Scenario):
        self.scenario = scenario

    def __call__(self, cmd: Commander, t: float, wall: float) -> None:
        ref = self.scenario.at(t)
        cmd.offboard_setpoint(ref.pos, 0.0, wall, ref.vel, ref.acc)
        if not cmd.armed and cmd.landed and t < 1.0:
            cmd.arm()
        if cmd.armed and cmd.mode is not Mode.OFFBOARD:
            cmd.set_mode(Mode.OFFBOARD, wall)
