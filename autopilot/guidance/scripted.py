"""A scripted pilot: feeds a scenario to the commander at fixed sim times (no MAVLink).

Installed as :attr:`autopilot.flight.FlightStack.script`: arms at the first sample that
allows it (a force-arm, as PX4's, when the world starts the vehicle in the air; on the truth
path the first sample, with ``--estimator ekf`` the first after the EKF converged: the
scenario's clock starts there, :attr:`ScriptedPilot.t_start`), then every sample streams the
scenario's reference as an offboard setpoint and holds OFFBOARD (a refused request, e.g.
after a rotor loss, is asked again at the next sample).
:class:`MissionPilot` does the same until the scenario's ``t0``, then gives the commander
the scenario's mission and switches to AUTO.MISSION (the navigator flies it).
Because it acts on sim time only, the same scenario in-process and in the autopilot process
(``sil-autopilot --lab-scenario NAME``) gives the same inputs at the same samples.
"""

from __future__ import annotations

from autopilot.guidance.commander import Commander
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import NAV_WAYPOINT, NavItem
from autopilot.guidance.trajectories import Scenario
from autopilot.guidance.types import Rejected


class ScriptedPilot:
    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.t_start: float | None = None  # sim time the scenario's clock started (armed), None: not yet

    def __call__(self, cmd: Commander, t: float, wall: float) -> None:
        start = t if self.t_start is None else self.t_start
        ref = self.scenario.at(t - start)
        cmd.offboard_setpoint(ref.pos, 0.0, wall, ref.vel, ref.acc)
        if not cmd.armed and t - start < 1.0:
            try:
                cmd.arm(force=not cmd.landed)  # started airborne: force-arm
            except Rejected:  # the estimator has not converged yet: the scenario waits for it
                return
        if self.t_start is None:
            self.t_start = t
        if cmd.armed and cmd.mode is not Mode.OFFBOARD:
            _request(cmd, Mode.OFFBOARD, wall)


class MissionPilot(ScriptedPilot):
    """Offboard hold until ``t0``, then the scenario's corners as an AUTO.MISSION."""

    def __init__(self, scenario: Scenario):
        super().__init__(scenario)
        self.started = False

    def __call__(self, cmd: Commander, t: float, wall: float) -> None:
        if self.t_start is None or t - self.t_start < self.scenario.t0:
            return super().__call__(cmd, t, wall)
        if not self.started and cmd.armed:
            self.started = True
            cmd.mission_changed([NavItem(i, NAV_WAYPOINT, x, y, z, False, p4=0.0)
                                 for i, (x, y, z) in enumerate(self.scenario.corners)])
            _request(cmd, Mode.MISSION, wall)


def _request(cmd: Commander, mode: Mode, wall: float) -> None:
    """Ask for ``mode`` as a ground station would: a refusal (e.g. after a rotor loss, only
    landing is flown) is an answer, not an error; the next sample asks again."""
    try:
        cmd.set_mode(mode, wall)
    except Rejected:
        pass


def pilot(scenario: Scenario) -> ScriptedPilot:
    """The scripted pilot that flies ``scenario`` (missions through the navigator)."""
    return MissionPilot(scenario) if scenario.mission else ScriptedPilot(scenario)
