"""MAVSDK (the `mavsdk` 4.x native binding) plugins of a complete PX4 vehicle, against one stack.

One simulator + autopilot pair and one MAVSDK connection serve the whole module (each test
starts and ends landed and disarmed), at ``--speed 0``; flights are short and judged from
the simulator's truth stream, budgets in sim time. Plugins: ``geofence`` and ``mission_raw``
(a QGC .plan with mission, fence and rally), rally RTL, ``action.do_orbit``, ``offboard``
attitude / attitude rate, ``manual_control``, ``ftp``, ``log_files``, ``failure``.
"""

from __future__ import annotations

import json
import math
import threading
import time

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="pip install mavsdk (the test extra)")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.geofence import (  # noqa: E402
    Circle, FenceType, Geofence, GeofenceData, GeofenceError, Point, Polygon)
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionNedYaw, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402


HOME = (47.397742, 8.545594, 488.0)
LOITER = (4 << 16) | (3 << 24)
ALT = 3.0


def geo(n: float, e: float) -> tuple[float, float]:
    """Latitude, longitude of a point n metres north, e metres east of home."""
    return (HOME[0] + math.degrees(n / 6378137.0),
            HOME[1] + math.degrees(e / (6378137.0 * math.cos(math.radians(HOME[0])))))


class Vehicle:
    """The module's stack, MAVSDK system and plugins."""

    def __init__(self, stack):
        self.stack = stack
        self.truth = stack.truth(1)  # the simulator's truth, every sample since the start
        self.sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        assert self.sdk.add_any_connection(f"udpin://127.0.0.1:{stack.api_port}") == \
            mavsdk.ConnectionResult.SUCCESS
        self.system = self.sdk.first_autopilot(20.0)
        assert self.system is not None, "MAVSDK found no autopilot"
        s = self.system
        self.tel, self.action, self.param = Telemetry(s), Action(s), Param(s)
        self.offboard, self.raw = Offboard(s), MissionRaw(s)
        end = time.monotonic() + 20.0
        while time.monotonic() < end:
            h = self.tel.health()
            if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
                break
            time.sleep(0.05)
        assert h.is_armable, vars(h)

    def take_off(self, alt: float = ALT) -> None:
        self.param.set_param_float("MIS_TAKEOFF_ALT", alt)
        self.action.arm()
        self.action.takeoff()
        self.truth.wait_until(lambda s: abs(s.d + alt) < 0.15, 15.0, f"takeoff to {alt} m (truth)")

    def wait_mode(self, custom_mode: int, what: str, wall: float = 30.0) -> None:
        end = time.monotonic() + wall
        while time.monotonic() < end:
            if self.hb_mode() == custom_mode:
                return
            time.sleep(0.02)
        raise AssertionError(f"{what}: custom_mode {self.hb_mode()} != {custom_mode}")

    def hb_mode(self) -> int:
        return self.truth_mode.get("custom_mode", -1)

    def wait_disarmed(self, wall: float = 60.0) -> None:
        end = time.monotonic() + wall
        while self.tel.armed() and time.monotonic() < end:
            time.sleep(0.05)
        assert not self.tel.armed(), "disarmed after landing"

    def land_and_disarm(self) -> None:
        if self.tel.armed():
            try:
                self.action.land()
            except Exception:  # noqa: BLE001 - already landing / landed: the wait decides
                pass
            self.wait_disarmed()

    def long(self, cmd: int, *params: float) -> int:
        """COMMAND_LONG from a QGC-like client on the GCS link; its COMMAND_ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(3):
            self.acks.clear()
            self.hb.mav.command_long_send(1, 1, cmd, attempt, *p)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                for a in list(self.acks):
                    if a.command == cmd:
                        return a.result
                time.sleep(0.01)
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def clear_all(self) -> None:
        """MISSION_CLEAR_ALL of type ALL (mission, fence and rally), as QGC's "clear all"."""
        from pymavlink import mavutil
        self.hb.mav.mission_clear_all_send(1, 1, mavutil.mavlink.MAV_MISSION_TYPE_ALL)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and (self.raw.download_rallypoints() or self.raw.download_mission()):
            time.sleep(0.1)

    def close(self) -> None:
        self.sdk.destroy()


