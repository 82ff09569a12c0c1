"""Telemetry: the messages the vehicle streams unasked, and their default rates (sim time).

PX4 clients never request streams (MAVLINK.md "Telemetry clients read"): everything MAVSDK
and QGC read is sent by default; SET_MESSAGE_INTERVAL and REQUEST_MESSAGE work for each.
:func:`encode` builds one message from a :class:`~autopilot.mavlink.vehicle.Vehicle`'s view of the
world; ``None`` when there is nothing to say yet (no state sample, no home).
"""

from __future__ import annotations

import math

from autopilot.guidance.commander import Motors
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState
from sil_contract import frames
from sil_contract.mavudp import mavlink as M

# message id -> default rate [Hz of sim time]
DEFAULT_RATES = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
}

_VEL_IGNORE, _ACC_IGNORE, _YAW_IGNORE, _YAW_RATE_IGNORE = 0x038, 0x1C0, 0x400, 0x800
_UINT16_MAX = 0xFFFF


def _cms(v: float) -> int:
    """m/s -> cm/s clamped to int16 (GLOBAL_POSITION_INT velocity fields)."""
    return max(-32768, min(32767, int(round(v * 100.0))))


def battery_ok(v) -> bool:
    return v.battery is not None and math.isfinite(v.battery[0])


def battery_remaining_pct(v) -> int:
    return max(0, min(100, int(round(v.battery[3] * 100.0)))) if battery_ok(v) else -1


def encode(v, mid: int, mav, t: float):
    """Message ``mid`` for vehicle ``v`` at sim time ``t`` [s], or None."""
    cmd = v.cmd
    ms = int(round(t * 1000.0)) & 0xFFFFFFFF
    if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
        return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base_mode(cmd),
                                    cmd.mode.custom_mode, system_status(v))
    if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
        return sys_status(v, mav)
    if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed_state(cmd))
    if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
        nav = cmd.nav
        total = len(nav.items)
        return mav.mission_current_encode(nav.current if total else 0, total, int(nav.state),
                                          1 if cmd.mode is Mode.MISSION else 2)
    if mid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        return battery_status(v, mav)
    if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
        if cmd.home is None:
            return None
        h = frames.nwu_to_ned(cmd.home)
        lat, lon, alt = frames.ned_to_geodetic(v.home_geo, h)
        return mav.home_position_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                        h[0], h[1], h[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                        time_usec=int(t * 1e6))
    X = v.X
    if X is None:
        return None
    pos, vel, att, rates = frames.state_to_mavlink(X)
    if mid == M.MAVLINK_MSG_ID_ATTITUDE:
        return mav.attitude_encode(ms, att[0], att[1], att[2], rates[0], rates[1], rates[2])
    if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return mav.local_position_ned_encode(ms, *pos, *vel)
    lat, lon, alt = frames.ned_to_geodetic(v.home_geo, pos)
    hdg_cdeg = int(round(math.degrees(att[2]) * 100)) % 36000
    ground_speed = math.hypot(vel[0], vel[1])
    if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        home_d = frames.nwu_to_ned(cmd.home)[2] if cmd.home else 0.0
        return mav.global_position_int_encode(
            ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int((home_d - pos[2]) * 1000),
            _cms(vel[0]), _cms(vel[1]), _cms(vel[2]), hdg_cdeg)
    if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
        cog = int(round(math.degrees(math.atan2(vel[1], vel[0])) * 100)) % 36000 \
            if ground_speed > 0.1 else _UINT16_MAX
        # a healthy simulated 3D fix: HDOP/VDOP 0.8/1.2, 12 satellites, 0.5 m / 0.8 m accuracy
        return mav.gps_raw_int_encode(int(t * 1e6), M.GPS_FIX_TYPE_3D_FIX, int(lat * 1e7),
                                      int(lon * 1e7), int(alt * 1000), 80, 120,
                                      min(int(round(ground_speed * 100)), _UINT16_MAX - 1), cog, 12,
                                      alt_ellipsoid=int(alt * 1000), h_acc=500, v_acc=800,
                                      vel_acc=100, hdg_acc=0)
    if mid == M.MAVLINK_MSG_ID_VFR_HUD:
        af = v.airframe
        w = v.w or (0.0,) * 4
        throttle = 0
        if af is not None and cmd.armed:
            throttle = int(round(100.0 * sum(x * x for x in w) / (4.0 * af.w_max ** 2)))
        return mav.vfr_hud_encode(ground_speed, ground_speed, (hdg_cdeg // 100) % 360,
                                  max(0, min(100, throttle)), alt, -vel[2])
    if mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
        g = v.guidance
        if g is None or g.motors is not Motors.FLY:
            return None
        tgt = frames.nwu_to_ned(g.pos)
        vt = frames.nwu_to_ned(g.vel) if g.vel is not None else (0.0, 0.0, 0.0)
        at = frames.nwu_to_ned(g.acc) if g.acc is not None else (0.0, 0.0, 0.0)
        mask = (_YAW_RATE_IGNORE | (_YAW_IGNORE if g.yaw is None else 0)
                | (_VEL_IGNORE if g.vel is None else 0) | (_ACC_IGNORE if g.acc is None else 0))
        yaw = frames.yaw_paper_to_ned(g.yaw) if g.yaw is not None else 0.0
        return mav.position_target_local_ned_encode(ms, M.MAV_FRAME_LOCAL_NED, mask, *tgt, *vt,
                                                    *at, yaw, 0)
    return None


def base_mode(cmd) -> int:
    bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if cmd.armed:
        bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if cmd.mode.is_auto:
        bm |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
               | M.MAV_MODE_FLAG_GUIDED_ENABLED)
    else:
        bm |= (M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
               | M.MAV_MODE_FLAG_GUIDED_ENABLED)
    return bm


