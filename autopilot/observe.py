"""What the autopilot tells observers on Zenoh (``sil view``), off the lockstep path.

Per state sample, after the answer went out: a :class:`~sil_contract.bus.observers.PilotStatus`
(mode, targets, the controller's references and output, the estimate it used) at
``--observe-rate`` Hz of sim time on ``sil/<id>/status``, and the mission in the local
frame on ``sil/<id>/mission`` when it changes and every :data:`MISSION_REPEAT` sim seconds
(for observers that join late). Both publishers drop under congestion
(``sil_contract.bus.link.observer_publisher``): an observer never slows the flight.

:func:`status` and :func:`mission_path` are pure (tested without Zenoh).
"""

from __future__ import annotations

import math

from autopilot.flight import FlightStack
from autopilot.guidance.commander import Commander
from sil_contract.bus import keys, link, observers, wire
from sil_contract.schedule import Periodic

MISSION_REPEAT = 2.0  # sim seconds between repeats of an unchanged mission


def status(stack: FlightStack, answer: wire.ActuatorCommand) -> observers.PilotStatus:
    """The status after ``stack`` answered a sample with ``answer``."""
    cmd = stack.commander
    flags = ((observers.STATUS_FLAG_ARMED if cmd.armed else 0)
             | (observers.STATUS_FLAG_LANDED if cmd.landed else 0)
             | (observers.STATUS_FLAG_STATE_LIVE if stack.state_live else 0))
    out = stack.last_output if stack.flying else None
    if out is not None:
        flags |= observers.STATUS_FLAG_FLYING | (observers.STATUS_FLAG_SATURATED if out.saturated else 0)
    g = stack.guidance
    return observers.PilotStatus(
        seq=answer.seq, t=answer.t, flags=flags, custom_mode=cmd.mode.custom_mode,
        mission_current=cmd.nav.current, mission_count=len(cmd.nav.items),
        target=tuple(g.pos) if g is not None else observers.NAN3,
        ref_pos=tuple(out.ref_pos) if out else observers.NAN3,
        ref_vel=tuple(out.ref_vel) if out else observers.NAN3,
        att_ref=tuple(out.att_ref) if out else observers.NAN3,
        estimate=tuple(stack.estimate) if stack.estimate is not None else (math.nan,) * 12,
        u=tuple(out.u) if out else observers.NAN4, w_cmd=tuple(answer.w),
        battery=tuple(stack.battery) if stack.battery is not None else wire.NO_BATTERY)


def mission_path(cmd: Commander) -> observers.MissionPath:
    """The commander's mission in the local frame: altitudes above home resolved."""
    home_z = cmd.home[2] if cmd.home is not None else 0.0
    items = []
    for it in cmd.nav.items:
        z = math.nan if it.z is None else it.z + (home_z if it.z_relative else 0.0)
        items.append((it.command, math.nan if it.x is None else it.x,
                      math.nan if it.y is None else it.y, z))
    return observers.MissionPath(tuple(items))


class Observers:
    """The two observer publishers and their sim-time schedules."""

    def __init__(self, session, vehicle_id: int, rate: float):
        self._status = link.observer_publisher(session, keys.status(vehicle_id))
        self._mission = link.observer_publisher(session, keys.mission(vehicle_id))
        self._due = Periodic.from_rate(rate)
        self._repeat = Periodic(MISSION_REPEAT)
        self._mission_of = None  # (items list, home) the cached payload was made from
        self._mission_payload = b""

    def update(self, stack: FlightStack, answer: wire.ActuatorCommand) -> None:
        """Called once per answered sample (cheap when nothing is due)."""
        if not self._due.due(answer.t):
            return
        self._status.put(status(stack, answer).encode())
        cmd = stack.commander
        source = (cmd.nav.items, cmd.home)
        changed = self._mission_of is None or source[0] is not self._mission_of[0] \
            or source[1] != self._mission_of[1]
        if changed:
            self._mission_of = source
            self._mission_payload = mission_path(cmd).encode()
        if self._repeat.due(answer.t) or changed:
            self._mission.put(self._mission_payload)

    def close(self) -> None:
        self._status.undeclare()
        self._mission.undeclare()