@pytest.fixture(scope="module")
def vehicle(sil_module_stack_factory):
    stack = sil_module_stack_factory(link=None)  # MAVSDK is the ground station, on the API link
    v = Vehicle(stack)
    v.truth_mode, v.msgs, v.acks, v.texts = {}, {}, [], []
    # HEARTBEAT custom_mode as MAVSDK receives it (flight_mode() folds PX4 modes MAVSDK lacks)
    from pymavlink import mavutil
    hb = mavutil.mavlink_connection(f"udpin:127.0.0.1:{stack.gcs_port}")
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            m = hb.recv_match(blocking=True, timeout=0.2)
            if m is None or m.get_srcComponent() != 1:
                continue
            kind = m.get_type()
            v.msgs[kind] = m
            if kind == "HEARTBEAT":
                v.truth_mode["custom_mode"] = m.custom_mode
                v.truth_mode["system_status"] = m.system_status
            elif kind == "COMMAND_ACK":
                v.acks.append(m)
            elif kind == "STATUSTEXT":
                v.texts.append(m.text)
    th = threading.Thread(target=watch, daemon=True)
    th.start()
    v.hb = hb
    yield v
    stop.set()
    th.join(1.0)
    hb.close()
    v.close()


def _download_fence(fence, tries: int = 20):
    """download_geofence(), again while MAVSDK says BUSY: its own transfer of a refused upload
    can outlive the error it returned (seen on a loaded machine), as a user's script retries."""
    from mavsdk.plugins.geofence import GeofenceError

    for _ in range(tries - 1):
        try:
            return fence.download_geofence()
        except GeofenceError as e:
            if e.result.name != "BUSY":
                raise
            time.sleep(0.1)
    return fence.download_geofence()


def test_geofence_inclusion_polygon_uploads_and_leaving_it_holds(vehicle):
    v = vehicle
    fence = Geofence(v.system)
    square = [Point(*geo(n, e)) for n, e in ((4, 4), (4, -4), (-4, -4), (-4, 4))]
    fence.upload_geofence(GeofenceData([Polygon(square, FenceType.INCLUSION)], []))
    down = fence.download_geofence()
    assert len(down.polygons) == 1 and len(down.polygons[0].points) == 4
    assert down.polygons[0].points[0].latitude_deg == pytest.approx(square[0].latitude_deg, abs=1e-7)
    # a polygon of two vertices is refused (MISSION_ACK INVALID_PARAM1 -> MAVSDK error)
    with pytest.raises(GeofenceError):
        fence.upload_geofence(GeofenceData([Polygon(square[:2], FenceType.INCLUSION)], []))
    assert len(_download_fence(fence).polygons) == 1  # the previous fence stays
    v.take_off()
    v.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    v.offboard.start()
    v.offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))  # north, out of the square
    v.wait_mode(LOITER, "GF_ACTION 2 (hold) on leaving the polygon")
    v.truth.sleep(3.0)
    n = v.truth.latest.pos[0]
    assert 3.8 < n < 5.5, f"held near the edge (north {n:.2f} m)"
    fence.clear_geofence()
    assert not fence.download_geofence().polygons
    v.land_and_disarm()


def _example_fence_items(square: list, circle) -> list:
    """The FENCE items MAVSDK's geofence plugin makes of a GeofenceData (``geofence_impl.cpp``
    ``assemble_items``): polygon vertices then circles, frame GLOBAL_INT, param1 the vertex
    count or the radius, ``current`` on the first."""
    from mavsdk.plugins.mission_raw import MissionItem

    rows = [(5001, len(square), p) for p in square] + [(5003, circle.radius, circle.point)]
    return [MissionItem(seq, 5, cmd, int(seq == 0), 0, float(p1), 0.0, 0.0, 0.0,
                        round(pt.latitude_deg * 1e7), round(pt.longitude_deg * 1e7), 0.0, 1)
            for seq, (cmd, p1, pt) in enumerate(rows)]


