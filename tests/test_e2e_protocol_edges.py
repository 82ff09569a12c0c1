"""Protocol edge cases against the real processes (pymavlink as the client).

A lost MISSION_ITEM_INT mid-upload (the vehicle re-requests it), an upload that fails midway
(the previous mission stays), duplicate commands (acked, not run twice), out-of-range
and mistyped PARAM_SETs (the unchanged value echoed, STATUSTEXT).
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from sil_tools.testing import Gcs

M = mavutil.mavlink
HANG = 20.0  # wall s: hang guard per protocol exchange


@pytest.fixture(scope="module")
def gcs(sil_module_stack_factory):
    # one stack for the module: the upload test leaves a mission, the other arms on the ground
    # and sends refused PARAM_SETs; neither depends on what the other left
    g = Gcs(sil_module_stack_factory(link=None, truth=False))
    g.wait_heartbeat()
    yield g
    g.close()


def recv(g: Gcs, types, timeout=HANG):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = g.link.recv_match(type=types, blocking=True, timeout=0.1)
        if m is not None:
            if m.get_type() == "STATUSTEXT":
                g.texts.append(m.text)
            return m
    raise AssertionError(f"no {types}")


def item(seq, lat_off=0.0):
    return (1, 1, seq, 6, 16, 0, 1, 0, 0, 0, math.nan, int((47.3977 + lat_off) * 1e7), 85456000, 3.0, 0)


def upload(g, n, lose=(), bad=None):
    g.link.mav.mission_count_send(1, 1, n, 0)
    lost = set()
    while True:
        m = recv(g, ["MISSION_REQUEST_INT", "MISSION_ACK"])
        if m.get_type() == "MISSION_ACK":
            return m, lost
        if m.seq in lose and m.seq not in lost:
            lost.add(m.seq)  # this item is "lost on the way": send nothing
            continue
        it = list(item(m.seq, 1e-5 * m.seq))
        if m.seq == bad:
            it[3] = M.MAV_FRAME_BODY_FRD  # a waypoint in a frame no vehicle can fly
        g.link.mav.mission_item_int_send(*it)


def count_on_vehicle(g):
    g.link.mav.mission_request_list_send(1, 1, 0)
    return recv(g, ["MISSION_COUNT"]).count


def test_lost_item_is_re_requested_and_a_failed_upload_keeps_the_old_mission(gcs):
    ack, lost = upload(gcs, 4, lose={2})
    assert ack.type == M.MAV_MISSION_ACCEPTED and lost == {2}
    assert count_on_vehicle(gcs) == 4
    # the client's upload fails at item 3 (the silent-client timeout is tested in
    # test_mission_params_protocol.py: 1.5 s x 5 retries of wall time is too slow here)
    ack, _ = upload(gcs, 6, bad=3)
    assert ack.type == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert count_on_vehicle(gcs) == 4  # the previous mission, unchanged
    gcs.link.mav.mission_request_int_send(1, 1, 3, 0)
    assert recv(gcs, ["MISSION_ITEM_INT"]).x == item(3, 3e-5)[11]


def test_duplicate_commands_and_bad_params_get_clear_answers(gcs):
    gcs.wait(lambda: gcs.hb.system_status == M.MAV_STATE_STANDBY, what="simulator live")
    for _ in range(3):  # MAVSDK retransmits the same command when an ack is late
        gcs.link.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    acks = [recv(gcs, ["COMMAND_ACK"]) for _ in range(3)]
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED] * 3
    gcs.wait(lambda: gcs.armed, what="armed")
    texts = []
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        m = gcs.link.recv_match(type="STATUSTEXT", blocking=True, timeout=0.1)
        if m:
            texts.append(m.text)
    assert sum("Armed" in t for t in texts) <= 1  # armed once, not three times
    for value, ptype in ((1e6, M.MAV_PARAM_TYPE_REAL32), (math.nan, M.MAV_PARAM_TYPE_REAL32),
                         (2.0, M.MAV_PARAM_TYPE_INT32)):
        gcs.link.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", value, ptype)
        texts = []
        while True:  # the STATUSTEXT (maybe in MAVLink 2 chunks) comes first, then the echo
            m = recv(gcs, ["PARAM_VALUE", "STATUSTEXT"])
            if m.get_type() == "PARAM_VALUE":
                break
            texts.append(m.text)
        assert m.param_value == 2.5 and m.param_type == M.MAV_PARAM_TYPE_REAL32
        assert "MIS_TAKEOFF_ALT" in "".join(texts), texts
