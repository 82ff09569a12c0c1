"""The sensor and estimator messages (``--estimator ekf``), from the telemetry snapshot.

HIGHRES_IMU, SCALED_PRESSURE, GPS_RAW_INT, ESTIMATOR_STATUS, VIBRATION and SYS_STATUS's
sensor bits, built as PX4 fills them (its ``mavlink/streams/*.hpp``) from what the
autopilot measured (:class:`~autopilot.sensor_status.SensorView`) and what its estimator
says (:class:`autopilot.estimation.Estimate`). :mod:`autopilot.mavlink.telemetry`
dispatches here; every function reads only the :class:`~autopilot.mavlink.telemetry.Snapshot`
and returns ``None`` when there is nothing to say (no sensor frame yet, or the truth path,
which has no sensors). docs/mavlink.md "Telemetry" says which field carries what.
"""

from __future__ import annotations

import math

from sil_contract.mavudp import mavlink as M

_UINT16_MAX = 0xFFFF
HIGHRES_WINDOW = 0.02  # s: a sensor read within the last 50 Hz HIGHRES_IMU period is "updated"
# HIGHRES_IMU fields_updated bits (MAVLink HIGHRES_IMU_UPDATED_FLAGS)
_IMU_BITS, _MAG_BITS, _BARO_BITS = 0x003F, 0x01C0, 0x1A00  # acc+gyro xyz; mag xyz; abs p, alt, temp

# SYS_STATUS bits this vehicle reports (present = enabled, as PX4 sets them)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
           | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_PREARM_CHECK
           | M.MAV_SYS_STATUS_SENSOR_BATTERY)


def _u16(x: float) -> int:
    """A non-negative value for a uint16 field (65535 = unknown, so at most 65534)."""
    if not math.isfinite(x):
        return _UINT16_MAX
    return max(0, min(_UINT16_MAX - 1, int(round(x))))


def _u32(x: float) -> int:
    return 0 if not math.isfinite(x) else max(0, min(0xFFFFFFFE, int(round(x))))


def _f(x: float) -> float:
    return float(x) if math.isfinite(x) else 0.0


def sensed(s) -> bool:
    """The snapshot carries sensors (the EKF path, after its first frame)."""
    return s.estimator == "ekf" and s.sensors is not None and s.sensors.imu is not None


def available(s, mid: int) -> bool:
    """Whether the message ``mid`` of this module has something to say now."""
    if mid == M.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
        return s.estimator == "ekf" and s.est is not None
    if not sensed(s):
        return False
    if mid == M.MAVLINK_MSG_ID_SCALED_PRESSURE:
        return s.sensors.baro is not None
    if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
        return s.sensors.gps is not None
    return True


def sensor_health(s) -> int:
    """SYS_STATUS health bits of the sensors and the estimator, PX4's way (health_report):
    each sensor while it produces finite readings; GPS while it has a 3D fix *and* the
    estimator fuses it (PX4's estimator checks report the GPS component unhealthy until
    then: MAVSDK's ``is_global_position_ok`` waits for this bit); AHRS (PX4's local position
    estimate) while the estimator has converged and its position is usable; PREARM_CHECK
    while arming would be accepted."""
    v, t, est = s.sensors, s.t, s.est
    health = M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    if v is not None:
        for ok, bit in ((v.gyro_ok, M.MAV_SYS_STATUS_SENSOR_3D_GYRO),
                        (v.accel_ok, M.MAV_SYS_STATUS_SENSOR_3D_ACCEL),
                        (v.mag_ok, M.MAV_SYS_STATUS_SENSOR_3D_MAG),
                        (v.baro_ok, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)):
            if ok(t):
                health |= bit
        if v.gps_ok(t) and est is not None and est.converged and est.gps_fused:
            health |= M.MAV_SYS_STATUS_SENSOR_GPS
    if est is not None and est.converged and est.attitude_valid and s.pos_valid:
        health |= M.MAV_SYS_STATUS_AHRS
    if s.state_live and s.arm_refusal is None:
        health |= M.MAV_SYS_STATUS_PREARM_CHECK
    return health


def highres_imu(s, mav):
    """The last raw gyro and accelerometer sample (FRD), the mag and baro of the period."""
    if not sensed(s):
        return None
    v = s.sensors
    imu, mag, baro = v.imu, v.mag, v.baro
    imu_new, mag_new, baro_new = v.updated_since(s.t - HIGHRES_WINDOW)
    updated = (_IMU_BITS if imu_new else 0) | (_MAG_BITS if mag_new and mag else 0) \
        | (_BARO_BITS if baro_new and baro else 0)
    mx, my, mz = mag.field if mag else (0.0, 0.0, 0.0)
    press, alt, temp = (baro.pressure * 0.01, baro.alt, baro.temperature) if baro else (0.0, 0.0, imu.temperature)
    return mav.highres_imu_encode(int(s.t * 1e6), *map(_f, imu.accel), *map(_f, imu.gyro),
                                  _f(mx), _f(my), _f(mz), _f(press), 0.0, _f(alt), _f(temp), updated)


def scaled_pressure(s, mav):
    """The barometer: absolute pressure [hPa], temperature [cdegC]."""
    if not sensed(s) or s.sensors.baro is None:
        return None
    b = s.sensors.baro
    return mav.scaled_pressure_encode(int(round(s.t * 1000.0)) & 0xFFFFFFFF, _f(b.pressure * 0.01), 0.0,
                                      int(round(_f(b.temperature) * 100.0)))


def gps_raw_int(s, mav):
    """The receiver's last fix: fix type (NO_FIX once silent for 1 s), satellites, position,
    eph/epv as accuracy in cm, h_acc/v_acc [mm], vel_acc [mm/s], ground speed, course."""
    if not sensed(s) or s.sensors.gps is None:
        return None
    g, fix = s.sensors.gps, s.sensors.gps_fix(s.t)
    vn, ve = _f(g.vel[0]), _f(g.vel[1])
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000 if speed > 0.1 else _UINT16_MAX
    lat, lon, alt = int(round(_f(g.lat) * 1e7)), int(round(_f(g.lon) * 1e7)), int(round(_f(g.alt) * 1000))
    return mav.gps_raw_int_encode(int(s.t * 1e6), fix, lat, lon, alt, _u16(g.eph * 100), _u16(g.epv * 100),
                                  _u16(speed * 100), cog, min(int(g.satellites), 255),
                                  alt_ellipsoid=alt, h_acc=_u32(g.eph * 1000), v_acc=_u32(g.epv * 1000),
                                  vel_acc=_u32(g.sacc * 1000), hdg_acc=0)


def estimator_status(s, mav):
    """The estimator's flags (ESTIMATOR_STATUS_FLAGS), innovation test ratios, accuracies."""
    est = s.est
    if s.estimator != "ekf" or est is None:
        return None
    return mav.estimator_status_encode(int(s.t * 1e6), int(est.flags), _f(est.vel_ratio),
                                       _f(est.pos_horiz_ratio), _f(est.pos_vert_ratio), _f(est.mag_ratio),
                                       0.0, 0.0, _f(est.pos_horiz_accuracy), _f(est.pos_vert_accuracy))


def vibration(s, mav):
    """PX4's vibration metrics: x gyro coning, y gyro, z accel; accelerometer clipping."""
    if not sensed(s):
        return None
    vx, vy, vz = s.sensors.vibration
    clip = sum(s.sensors.clipping)
    return mav.vibration_encode(int(s.t * 1e6), vx, vy, vz, min(clip, 0xFFFFFFFF), 0, 0)