def test_mavsdk_geofence_example_upload_polygon_and_radius_0_circle_accepted_polygon_enforced(vehicle):
    """MAVSDK's own ``geofence.py`` example: an inclusion square of +-0.0001 deg around
    ``telemetry.home()`` and ``Circle(Point(0, 0), 0, FenceType.INCLUSION)`` ("if you don't
    want to set the circular geofence, send it like this"). As PX4: accepted, the circle
    (which contains nothing) discarded with a critical STATUSTEXT, the square enforced.

    MAVSDK 4.1's geofence plugin refuses a radius of 0 itself (INVALID_ARGUMENT, no
    MISSION_COUNT leaves it), so the example fails there against any vehicle; the items it
    sends with other MAVSDK versions then go through MAVSDK's ``MissionRaw``, the same bytes."""
    from mavsdk.plugins.telemetry import StatusTextType

    v = vehicle
    fence = Geofence(v.system)
    said = []
    sub = v.tel.subscribe_status_text(lambda s, _: said.append((s.type, s.text)))
    try:
        home = v.tel.home()
        lat, lon = home.latitude_deg, home.longitude_deg
        square = [Point(lat - 0.0001, lon - 0.0001), Point(lat + 0.0001, lon - 0.0001),
                  Point(lat + 0.0001, lon + 0.0001), Point(lat - 0.0001, lon + 0.0001)]
        circle = Circle(Point(0, 0), 0, FenceType.INCLUSION)
        try:
            fence.upload_geofence(GeofenceData([Polygon(square, FenceType.INCLUSION)], [circle]))
        except GeofenceError as e:  # MAVSDK 4.1, before sending anything
            assert e.result.name == "INVALID_ARGUMENT", e
            v.raw.upload_geofence(_example_fence_items(square, circle))
        discarded = (StatusTextType.CRITICAL,
                     "Geofence invalid, doesn't contain Home position (inclusion circle 1 discarded)")
        end = time.monotonic() + 10.0
        while discarded not in said and time.monotonic() < end:
            time.sleep(0.05)
        assert discarded in said, said[-5:]
        down = _download_fence(fence)  # stored as uploaded, as PX4 does
        assert len(down.polygons) == 1 and [c.radius for c in down.circles] == [0.0]
        # the square is enforced: fly north out of it, GF_ACTION 2 holds at its edge
        edge = math.radians(lat + 0.0001 - HOME[0]) * 6378137.0  # truth north of the edge [m]
        v.take_off()
        v.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        v.offboard.start()
        v.offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
        v.wait_mode(LOITER, "GF_ACTION 2 (hold) on leaving the example's square")
        assert any("Geofence breached (outside inclusion polygon 1)" in t for _, t in said), said[-5:]
        v.truth.sleep(3.0)
        n = v.truth.latest.pos[0]
        assert edge - 0.3 < n < edge + 1.5, f"held near the edge {edge:.2f} m (north {n:.2f} m)"
    finally:
        v.tel.unsubscribe_status_text(sub)
    fence.clear_geofence()
    assert not fence.download_geofence().polygons
    v.action.goto_location(*geo(0.0, 0.0), HOME[2] + ALT, 0.0)  # land where the next test expects
    v.truth.wait_until(lambda s: math.dist(s.pos, (0.0, 0.0, -ALT)) < 0.3, 30.0, "back over the origin")
    v.land_and_disarm()


def _plan(path) -> None:
    """A QGC .plan: takeoff + 2 waypoints, an inclusion polygon 40 x 40 m containing them and
    the rally point, an exclusion circle away from the route, one rally point 15 m north."""
    wp = lambda seq, cmd, n, e, alt: {  # noqa: E731
        "type": "SimpleItem", "doJumpId": seq + 1, "autoContinue": True, "command": cmd, "frame": 3,
        "params": [0, 0, 0, None, *geo(n, e), alt]}
    plan = {
        "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 2,
                    "hoverSpeed": 2, "plannedHomePosition": [HOME[0], HOME[1], HOME[2]],
                    "items": [wp(0, 22, 0, 0, ALT), wp(1, 16, 5, 0, ALT), wp(2, 16, 5, 5, ALT)]},
        "geoFence": {"version": 2, "circles": [
            {"circle": {"center": list(geo(-10, -10)), "radius": 3.0}, "inclusion": False, "version": 1}],
            "polygons": [{"inclusion": True, "version": 1, "polygon": [
                list(geo(20, 20)), list(geo(20, -20)), list(geo(-20, -20)), list(geo(-20, 20))]}]},
        "rallyPoints": {"version": 2, "points": [[*geo(15, 0), 10.0]]},
    }
    path.write_text(json.dumps(plan))


