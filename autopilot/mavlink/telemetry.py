"""Telemetry: the messages the vehicle streams unasked, from a typed snapshot, on sim time.

PX4 clients never request streams (docs/mavlink.md "Telemetry clients read"): everything MAVSDK
and QGC read is sent by default; SET_MESSAGE_INTERVAL and REQUEST_MESSAGE work for each.
:func:`encode` builds one message from a :class:`Snapshot` (everything a message may say,
named and typed; nothing else is read), ``None`` when there is nothing to say yet (no state
sample, no home). :class:`Streams` holds each message's rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.guidance.types import Guidance, Motors
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState
from autopilot.mavlink import sensor_telemetry as sensing
from sil_contract import frames
from sil_contract.mavudp import mavlink as M
from sil_contract.schedule import Periodic, Schedules
from sil_contract.state import State

# message id -> default rate [Hz of sim time]; the sensor and estimator messages at PX4's
# "onboard" link rates (mavlink_main.cpp: the API link MAVSDK uses in PX4 SITL)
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
    M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 2.0,  # only while orbiting
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,  # the sensor messages: --estimator ekf only
    M.MAVLINK_MSG_ID_SCALED_PRESSURE: 1.0,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,
    M.MAVLINK_MSG_ID_VIBRATION: 0.5,
}
_SENSED = {M.MAVLINK_MSG_ID_HIGHRES_IMU: sensing.highres_imu, M.MAVLINK_MSG_ID_SCALED_PRESSURE:
           sensing.scaled_pressure, M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: sensing.estimator_status,
           M.MAVLINK_MSG_ID_VIBRATION: sensing.vibration}

PX4_VERSION = (1, 15, 0)  # advertised flight_sw_version; QGC warns below 1.4.1
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # MAVSDK refuses missions without
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE  # QGC's GeoFence editor needs it
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY  # and its Rally editor this
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_FTP  # read-only, inside the data directory
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION)

_VEL_IGNORE, _ACC_IGNORE, _YAW_IGNORE, _YAW_RATE_IGNORE = 0x038, 0x1C0, 0x400, 0x800
_UINT16_MAX = 0xFFFF


@dataclass(frozen=True, slots=True)
class FlightView:
    """What the flight loop knows that telemetry reports (built once per step it serves)."""

    t: float  # sim time [s] (advanced by wall time while the state stream is lost)
    state_live: bool  # state samples arrive from the simulator
    state: State | None  # the estimate the controller flies on (None before the first sample)
    rotors: tuple | None  # rotor speeds acting [rad/s]
    battery: tuple | None  # (V, A, mAh consumed, remaining 0..1), NaN = no battery model
    guidance: Guidance | None  # what the commander asked for this step
    est: object = None  # the EKF's Estimate (autopilot.estimation) of this step; None: truth path
    sensors: object = None  # the sensors (autopilot.sensor_status.SensorView); None: truth path


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Everything a telemetry message may say, at one sim time."""

    t: float  # sim time [s]
    sysid: int
    armed: bool
    mode: Mode
    landed: bool
    landing: bool  # descending to land (EXTENDED_SYS_STATE)
    state_live: bool
    state: State | None  # NWU/ZYX estimate
    rotors: tuple | None  # [rad/s]
    w_max: float  # nominal fastest rotor speed [rad/s] (VFR_HUD throttle)
    battery: tuple | None  # (V, A, mAh consumed, remaining) or None
    battery_level: int  # 0 ok, 1 low, 2 critical, 3 emergency
    home: tuple | None  # NWU [m]
    home_geo: tuple  # (lat deg, lon deg, alt m AMSL) of the local origin
    target: Guidance | None  # the active target (POSITION_TARGET_LOCAL_NED)
    mission_current: int
    mission_total: int
    mission_state: MissionState
    rx_drops: int  # messages that failed to parse, all links
    orbit: object = None  # the :class:`~autopilot.guidance.orbit.Orbit` flown in Mode.ORBIT
    manual_seen: bool = False  # MANUAL_CONTROL has arrived (a joystick is in use)
    manual_ok: bool = False  # ... and is not lost
    failsafe: bool = False  # a failsafe action is in effect (HEARTBEAT CRITICAL, as PX4)
    terminated: bool = False  # flight termination (HEARTBEAT FLIGHT_TERMINATION)
    pos_valid: bool = True  # the horizontal position is measured (GPS_RAW_INT fix, SYS_STATUS GPS)
    estimator: str = "truth"  # what the controller flies on (--estimator): ekf or truth
    est: object = None  # the EKF's Estimate (ESTIMATOR_STATUS), None on the truth path
    sensors: object = None  # the sensors' SensorView (HIGHRES_IMU, ...), None on the truth path
    arm_refusal: str | None = None  # why arming is refused now (SYS_STATUS PREARM_CHECK), None: armable

    @property
    def battery_ok(self) -> bool:
        return self.battery is not None and math.isfinite(self.battery[0])

    @property
    def battery_pct(self) -> int:
        return max(0, min(100, int(round(self.battery[3] * 100.0)))) if self.battery_ok else -1


