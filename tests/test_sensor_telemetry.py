"""What a ground station reads on the EKF path, from the typed snapshot (no sockets):
HIGHRES_IMU, SCALED_PRESSURE, GPS_RAW_INT, ESTIMATOR_STATUS, VIBRATION and SYS_STATUS's
sensor bits (MAVSDK's health flags), the vibration metrics, and the commander's estimator
checks (arming refused until converged, the position lost after COM_POS_FS_DELAY)."""

from __future__ import annotations

import math
from collections import namedtuple

import pytest
from pymavlink import mavutil

from autopilot.guidance.estimator_checks import PROBATION, EstimatorCheckSettings, PositionValidity, preflight
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import MissionState
from autopilot.mavlink import telemetry
from autopilot.sensor_status import SensorStatus
from sil_contract.sensing import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame
from sil_contract.state import REST

M = mavutil.mavlink
HOME = (47.397742, 8.545594, 488.0)
MAV = M.MAVLink(None)

_FIELDS = ("t pos vel q rates accel gyro_bias accel_bias pos_var vel_var att_var flags vel_ratio "
           "pos_horiz_ratio pos_vert_ratio mag_ratio pos_horiz_accuracy pos_vert_accuracy gps_fused "
           "baro_fused mag_fused xy_valid z_valid v_xy_valid v_z_valid attitude_valid converged").split()
Est = namedtuple("Est", _FIELDS)  # the Estimate's fields the vehicle reads (autopilot.estimation)


def estimate(**kw):
    base = dict(t=1.0, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0),
                rates=(0.0, 0.0, 0.0), accel=(0.0, 0.0, -9.81), gyro_bias=(0.0,) * 3, accel_bias=(0.0,) * 3,
                pos_var=(0.01,) * 3, vel_var=(0.01,) * 3, att_var=(1e-4,) * 3, flags=0x37F, vel_ratio=0.1,
                pos_horiz_ratio=0.2, pos_vert_ratio=0.3, mag_ratio=0.05, pos_horiz_accuracy=0.4,
                pos_vert_accuracy=0.6, gps_fused=True, baro_fused=True, mag_fused=True, xy_valid=True,
                z_valid=True, v_xy_valid=True, v_z_valid=True, attitude_valid=True, converged=True)
    base.update(kw)
    return Est(**base)


def imu(accel=(0.0, 0.0, -9.81), gyro=(0.0, 0.0, 0.0), dang=(0.0, 0.0, 0.0), clipping=(0, 0, 0)):
    dt = 0.004
    return ImuSample(dt, dang, tuple(a * dt for a in accel), gyro, accel, 31.5, clipping)


BARO = BaroSample(95461.0, 24.0, 488.3)
MAG = MagSample((0.21, 0.01, 0.42))
GPS = GpsSample(3, 14, 47.3977425, 8.5455941, 488.2, (3.0, 4.0, -0.5), 0.62, 0.95, 0.12)


def sensed(frames, t0=0.0, dt=0.004) -> SensorStatus:
    status = SensorStatus()
    for k, f in enumerate(frames):
        status.update(t0 + k * dt, f)
    return status


def snapshot(t=1.0, **kw) -> telemetry.Snapshot:
    base = dict(t=t, sysid=1, armed=False, mode=Mode.LOITER, landed=True, landing=False, state_live=True,
                state=REST, rotors=None, w_max=330.0, battery=(12.1, 1.0, 10.0, 0.9), battery_level=0,
                home=(0.0, 0.0, 0.0), home_geo=HOME, target=None, mission_current=0, mission_total=0,
                mission_state=MissionState.NO_MISSION, rx_drops=0, estimator="ekf")
    base.update(kw)
    return telemetry.Snapshot(**base)