def test_a_qgc_plan_with_mission_fence_and_rally_uploads_whole_and_rtl_lands_at_the_rally_point(
        vehicle, tmp_path):
    v = vehicle
    _plan(tmp_path / "f.plan")
    d = v.raw.import_qgroundcontrol_mission(str(tmp_path / "f.plan"))
    assert (len(d.mission_items), len(d.geofence_items), len(d.rally_items)) == (3, 5, 1)
    v.raw.upload_mission(d.mission_items)
    v.raw.upload_geofence(d.geofence_items)
    v.raw.upload_rally_points(d.rally_items)
    assert [(i.command, i.x, i.y) for i in v.raw.download_mission()] == \
        [(i.command, i.x, i.y) for i in d.mission_items]
    assert [(i.command, i.x, i.y, i.param1) for i in v.raw.download_geofence()] == \
        [(i.command, i.x, i.y, i.param1) for i in d.geofence_items]
    assert [(i.command, i.x, i.y) for i in v.raw.download_rallypoints()] == \
        [(i.command, i.x, i.y) for i in d.rally_items]
    v.take_off()
    v.action.goto_location(*geo(12.0, 0.0), HOME[2] + ALT, 0.0)  # nearer the rally point than home
    v.truth.wait_until(lambda s: math.dist(s.pos, (12.0, 0.0, -ALT)) < 0.3, 20.0, "goto inside the fence")
    v.action.return_to_launch()
    v.truth.wait_until(lambda s: s.d > -0.05 and math.hypot(s.n - 15.0, s.e) < 0.5, 60.0,
                 "RTL landed at the rally point (truth)")
    v.wait_disarmed()
    v.clear_all()


ORBIT = (3 << 16) | (1 << 24)  # PX4 POSCTL.ORBIT: 16973824


