"""The vehicle on its estimator (``--estimator ekf``), end to end with real processes: the
simulator's sensor models, the samples over Zenoh, the autopilot's EKF, what a ground
station reads, and the reactions to a sensor failure, judged from the simulator's truth.

- pymavlink (the plugin's gated ground station): arming refused until the EKF converged,
  then HIGHRES_IMU, GPS_RAW_INT, ESTIMATOR_STATUS, VIBRATION, SCALED_PRESSURE and
  SYS_STATUS's sensor bits as PX4 streams them; a takeoff, a hover, a landing on the estimate;
- a GPS failure injected in a hover (MAV_CMD_INJECT_FAILURE, SYS_FAILURE_EN 1, as MAVSDK's
  ``failure_injection.py`` does): dead reckoning, then the position-loss failsafe
  EKF2_NOAID_TOUT + COM_POS_FS_DELAY later, a level descent and a landing (docs/failsafes.md);
- MAVSDK: health true only once the estimator converged, takeoff, a waypoint, land.
"""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

M = mavutil.mavlink
EKF = pytest.mark.sil(estimator="ekf")
ATT, VH, VV, PH_ABS, PV_ABS = 1, 2, 4, 16, 32  # ESTIMATOR_STATUS_FLAGS
GPS_UNIT, FAIL_OK, FAIL_OFF = 4, 0, 1  # FAILURE_UNIT_SENSOR_GPS, FAILURE_TYPE_OK / _OFF
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
           | M.MAV_SYS_STATUS_PREARM_CHECK)
LAND_MODE = "AUTO.LAND"
HOME = (47.397742, 8.545594, 488.0)  # --home's default: the simulator's NED origin


class Record:
    """Every message of the kinds asked for, with the vehicle's clock when it arrived."""

    def __init__(self, v, *kinds):
        self.v, self.kinds, self.seen = v, set(kinds), {k: [] for k in kinds}
        v.link.listeners.append(self)

    def __call__(self, msg) -> None:
        kind = msg.get_type()
        if kind in self.kinds:
            self.seen[kind].append((self.v.link.vehicle_s, msg))

    def last(self, kind: str):
        return self.seen[kind][-1][1] if self.seen[kind] else None


def _armable(v) -> bool:
    s = v.message("SYS_STATUS")
    return s is not None and bool(s.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)


@EKF
def test_on_the_ekf_arming_waits_for_convergence_and_the_sensors_stream_as_px4s(sil_vehicle, sil_truth):
    v = sil_vehicle
    rec = Record(v, "SYS_STATUS", "ESTIMATOR_STATUS", "HIGHRES_IMU", "GPS_RAW_INT", "VIBRATION",
                 "SCALED_PRESSURE")
    v.wait_until(lambda: rec.last("SYS_STATUS") is not None, 5.0, "a SYS_STATUS")
    first = rec.last("SYS_STATUS")
    assert first.onboard_control_sensors_present & SENSORS == SENSORS
    if not first.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK:  # not converged yet
        ack = v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        assert ack.result == M.MAV_RESULT_DENIED
        v.wait_until(lambda: any("Arming denied: estimator" in t for t in v.texts), 2.0, "the reason")
        assert not v.armed
    v.wait_until(lambda: _armable(v), 60.0, "the estimator converged (SYS_STATUS PREARM_CHECK)")
    t_ready = v.link.vehicle_s
    # GPS and AHRS healthy only once converged; MAVSDK's is_global_position_ok reads the GPS bit
    for t, s in rec.seen["SYS_STATUS"]:
        if s.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS:
            est = [e for te, e in rec.seen["ESTIMATOR_STATUS"] if te <= t + 1.0]
            assert est and est[-1].flags & PH_ABS, f"GPS healthy at {t:.1f} s before GPS fusion"
    v.wait_until(lambda: v.link.vehicle_s > t_ready + 1.0, 3.0, "a second of streams")
    imu = rec.last("HIGHRES_IMU")
    assert imu.zacc == pytest.approx(-9.81, abs=0.5) and abs(imu.xacc) < 0.5  # at rest, FRD
    assert abs(imu.zgyro) < 0.05 and imu.fields_updated & 0x3F == 0x3F
    gps = rec.last("GPS_RAW_INT")
    assert gps.fix_type >= M.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible >= 6
    assert 0 < gps.eph < 500 and 0 < gps.h_acc < 5000  # cm, mm
    home = v.link.home
    assert home is not None and abs(gps.lat - home.latitude) < 2000 and abs(gps.lon - home.longitude) < 3000
    est = rec.last("ESTIMATOR_STATUS")
    assert est.flags & (ATT | VH | VV | PH_ABS | PV_ABS) == ATT | VH | VV | PH_ABS | PV_ABS
    assert 0 < est.pos_horiz_accuracy < 3.0 and max(est.vel_ratio, est.pos_horiz_ratio) < 1.0
    vib = rec.last("VIBRATION")
    assert math.isfinite(vib.vibration_z) and vib.vibration_z >= 0.0
    sp = rec.last("SCALED_PRESSURE")
    assert sp.press_abs == pytest.approx(954.6, abs=3.0)  # ISA at 488 m AMSL
    status = rec.last("SYS_STATUS")
    assert status.onboard_control_sensors_health & SENSORS == SENSORS
    # flying on the estimate, judged from truth
    v.takeoff(3.0)
    sil_truth.wait_near((0.0, 0.0, -3.0), 0.5, hold=2.0, sim_timeout=20.0)
    v.hover(5.0)
    sil_truth.assert_near((0.0, 0.0, -3.0), 0.6, "hover on the EKF (truth)")
    v.land()
    sil_truth.assert_landed()
    sil_truth.assert_not_crashed(since=t_ready)