def system_status(v) -> int:
    if not v.state_live:
        return M.MAV_STATE_CRITICAL
    return M.MAV_STATE_ACTIVE if v.cmd.armed else M.MAV_STATE_STANDBY


def landed_state(cmd) -> int:
    if cmd.landed or not cmd.armed:
        return M.MAV_LANDED_STATE_ON_GROUND
    if cmd.mode is Mode.TAKEOFF:
        return M.MAV_LANDED_STATE_TAKEOFF
    if cmd.mode is Mode.LAND or (cmd.mode is Mode.MISSION and cmd._mission_landing):
        return M.MAV_LANDED_STATE_LANDING
    return M.MAV_LANDED_STATE_IN_AIR


def sys_status(v, mav):
    S = M
    sensors = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
               | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_AHRS
               | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | S.MAV_SYS_STATUS_PREARM_CHECK
               | S.MAV_SYS_STATUS_SENSOR_BATTERY)
    health = sensors
    if not v.state_live:  # no state: no position, cannot arm
        health &= ~(S.MAV_SYS_STATUS_PREARM_CHECK | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_AHRS)
    if not battery_ok(v) or v.battery_level >= 2:  # unknown, critical or emergency
        health &= ~S.MAV_SYS_STATUS_SENSOR_BATTERY
    drops = sum(lk.rx_bad for lk in v.links)
    if battery_ok(v):
        volt = min(int(v.battery[0] * 1000), _UINT16_MAX - 1)
        curr = min(int(v.battery[1] * 100), 32767)
    else:
        volt, curr = _UINT16_MAX, -1
    return mav.sys_status_encode(sensors, sensors, health, 0, volt, curr,
                                 battery_remaining_pct(v), 0, min(drops, _UINT16_MAX), 0, 0, 0, 0)


def battery_status(v, mav):
    if not battery_ok(v):
        return None
    volt, curr, consumed, _ = v.battery
    cells = [_UINT16_MAX] * 10
    cells[0] = min(int(volt * 1000), _UINT16_MAX - 1)  # total in cell 0: cells not measured
    charge = (M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW,
              M.MAV_BATTERY_CHARGE_STATE_CRITICAL, M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)[v.battery_level]
    return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                                     32767, cells, min(int(curr * 100), 32767), int(consumed), -1,
                                     battery_remaining_pct(v), time_remaining=0,
                                     charge_state=charge)