def test_orbit_flies_its_circle_as_px4_reports_it_and_radius_0_is_denied(vehicle):
    from mavsdk.plugins.action import ActionError, OrbitYawBehavior
    from pymavlink import mavutil
    v = vehicle
    v.take_off()
    with pytest.raises(ActionError) as e:  # radius 0: COMMAND_ACK DENIED
        v.action.do_orbit(0.0, 1.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, *geo(3, 0), HOME[2] + ALT)
    assert e.value.result.name == "COMMAND_DENIED"
    centre = (3.0, 0.0)
    v.action.do_orbit(3.0, 1.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, *geo(*centre), HOME[2] + ALT)
    assert ORBIT == 16973824
    v.wait_mode(ORBIT, "Mode ORBIT (POSCTL.ORBIT)")
    v.truth.wait_until(lambda s: abs(math.hypot(s.n - centre[0], s.e - centre[1]) - 3.0) < 0.3, 15.0, "on the circle")
    v.truth.sleep(4.0)  # let the speed ramp up
    t0 = v.truth.t
    v.truth.sleep(6.0)
    pos = v.truth.between(t0)
    r = [math.hypot(s.n - centre[0], s.e - centre[1]) for s in pos]
    assert max(abs(x - 3.0) for x in r) < 0.3, (min(r), max(r))
    path = sum(math.dist(a.pos[:2], b.pos[:2]) for a, b in zip(pos, pos[1:]))
    speed = path / (pos[-1].t - pos[0].t)
    assert speed == pytest.approx(1.0, abs=0.15)
    # clockwise seen from above: the NED angle about the centre grows
    a0 = math.atan2(pos[0].e - centre[1], pos[0].n - centre[0])
    a1 = math.atan2(pos[len(pos) // 4].e - centre[1], pos[len(pos) // 4].n - centre[0])
    assert math.remainder(a1 - a0, 2 * math.pi) > 0
    # yaw: front to the centre (truth ATTITUDE yaw = bearing from the vehicle to the centre)
    n, e, _ = v.truth.latest.pos
    bearing = math.atan2(centre[1] - e, centre[0] - n)
    assert abs(math.remainder(v.truth.latest.yaw - bearing, 2 * math.pi)) < math.radians(10)
    st = v.msgs.get("ORBIT_EXECUTION_STATUS")
    assert st is not None and st.radius == pytest.approx(3.0) and st.frame == mavutil.mavlink.MAV_FRAME_GLOBAL
    assert st.x == pytest.approx(geo(*centre)[0] * 1e7, abs=2) and st.z == pytest.approx(HOME[2] + ALT, abs=0.01)
    # QGC's pause (DO_REPOSITION all NaN) holds, change altitude (DO_REPOSITION p7 AMSL) climbs there
    M = mavutil.mavlink
    assert v.long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, *[math.nan] * 4) == M.MAV_RESULT_ACCEPTED
    v.wait_mode(LOITER, "paused: AUTO.LOITER")
    held = v.truth.latest.pos
    assert v.long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, math.nan, math.nan, HOME[2] + 5.0) == 0
    v.truth.wait_until(lambda s: abs(s.d + 5.0) < 0.15, 10.0, "change altitude to 5 m")
    assert math.hypot(v.truth.latest.pos[0] - held[0], v.truth.latest.pos[1] - held[1]) < 0.4
    # ROI east of the vehicle: the hold faces it (yaw 90 deg NED); ROI NONE keeps the heading
    n, e, _ = v.truth.latest.pos
    lat, lon = geo(n, e + 20.0)
    assert v.long(M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, lat, lon, HOME[2]) == M.MAV_RESULT_ACCEPTED
    v.truth.wait_until(lambda s: abs(math.remainder(s.yaw - math.pi / 2, 2 * math.pi)) < math.radians(5),
                 10.0, "yaw toward the ROI (truth)")
    assert v.long(M.MAV_CMD_DO_SET_ROI_NONE) == M.MAV_RESULT_ACCEPTED
    v.truth.sleep(2.0)
    assert abs(math.remainder(v.truth.latest.yaw - math.pi / 2, 2 * math.pi)) < math.radians(5)
    v.land_and_disarm()


def test_offboard_attitude_holds_a_tilt_and_attitude_rate_a_yaw_rate_judged_from_truth(vehicle):
    from mavsdk.plugins.offboard import Attitude, AttitudeRate
    v = vehicle
    hover = v.param.get_param_float("MPC_THR_HOVER")
    assert 0.4 < hover < 0.55
    v.take_off()
    yaw0 = math.degrees(v.truth.latest.yaw)
    v.offboard.set_attitude(Attitude(0.0, 0.0, yaw0, hover))  # mask 0x07: quaternion + thrust
    v.offboard.start()
    tilt = 10.0
    v.offboard.set_attitude(Attitude(tilt, 0.0, yaw0, hover / math.cos(math.radians(tilt))))
    v.truth.sleep(1.0)
    t0, z0 = v.truth.t, v.truth.latest.pos[2]
    v.truth.sleep(2.0)
    rolls = [math.degrees(s.roll) for s in v.truth.between(t0)]
    assert all(abs(r - tilt) < 1.5 for r in rolls), (min(rolls), max(rolls))
    assert abs(v.truth.latest.pos[2] - z0) < 1.0
    v.offboard.set_attitude(Attitude(0.0, 0.0, yaw0, hover))  # level again: body rates keep a tilt
    v.truth.sleep(1.0)
    v.offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 30.0, hover))  # mask 0x80: body rates
    v.truth.sleep(1.0)
    t0, yaw_a = v.truth.t, v.truth.latest.yaw
    v.truth.sleep(3.0)
    att = v.truth.between(t0)
    rate = math.degrees(sum(math.remainder(b.yaw - a.yaw, 2 * math.pi) for a, b in zip(att, att[1:]))) \
        / (att[-1].t - att[0].t)
    assert rate == pytest.approx(30.0, abs=3.0), rate
    assert all(abs(s.roll) < math.radians(3) for s in att)  # level while yawing
    here = v.truth.latest.pos
    v.offboard.set_position_ned(PositionNedYaw(here[0], here[1], -ALT, 0.0))
    v.truth.sleep(2.0)
    v.offboard.stop()
    v.land_and_disarm()


