"""The MAVLink vehicle over real UDP sockets, with a pymavlink client (no simulator).

The vehicle is polled by hand here, so each exchange is deterministic.
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from autopilot.guidance.commander import Commander
from autopilot.guidance.modes import Mode
from autopilot.mavlink.telemetry import FlightView
from autopilot.mavlink.vehicle import Vehicle
from autopilot.process import build_vehicle
from sil_contract.state import State
from sil_contract.mavudp import MavUdpLink
from sil_tools.procs import free_port

M = mavutil.mavlink
GROUND = (0.0,) * 12
SENSOR_MESSAGES = (M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_SCALED_PRESSURE,
                   M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, M.MAVLINK_MSG_ID_VIBRATION)


class Rig:
    """A vehicle polled by hand, with the flight loop's view set by the test (live, on the
    ground at the origin unless changed); everything else is the vehicle's."""

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        self.state_live, self.X, self.battery, self.guidance = True, State.of(GROUND), None, None

    def __getattr__(self, name):
        return getattr(self.vehicle, name)

    def view(self, t: float = 0.0) -> FlightView:
        return FlightView(t, self.state_live, self.X, None, self.battery, self.guidance)

    def poll(self, wall: float | None = None) -> None:
        self.vehicle.poll(self.view(self.vehicle.cmd.t), wall)

    def stream(self, t: float) -> None:
        self.vehicle.stream(self.view(t))

    def on_battery(self, battery: tuple) -> None:
        """A battery sample as the flight loop hands it on."""
        self.battery = battery
        self.vehicle.cmd.on_battery(battery[3])
        self.vehicle.cmd.update(0.004)  # the step that decides it


@pytest.fixture
def rig():
    port = free_port()
    link = MavUdpLink("api", ("127.0.0.1", port), ("127.0.0.1", 0), sysid=1, compid=1)
    v = Rig(build_vehicle(1, [link], Commander()))
    v.cmd.on_state(0.0, GROUND, True)
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    v.stream(0.0)  # udpin learns where to answer from the first packet it receives
    assert client.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0) is not None
    yield v, client
    client.close()
    link.close()


def exchange(v: Vehicle, client, send, want: str, t: float = 0.0, timeout: float = 2.0):
    """Send, then poll the vehicle until a ``want`` message arrives (others are kept)."""
    seen = client.__dict__.setdefault("seen", [])
    send()
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for i, m in enumerate(seen):
            if m.get_type() == want:
                return seen.pop(i)
        v.poll()
        v.stream(t)
        m = client.recv_match(blocking=True, timeout=0.02)
        if m is not None:
            seen.append(m)
    raise AssertionError(f"no {want}")


def command(v, client, cmd, *p, target=(1, 1)):
    p = list(p) + [0.0] * (7 - len(p))
    return exchange(v, client, lambda: client.mav.command_long_send(*target, cmd, 0, *p), "COMMAND_ACK")


def test_heartbeat_advertises_px4_quadrotor_with_packed_mode(rig):
    v, client = rig
    hb = exchange(v, client, lambda: None, "HEARTBEAT", t=1.0)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
    assert hb.custom_mode == Mode.LOITER.custom_mode
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_srcComponent() == 1 and hb.system_status == M.MAV_STATE_STANDBY


