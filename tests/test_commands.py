"""MAVLink commands as a pure module: each handler's MAV_RESULT, refusals, retransmissions,
and REQUEST_MESSAGE answered exactly when telemetry has the message (no sockets)."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from autopilot.guidance.commander import Commander
from autopilot.guidance.types import Guidance, Motors, Rejected
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState, NavItem
from autopilot.mavlink import commands, telemetry
from autopilot.mavlink.commands import Command, Context, Outcome, Retransmissions, execute
from sil_contract.state import REST, State

M = mavutil.mavlink
HOME = (47.397742, 8.545594, 488.0)
NAN = math.nan


def snapshot(**kw) -> telemetry.Snapshot:
    base = dict(t=1.0, sysid=1, armed=False, mode=Mode.LOITER, landed=True, landing=False, state_live=True,
                state=REST, rotors=None, w_max=330.0, battery=None, battery_level=0, home=(0.0, 0.0, 0.0),
                home_geo=HOME, target=None, mission_current=0, mission_total=0,
                mission_state=MissionState.NO_MISSION, rx_drops=0)
    base.update(kw)
    return telemetry.Snapshot(**base)


def ctx(cmd: Commander, live: bool = True, **snap) -> Context:
    return Context(cmd, HOME, live, 0.0, telemetry.Streams(), snapshot(**snap))


def long(cmd_id: int, *p: float) -> Command:
    p = tuple(p) + (0.0,) * (7 - len(p))
    return Command(cmd_id, p, False, M.MAV_FRAME_GLOBAL, (255, 190))


def on_ground() -> Commander:
    c = Commander()
    c.on_state(0.0, REST, True)
    return c


def test_arm_needs_the_state_stream_unless_forced():
    c = on_ground()
    with pytest.raises(Rejected, match="no state"):
        execute(long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), ctx(c, live=False))
    assert execute(long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196), ctx(c, live=False)).result == M.MAV_RESULT_ACCEPTED
    assert c.armed


def test_unknown_command_is_unsupported_and_nan_params_never_raise():
    c = on_ground()
    assert execute(long(31000), ctx(c)).result == M.MAV_RESULT_UNSUPPORTED
    for cmd_id in commands.HANDLERS:
        try:
            out = execute(Command(cmd_id, (NAN,) * 7, False, M.MAV_FRAME_GLOBAL, (255, 190)), ctx(c))
        except Rejected:
            continue
        assert isinstance(out, Outcome)


def test_takeoff_altitude_reads_mavsdk_qgc_and_mavproxy_conventions():
    assert commands.takeoff_altitude((NAN,) * 7, HOME) is None  # MAVSDK: MIS_TAKEOFF_ALT
    assert commands.takeoff_altitude((-1, 0, 0, NAN, NAN, NAN, 491.0), HOME) == pytest.approx(3.0)  # QGC AMSL
    assert commands.takeoff_altitude((0, 0, 0, 0, 0, 0, 4.0), HOME) == 4.0  # MAVProxy relative
    with pytest.raises(Rejected, match="below home"):
        commands.takeoff_altitude((0, 0, 0, 0, 1.0, 1.0, 400.0), HOME)


def test_mission_start_arms_in_auto_mission_from_the_requested_item():
    c = on_ground()
    with pytest.raises(Rejected, match="no mission"):
        execute(long(M.MAV_CMD_MISSION_START), ctx(c))
    c.mission_changed([NavItem(0, 16, 1.0, 0.0, 2.0, True), NavItem(1, 16, 2.0, 0.0, 2.0, True)])
    with pytest.raises(Rejected, match="no item 5"):
        execute(long(M.MAV_CMD_MISSION_START, 5), ctx(c))
    assert execute(long(M.MAV_CMD_MISSION_START, 1), ctx(c)).result == M.MAV_RESULT_ACCEPTED
    assert c.mode is Mode.MISSION and c.armed and c.nav.current == 1


def test_a_retry_is_acked_again_without_running_twice():
    c, r = on_ground(), Retransmissions()
    arm = long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    out = execute(arm, ctx(c))
    r.record(arm, out, 0.0, 0.0)
    assert r.repeat_of(arm, 0.3, 0.3) == out  # MAVSDK's retry 0.3 s later
    assert r.repeat_of(arm, 5.0, 5.0) is None  # the same command much later is a new one
    disarm = long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert r.repeat_of(disarm, 0.3, 0.3) is None  # ARM, DISARM, ARM are three commands


def test_a_refused_command_is_not_remembered():
    c, r = on_ground(), Retransmissions()
    land = long(M.MAV_CMD_NAV_LAND)
    with pytest.raises(Rejected):
        execute(land, ctx(c))
    r.record(land, Outcome(M.MAV_RESULT_DENIED), 0.0, 0.0)
    assert r.repeat_of(land, 0.1, 0.1) is None


def test_request_message_answers_what_telemetry_can_send_now():
    c = on_ground()
    out = execute(long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION), ctx(c))
    assert out == Outcome(M.MAV_RESULT_ACCEPTED, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
    assert execute(long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION),
                   ctx(c, home=None)).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert execute(long(M.MAV_CMD_REQUEST_MESSAGE, 397), ctx(c)).result == M.MAV_RESULT_UNSUPPORTED


SNAPSHOTS = [snapshot(), snapshot(state=None, home=None), snapshot(battery=(11.8, 5.0, 100.0, 0.95)),
             snapshot(armed=True, landed=False, state=State.of((1.0,) * 12),
                      target=Guidance((1.0, 2.0, 3.0), None, Motors.FLY, speed=2.0)),
             snapshot(armed=True, target=Guidance((0.0, 0.0, 0.0), 0.0, Motors.IDLE))]


@pytest.mark.parametrize("snap", SNAPSHOTS)
def test_available_says_exactly_when_encode_has_a_message(snap):
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    for mid in [*telemetry.DEFAULT_RATES, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION]:
        assert telemetry.available(snap, mid) == (telemetry.encode(snap, mid, mav) is not None), mid


def test_set_message_interval_stops_restores_and_refuses():
    s = telemetry.Streams()
    att = M.MAVLINK_MSG_ID_ATTITUDE
    assert s.set_interval(att, -1) == M.MAV_RESULT_ACCEPTED and att not in s.due(0.0)
    assert s.set_interval(att, 0) == M.MAV_RESULT_ACCEPTED and att in s.due(0.0)
    assert s.set_interval(att, NAN) == M.MAV_RESULT_DENIED
    assert s.set_interval(9999, 1000) == M.MAV_RESULT_UNSUPPORTED


def hovering(z: float = 3.0) -> Commander:
    c = on_ground()
    c.arm()
    c.on_state(1.0, State.of((0.0,) * 4 + (z,) + (0.0,) * 7), False)
    c.set_mode(Mode.LOITER)
    return c


def test_orbit_refuses_bad_radius_and_the_ground_and_starts_px4s_orbit_mode():
    c = on_ground()
    with pytest.raises(Rejected, match="not flying"):
        execute(long(M.MAV_CMD_DO_ORBIT, 3.0, 1.0, 0, NAN, NAN, NAN, NAN), ctx(c))
    c = hovering()
    for r in (0.0, 0.5, -0.5, 5000.0):
        with pytest.raises(Rejected, match="radius"):
            execute(long(M.MAV_CMD_DO_ORBIT, r, 1.0, 0, NAN, NAN, NAN, NAN), ctx(c))
    with pytest.raises(Rejected, match="yaw"):
        execute(long(M.MAV_CMD_DO_ORBIT, 3.0, 1.0, 2.5, NAN, NAN, NAN, NAN), ctx(c))
    assert c.mode is Mode.LOITER
    # all NaN but the radius: around here, 1 m/s, MC_ORBIT_YAW_MOD; counter-clockwise
    assert execute(long(M.MAV_CMD_DO_ORBIT, -2.0, NAN, NAN, NAN, NAN, NAN, NAN), ctx(c)).result == 0
    o = c.orbit_state
    assert c.mode is Mode.ORBIT and Mode.ORBIT.custom_mode == 16973824
    assert (o.radius, o.speed, o.clockwise, o.yaw_mode, o.centre, o.z) == (2.0, 1.0, False, 0, (0.0, 0.0), 3.0)
    # NaN keeps the running orbit's values; the altitude is AMSL whatever the frame (as PX4)
    cint = Command(M.MAV_CMD_DO_ORBIT, (NAN, 2.0, 5, NAN, 0.0, 0.0, HOME[2] + 4.0), True,
                   M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, (255, 190))
    assert execute(cint, ctx(c)).result == 0
    assert (c.orbit_state.radius, c.orbit_state.speed, c.orbit_state.z) == (2.0, 2.0, 4.0)
    assert not c.orbit_state.clockwise  # the kept -2 m radius times +2 m/s: counter-clockwise
    with pytest.raises(Rejected, match="ORBIT denied"):
        hovering().set_mode(Mode.ORBIT)


def test_pause_continue_change_altitude_and_roi_commands():
    c = hovering()
    c.nav.set_mission([NavItem(0, 16, 10.0, 0.0, 3.0, False)])
    c.set_mode(Mode.MISSION)
    assert execute(long(M.MAV_CMD_DO_PAUSE_CONTINUE, 0), ctx(c)).result == 0
    assert c.mode is Mode.LOITER and c.hold_position == (0.0, 0.0, 3.0)
    assert execute(long(M.MAV_CMD_DO_PAUSE_CONTINUE, 1), ctx(c)).result == 0
    assert c.mode is Mode.MISSION
    with pytest.raises(Rejected, match="nothing paused"):
        execute(long(M.MAV_CMD_DO_PAUSE_CONTINUE, 1), ctx(c))
    with pytest.raises(Rejected, match="param1"):
        execute(long(M.MAV_CMD_DO_PAUSE_CONTINUE, NAN), ctx(c))
    # DO_CHANGE_ALTITUDE: p1 AMSL (PX4), or above home with a relative frame in p2
    assert execute(long(M.MAV_CMD_DO_CHANGE_ALTITUDE, HOME[2] + 6.0, 0), ctx(c)).result == 0
    assert c.mode is Mode.LOITER and c.hold_position[2] == pytest.approx(6.0)
    assert execute(long(M.MAV_CMD_DO_CHANGE_ALTITUDE, 4.0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT), ctx(c)).result == 0
    assert c.hold_position[2] == pytest.approx(4.0)
    with pytest.raises(Rejected, match="below home"):
        execute(long(M.MAV_CMD_DO_CHANGE_ALTITUDE, HOME[2] - 1.0, 0), ctx(c))
    # ROI: location, next waypoint with an offset, none; legacy DO_SET_ROI; unsupported modes
    assert execute(long(M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, HOME[0], HOME[1] + 0.001, HOME[2]),
                   ctx(c)).result == 0
    assert c.nav.roi[1] < -70  # 75 m east = -y
    assert execute(long(M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, 0, 0, 0, 0, 0, 0, 10.0), ctx(c)).result == 0
    assert c.nav.roi == ("next waypoint", pytest.approx(-math.radians(10)))
    assert execute(long(M.MAV_CMD_DO_SET_ROI, 0), ctx(c)).result == 0 and c.nav.roi is None
    assert execute(long(M.MAV_CMD_DO_SET_ROI, 2), ctx(c)).result == M.MAV_RESULT_UNSUPPORTED
    with pytest.raises(Rejected, match="no location"):
        execute(long(M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, NAN, NAN, NAN), ctx(c))