POSCTL = 3 << 16
RTL = (4 << 16) | (5 << 24)


def test_manual_control_flies_a_box_in_posctl_and_its_loss_returns_home(vehicle):
    from mavsdk.plugins.manual_control import ManualControl, ManualControlError
    from mavsdk.plugins.telemetry import FlightMode
    v = vehicle
    mc = ManualControl(v.system)
    with pytest.raises(ManualControlError) as e:  # MAVSDK refuses out-of-range sticks itself
        mc.set_manual_control_input(2.0, 0.0, 0.5, 0.0)
    assert e.value.result.name == "INPUT_OUT_OF_RANGE"
    v.param.set_param_float("MPC_VEL_MANUAL", 1.0)
    stick = [0.0, 0.0, 0.5, 0.0]  # x pitch, y roll, z throttle (0.5 = centre), r yaw
    stop = threading.Event()

    def joystick():  # QGC's virtual joystick sends at 25 Hz, MAVSDK's example every 20 ms
        while not stop.is_set():
            mc.set_manual_control_input(*stick)
            time.sleep(0.02)
    js = threading.Thread(target=joystick, daemon=True)
    js.start()
    try:
        armed_at = v.truth.latest.pos  # home: where it arms
        v.take_off()
        mc.start_position_control()  # DO_SET_MODE POSCTL: accepted with sticks live
        v.wait_mode(POSCTL, "POSCTL")
        assert v.tel.flight_mode() == FlightMode.POSCTL
        assert v.tel.rc_status().is_available  # SYS_STATUS RC_RECEIVER healthy
        start, t_start = v.truth.latest.pos, v.truth.t
        corners = [start]
        yaw = v.truth.latest.yaw  # the sticks are in the heading frame: forward, right
        fwd, right = (math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))
        for (x, y) in ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)):
            dn, de = x * fwd[0] + y * right[0], x * fwd[1] + y * right[1]
            p0 = v.truth.latest.pos
            stick[:2] = [x, y]
            v.truth.wait_until(lambda s: (s.n - p0[0]) * dn + (s.e - p0[1]) * de > 2.5, 15.0, f"leg {x},{y}")
            stick[:2] = [0.0, 0.0]  # centred: brake, then hold
            v.truth.sleep(3.0)
            t0 = v.truth.t
            v.truth.sleep(1.0)
            held = v.truth.between(t0)
            assert math.dist(held[0].pos, held[-1].pos) < 0.1, "position held with centred sticks"
            p1 = v.truth.latest.pos
            along = (p1[0] - p0[0]) * dn + (p1[1] - p0[1]) * de
            across = abs((p1[0] - p0[0]) * de - (p1[1] - p0[1]) * dn)
            assert along > 2.5 and across < 0.3, (along, across)
            corners.append(p1)
        assert all(abs(s.d - start[2]) < 0.3 for s in v.truth.between(t_start))  # altitude held
        assert math.hypot(corners[-1][0] - start[0], corners[-1][1] - start[1]) < 1.0, corners
    finally:
        stop.set()
        js.join(1.0)
    # the joystick stops: after COM_RC_LOSS_T the vehicle returns (NAV_RCL_ACT 2) and lands
    v.wait_mode(RTL, "manual control loss -> AUTO.RTL")
    assert any("Manual control lost" in t for t in v.texts)
    v.truth.wait_until(lambda s: s.d > -0.05 and math.hypot(s.n - armed_at[0], s.e - armed_at[1]) < 0.5,
                 60.0, "RTL landed at home (truth)")
    v.wait_disarmed()
    assert not v.tel.rc_status().is_available


