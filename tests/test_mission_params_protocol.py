"""Parameter and mission protocols over real UDP with a pymavlink client (no simulator).

The vehicle is polled by hand, so every exchange is deterministic; sim time is passed in.
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from autopilot.mavlink import mission as mission_mod
from autopilot.guidance.commander import Commander
from autopilot.mavlink.mission import MissionService
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState
from autopilot.params.spec import INT32, REAL32
from autopilot.params.store import ParamStore, decode_value
from sil_contract import airframe
from autopilot.process import build_vehicle
from sil_contract.mavudp import MavUdpLink
from sil_tools.procs import free_port
from tests.test_vehicle_mavlink import Rig, command, exchange

M = mavutil.mavlink
GROUND = (0.0,) * 12
HOME = (47.397742, 8.545594, 488.0)
AF = airframe.load()


def _rig(tmp_path):
    port = free_port()
    link = MavUdpLink("api", ("127.0.0.1", port), ("127.0.0.1", 0), sysid=1, compid=1)
    cmd = Commander()
    store = ParamStore(tmp_path / "params.json")
    v = Rig(build_vehicle(1, [link], cmd, AF, store, home=HOME, mission_file=tmp_path / "mission.json"))
    cmd.on_state(0.0, GROUND, True)
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    v.stream(0.0)
    assert client.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0) is not None
    return v, client, link


@pytest.fixture
def rig(tmp_path):
    v, client, link = _rig(tmp_path)
    yield v, client
    client.close()
    link.close()


def _pid(m) -> str:
    return m.param_id if isinstance(m.param_id, str) else m.param_id.decode()


def test_param_list_streams_every_value_with_count_and_index(rig):
    v, client = rig
    client.mav.param_request_list_send(1, 1)
    got = {}
    end = time.monotonic() + 3.0
    while len(got) < len(v.params.store) and time.monotonic() < end:
        v.poll()
        m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
        if m:
            got[m.param_index] = m
    n = len(v.params.store)
    assert sorted(got) == list(range(n)) and all(m.param_count == n for m in got.values())
    auto = next(m for m in got.values() if _pid(m) == "SYS_AUTOSTART")
    assert auto.param_type == INT32 and decode_value(INT32, auto.param_value) == 4001


def test_param_set_is_echoed_applied_and_persisted(rig, tmp_path):
    v, client = rig
    echo = exchange(v, client, lambda: client.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 4.5, REAL32),
                    "PARAM_VALUE")
    assert _pid(echo) == "MIS_TAKEOFF_ALT" and echo.param_value == 4.5 and echo.param_type == REAL32
    assert v.cmd.settings.takeoff_alt == 4.5
    assert ParamStore(tmp_path / "params.json").get("MIS_TAKEOFF_ALT") == 4.5


@pytest.mark.parametrize("name,value,ptype", [
    (b"MIS_TAKEOFF_ALT", 1e6, REAL32),  # out of range
    (b"MIS_TAKEOFF_ALT", math.nan, REAL32),
    (b"MIS_TAKEOFF_ALT", 3.0, INT32),  # wrong type
])
def test_out_of_range_nan_or_mistyped_param_set_echoes_the_unchanged_value(rig, name, value, ptype):
    v, client = rig
    echo = exchange(v, client, lambda: client.mav.param_set_send(1, 1, name, value, ptype), "PARAM_VALUE")
    assert echo.param_value == 2.5 and v.cmd.settings.takeoff_alt == 2.5
    assert "MIS_TAKEOFF_ALT" in exchange(v, client, lambda: None, "STATUSTEXT").text


def _item(seq, cmd=M.MAV_CMD_NAV_WAYPOINT, lat=47.3978, lon=8.5456, alt=3.0, frame=6, p1=0.0, mtype=0):
    return (1, 1, seq, frame, cmd, 0, 1, p1, 0.0, 0.0, math.nan, int(lat * 1e7), int(lon * 1e7), alt, mtype)


def _upload(v, client, items, drop=(), t0=0.0, mtype=0):
    """Upload like QGC; ``drop`` = seqs whose first request is ignored (a lost item)."""
    client.mav.mission_count_send(1, 1, len(items), mtype)
    dropped = set()
    t = t0
    end = time.monotonic() + 10.0
    while time.monotonic() < end:
        v.poll()
        t += 0.1
        v.stream(t)
        m = client.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.02)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m
        if m.seq in drop and m.seq not in dropped:
            dropped.add(m.seq)
            continue
        client.mav.mission_item_int_send(*items[m.seq])
    raise AssertionError("upload did not finish")


def _download(v, client):
    client.mav.mission_request_list_send(1, 1, 0)
    cnt = exchange(v, client, lambda: None, "MISSION_COUNT")
    out = []
    for seq in range(cnt.count):
        out.append(exchange(v, client, lambda: client.mav.mission_request_int_send(1, 1, seq, 0),
                            "MISSION_ITEM_INT"))
    client.mav.mission_ack_send(1, 1, 0, 0)
    return out


def test_upload_download_clear_round_trip(rig):
    v, client = rig
    items = [_item(0, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 3.0), _item(1), _item(2, lat=47.3979),
             _item(3, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, frame=2)]
    assert _upload(v, client, items).type == M.MAV_MISSION_ACCEPTED
    down = _download(v, client)
    assert [(m.seq, m.command, m.x, m.y, m.z) for m in down] == [(i[2], i[4], i[11], i[12], i[13]) for i in items]
    ack = exchange(v, client, lambda: client.mav.mission_clear_all_send(1, 1, 0), "MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ACCEPTED and _download(v, client) == []


def test_lost_item_is_requested_again_and_the_upload_completes(rig, monkeypatch):
    v, client = rig
    monkeypatch.setattr(mission_mod, "TIMEOUT", 0.05)
    items = [_item(i, lat=47.3978 + i * 1e-5) for i in range(4)]
    assert _upload(v, client, items, drop={2}).type == M.MAV_MISSION_ACCEPTED
    assert len(v.missions.items) == 4


def test_interrupted_or_refused_upload_keeps_the_old_mission(rig, monkeypatch, tmp_path):
    v, client = rig
    monkeypatch.setattr(mission_mod, "TIMEOUT", 0.02)
    old = [_item(0), _item(1, lat=47.3979)]
    assert _upload(v, client, old).type == M.MAV_MISSION_ACCEPTED
    # the client vanishes after the count: re-requests, then the upload is abandoned
    client.mav.mission_count_send(1, 1, 5, 0)
    requests, ack, t = 0, None, 0.0
    end = time.monotonic() + 5.0
    while ack is None and time.monotonic() < end:
        v.poll()
        t += 0.1
        v.stream(t)
        m = client.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.01)
        if m is not None and m.get_type() == "MISSION_ACK":
            ack = m
        elif m is not None:
            requests += 1
    assert requests == 1 + mission_mod.RETRIES and ack is not None
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert [it.x for it in v.missions.items] == [o[11] for o in old]
    # an item the vehicle cannot fly (bad frame) refuses the whole upload
    bad = [_item(0), _item(1, frame=M.MAV_FRAME_BODY_FRD)]
    assert _upload(v, client, bad).type == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert len(v.missions.items) == 2
    # and the kept mission is the one on disk for the next start
    assert len(mission_mod.load(tmp_path / "mission.json")[0]) == 2


def test_unknown_items_are_accepted_and_reported(rig):
    v, client = rig
    items = [_item(0), _item(1, cmd=M.MAV_CMD_DO_DIGICAM_CONTROL, lat=0, lon=0, frame=2)]
    assert _upload(v, client, items).type == M.MAV_MISSION_ACCEPTED
    text = exchange(v, client, lambda: None, "STATUSTEXT")
    assert "skips cmd 203" in text.text


def test_set_current_answers_mission_current(rig):
    v, client = rig
    assert _upload(v, client, [_item(0), _item(1)]).type == M.MAV_MISSION_ACCEPTED
    client.__dict__.get("seen", []).clear()
    client.mav.mission_set_current_send(1, 1, 1)
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        mc = exchange(v, client, lambda: None, "MISSION_CURRENT")
        if mc.seq == 1:
            break
    assert (mc.seq, mc.total, mc.mission_state) == (1, 2, MissionState.NOT_STARTED)


def test_mission_start_arms_into_auto_mission_and_retransmission_is_idempotent(rig):
    v, client = rig
    assert command(v, client, M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_DENIED  # no mission
    assert _upload(v, client, [_item(0), _item(1)]).type == M.MAV_MISSION_ACCEPTED
    assert command(v, client, M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    assert v.cmd.armed and v.cmd.mode is Mode.MISSION and v.cmd.nav.state is MissionState.ACTIVE
    v.cmd.nav.current = 1  # progress was made
    assert command(v, client, M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    assert v.cmd.nav.current == 1  # the duplicate did not restart the mission


def test_duplicate_takeoff_is_answered_without_acting_twice(rig):
    v, client = rig
    nan = math.nan
    assert command(v, client, M.MAV_CMD_NAV_TAKEOFF, *([nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    events = len(v.cmd.events)
    assert command(v, client, M.MAV_CMD_NAV_TAKEOFF, *([nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    assert len(v.cmd.events) == events


def test_mission_persists_across_a_restart(tmp_path):
    v, client, link = _rig(tmp_path)
    try:
        assert _upload(v, client, [_item(0), _item(1), _item(2)]).type == M.MAV_MISSION_ACCEPTED
    finally:
        client.close()
        link.close()
    again = MissionService(Commander(), HOME, tmp_path / "mission.json")
    assert len(again.items) == 3 and len(again.cmd.nav.items) == 3


def test_hostile_field_values_get_answers_never_exceptions(rig, caplog):
    """NaN, inf, huge and negative values in every field the vehicle reads: no handler raises."""
    import random

    v, client = rig
    rnd = random.Random(4)
    nasty = [math.nan, math.inf, -math.inf, 1e30, -1e30, -1.0, 0.0, 2.0**31, 21196.0, 65535.0]
    mav = client.mav
    senders = [
        lambda f: mav.command_long_send(1, 1, rnd.choice([16, 20, 21, 22, 176, 177, 178, 192, 224, 300,
                                                         400, 511, 512, 520]), 0, *[rnd.choice(nasty) for _ in range(7)]),
        lambda f: mav.command_int_send(1, 1, rnd.choice([0, 3, 5, 6, 99]), rnd.choice([192, 300, 22, 176]), 0, 0,
                                       *[rnd.choice(nasty) for _ in range(4)], rnd.choice([0, 2**31 - 1, -2**31]),
                                       rnd.choice([0, 2**31 - 1]), rnd.choice(nasty)),
        lambda f: mav.set_position_target_local_ned_send(0, 1, 1, rnd.choice([1, 7, 8, 9, 12]), rnd.randrange(0, 65536),
                                                         *[rnd.choice(nasty) for _ in range(11)]),
        lambda f: mav.set_position_target_global_int_send(0, 1, 1, rnd.choice([0, 5, 6, 11]), rnd.randrange(0, 65536),
                                                          rnd.choice([0, 2**31 - 1, -2**31]), rnd.choice([0, 2**31 - 1]),
                                                          *[rnd.choice(nasty) for _ in range(9)]),
        lambda f: mav.param_set_send(1, 1, rnd.choice([b"MIS_TAKEOFF_ALT", b"COM_OBL_RC_ACT", b"MDL_W_MAX", b"\xff\xfe",
                                                       b"BS_CZ1"]), rnd.choice(nasty), rnd.choice([1, 6, 9, 10])),
        lambda f: mav.param_request_read_send(1, 1, b"X", rnd.choice([-1, 0, 71, 72, 30000])),
        lambda f: mav.mission_count_send(1, 1, rnd.choice([0, 1, 3, 5000, 65535]), rnd.choice([0, 1, 2, 255])),
        lambda f: mav.mission_item_int_send(1, 1, rnd.randrange(0, 5), rnd.choice([0, 2, 3, 6, 12]),
                                            rnd.choice([16, 21, 22, 177, 178, 19, 93, 999]), 0, 1,
                                            *[rnd.choice(nasty) for _ in range(4)], rnd.choice([0, 2**31 - 1]),
                                            rnd.choice([0, -2**31]), rnd.choice(nasty), 0),
        lambda f: mav.mission_request_int_send(1, 1, rnd.randrange(0, 70000) % 65536, rnd.choice([0, 1, 2])),
        lambda f: mav.mission_set_current_send(1, 1, rnd.randrange(0, 65536)),
        lambda f: mav.set_mode_send(1, rnd.randrange(0, 256), rnd.randrange(0, 2**32)),
    ]
    import logging
    caplog.set_level(logging.ERROR, logger="autopilot.mavlink.vehicle")
    for i in range(400):
        rnd.choice(senders)(None)
        if i % 20 == 0:
            v.poll()
            v.stream(i * 0.05)
    for _ in range(20):
        v.poll()
        v.stream(30.0)
        time.sleep(0.005)
    assert v.links[0].rx_count >= 390  # they all arrived (a few pymavlink may refuse to pack)
    assert not [r for r in caplog.records if "error handling" in r.getMessage()], caplog.text[-3000:]


def _fence_items(n=4, half=0.0001):
    """An inclusion square of ``n`` vertices around home (QGC: frame GLOBAL, param1 = count)
    and an exclusion circle of 2 m 5 m north."""
    lat0, lon0 = HOME[0], HOME[1]
    corners = [(lat0 + half, lon0 + half), (lat0 + half, lon0 - half), (lat0 - half, lon0 - half),
               (lat0 - half, lon0 + half)][:n]
    items = [_item(i, 5001, lat, lon, 0.0, 0, p1=n, mtype=1) for i, (lat, lon) in enumerate(corners)]
    return items + [_item(len(items), 5004, lat0 + 5 / 111195.0, lon0, 0.0, 0, p1=2.0, mtype=1)]


def test_fence_and_rally_upload_download_clear_persist_and_legacy_requests(rig, tmp_path):
    v, client = rig
    F, R = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
    for mtype in (F, R):
        cnt = exchange(v, client, lambda: client.mav.mission_request_list_send(1, 1, mtype), "MISSION_COUNT")
        assert (cnt.count, cnt.mission_type) == (0, mtype)
    fence = _fence_items()
    ack = _upload(v, client, fence, mtype=F)
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, F)
    rally = [_item(0, 5100, HOME[0] + 15 / 111195.0, HOME[1], 10.0, 3, mtype=R)]
    assert _upload(v, client, rally, mtype=R).type == M.MAV_MISSION_ACCEPTED
    assert _upload(v, client, [_item(0), _item(1)]).type == M.MAV_MISSION_ACCEPTED  # the mission stays apart
    fs = v.cmd.failsafes
    assert len(fs.fence.polygons) == 1 and len(fs.fence.circles) == 1 and fs.fence_active == fs.fence
    assert fs.fence_violation((0.0, 0.0, 1.0), (0, 0, 0)) is None
    assert "outside inclusion polygon" in fs.fence_violation((20.0, 0.0, 1.0), (0, 0, 0))
    assert "inside exclusion circle" in fs.fence_violation((5.0, 0.5, 1.0), (0, 0, 0))
    assert v.cmd.rally == (pytest.approx((15.0, 0.0), abs=0.01),)
    # download per type: the items as uploaded
    cnt = exchange(v, client, lambda: client.mav.mission_request_list_send(1, 1, F), "MISSION_COUNT")
    assert cnt.count == 5
    it = exchange(v, client, lambda: client.mav.mission_request_int_send(1, 1, 4, F), "MISSION_ITEM_INT")
    assert (it.command, it.param1, it.mission_type) == (5004, 2.0, F)
    # a legacy request gets the INT item
    it = exchange(v, client, lambda: client.mav.mission_request_send(1, 1, 1, 0), "MISSION_ITEM_INT")
    assert it.seq == 1 and it.x == _item(1)[11]
    # saved side by side, loaded by the next start
    assert (tmp_path / "fence.json").exists() and (tmp_path / "rally.json").exists()
    again = MissionService(Commander(), HOME, tmp_path / "mission.json")
    assert [len(again.lists[t]) for t in (0, F, R)] == [2, 5, 1]
    # clear one type, then all
    ack = exchange(v, client, lambda: client.mav.mission_clear_all_send(1, 1, R), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, R) and v.cmd.rally == ()
    assert len(v.missions.lists[F]) == 5
    exchange(v, client, lambda: client.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_ALL), "MISSION_ACK")
    assert [len(v.missions.lists[t]) for t in (0, F, R)] == [0, 0, 0] and v.cmd.failsafes.fence.empty


@pytest.mark.parametrize("items,mtype,result", [
    (_fence_items(2), 1, M.MAV_MISSION_INVALID_PARAM1),  # a polygon of 2 vertices (PX4 refuses < 3)
    (_fence_items()[:3], 1, M.MAV_MISSION_INVALID_PARAM1),  # a 4-vertex polygon cut short
    ([_item(0, 5003, p1=-1.0, frame=0, mtype=1)], 1, M.MAV_MISSION_INVALID_PARAM1),  # radius < 0
    ([_item(0, 5004, p1=math.nan, frame=0, mtype=1)], 1, M.MAV_MISSION_INVALID_PARAM1),  # radius NaN
    ([_item(0, 5003, p1=3.0, frame=1, mtype=1)], 1, M.MAV_MISSION_UNSUPPORTED_FRAME),
    ([_item(0, 5003, lat=91.0, p1=3.0, frame=0, mtype=1)], 1, M.MAV_MISSION_INVALID_PARAM5_X),
    ([_item(0, M.MAV_CMD_NAV_WAYPOINT, mtype=1)], 1, M.MAV_MISSION_UNSUPPORTED),
    ([_item(0, 5001, mtype=2)], 2, M.MAV_MISSION_UNSUPPORTED),
    ([_item(0, 5100, lon=200.0, mtype=2)], 2, M.MAV_MISSION_INVALID_PARAM6_Y),
    ([_item(0), _item(1, 5100)], 0, M.MAV_MISSION_UNSUPPORTED),  # rally point inside a mission
])
def test_bad_fence_and_rally_lists_get_their_mission_result_and_change_nothing(rig, items, mtype, result):
    v, client = rig
    ack = _upload(v, client, items, mtype=mtype)
    assert (ack.type, ack.mission_type) == (result, mtype)
    assert all(not v.missions.lists[t] for t in (0, 1, 2)) and v.cmd.failsafes.fence.empty


def test_a_shape_that_does_not_contain_home_is_discarded_alone_as_px4_does(rig):
    """PX4's _updateFence checks each shape against home on its own: a polygon far from home
    and MAVSDK's radius-0 "no circle" are discarded (critical STATUSTEXT each), the square
    around home stays enforced; the upload is accepted and downloads as sent."""
    v, client = rig
    far = [_item(i + 4, 5001, lat, lon, 0.0, 0, p1=3, mtype=1) for i, (lat, lon) in
           enumerate([(HOME[0] + 0.001, HOME[1]), (HOME[0] + 0.002, HOME[1]), (HOME[0] + 0.0015, HOME[1] + 0.001)])]
    square = _fence_items()[:4]
    nothing = [_item(7, 5003, 0.0, 0.0, 0.0, 0, p1=0.0, mtype=1)]  # Circle(Point(0, 0), 0, INCLUSION)
    assert _upload(v, client, square + far + nothing, mtype=1).type == M.MAV_MISSION_ACCEPTED
    fs = v.cmd.failsafes
    assert (len(fs.fence.polygons), len(fs.fence.circles)) == (2, 1)
    assert fs.fence_active.polygons == fs.fence.polygons[:1] and fs.fence_active.circles == ()
    assert fs.fence_violation((0.0, 0.0, 1.0), (0, 0, 0)) is None
    assert fs.fence_violation((20.0, 0.0, 1.0), (0, 0, 0)) == "outside inclusion polygon 1"
    chunks, end = {}, time.monotonic() + 10.0  # id -> [severity, text]: long texts come in chunks
    while sum(t.endswith("discarded)") for _, t in chunks.values()) < 2 and time.monotonic() < end:
        v.stream(1.0)
        m = client.recv_match(type="STATUSTEXT", blocking=True, timeout=0.05)
        if m is not None:
            chunks.setdefault(m.id, [m.severity, ""])[1] += m.text
    got = [(sev, t) for sev, t in chunks.values() if t.startswith("Geofence invalid")]
    assert got == [(M.MAV_SEVERITY_CRITICAL, "Geofence invalid, doesn't contain Home position "
                    f"(inclusion {kind} discarded)") for kind in ("polygon 2", "circle 1")]
    cnt = exchange(v, client, lambda: client.mav.mission_request_list_send(1, 1, 1), "MISSION_COUNT")
    assert cnt.count == 8


def test_an_accepted_param_set_is_echoed_on_every_link(tmp_path):
    """PX4 broadcasts a changed value: a ground station on the other link sees it too."""
    port_a, port_b = free_port(), free_port()
    links = [MavUdpLink(name, ("127.0.0.1", port), ("127.0.0.1", 0), sysid=1, compid=1)
             for name, port in (("gcs", port_a), ("api", port_b))]
    cmd = Commander()
    v = Rig(build_vehicle(1, links, cmd, AF, ParamStore(tmp_path / "p.json"), home=HOME))
    cmd.on_state(0.0, GROUND, True)
    a, b = (mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=255, source_component=190)
            for p in (port_a, port_b))
    try:
        v.stream(0.0)  # both clients learn where the vehicle is
        for c in (a, b):
            assert c.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0) is not None
        b.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 4.0, M.MAV_PARAM_TYPE_REAL32)
        end = time.monotonic() + 2.0
        seen = None
        while seen is None and time.monotonic() < end:
            v.poll()
            seen = a.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
        assert seen is not None and _pid(seen) == "MIS_TAKEOFF_ALT" and seen.param_value == 4.0
    finally:
        for c in (a, b):
            c.close()
        for lk in links:
            lk.close()