def test_vibration_metrics_are_px4s_filtered_differences_and_clipping_counts():
    a = [(0.1 * (k % 3), -0.2 * (k % 2), -9.81 + 0.05 * k) for k in range(50)]
    g = [(0.01 * (k % 4), 0.0, -0.02 * (k % 2)) for k in range(50)]
    d = [(0.004 * x, 0.004 * y, 0.004 * z) for x, y, z in g]
    frames = [SensorFrame(imu(a[k], g[k], d[k], (k % 2, 0, 1))) for k in range(50)]
    v = sensed(frames).view()
    acc = gyr = con = 0.0
    for k in range(1, 50):  # by hand: m = 0.99 m + 0.01 |x_k - x_{k-1}| (cross product for coning)
        acc = 0.99 * acc + 0.01 * math.dist(a[k], a[k - 1])
        gyr = 0.99 * gyr + 0.01 * math.dist(g[k], g[k - 1])
        p, q = d[k], d[k - 1]
        c = (p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0])
        con = 0.99 * con + 0.01 * math.hypot(*c)
    assert v.vibration == pytest.approx((con, gyr, acc), rel=1e-12)
    assert v.clipping == (25, 0, 50)
    msg = telemetry.encode(snapshot(t=0.196, sensors=v), M.MAVLINK_MSG_ID_VIBRATION, MAV)
    assert (msg.vibration_x, msg.vibration_y, msg.vibration_z) == pytest.approx((con, gyr, acc), rel=1e-6)
    assert (msg.clipping_0, msg.clipping_1, msg.clipping_2) == (75, 0, 0)


def test_highres_imu_carries_the_raw_sample_and_flags_only_what_was_read():
    frames = [SensorFrame(imu(), BARO, MAG, GPS)] + [SensorFrame(imu(accel=(0.3, -0.1, -9.7), gyro=(0.01, 0.02, 0.03)))] * 9
    v = sensed(frames).view()  # the baro and mag were read at t = 0, the IMU last at 0.036 s
    msg = telemetry.encode(snapshot(t=0.036, sensors=v), M.MAVLINK_MSG_ID_HIGHRES_IMU, MAV)
    assert (msg.xacc, msg.yacc, msg.zacc) == pytest.approx((0.3, -0.1, -9.7), rel=1e-6)
    assert (msg.xgyro, msg.ygyro, msg.zgyro) == pytest.approx((0.01, 0.02, 0.03), rel=1e-6)
    assert (msg.xmag, msg.ymag, msg.zmag) == pytest.approx(MAG.field, rel=1e-6)
    assert msg.abs_pressure == pytest.approx(954.61) and msg.pressure_alt == pytest.approx(488.3)
    assert msg.temperature == pytest.approx(24.0)
    assert msg.fields_updated == 0x003F  # acc and gyro; mag and baro older than the 50 Hz period
    msg = telemetry.encode(snapshot(t=0.0, sensors=sensed(frames[:1]).view()), M.MAVLINK_MSG_ID_HIGHRES_IMU, MAV)
    assert msg.fields_updated == 0x003F | 0x01C0 | 0x1A00
    sp = telemetry.encode(snapshot(t=0.5, sensors=v), M.MAVLINK_MSG_ID_SCALED_PRESSURE, MAV)
    assert sp.press_abs == pytest.approx(954.61) and sp.temperature == 2400


def test_gps_raw_int_is_the_receivers_fix_and_no_fix_once_silent():
    v = sensed([SensorFrame(imu(), gps=GPS)]).view()
    g = telemetry.encode(snapshot(t=0.5, sensors=v), M.MAVLINK_MSG_ID_GPS_RAW_INT, MAV)
    assert (g.fix_type, g.satellites_visible) == (3, 14)
    assert (g.lat, g.lon, g.alt) == (473977425, 85455941, 488200)
    assert (g.eph, g.epv) == (62, 95)  # accuracy in cm
    assert (g.h_acc, g.v_acc, g.vel_acc) == (620, 950, 120)  # mm, mm/s
    assert g.vel == 500 and g.cog == int(round(math.degrees(math.atan2(4.0, 3.0)) * 100))
    stale = telemetry.encode(snapshot(t=1.2, sensors=v), M.MAVLINK_MSG_ID_GPS_RAW_INT, MAV)
    assert stale.fix_type == M.GPS_FIX_TYPE_NO_FIX  # silent for more than 1 s
    # the truth path keeps its stand-in fix; the EKF path without a GPS reading says nothing
    assert telemetry.encode(snapshot(estimator="truth"), M.MAVLINK_MSG_ID_GPS_RAW_INT, MAV).fix_type == 3
    no_gps = sensed([SensorFrame(imu())]).view()
    assert telemetry.encode(snapshot(t=0.0, sensors=no_gps), M.MAVLINK_MSG_ID_GPS_RAW_INT, MAV) is None
    assert not telemetry.available(snapshot(t=0.0, sensors=no_gps), M.MAVLINK_MSG_ID_GPS_RAW_INT)