def _until_done(start, wall: float = 60.0):
    """Run an async MAVSDK transfer ``start(cb)``; returns (final result, progress seen)."""
    done, seen, final = threading.Event(), [], []

    def cb(result, data, _ud):
        seen.append((result.name, data))
        if result.name != "NEXT":
            final.append(result)
            done.set()
    start(cb)
    assert done.wait(wall), f"transfer did not finish: {seen[-3:]}"
    return final[0], seen


def test_ftp_lists_downloads_and_refuses_escapes_and_writes(vehicle, tmp_path):
    from mavsdk.plugins.ftp import Ftp, FtpError
    v = vehicle
    f = Ftp(v.system)
    v.param.set_param_float("MIS_TAKEOFF_ALT", 2.7)  # params.json exists and changed
    listing = f.list_directory("/")
    names = {e.name: e for e in listing.entries} if hasattr(listing, "entries") else {}
    assert "logs" in names and names["logs"].entry_type.name == "DIRECTORY", listing
    want = (v.stack.vehicle_dir(1) / "params.json").read_bytes()
    assert names["params.json"].size_bytes == len(want)
    for burst in (True, False):
        out = tmp_path / ("burst" if burst else "plain")
        out.mkdir()  # MAVSDK's burst download does not create the local folder
        result, progress = _until_done(lambda cb: f.download_async("/params.json", str(out), burst, cb))
        assert result.name == "SUCCESS", progress[-3:]
        assert (out / "params.json").read_bytes() == want
    result, _ = _until_done(lambda cb: f.download_async("/missing.txt", str(tmp_path / "m"), False, cb))
    assert result.name == "FILE_DOES_NOT_EXIST"
    (tmp_path / "e").mkdir()
    result, _ = _until_done(lambda cb: f.download_async("/../../etc/passwd", str(tmp_path / "e"), True, cb))
    assert result.name == "FILE_PROTECTED"
    with pytest.raises(FtpError) as e:
        f.list_directory("/..")
    assert e.value.result.name == "FILE_PROTECTED"
    (tmp_path / "up.txt").write_text("x")
    result, _ = _until_done(lambda cb: f.upload_async(str(tmp_path / "up.txt"), "/", cb))
    assert result.name == "FILE_PROTECTED"
    assert not (v.stack.vehicle_dir(1) / "up.txt").exists()


def test_log_files_lists_and_downloads_a_flight_ulog_that_pyulog_reads_completely(vehicle, tmp_path):
    from mavsdk.plugins.log_files import LogFiles, LogFilesError
    pyulog = pytest.importorskip("pyulog", reason="pip install pyulog (the test extra)")
    v = vehicle
    lf = LogFiles(v.system)
    v.take_off(2.0)  # one short flight of its own
    v.land_and_disarm()
    entries = lf.get_entries()
    assert entries and [e.id for e in entries] == list(range(len(entries)))
    last = entries[-1]
    assert last.size_bytes > 10_000 and last.date.startswith("20"), (last.date, last.size_bytes)
    path = tmp_path / "flight.ulg"
    result, progress = _until_done(lambda cb: lf.download_log_file_async(last, str(path), cb))
    assert result.name == "SUCCESS" and path.stat().st_size == last.size_bytes
    u = pyulog.ULog(str(path))
    assert not u.file_corruption
    lp = u.get_dataset("vehicle_local_position").data
    assert lp["z"].min() == pytest.approx(-2.0, abs=0.15) and abs(lp["z"][-1]) < 0.05
    assert any("Armed" in m.message for m in u.logged_messages) and "MIS_TAKEOFF_ALT" in u.initial_parameters
    # the tlog of every packet (listed over MAVLink FTP), read to its end by pymavlink
    from mavsdk.plugins.ftp import Ftp
    from pymavlink import mavutil
    tlog = next(e.name for e in Ftp(v.system).list_directory("/logs").entries if e.name.endswith(".tlog"))
    m = mavutil.mavlink_connection(str(v.stack.vehicle_dir(1) / "logs" / tlog))
    kinds = set()
    while (msg := m.recv_match()) is not None:
        kinds.add(msg.get_type())
    assert {"HEARTBEAT", "COMMAND_LONG", "COMMAND_ACK", "LOCAL_POSITION_NED", "LOG_REQUEST_DATA"} <= kinds
    assert m.mav.total_receive_errors == 0
    lf.erase_all_log_files()
    with pytest.raises(LogFilesError) as e:
        lf.get_entries()
    assert e.value.result.name == "NO_LOGFILES"


