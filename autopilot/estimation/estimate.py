"""What the estimator hands the vehicle: :class:`Estimate`, PX4's status flags, and the paper
state the controllers fly on (:func:`paper_state`)."""

from __future__ import annotations

import math
from typing import NamedTuple

from sil_contract import frames
from sil_contract.state import State

Vec3 = tuple[float, float, float]

# ESTIMATOR_STATUS_FLAGS (MAVLink common.xml), filled as PX4's Ekf::get_ekf_soln_status
ESTIMATOR_ATTITUDE = 1
ESTIMATOR_VELOCITY_HORIZ = 2
ESTIMATOR_VELOCITY_VERT = 4
ESTIMATOR_POS_HORIZ_REL = 8
ESTIMATOR_POS_HORIZ_ABS = 16
ESTIMATOR_POS_VERT_ABS = 32
ESTIMATOR_POS_VERT_AGL = 64
ESTIMATOR_CONST_POS_MODE = 128
ESTIMATOR_PRED_POS_HORIZ_REL = 256
ESTIMATOR_PRED_POS_HORIZ_ABS = 512
ESTIMATOR_GPS_GLITCH = 1024
ESTIMATOR_ACCEL_ERROR = 2048

# Estimate.rejected: the sensor samples of this step refused before fusion (not a number,
# out of any physical range, a GPS without a 3D fix)
REJECT_IMU, REJECT_BARO, REJECT_MAG, REJECT_GPS = 1, 2, 4, 8


class Estimate(NamedTuple):
    """One step's estimate (NED / FRD, SI). Test ratios as ESTIMATOR_STATUS carries them
    (the square root of innovation^2 / (gate^2 S): above 1 is rejected)."""

    t: float
    pos: Vec3  # NED from home [m]
    vel: Vec3  # NED [m/s]
    q: tuple  # (w, x, y, z) body FRD -> NED
    rates: Vec3  # bias-corrected body rates FRD [rad/s] (the period's mean)
    accel: Vec3  # bias-corrected specific force FRD [m/s^2] (the period's mean)
    gyro_bias: Vec3
    accel_bias: Vec3
    pos_var: Vec3
    vel_var: Vec3
    att_var: Vec3  # roll, pitch, yaw [rad^2]
    flags: int  # ESTIMATOR_STATUS_FLAGS
    vel_ratio: float
    pos_horiz_ratio: float
    pos_vert_ratio: float
    mag_ratio: float
    pos_horiz_accuracy: float  # [m], 1 sigma
    pos_vert_accuracy: float
    gps_fused: bool
    baro_fused: bool
    mag_fused: bool
    xy_valid: bool
    z_valid: bool
    v_xy_valid: bool
    v_z_valid: bool
    attitude_valid: bool
    converged: bool
    gps_glitch: bool = False
    rejected: int = 0  # REJECT_* bits of this step's samples
    baro_offset: float = 0.0  # baro height - estimated height [m]
    dead_reckoning: bool = False  # no horizontal aiding fused within the last second


def uninitialised(t: float) -> Estimate:
    """Before the initial alignment: level, at home, nothing valid."""
    z3 = (0.0, 0.0, 0.0)
    big = (1e6, 1e6, 1e6)
    return Estimate(t, z3, z3, (1.0, 0.0, 0.0, 0.0), z3, z3, z3, z3, big, big, (1.0, 1.0, 1.0), 0,
                    0.0, 0.0, 0.0, 0.0, 1e3, 1e3, False, False, False, False, False, False, False,
                    False, False)


def paper_state(est: Estimate) -> State:
    """The paper's 12-state (NWU, ZYX Euler angles, Euler-angle rates from the bias-corrected
    body rates) of an estimate, through :mod:`sil_contract.frames`."""
    roll, pitch, yaw = frames.quat_to_euler_ned(est.q)
    phi, theta, psi = frames.euler_ned_to_paper(roll, pitch, yaw)
    p, q, r = frames.body_rates_flu_to_frd(*est.rates)  # FRD -> FLU (self-inverse)
    c = math.cos(theta)
    if abs(c) < 1e-6:  # at +-90 deg pitch the Euler rates are undefined: keep them finite
        theta = math.copysign(math.pi / 2 - 1e-6, theta)
    dphi, dtheta, dpsi = frames.body_rates_to_euler_rates(phi, theta, p, q, r)
    x, y, z = frames.ned_to_nwu(est.pos)
    dx, dy, dz = frames.ned_to_nwu(est.vel)
    return State.of((x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi))