def test_estimator_status_reports_the_estimates_flags_ratios_and_accuracies():
    e = estimate(flags=0x0437, vel_ratio=0.11, pos_horiz_ratio=0.22, pos_vert_ratio=0.33, mag_ratio=0.44,
                 pos_horiz_accuracy=0.5, pos_vert_accuracy=0.7)
    msg = telemetry.encode(snapshot(est=e), M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, MAV)
    assert msg.flags == 0x0437
    assert (msg.vel_ratio, msg.pos_horiz_ratio, msg.pos_vert_ratio, msg.mag_ratio) == \
        pytest.approx((0.11, 0.22, 0.33, 0.44), rel=1e-6)
    assert (msg.pos_horiz_accuracy, msg.pos_vert_accuracy) == pytest.approx((0.5, 0.7), rel=1e-6)
    for mid in (M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_VIBRATION,
                M.MAVLINK_MSG_ID_SCALED_PRESSURE):  # the truth path has no sensors and no EKF
        assert telemetry.encode(snapshot(estimator="truth", est=e), mid, MAV) is None
        assert not telemetry.available(snapshot(estimator="truth", est=e), mid)


def _health(s) -> int:
    return telemetry.encode(s, M.MAVLINK_MSG_ID_SYS_STATUS, MAV).onboard_control_sensors_health


GYRO, ACC, MAGB, BAROB = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO, M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                          M.MAV_SYS_STATUS_SENSOR_3D_MAG, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
GPSB, AHRS, PREARM = M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_AHRS, M.MAV_SYS_STATUS_PREARM_CHECK


def test_sys_status_gps_ahrs_and_prearm_turn_healthy_only_once_the_estimator_converged():
    """MAVSDK: is_global_position_ok = GPS present and healthy, is_armable = PREARM_CHECK."""
    v = sensed([SensorFrame(imu(), BARO, MAG, GPS)]).view()
    waiting = snapshot(t=0.0, sensors=v, est=estimate(converged=False, gps_fused=False),
                       arm_refusal="estimator not converged")
    h = _health(waiting)
    assert h & GYRO and h & ACC and h & MAGB and h & BAROB  # the sensors themselves are alive
    assert not h & (GPSB | AHRS | PREARM)
    ready = snapshot(t=0.0, sensors=v, est=estimate())
    assert _health(ready) & (GPSB | AHRS | PREARM) == GPSB | AHRS | PREARM
    present = telemetry.encode(ready, M.MAVLINK_MSG_ID_SYS_STATUS, MAV).onboard_control_sensors_present
    assert present & (GYRO | ACC | MAGB | BAROB | GPSB | AHRS | PREARM) == GYRO | ACC | MAGB | BAROB | GPSB | AHRS | PREARM
    later = snapshot(t=2.0, sensors=v, est=estimate(), pos_valid=False)  # every sensor silent since t = 0
    h = _health(later)
    assert not h & (GYRO | ACC | MAGB | BAROB | GPSB | AHRS)
    # the truth path: healthy at once (today's behaviour)
    assert _health(snapshot(estimator="truth")) & (GPSB | AHRS | PREARM | GYRO) == GPSB | AHRS | PREARM | GYRO