TERMINATION = 10 << 16  # 655360


def test_failure_injection_is_gated_and_a_motor_off_terminates_a_gps_loss_descends(vehicle):
    from mavsdk.plugins.failure import Failure, FailureError, FailureType, FailureUnit
    from pymavlink import mavutil
    M = mavutil.mavlink
    v = vehicle
    fail = Failure(v.system)
    assert v.param.get_param_int("SYS_FAILURE_EN") == 0
    with pytest.raises(FailureError) as e:  # MAVSDK reads SYS_FAILURE_EN and refuses itself
        fail.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
    # DISABLED once MAVSDK has read the parameter; DENIED (the vehicle's answer) when the
    # plugin's own read had not come back yet: both a refusal, which one is MAVSDK's timing
    assert e.value.result.name in ("DISABLED", "DENIED")
    assert v.long(M.MAV_CMD_INJECT_FAILURE, 101, 1, 1) == M.MAV_RESULT_DENIED  # as PX4
    v.param.set_param_int("SYS_FAILURE_EN", 1)
    assert v.long(M.MAV_CMD_INJECT_FAILURE, 99, 1, 0) == M.MAV_RESULT_UNSUPPORTED  # unknown unit
    assert v.long(M.MAV_CMD_INJECT_FAILURE, 101, 7, 1) == M.MAV_RESULT_UNSUPPORTED  # intermittent
    assert v.long(M.MAV_CMD_INJECT_FAILURE, 101, math.nan, 1) == M.MAV_RESULT_DENIED
    v.param.set_param_int("CBRK_FLIGHTTERM", 0)  # termination enabled (PX4: 121212 = warn only)
    # the attitude-failure path as PX4 flies it: without this vehicle's rotor-loss landing
    # (SIL_RL_EN, tests/test_e2e_rotor_loss.py), the lost motor tips it over
    v.param.set_param_int("SIL_RL_EN", 0)
    v.take_off(5.0)
    # MAVSDK 4.1's plugin reads SYS_FAILURE_EN when it is created (a later PARAM_SET's echo
    # does not reach its subscription): create it again after enabling
    fail = Failure(v.system)
    fail.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
    v.wait_mode(TERMINATION, "attitude failure -> flight termination")
    assert v.truth_mode["system_status"] == M.MAV_STATE_FLIGHT_TERMINATION
    assert any("Injected: motor 1 off" in t for t in v.texts)
    said = "".join(v.texts)  # long texts arrive in chunks
    assert "Attitude failure" in said and "flight terminated" in said, v.texts[-5:]
    v.truth.wait_until(lambda s: s.d > -0.05, 10.0, "fell to the ground (truth)")
    v.wait_disarmed(10.0)
    # motor repaired, off again: a GPS loss in HOLD descends level and lands (PX4's DESCEND)
    fail.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 0)
    v.param.set_param_int("CBRK_FLIGHTTERM", 121212)
    v.param.set_param_int("SIL_RL_EN", 1)
    v.truth.sleep(1.0)
    v.take_off(3.0)
    fail.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
    v.wait_mode((4 << 16) | (6 << 24), "no position -> AUTO.LAND (descend)")
    assert any("no position" in t for t in v.texts)
    with pytest.raises(Exception):
        v.action.hold()  # position modes refused meanwhile
    v.truth.wait_until(lambda s: s.d > -0.05, 15.0, "descended and landed (truth)")
    v.wait_disarmed(20.0)
    fail.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
    v.param.set_param_int("SYS_FAILURE_EN", 0)