class Streams:
    """The rate of every streamed message, in sim time (SET_MESSAGE_INTERVAL changes one)."""

    def __init__(self) -> None:
        self.schedules = Schedules({mid: Periodic.from_rate(r) for mid, r in DEFAULT_RATES.items()})

    def set_interval(self, msg_id: float, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default; a MAV_RESULT."""
        if not (_finite(msg_id) and _finite(interval_us)):
            return M.MAV_RESULT_DENIED
        mid = int(msg_id)
        if mid not in DEFAULT_RATES:
            return M.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.schedules[mid] = Periodic(math.inf)
        elif interval_us == 0:
            self.schedules[mid] = Periodic.from_rate(DEFAULT_RATES[mid])
        else:
            self.schedules[mid] = Periodic(interval_us * 1e-6)
        return M.MAV_RESULT_ACCEPTED

    def due(self, t: float) -> list[int]:
        return self.schedules.due(t)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _cms(v: float) -> int:
    """m/s -> cm/s clamped to int16 (GLOBAL_POSITION_INT velocity fields)."""
    return max(-32768, min(32767, int(round(v * 100.0))))


def available(s: Snapshot, mid: int) -> bool:
    """Whether :func:`encode` has something to say for ``mid`` now (REQUEST_MESSAGE)."""
    if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
        return s.home is not None
    if mid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        return s.battery_ok
    if mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
        return s.target is not None and s.target.motors is Motors.FLY and s.state is not None
    if mid == M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS:
        return s.mode is Mode.ORBIT and s.orbit is not None
    if mid in _SENSED or (mid == M.MAVLINK_MSG_ID_GPS_RAW_INT and s.estimator == "ekf"):
        return sensing.available(s, mid)
    if mid in (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
               M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
        return True
    return s.state is not None


def encode(s: Snapshot, mid: int, mav):
    """Message ``mid`` for snapshot ``s``, or None (nothing to say yet)."""
    ms = int(round(s.t * 1000.0)) & 0xFFFFFFFF
    if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
        return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base_mode(s),
                                    s.mode.custom_mode, system_status(s))
    if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
        return sys_status(s, mav)
    if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed_state(s))
    if mid == M.MAVLINK_MSG_ID_MISSION_CURRENT:
        total = s.mission_total
        return mav.mission_current_encode(s.mission_current if total else 0, total, int(s.mission_state),
                                          1 if s.mode is Mode.MISSION else 2)
    if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return autopilot_version(s, mav)
    if mid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        return battery_status(s, mav)
    if mid in _SENSED:
        return _SENSED[mid](s, mav)
    if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT and s.estimator == "ekf":
        return sensing.gps_raw_int(s, mav)  # the receiver's fix (below: the truth path's stand-in)
    if mid == M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS:
        if not available(s, mid):
            return None
        o = s.orbit
        lat, lon, alt = frames.ned_to_geodetic(s.home_geo, frames.nwu_to_ned((*o.centre, o.z)))
        return mav.orbit_execution_status_encode(int(s.t * 1e6), o.signed_radius, M.MAV_FRAME_GLOBAL,
                                                 int(round(lat * 1e7)), int(round(lon * 1e7)), alt)
    if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
        if s.home is None:
            return None
        h = frames.nwu_to_ned(s.home)
        lat, lon, alt = frames.ned_to_geodetic(s.home_geo, h)
        return mav.home_position_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                        h[0], h[1], h[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                        time_usec=int(s.t * 1e6))
    X = s.state
    if X is None:
        return None
    pos, vel, att, rates = frames.state_to_mavlink(X)
    if mid == M.MAVLINK_MSG_ID_ATTITUDE:
        return mav.attitude_encode(ms, att[0], att[1], att[2], rates[0], rates[1], rates[2])
    if mid == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        return mav.attitude_quaternion_encode(ms, *frames.euler_ned_to_quat(*att), *rates)
    if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return mav.local_position_ned_encode(ms, *pos, *vel)
    lat, lon, alt = frames.ned_to_geodetic(s.home_geo, pos)
    hdg_cdeg = int(round(math.degrees(att[2]) * 100)) % 36000
    ground_speed = math.hypot(vel[0], vel[1])
    if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        home_d = frames.nwu_to_ned(s.home)[2] if s.home else 0.0
        return mav.global_position_int_encode(
            ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int((home_d - pos[2]) * 1000),
            _cms(vel[0]), _cms(vel[1]), _cms(vel[2]), hdg_cdeg)
    if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
        cog = int(round(math.degrees(math.atan2(vel[1], vel[0])) * 100)) % 36000 \
            if ground_speed > 0.1 else _UINT16_MAX
        # a healthy simulated 3D fix: HDOP/VDOP 0.8/1.2, 12 satellites, 0.5 m / 0.8 m accuracy
        return mav.gps_raw_int_encode(int(s.t * 1e6), M.GPS_FIX_TYPE_3D_FIX if s.pos_valid
                                      else M.GPS_FIX_TYPE_NO_FIX, int(lat * 1e7),
                                      int(lon * 1e7), int(alt * 1000), 80, 120,
                                      min(int(round(ground_speed * 100)), _UINT16_MAX - 1), cog, 12,
                                      alt_ellipsoid=int(alt * 1000), h_acc=500, v_acc=800,
                                      vel_acc=100, hdg_acc=0)
    if mid == M.MAVLINK_MSG_ID_VFR_HUD:
        w = s.rotors or (0.0,) * 4
        throttle = int(round(100.0 * sum(x * x for x in w) / (4.0 * s.w_max ** 2))) if s.armed else 0
        return mav.vfr_hud_encode(ground_speed, ground_speed, (hdg_cdeg // 100) % 360,
                                  max(0, min(100, throttle)), alt, -vel[2])
    if mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
        g = s.target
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


def base_mode(s: Snapshot) -> int:
    bm = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if s.armed:
        bm |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if s.mode.is_auto:
        bm |= (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
               | M.MAV_MODE_FLAG_GUIDED_ENABLED)
    elif s.mode.manual:  # PX4: flag_control_manual_enabled, attitude controlled
        bm |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    return bm


def system_status(s: Snapshot) -> int:
    if s.terminated:
        return M.MAV_STATE_FLIGHT_TERMINATION
    if not s.state_live or (s.failsafe and s.armed):
        return M.MAV_STATE_CRITICAL
    return M.MAV_STATE_ACTIVE if s.armed else M.MAV_STATE_STANDBY


def landed_state(s: Snapshot) -> int:
    if s.landed or not s.armed:
        return M.MAV_LANDED_STATE_ON_GROUND
    if s.mode is Mode.TAKEOFF:
        return M.MAV_LANDED_STATE_TAKEOFF
    if s.landing:
        return M.MAV_LANDED_STATE_LANDING
    return M.MAV_LANDED_STATE_IN_AIR


def sys_status(s: Snapshot, mav):
    S = M
    sensors = sensing.SENSORS
    if s.estimator == "ekf":  # each sensor and the estimator as measured (sensor_telemetry)
        health = sensing.sensor_health(s) | S.MAV_SYS_STATUS_SENSOR_BATTERY
    else:  # the truth path: healthy at once
        health = sensors
    if not s.state_live:  # no state: no position, cannot arm
        health &= ~(S.MAV_SYS_STATUS_PREARM_CHECK | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_AHRS)
    if s.arm_refusal is not None:  # arming would be denied (e.g. the estimator has not converged)
        health &= ~S.MAV_SYS_STATUS_PREARM_CHECK
    if not s.battery_ok or s.battery_level >= 2:  # unknown, critical or emergency
        health &= ~S.MAV_SYS_STATUS_SENSOR_BATTERY
    if not s.pos_valid:
        health &= ~S.MAV_SYS_STATUS_SENSOR_GPS
    if s.manual_seen:  # a joystick in use: present and enabled; healthy while it streams
        sensors |= S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        if s.manual_ok:
            health |= S.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    if s.battery_ok:
        volt = min(int(s.battery[0] * 1000), _UINT16_MAX - 1)
        curr = min(int(s.battery[1] * 100), 32767)
    else:
        volt, curr = _UINT16_MAX, -1
    return mav.sys_status_encode(sensors, sensors, health, 0, volt, curr, s.battery_pct, 0,
                                 min(s.rx_drops, _UINT16_MAX), 0, 0, 0, 0)


def battery_status(s: Snapshot, mav):
    if not s.battery_ok:
        return None
    volt, curr, consumed, _ = s.battery
    cells = [_UINT16_MAX] * 10
    cells[0] = min(int(volt * 1000), _UINT16_MAX - 1)  # total in cell 0: cells not measured
    charge = (M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW,
              M.MAV_BATTERY_CHARGE_STATE_CRITICAL, M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)[s.battery_level]
    return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                                     32767, cells, min(int(curr * 100), 32767), int(consumed), -1,
                                     s.battery_pct, time_remaining=0, charge_state=charge)


def autopilot_version(s: Snapshot, mav):
    major, minor, patch = PX4_VERSION
    sw = (major << 24) | (minor << 16) | (patch << 8) | M.FIRMWARE_VERSION_TYPE_OFFICIAL
    return mav.autopilot_version_encode(CAPABILITIES, sw, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0,
                                        s.sysid, bytes(18))
