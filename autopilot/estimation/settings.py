"""The estimator's tunables: PX4 EKF2's parameter names, units and defaults (docs/estimator.md).

Each field is a MAVLink parameter (``param()``, docs/architecture.md "Parameters are declared
once"); the field holds the value in SI units (``to_field`` converts PX4's milliseconds,
microseconds and degrees). Defaults are PX4's (``src/modules/ekf2/module.yaml`` of
PX4-Autopilot v1.14/1.15) except ``EKF2_MAG_DECL``: PX4 looks the declination up in its
world magnetic table when ``EKF2_DECL_TYPE`` says so; here it is the parameter's default,
3.2 deg East, the World Magnetic Model value at the simulator's default home (Zurich),
which is also the simulator's magnetometer default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.params.spec import param


def _ms(v: float) -> float:
    return float(v) * 1e-3


def _us(v: float) -> float:
    return float(v) * 1e-6


@dataclass(frozen=True)
class EkfSettings:
    """Noise densities, gates, delays and the aiding timeouts of the error-state EKF."""

    gyr_noise: float = param("EKF2_GYR_NOISE", 0.015, 0.0001, 0.1, "rad/s",
                             "rate gyro noise for covariance prediction")
    acc_noise: float = param("EKF2_ACC_NOISE", 0.35, 0.01, 1.0, "m/s^2",
                             "accelerometer noise for covariance prediction")
    gyr_b_noise: float = param("EKF2_GYR_B_NOISE", 0.001, 0.0, 0.01, "rad/s^2",
                               "process noise for the rate gyro bias")
    acc_b_noise: float = param("EKF2_ACC_B_NOISE", 0.003, 0.0, 0.01, "m/s^3",
                               "process noise for the accelerometer bias")
    gbias_init: float = param("EKF2_GBIAS_INIT", 0.1, 0.0, 0.2, "rad/s",
                              "1-sigma gyro bias uncertainty at switch on")
    abias_init: float = param("EKF2_ABIAS_INIT", 0.2, 0.0, 0.5, "m/s^2",
                              "1-sigma accelerometer bias uncertainty at switch on")
    angerr_init: float = param("EKF2_ANGERR_INIT", 0.1, 0.0, 1.0, "rad",
                               "1-sigma tilt uncertainty after the initial alignment")
    abl_lim: float = param("EKF2_ABL_LIM", 0.4, 0.0, 0.8, "m/s^2",
                           "accelerometer bias learning limit")
    gps_p_noise: float = param("EKF2_GPS_P_NOISE", 0.5, 0.01, 10.0, "m",
                               "GPS position noise floor (the receiver's eph/epv when larger)")
    gps_v_noise: float = param("EKF2_GPS_V_NOISE", 0.3, 0.01, 5.0, "m/s",
                               "GPS velocity noise floor (the receiver's sacc when larger)")
    gps_p_gate: float = param("EKF2_GPS_P_GATE", 5.0, 1.0, 100.0, "SD",
                              "gate size for GPS horizontal position fusion")
    gps_v_gate: float = param("EKF2_GPS_V_GATE", 5.0, 1.0, 100.0, "SD",
                              "gate size for GPS velocity fusion")
    gps_delay: float = param("EKF2_GPS_DELAY", 110.0, 0.0, 300.0, "ms",
                             "GPS measurement delay relative to the IMU", to_field=_ms)
    req_eph: float = param("EKF2_REQ_EPH", 3.0, 2.0, 100.0, "m",
                           "required horizontal accuracy to start GPS aiding")
    req_epv: float = param("EKF2_REQ_EPV", 5.0, 2.0, 100.0, "m",
                           "required vertical accuracy to start GPS aiding")
    req_sacc: float = param("EKF2_REQ_SACC", 0.5, 0.5, 5.0, "m/s",
                            "required speed accuracy to start GPS aiding")
    req_nsats: int = param("EKF2_REQ_NSATS", 6, 4, 12, "", "required satellites to start GPS aiding",
                           integer=True)
    hgt_ref: int = param("EKF2_HGT_REF", 1, 0, 1, "", "height reference: 0 barometer (GPS height "
                         "only without one), 1 GPS (the barometer fused against its offset)", integer=True)
    baro_noise: float = param("EKF2_BARO_NOISE", 3.5, 0.01, 15.0, "m",
                              "barometric height measurement noise")
    baro_gate: float = param("EKF2_BARO_GATE", 5.0, 1.0, 100.0, "SD",
                             "gate size for barometric height fusion")
    head_noise: float = param("EKF2_HEAD_NOISE", 0.3, 0.01, 1.0, "rad",
                              "magnetometer heading measurement noise")
    hdg_gate: float = param("EKF2_HDG_GATE", 2.6, 1.0, 100.0, "SD",
                            "gate size for magnetometer heading fusion")
    mag_decl: float = param("EKF2_MAG_DECL", 3.2, -180.0, 180.0, "deg",
                            "magnetic declination (East positive)", to_field=math.radians)
    noaid_noise: float = param("EKF2_NOAID_NOISE", 10.0, 0.5, 50.0, "m",
                               "observation noise of the last known position fused without aiding")
    noaid_tout: float = param("EKF2_NOAID_TOUT", 5000000, 500000, 50000000, "us",
                              "dead reckoning time after which the horizontal position is invalid",
                              integer=True, to_field=_us)
