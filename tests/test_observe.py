"""What the autopilot publishes for observers (autopilot/observe.py), built without Zenoh."""

from __future__ import annotations

import math

from autopilot.control.cascade import BacksteppingCascade
from autopilot.flight import FlightStack
from autopilot.guidance.commander import Commander
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, NavItem
from autopilot.observe import mission_path, status
from sil_contract import airframe
from sil_contract.bus import observers, wire
from simulator.world import World

AF = airframe.load(None)


def fly(stack, world, seconds, seq=0):
    answer = None
    end = world.t + seconds
    while world.t < end - 1e-9:
        answer = stack.control(wire.StateSample(seq, world.t, world.X, world.w, world.landed), world.t)
        stack.service(world.t)
        world.advance(answer.w)
        seq += 1
    return answer, seq


def test_status_reports_mode_targets_references_and_the_answer():
    world, cmd = World(AF), Commander()
    stack = FlightStack(cmd, BacksteppingCascade(AF))
    answer, seq = fly(stack, world, 0.2)
    st = status(stack, answer)
    assert (st.seq, st.t) == (answer.seq, answer.t)
    assert not st.has(observers.STATUS_FLAG_ARMED) and not st.has(observers.STATUS_FLAG_FLYING)
    assert st.has(observers.STATUS_FLAG_LANDED) and st.has(observers.STATUS_FLAG_STATE_LIVE)
    assert all(math.isnan(v) for v in st.ref_pos + st.att_ref + st.u)  # no controller output yet
    cmd.arm()
    cmd.takeoff(2.0)
    answer, _ = fly(stack, world, 3.0, seq)
    st = observers.PilotStatus.decode(status(stack, answer).encode())
    assert st.has(observers.STATUS_FLAG_ARMED) and st.has(observers.STATUS_FLAG_FLYING)
    assert st.custom_mode == cmd.mode.custom_mode
    assert st.w_cmd == answer.w and st.estimate == tuple(stack.estimate)
    assert st.target == tuple(stack.guidance.pos) and st.target[2] > 1.5
    out = stack.last_output
    assert st.ref_pos == tuple(out.ref_pos) and st.att_ref == tuple(out.att_ref) and st.u == tuple(out.u)
    assert 0 < st.u[0] < 4 * AF.b * AF.w_max ** 2  # a thrust [N]


def test_mission_path_is_local_with_altitudes_above_home_resolved():
    cmd = Commander()
    cmd.home = (0.0, 0.0, 0.5)  # NWU: home half a metre above the origin
    cmd.mission_changed([
        NavItem(0, NAV_TAKEOFF, None, None, 3.0, True),
        NavItem(1, NAV_WAYPOINT, 5.0, -2.0, 3.0, True),
        NavItem(2, NAV_WAYPOINT, 5.0, 0.0, 4.0, False),
        NavItem(3, 178, None, None, None, False, 1.0, 2.0),
        NavItem(4, NAV_LAND, 0.0, 0.0, None, False),
    ])
    items = observers.MissionPath.decode(mission_path(cmd).encode()).items
    assert [it[0] for it in items] == [NAV_TAKEOFF, NAV_WAYPOINT, NAV_WAYPOINT, 178, NAV_LAND]
    assert math.isnan(items[0][1]) and items[0][3] == 3.5
    assert items[1][1:] == (5.0, -2.0, 3.5) and items[2][1:] == (5.0, 0.0, 4.0)
    assert all(math.isnan(v) for v in items[3][1:]) and math.isnan(items[4][3])
    assert cmd.mode is Mode.LOITER  # building it changed nothing