def test_arm_ack_and_heartbeat_armed_flag(rig):
    v, client = rig
    ack = command(v, client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED and (ack.target_system, ack.target_component) == (255, 190)
    hb = exchange(v, client, lambda: None, "HEARTBEAT", t=1.0)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE
    # retransmission (same command again) is idempotent
    assert command(v, client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert v.cmd.armed


def test_arming_without_simulator_is_denied_with_a_reason(rig):
    v, client = rig
    v.state_live = False
    ack = command(v, client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_DENIED
    text = exchange(v, client, lambda: None, "STATUSTEXT")
    assert "no state" in text.text


def test_unknown_command_is_unsupported(rig):
    v, client = rig
    assert command(v, client, 31000).result == M.MAV_RESULT_UNSUPPORTED


def test_commands_for_another_system_are_ignored(rig):
    v, client = rig
    client.mav.command_long_send(7, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        v.poll()
        assert client.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.02) is None
    assert not v.cmd.armed


def test_do_set_mode_with_main_sub_and_nan_params(rig):
    v, client = rig
    assert command(v, client, M.MAV_CMD_DO_SET_MODE, 1, 4, 6).result == M.MAV_RESULT_ACCEPTED
    assert v.cmd.mode is Mode.LAND
    assert command(v, client, M.MAV_CMD_DO_SET_MODE, 1, math.nan, math.nan).result == M.MAV_RESULT_DENIED
    assert command(v, client, M.MAV_CMD_DO_SET_MODE, 1, 4, 99).result == M.MAV_RESULT_DENIED
    assert v.cmd.mode is Mode.LAND


def test_set_mode_message_changes_mode_and_never_arms(rig):
    v, client = rig
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED  # QGC sends its view
    hb = exchange(v, client, lambda: client.mav.set_mode_send(1, base, Mode.TAKEOFF.custom_mode),
                  "HEARTBEAT", t=1.0)
    assert hb.custom_mode == Mode.TAKEOFF.custom_mode and not v.cmd.armed


def test_takeoff_altitude_rules(rig):
    v, client = rig
    nan = math.nan
    assert command(v, client, M.MAV_CMD_NAV_TAKEOFF, *([nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    v.cmd.arm()
    assert v.cmd.update(0.004).pos[2] == pytest.approx(2.5)  # MIS_TAKEOFF_ALT
    # QGC: param7 AMSL
    assert command(v, client, M.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, nan, nan, nan, 488.0 + 4.0).result == 0
    assert v.cmd.update(0.004).pos[2] == pytest.approx(4.0)
    # MAVProxy "takeoff 3": p1-p6 = 0, p7 = 3 relative
    assert command(v, client, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0).result == 0
    assert v.cmd.update(0.004).pos[2] == pytest.approx(3.0)
    # an AMSL altitude below home is refused
    ack = command(v, client, M.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, 100.0)
    assert ack.result == M.MAV_RESULT_DENIED


def test_request_autopilot_version_and_unsupported_metadata(rig):
    v, client = rig
    client.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                 0, 0, 0, 0, 0, 0)
    av = exchange(v, client, lambda: None, "AUTOPILOT_VERSION")
    assert exchange(v, client, lambda: None, "COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.flight_sw_version >> 24 == 1 and (av.flight_sw_version >> 16) & 0xFF >= 4
    ack = command(v, client, M.MAV_CMD_REQUEST_MESSAGE, 435)  # AVAILABLE_MODES
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


def test_setpoint_with_nan_or_bad_mask_is_refused_and_keeps_the_target(rig):
    v, client = rig
    mav = client.mav
    mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x9F8, 1.0, 2.0, -3.0,
                                           0, 0, 0, 0, 0, 0, 0.5, 0)
    end = time.monotonic() + 1.0
    while v.cmd.setpoint is None and time.monotonic() < end:
        v.poll()
    sp = v.cmd.setpoint
    assert sp.pos == pytest.approx((1.0, -2.0, 3.0)) and sp.yaw == pytest.approx(-0.5)  # NED -> NWU
    for mask, x, frame in ((0x9F8, math.nan, M.MAV_FRAME_LOCAL_NED), (0xFFF, 1.0, M.MAV_FRAME_LOCAL_NED),
                           (0xDFF, 1.0, M.MAV_FRAME_LOCAL_NED), (0x9F8, 9.0, M.MAV_FRAME_BODY_OFFSET_NED),
                           (0x9F8, 9.0, M.MAV_FRAME_LOCAL_OFFSET_NED), (0x19F8, 1.0, M.MAV_FRAME_LOCAL_NED)):
        text = exchange(v, client, lambda: mav.set_position_target_local_ned_send(
            0, 1, 1, frame, mask, x, 0.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0), "STATUSTEXT")
        assert "refused" in text.text
        assert v.cmd.setpoint.pos == sp.pos
        v.statustext._last.clear()


def test_set_message_interval_changes_a_rate(rig):
    v, client = rig
    ack = command(v, client, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    for k in range(30):
        v.stream(k * 0.02)
    assert client.recv_match(type="ATTITUDE", blocking=True, timeout=0.2) is None


def test_every_streamed_message_can_be_requested_and_rate_changed(rig):
    from autopilot.mavlink.telemetry import DEFAULT_RATES
    v, client = rig
    v.battery = (11.8, 5.0, 100.0, 0.95)
    for mid in DEFAULT_RATES:
        ack = command(v, client, M.MAV_CMD_REQUEST_MESSAGE, mid)
        if mid in (M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,  # no target on the ground
                   M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS,  # nor an orbit
                   *SENSOR_MESSAGES):  # the truth path has no sensors (tests/test_sensor_telemetry.py)
            assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        else:
            assert ack.result == M.MAV_RESULT_ACCEPTED, mid
        assert command(v, client, M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 200000).result == M.MAV_RESULT_ACCEPTED
    assert command(v, client, M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000).result == M.MAV_RESULT_UNSUPPORTED


def test_autopilot_version_has_the_capabilities_mavsdk_and_qgc_need(rig):
    v, client = rig
    client.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0, 1, 0, 0, 0, 0, 0, 0)
    av = exchange(v, client, lambda: None, "AUTOPILOT_VERSION")
    for bit in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT):
        assert av.capabilities & bit
    assert exchange(v, client, lambda: None, "COMMAND_ACK").result == M.MAV_RESULT_ACCEPTED
    for mid in (395, 397):  # COMPONENT_INFORMATION, COMPONENT_METADATA
        assert command(v, client, M.MAV_CMD_REQUEST_MESSAGE, mid).result == M.MAV_RESULT_UNSUPPORTED


def test_kill_disarms_in_the_air(rig):
    v, client = rig
    v.cmd.arm()
    v.cmd.on_state(1.0, (0.0,) * 4 + (3.0,) + (0.0,) * 7, False)  # flying at 3 m
    assert command(v, client, M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_DENIED
    assert v.cmd.armed
    assert command(v, client, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196).result == M.MAV_RESULT_ACCEPTED
    assert not v.cmd.armed


def test_do_reposition_as_command_int_and_long(rig):
    from sil_contract import frames
    v, client = rig
    v.cmd.arm()
    v.cmd.on_state(1.0, (0.0,) * 4 + (3.0,) + (0.0,) * 7, False)
    lat, lon, _ = frames.ned_to_geodetic(v.home_geo, (4.0, 2.0, 0.0))
    ack = exchange(v, client, lambda: client.mav.command_int_send(
        1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
        int(round(lat * 1e7)), int(round(lon * 1e7)), 5.0), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED and v.cmd.mode is Mode.LOITER
    assert v.cmd.hold_position == pytest.approx((4.0, -2.0, 5.0), abs=0.02)
    # COMMAND_LONG, NaN position = keep the held x/y (QGC's change altitude, PX4 keeps its
    # setpoint), only the altitude (AMSL) changes; all-NaN = pause here
    assert command(v, client, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, math.nan, math.nan, 488.0 + 6.0).result == 0
    assert v.cmd.hold_position == pytest.approx((4.0, -2.0, 6.0), abs=0.02)
    assert command(v, client, M.MAV_CMD_DO_REPOSITION, *([math.nan] * 7)).result == 0
    assert v.cmd.hold_position == pytest.approx((0.0, 0.0, 3.0), abs=0.02)
    # param4 is a yaw in radians (PX4, MAVSDK goto_location, QGC's change heading): east = pi/2
    assert command(v, client, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.pi / 2, math.nan, math.nan,
                   math.nan).result == 0
    assert v.cmd.task.yaw == pytest.approx(-math.pi / 2)  # paper psi: east is -90 deg


def test_mavlink_ftp_is_nakked_so_clients_fall_back(rig):
    v, client = rig
    payload = [0] * 251
    payload[3] = 4  # OpenFileRO
    reply = exchange(v, client, lambda: client.mav.file_transfer_protocol_send(0, 1, 1, payload),
                     "FILE_TRANSFER_PROTOCOL")
    assert reply.payload[3] == 129 and reply.payload[5] == 4  # NAK of OpenFileRO


def test_battery_levels_warn_once_and_show_in_sys_status(rig):
    v, client = rig
    v.on_battery((12.1, 5.0, 200.0, 0.9))
    v.cmd.drain()
    assert v.cmd.failsafes.battery_level == 0 and not v.cmd.events
    v.on_battery((11.0, 5.0, 1900.0, 0.12))
    v.on_battery((11.0, 5.0, 1901.0, 0.12))
    assert v.cmd.failsafes.battery_level == 1 and v.cmd.events == ["Low battery: 12% remaining"]
    v.streams.schedules.clear()
    client.__dict__.setdefault("seen", []).clear()
    while client.recv_match(blocking=False) is not None:  # drop what the rig streamed before
        pass
    ss = exchange(v, client, lambda: client.mav.command_long_send(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_SYS_STATUS, 0, 0, 0, 0, 0, 0), "SYS_STATUS")
    assert (ss.voltage_battery, ss.current_battery, ss.battery_remaining) == (11000, 500, 12)
    assert ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY  # low is still healthy


def test_long_statustext_is_sent_in_mavlink2_chunks(rig):
    v, client = rig
    text = "Mission upload timed out at item 12: the previous mission is kept as it was"
    v.statustext(None, text, M.MAV_SEVERITY_WARNING)
    parts = [exchange(v, client, lambda: None, "STATUSTEXT") for _ in range(2)]
    assert {p.id for p in parts} == {1} and [p.chunk_seq for p in parts] == [0, 1]
    assert "".join(p.text for p in parts) == text


@pytest.mark.parametrize("mask,q,thrust,why", [
    (0x07, [0.0, 0.0, 0.0, 0.0], 0.5, "unit length"),
    (0x07, [math.nan, 0.0, 0.0, 0.0], 0.5, "unit length"),
    (0x07, [1.0, 0.0, 0.0, 0.0], math.nan, "thrust"),
    (0x07, [1.0, 0.0, 0.0, 0.0], 2.0, "thrust"),
    (0xFF, [1.0, 0.0, 0.0, 0.0], 0.5, "uses nothing"),
])
def test_bad_attitude_setpoints_are_refused_with_a_reason_and_change_nothing(rig, mask, q, thrust, why):
    v, client = rig
    good = lambda: client.mav.set_attitude_target_send(0, 1, 1, 0x07, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.4)  # noqa: E731
    good()
    for _ in range(5):
        v.poll()
        time.sleep(0.01)
    before = v.cmd.offboard.setpoint
    assert before is not None and before.target.thrust == pytest.approx(0.4)
    text = exchange(v, client, lambda: client.mav.set_attitude_target_send(0, 1, 1, mask, q, 0, 0, 0, thrust),
                    "STATUSTEXT")
    assert why in text.text and v.cmd.offboard.setpoint is before


def test_attitude_setpoints_as_mavsdk_sends_them():
    from autopilot.guidance import offboard
    from sil_contract import frames
    ENC = M.MAVLink(None).set_attitude_target_encode  # noqa: N806
    q = frames.euler_ned_to_quat(math.radians(10), math.radians(-5), math.radians(90))
    msg = ENC(0, 1, 1, 0x07, q, 0, 0, 0, 0.5)
    t = offboard.parse_attitude(msg)  # set_attitude: attitude + thrust, rates ignored
    assert t.att == pytest.approx((math.radians(10), math.radians(5), -math.radians(90)))
    assert t.thrust == 0.5 and t.rates == (None, None, None)
    msg = ENC(0, 1, 1, 0x80, [0, 0, 0, 0], 0.1, 0.2, 0.3, 0.45)
    t = offboard.parse_attitude(msg)  # set_attitude_rate: FRD body rates -> FLU
    assert t.att is None and t.rates == pytest.approx((0.1, -0.2, -0.3)) and t.thrust == 0.45
    msg = ENC(0, 1, 1, 0x40 | 0x03, q, 0, 0, 0.3, 0)
    t = offboard.parse_attitude(msg)  # attitude with a yaw-rate feedforward, throttle ignored
    assert t.thrust is None and t.rates == (None, None, pytest.approx(-0.3))
    from types import SimpleNamespace
    msg = SimpleNamespace(**{k: getattr(msg, k) for k in msg.get_fieldnames()}, thrust_body=[0, 0, -0.6])
    msg.type_mask = 0x20 | 0x07
    assert offboard.parse_attitude(msg).thrust == pytest.approx(0.6)  # THRUST_BODY_SET


def test_manual_control_out_of_range_is_centred_with_a_statustext_and_posctl_needs_sticks(rig):
    v, client = rig
    ack = command(v, client, M.MAV_CMD_DO_SET_MODE, 1, 3, 0)  # POSCTL without sticks
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert "no manual control" in exchange(v, client, lambda: None, "STATUSTEXT").text
    text = exchange(v, client, lambda: client.mav.manual_control_send(1, 5000, 0, 500, 32767, 0),
                    "STATUSTEXT")
    assert text.text == "MANUAL_CONTROL x=5000 r=32767 invalid: centred"
    assert (v.cmd.sticks.pitch, v.cmd.sticks.yaw) == (0.0, 0.0)
    client.mav.manual_control_send(7, 900, 0, 500, 0, 0)  # another system's: ignored
    client.mav.manual_control_send(1, 300, -200, 750, 100, 0)
    for _ in range(5):
        v.poll()
        time.sleep(0.01)
    s = v.cmd.sticks
    assert (s.pitch, s.roll, s.throttle, s.yaw) == pytest.approx((0.3, -0.2, 0.5, 0.1))
    assert command(v, client, M.MAV_CMD_DO_SET_MODE, 1, 3, 0).result == M.MAV_RESULT_ACCEPTED
    client.__dict__.setdefault("seen", []).clear()  # SYS_STATUS streamed before the sticks
    ss = exchange(v, client, lambda: client.mav.command_long_send(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_SYS_STATUS, 0, 0, 0, 0, 0, 0), "SYS_STATUS")
    rc = M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    assert ss.onboard_control_sensors_present & rc and ss.onboard_control_sensors_health & rc
    hb = exchange(v, client, lambda: None, "HEARTBEAT", t=1.0)
    assert hb.custom_mode == 3 << 16 and hb.base_mode & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED


def test_telemetry_schedules_skip_quiet_periods_with_the_same_answers():
    """Schedules.due answers [] without asking each schedule while none is due, and says
    exactly what asking every Periodic would: across rate changes, a restart (sim time
    going back) and a leap ahead."""
    import random

    from sil_contract.schedule import Periodic, Schedules

    rates = {1: 50.0, 2: 30.0, 3: 1.0, 4: 0.0, 5: 10.0}
    fast = Schedules({k: Periodic.from_rate(r) for k, r in rates.items()})
    slow = {k: Periodic.from_rate(r) for k, r in rates.items()}
    rnd, t = random.Random(3), 0.0
    for step in range(20000):
        t = t + 0.004 if step % 3000 else (t - 5.0 if step % 6000 else t + 7.0)  # restarts and leaps
        if step % 4111 == 0:
            fast[2] = Periodic(0.05)
            slow[2] = Periodic(0.05)
        if rnd.random() < 0.01:
            t += rnd.uniform(0.0, 0.5)
        assert fast.due(t) == [k for k, s in slow.items() if s.due(t)], (step, t)


def test_a_periods_telemetry_leaves_as_one_datagram_every_parser_splits():
    import socket

    from pymavlink.dialects.v20 import common as mavlink2

    from sil_contract.mavudp import MavUdpLink

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    link = MavUdpLink("gcs", sink.getsockname(), ("127.0.0.1", 0), 1, 1)
    try:
        link.queue(link.mav.attitude_encode(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
        link.queue(link.mav.local_position_ned_encode(1, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0))
        link.queue(link.mav.heartbeat_encode(2, 12, 0, 0, 4))
        link.flush()
        link.flush()  # nothing queued: nothing sent
        data, _ = sink.recvfrom(4096)
        msgs = mavlink2.MAVLink(None).parse_buffer(data)
        assert [m.get_type() for m in msgs] == ["ATTITUDE", "LOCAL_POSITION_NED", "HEARTBEAT"]
        assert [m.get_seq() for m in msgs] == [0, 1, 2]
        sink.settimeout(0.2)
        with pytest.raises(socket.timeout):
            sink.recvfrom(4096)
    finally:
        link.close()
        sink.close()