def test_garbage_readings_are_unhealthy_and_never_reach_a_field_as_nan():
    nan = math.nan
    bad = ImuSample(0.004, (nan,) * 3, (nan,) * 3, (nan,) * 3, (nan,) * 3)
    v = sensed([SensorFrame(imu(), BARO, MAG, GPS), SensorFrame(bad, BaroSample(nan, nan, nan),
                                                            MagSample((nan, 0.0, 0.0)))]).view()
    s = snapshot(t=0.004, sensors=v, est=estimate())
    assert not _health(s) & (GYRO | ACC | MAGB | BAROB)
    msg = telemetry.encode(s, M.MAVLINK_MSG_ID_HIGHRES_IMU, MAV)
    assert all(math.isfinite(getattr(msg, f)) for f in ("xacc", "xgyro", "xmag", "abs_pressure", "pressure_alt"))
    assert v.vibration == (0.0, 0.0, 0.0)  # a NaN sample does not poison the metrics


def test_preflight_refuses_until_converged_and_while_a_test_ratio_is_high():
    s = EstimatorCheckSettings()
    assert "not initialised" in preflight(None, s)
    assert "not converged" in preflight(estimate(converged=False), s)
    assert preflight(estimate(), s) is None
    why = preflight(estimate(pos_horiz_ratio=0.8), s)
    assert why.startswith("Preflight Fail: EKF HORIZ POS ERROR") and "0.80 > 0.5" in why
    assert "HGT" in preflight(estimate(pos_vert_ratio=1.5), s)
    assert "YAW" in preflight(estimate(mag_ratio=math.nan), s)


def test_position_is_lost_after_com_pos_fs_delay_and_regained_after_probation():
    s = EstimatorCheckSettings()  # COM_POS_FS_DELAY 1 s, COM_POS_FS_EPH 5 m
    p, dt = PositionValidity(), 0.004
    t, lost_at, back_at = 0.0, None, None
    while t < 6.0:
        xy_valid = not (1.0 <= t < 3.0)  # dead reckoning ran out at 1 s, position back at 3 s
        valid = p.update(t, xy_valid, 0.5, s)
        if not valid and lost_at is None:
            lost_at = t
        if valid and lost_at is not None and back_at is None:
            back_at = t
        t = round(t + dt, 9)
    assert lost_at == pytest.approx(2.0, abs=dt)
    assert back_at == pytest.approx(3.0 + PROBATION, abs=dt)
    q = PositionValidity()
    assert q.update(0.0, True, 6.0, s) and not q.update(1.0, True, 6.0, s)  # eph beyond COM_POS_FS_EPH
    r = PositionValidity()
    assert r.update(0.0, True, 0.3, s) and r.update(0.9, False, 0.3, s) and r.update(0.95, True, 0.3, s)
    assert r.update(1.9, False, 0.3, s)  # a short dropout restarts the count


def test_an_estimators_position_is_valid_only_after_probation_and_arming_needs_it_where_the_mode_does():
    from autopilot.guidance.commander import Commander
    from autopilot.guidance.types import Rejected
    s = EstimatorCheckSettings()
    p = PositionValidity(valid=False)  # the EKF path: nothing valid before the estimate is
    assert not p.update(0.0, True, 0.3, s) and not p.update(0.99, True, 0.3, s) and p.update(1.0, True, 0.3, s)
    c = Commander()
    c.on_state(0.0, REST, True, pos_valid=False)
    with pytest.raises(Rejected, match="AUTO.LOITER needs a valid position estimate"):
        c.arm()  # PX4's mode requirement: Hold needs a position
    c.arm_refusal = "estimator not converged"
    with pytest.raises(Rejected, match="Arming denied: estimator not converged"):
        c.arm()
    assert not c.armed
    c.arm_refusal = None
    c.on_state(0.1, REST, True, pos_valid=True)
    c.arm()
    assert c.armed
    texts = [str(e) for e in c.drain().texts]
    assert not any("Position" in t for t in texts)  # the first valid position is no news
    c.on_state(0.2, REST, True, pos_valid=False)
    assert any("Position lost (GPS)" in str(t) for t in c.drain().texts)
