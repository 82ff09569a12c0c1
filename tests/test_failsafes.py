"""Failsafes end to end on the pytest plugin (docs/failsafes.md): configured by MAVLink
parameters (preloaded by the marker, or set in the test), triggered in flight, judged from
the simulator's truth stream."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

M = mavutil.mavlink
HOME_LAT, HOME_LON = 47.397742, 8.545594


@pytest.mark.sil(params={"GF_MAX_HOR_DIST": 5.0, "GF_ACTION": 3})  # fence 5 m, breach -> RTL
def test_geofence_refuses_outside_setpoints_and_a_breach_returns_home(sil_vehicle, sil_truth):
    assert sil_vehicle.param("GF_ACTION") == 3
    sil_vehicle.takeoff(sim_timeout=10.0)
    sil_vehicle.start_offboard((0.0, 0.0, -2.5), yaw_deg=0.0)
    sil_vehicle.setpoint(9.0, 0.0, -2.5, yaw_deg=0.0)  # outside: refused, the vehicle stays
    sil_vehicle.wait_until(lambda: any("outside geofence" in t for t in sil_vehicle.texts), 5.0,
                           "refusal STATUSTEXT")
    since = sil_truth.t
    # a refused setpoint does not keep the stream alive: look for less than COM_OF_LOSS_T (1 s)
    sil_truth.sleep(0.6)
    sil_truth.assert_inside((-0.15, -0.15, -2.65), (0.15, 0.15, -2.35), since=since)
    # a velocity setpoint (no position to check) carries it out: breach -> RTL, home again
    sil_vehicle.stop_setpoints()
    link = sil_vehicle.link.conn.mav

    def pushed_out():
        link.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0xDC7,
                                                0, 0, 0, 2.0, 0, 0, 0, 0, 0, 0, 0)
        return sil_vehicle.mode == "AUTO.RTL"

    sil_vehicle.wait_until(pushed_out, 20.0, "geofence breach -> AUTO.RTL")
    assert any("Geofence breached" in t for t in sil_vehicle.texts)
    assert math.hypot(sil_truth.latest.n, sil_truth.latest.e) > 5.0
    sil_vehicle.wait_until(lambda: not sil_vehicle.armed, 40.0, "RTL home and land")
    sil_truth.assert_landed()
    sil_truth.assert_reached((0.0, 0.0, 0.0), 0.5, since=sil_truth.t - 1.0)  # at home (truth)
    sil_truth.assert_not_crashed()


# the loss is judged on both clocks (clients send heartbeats on the wall clock): at a bounded
# speed 1 s of wall time is at most 10 s of sim time, whatever the machine's load
# (the client heartbeats at 4 Hz here: at its default 1 Hz a 1 s timeout is lost on any jitter)
@pytest.mark.sil(speed=10, params={"NAV_DLL_ACT": 3, "COM_DL_LOSS_T": 1})  # GCS silent 1 s -> land
def test_gcs_heartbeat_loss_lands_when_enabled(sil_vehicle, sil_truth):
    sil_vehicle.link.gcs_heartbeat_period_s = 0.25
    sil_vehicle.takeoff(sim_timeout=10.0)
    # a fast stack can take off within the client's first heartbeat period (1 s of wall time,
    # and udpin drops what it sends before the vehicle spoke): make sure one got through
    sil_vehicle.link.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
    sil_vehicle.link.gcs_heartbeat_period_s = None  # the ground station goes silent
    sil_vehicle.wait_until(lambda: sil_vehicle.mode == "AUTO.LAND", 60.0, "data link loss -> AUTO.LAND")
    assert any("Data link lost" in t for t in sil_vehicle.texts)
    sil_vehicle.wait_until(lambda: not sil_vehicle.armed, 15.0, "landed and disarmed")
    sil_truth.assert_landed()
    sil_truth.assert_not_crashed()


@pytest.mark.sil(sim_args=["--battery-mah", "25"],  # a 25 mAh pack: ~18 s of hover
                 params={"COM_LOW_BAT_ACT": 3, "BAT_LOW_THR": 0.5, "BAT_CRIT_THR": 0.45,  # RTL after ~55 %
                         "BAT_EMERGEN_THR": 0.1})
def test_battery_rtl_at_critical_then_land_at_emergency(sil_vehicle, sil_truth):
    """COM_LOW_BAT_ACT 3 with the simulator's battery model."""
    sil_vehicle.takeoff(sim_timeout=10.0)
    sil_truth.wait_near((0.0, 0.0, -2.5), 0.15, sim_timeout=5.0)
    lat, lon = HOME_LAT + math.degrees(4.0 / 6378137.0), HOME_LON
    sil_vehicle.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, lon, 488.0 + 2.5)
    sil_vehicle.wait_until(lambda: sil_vehicle.mode == "AUTO.RTL", 20.0, "critical battery -> RTL")
    assert any("Critical battery" in t for t in sil_vehicle.texts)
    sil_vehicle.wait_until(lambda: sil_vehicle.mode == "AUTO.LAND", 15.0, "emergency battery -> LAND")
    assert any("Emergency battery" in t for t in sil_vehicle.texts)
    sil_vehicle.wait_until(lambda: not sil_vehicle.armed, 15.0, "landed and disarmed")
    sil_truth.assert_landed()