@pytest.mark.sil(estimator="ekf", world="moderate", seed=2, params={"SYS_FAILURE_EN": 1})
def test_gps_lost_in_a_hover_dead_reckons_then_the_position_failsafe_descends_and_lands(sil_vehicle, sil_truth):
    v = sil_vehicle
    v.takeoff(4.0)
    sil_truth.wait_near((0.0, 0.0, -4.0), 1.0, hold=3.0, sim_timeout=30.0)  # the moderate world's GPS error
    noaid = v.param("EKF2_NOAID_TOUT") * 1e-6  # us, as PX4
    delay = v.param("COM_POS_FS_DELAY")
    where = sil_truth.latest
    ack = v.command(M.MAV_CMD_INJECT_FAILURE, GPS_UNIT, FAIL_OFF, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    t_fail = where.t
    v.wait_until(lambda: v.mode == LAND_MODE, noaid + delay + 10.0, "the position-loss failsafe (AUTO.LAND)")
    t_act = v.link.vehicle_s
    assert noaid + delay - 0.5 <= t_act - t_fail <= noaid + delay + 2.0, (t_act - t_fail, noaid, delay)
    assert any("Position lost" in t for t in v.texts) and any("no position" in t for t in v.texts)
    # dead reckoning held the vehicle until the failsafe: horizontal drift from truth
    drift = max(math.hypot(s.n - where.n, s.e - where.e) for s in sil_truth.between(t_fail, t_act))
    assert drift < 5.0, f"drifted {drift:.1f} m while dead reckoning"
    hold = v.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3)  # AUTO.LOITER needs a position: refused meanwhile
    assert hold.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    # level, on the altitude loop alone: the moderate world's wind carries it (as PX4's Descend)
    sil_truth.wait_until(lambda s: s.on_ground, 30.0, "descended and landed (truth)")
    v.wait_until(lambda: not v.armed, 10.0, "disarmed after landing")
    sil_truth.assert_not_crashed(since=t_fail)
    assert v.command(M.MAV_CMD_INJECT_FAILURE, GPS_UNIT, FAIL_OK, 0).result == M.MAV_RESULT_ACCEPTED
    v.wait_until(lambda: any("Position regained" in t for t in v.texts), 30.0, "the GPS back")


@pytest.mark.sil(estimator="ekf")
def test_mavsdk_health_waits_for_the_estimator_then_it_flies_a_waypoint(sil_stack, sil_mavsdk, sil_truth):
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    tel, action = Telemetry(sil_mavsdk), Action(sil_mavsdk)
    seen = []  # (sim t, health ok) as MAVSDK reports it

    def healthy():
        h = tel.health()
        ok = h.is_global_position_ok and h.is_home_position_ok and h.is_armable
        seen.append((sil_truth.t, ok))
        return h if ok else None
    h = sil_stack.wait_until(healthy, 60.0, "MAVSDK's health() all ok")  # serves the plugin's link meanwhile
    assert h.is_local_position_ok and h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
    assert h.is_magnetometer_calibration_ok
    t_ok = next(t for t, ok in seen if ok)
    assert t_ok is not None and t_ok > 5.0, f"healthy at sim t={t_ok}: before the EKF could converge"
    assert h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok and h.is_magnetometer_calibration_ok
    action.set_takeoff_altitude(3.0)
    action.arm()
    action.takeoff()
    sil_truth.wait_until(lambda s: abs(s.d + 3.0) < 0.3, 30.0, "takeoff (truth)")
    lat = HOME[0] + math.degrees(4.0 / 6378137.0)  # 4 m north of home
    action.goto_location(lat, HOME[1], HOME[2] + 3.0, 0.0)
    s = sil_truth.wait_until(lambda s: math.dist(s.pos, (4.0, 0.0, -3.0)) < 0.6, 30.0, "the waypoint (truth)")
    assert abs(s.e) < 0.6
    action.land()
    sil_truth.wait_until(lambda s: s.on_ground, 30.0, "landed (truth)")
    sil_stack.wait_until(lambda: not tel.armed(), 20.0, "disarmed after landing")
    sil_truth.assert_not_crashed()


def test_a_gcs_script_waits_for_the_estimator_then_takes_off_and_lands(sil_stack_factory):
    """gcs_scripts/takeoff_land.py as a user runs it (it speaks only MAVLink, as to PX4
    SITL): it waits for the pre-arm checks, so it flies a vehicle whose EKF converges first."""
    import subprocess
    import sys

    from sil_tools.testing.gcs import WALL_CAP
    from tests import ROOT

    stack = sil_stack_factory(link=None, estimator="ekf")
    truth = stack.truth(1)
    cmd = [sys.executable, str(ROOT / "gcs_scripts" / "takeoff_land.py"), "--connect",
           f"udpin:127.0.0.1:{stack.api_port}", "--alt", "3", "--hover", "2"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=WALL_CAP)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "pre-arm checks pass" in r.stdout and "landed and disarmed" in r.stdout, r.stdout
    top = min(s.d for s in truth.between())
    assert top == pytest.approx(-3.0, abs=0.3) and truth.latest.on_ground
    assert truth.crash() is None
