"""Failsafes end to end (docs/failsafes.md): configured by MAVLink parameters, triggered in
flight, judged from the simulator's truth stream."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from tests.stack import Gcs, Stack

M = mavutil.mavlink
RTL = (4 << 16) | (5 << 24)
LAND = (4 << 16) | (6 << 24)
OFFBOARD = 6 << 16
HOME_LAT, HOME_LON = 47.397742, 8.545594


@pytest.fixture
def hovering(tmp_path):
    stack = Stack(log_dir=tmp_path).start()
    gcs = Gcs(stack)
    gcs.wait(lambda: gcs.hb is not None and gcs.pos is not None and gcs.hb.system_status != M.MAV_STATE_CRITICAL,
             what="stack up")
    yield stack, gcs
    gcs.close()
    stack.stop()


def set_param(gcs: Gcs, name: str, value: float, kind=M.MAV_PARAM_TYPE_REAL32):
    import struct

    wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if kind == M.MAV_PARAM_TYPE_INT32 else value
    for _ in range(3):
        gcs.link.mav.param_set_send(1, 1, name.encode(), wire, kind)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            gcs.pump()
            m = gcs.msgs.get("PARAM_VALUE")
            if m is not None and m.param_id == name:
                gcs.msgs.pop("PARAM_VALUE")
                return m
    raise AssertionError(f"no PARAM_VALUE echo for {name}")


def take_off(gcs: Gcs):
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: abs(gcs.pos.z + 2.5) < 0.15, sim_budget=10.0, what="takeoff (truth)")


def test_geofence_refuses_outside_setpoints_and_a_breach_returns_home(hovering):
    stack, gcs = hovering
    set_param(gcs, "GF_MAX_HOR_DIST", 5.0)
    set_param(gcs, "GF_ACTION", 3, M.MAV_PARAM_TYPE_INT32)  # RTL
    take_off(gcs)
    gcs.setpoint = (0.0, 0.0, -2.5, 0.0)
    gcs.pump()
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
    gcs.setpoint = (9.0, 0.0, -2.5, 0.0)  # outside: refused, the vehicle stays
    gcs.wait(lambda: any("outside geofence" in t for t in gcs.texts), what="refusal STATUSTEXT")
    start = gcs.truth_ms
    gcs.wait(lambda: gcs.truth_ms - start > 2000, what="2 s of sim time")
    assert gcs.truth_error((0.0, 0.0, -2.5)) < 0.15
    # a velocity setpoint (no position to check) carries it out: breach -> RTL, home again
    gcs.setpoint = None
    end = time.monotonic() + 60
    while gcs.hb.custom_mode != RTL and time.monotonic() < end:
        gcs.link.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0xDC7,
                                                       0, 0, 0, 2.0, 0, 0, 0, 0, 0, 0, 0)
        gcs.pump(wait=0.02)
    assert gcs.hb.custom_mode == RTL and any("Geofence breached" in t for t in gcs.texts)
    assert math.hypot(gcs.pos.x, gcs.pos.y) > 5.0
    gcs.wait(lambda: not gcs.armed and math.hypot(gcs.pos.x, gcs.pos.y) < 0.5, sim_budget=40.0,
             what="RTL home and land (truth)")


def test_gcs_heartbeat_loss_lands_when_enabled(hovering):
    stack, gcs = hovering
    set_param(gcs, "NAV_DLL_ACT", 3, M.MAV_PARAM_TYPE_INT32)  # land
    set_param(gcs, "COM_DL_LOSS_T", 1, M.MAV_PARAM_TYPE_INT32)
    take_off(gcs)
    for _ in range(3):
        gcs.link.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        gcs.pump()
    # then silence: after COM_DL_LOSS_T of both sim and wall time the vehicle lands
    gcs.wait(lambda: gcs.hb.custom_mode == LAND, what="data link loss -> AUTO.LAND")
    assert any("Data link lost" in t for t in gcs.texts)
    gcs.wait(lambda: not gcs.armed and gcs.pos.z > -0.05, sim_budget=15.0, what="landed (truth)")


def test_battery_rtl_at_critical_then_land_at_emergency(tmp_path):
    """COM_LOW_BAT_ACT 3 with the simulator's battery model, a 25 mAh pack (~18 s of hover)."""
    stack = Stack(log_dir=tmp_path, extra_sim=["--battery-mah", "25"]).start()
    gcs = Gcs(stack)
    try:
        gcs.wait(lambda: gcs.hb is not None and gcs.pos is not None
                 and gcs.hb.system_status != M.MAV_STATE_CRITICAL, what="stack up")
        set_param(gcs, "COM_LOW_BAT_ACT", 3, M.MAV_PARAM_TYPE_INT32)
        set_param(gcs, "BAT_LOW_THR", 0.5)
        set_param(gcs, "BAT_CRIT_THR", 0.45)  # RTL after ~55 % of the pack
        set_param(gcs, "BAT_EMERGEN_THR", 0.1)
        take_off(gcs)
        lat, lon = HOME_LAT + math.degrees(4.0 / 6378137.0), HOME_LON
        gcs.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, 488.0 + 2.5)
        gcs.wait(lambda: gcs.hb.custom_mode == RTL, sim_budget=20.0, what="critical battery -> RTL")
        assert any("Critical battery" in t for t in gcs.texts)
        gcs.wait(lambda: gcs.hb.custom_mode == LAND, sim_budget=15.0, what="emergency battery -> LAND")
        assert any("Emergency battery" in t for t in gcs.texts)
        gcs.wait(lambda: not gcs.armed and gcs.pos.z > -0.05, sim_budget=15.0, what="landed (truth)")
    finally:
        gcs.close()
        stack.stop()
