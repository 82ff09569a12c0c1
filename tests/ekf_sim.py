"""A test-local truth and sensor generator for the EKF tests (not the simulator's models).

Truth: an analytic trajectory (position, velocity, acceleration NED and a heading) flown by a
quadrotor, whose attitude follows from the thrust direction the acceleration needs. Sensors,
seeded: the IMU integrated over the control period (delta angle exact, delta velocity by
sub-steps), white noise and random-walk biases with the EKF's own noise model, a barometer at
50 Hz, a magnetometer at 50 Hz (the field at Zurich: 0.216 G horizontal, 0.43 G down, 3.2 deg
East), a GPS at 10 Hz delayed by 110 ms. Events switch sensors off, shift the GPS, or send
garbage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sil_contract.frames import ned_to_geodetic
from sil_contract.sensing import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame

G = 9.80665
HOME = (47.397742, 8.545594, 488.0)  # the simulator's default home (Zurich)
DECL = math.radians(3.2)
FIELD = (0.216 * math.cos(DECL), 0.216 * math.sin(DECL), 0.43)  # NED [gauss]
DT = 0.004


def _smooth(t: float, t0: float, T: float) -> tuple[float, float, float]:
    """A 0 -> 1 ramp from t0 over T with zero end slopes and curvatures: (s, s', s'')."""
    u = min(max((t - t0) / T, 0.0), 1.0)
    if u <= 0.0 or u >= 1.0:
        return u, 0.0, 0.0
    s = u ** 3 * (10 - 15 * u + 6 * u * u)
    ds = 30 * u * u * (1 - u) ** 2 / T
    dds = 60 * u * (1 - 3 * u + 2 * u * u) / T / T
    return s, ds, dds


def hover(t):
    """On the ground, then up to 2 m at 12 s, then hovering (heading 30 deg)."""
    s, ds, dds = _smooth(t, 12.0, 4.0)
    return (0.0, 0.0, -2.0 * s), (0.0, 0.0, -2.0 * ds), (0.0, 0.0, -2.0 * dds), math.radians(30.0)


def climb(t):
    """On the ground, then a 20 m climb from 12 s to 22 s."""
    s, ds, dds = _smooth(t, 12.0, 10.0)
    return (0.0, 0.0, -20.0 * s), (0.0, 0.0, -20.0 * ds), (0.0, 0.0, -20.0 * dds), math.radians(-60.0)


def circle(t, radius: float = 6.0, omega: float = 0.4):
    """On the ground, up at 12 s, then a circle of 6 m at 0.4 rad/s (2.4 m/s) from 16 s, the
    nose along the path."""
    h, dh, ddh = _smooth(t, 12.0, 3.0)
    s, ds, dds = _smooth(t, 16.0, 6.0)
    # phase th(t): angular speed ramps up with s
    tau = max(t - 16.0, 0.0)
    th = omega * (tau - 6.0 * 0.5) if t >= 22.0 else omega * _ramp_integral(tau, 6.0)
    w = omega * s
    dw = omega * ds
    c, sn = math.cos(th), math.sin(th)
    p = (radius * sn, radius * (1 - c), -2.0 * h)
    v = (radius * c * w, radius * sn * w, -2.0 * dh)
    a = (radius * (-sn * w * w + c * dw), radius * (c * w * w + sn * dw), -2.0 * ddh)
    return p, v, a, th


def _ramp_integral(tau: float, T: float) -> float:
    """The integral of the smooth ramp's s over [0, tau], tau <= T."""
    u = min(max(tau / T, 0.0), 1.0)
    return T * (2.5 * u ** 4 - 3.0 * u ** 5 + u ** 6)


def attitude(a, yaw):
    """R body FRD -> NED for the acceleration ``a`` and heading ``yaw``; and f NED."""
    f0, f1, f2 = a[0], a[1], a[2] - G
    n = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    z0, z1, z2 = -f0 / n, -f1 / n, -f2 / n
    c0, c1 = math.cos(yaw), math.sin(yaw)
    y0, y1, y2 = -z2 * c1, z2 * c0, z0 * c1 - z1 * c0  # z x (c0, c1, 0)
    m = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / m, y1 / m, y2 / m
    x0, x1, x2 = y1 * z2 - y2 * z1, y2 * z0 - y0 * z2, y0 * z1 - y1 * z0
    return np.array(((x0, y0, z0), (x1, y1, z1), (x2, y2, z2))), np.array((f0, f1, f2))


def _rotvec(R):
    """The rotation vector of a rotation matrix."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    ang = math.acos(c)
    v = np.array((R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]))
    if ang < 1e-9:
        return v / 2.0
    return v * ang / (2.0 * math.sin(ang))


def quat_of(R):
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    return np.array((w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)))


@dataclass
class Levels:
    """Noise levels (1 sigma) the generator draws: the EKF's default parameters by default."""

    gyro: float = 0.015  # rad/s (EKF2_GYR_NOISE)
    accel: float = 0.35  # m/s^2 (EKF2_ACC_NOISE)
    gyro_bias_rw: float = 0.001  # EKF2_GYR_B_NOISE
    accel_bias_rw: float = 0.003  # EKF2_ACC_B_NOISE
    gyro_bias0: float = 0.01  # rad/s, initial bias drawn
    accel_bias0: float = 0.05  # m/s^2
    baro: float = 3.5  # m (EKF2_BARO_NOISE)
    gps_h: float = 0.5  # m (EKF2_GPS_P_NOISE)
    gps_v: float = 0.75  # m (1.5 x EKF2_GPS_P_NOISE)
    gps_vel: float = 0.3  # m/s (EKF2_GPS_V_NOISE)
    mag: float = 0.065  # gauss per axis: 0.3 rad of heading on 0.216 G (EKF2_HEAD_NOISE)
    gps_delay: float = 0.11  # s (EKF2_GPS_DELAY)


MODERATE = Levels(gyro=0.005, accel=0.1, gyro_bias0=0.005, accel_bias0=0.03, baro=0.3, gps_h=0.4,
                  gps_v=0.75, gps_vel=0.1, mag=0.01)


@dataclass
class Events:
    """Sensor outages and faults, as sim-time intervals [t0, t1)."""

    gps_off: tuple = ()
    baro_off: tuple = ()
    mag_off: tuple = ()
    glitch: tuple = ()  # (t0, t1, north offset m)
    garbage: tuple = ()  # (t0, t1): every sensor sends NaN and huge values
    gps_alt_offset: float = 0.0  # a constant error of the GPS altitude [m]
    gps_poor: tuple = ()  # (t0, t1): the receiver reports eph 5 m (above EKF2_REQ_EPH), 5 satellites


def _in(t, spans):
    return any(a <= t < b for a, b, *_ in spans)


def frames(traj, seconds: float, seed: int, lv: Levels = Levels(), ev: Events = Events(), sub: int = 4):
    """Yield (t, frame, truth) per control period; truth = (p, v, q, gyro bias, accel bias)."""
    rng = np.random.default_rng(seed)
    bg = rng.normal(0.0, lv.gyro_bias0, 3)
    ba = rng.normal(0.0, lv.accel_bias0, 3)
    baro_off = rng.normal(0.0, 1.0)
    p, v, a, yaw = traj(0.0)
    R0, _ = attitude(a, yaw)
    n = int(round(seconds / DT))
    for k in range(1, n + 1):
        t0, t = (k - 1) * DT, k * DT
        dvel = np.zeros(3)
        h = DT / sub
        for j in range(sub):
            tm = t0 + (j + 0.5) * h
            _, _, am, ym = traj(tm)
            Rm, fm = attitude(am, ym)
            dvel += Rm.T @ fm * h
        p, v, a, yaw = traj(t)
        R1, _ = attitude(a, yaw)
        dang = _rotvec(R0.T @ R1)
        R0 = R1
        bg = bg + rng.normal(0.0, lv.gyro_bias_rw * DT, 3)
        ba = ba + rng.normal(0.0, lv.accel_bias_rw * DT, 3)
        dang_m = dang + bg * DT + rng.normal(0.0, lv.gyro * DT, 3)
        dvel_m = dvel + ba * DT + rng.normal(0.0, lv.accel * DT, 3)
        bad = _in(t, ev.garbage)
        if bad:
            dang_m = np.array((math.nan, 1e30, 0.0))
            dvel_m = np.array((math.inf, 0.0, -1e30))
        imu = ImuSample(DT, tuple(dang_m), tuple(dvel_m), tuple(dang_m / DT), tuple(dvel_m / DT))
        baro = mag = gps = None
        if k % 5 == 0 and not _in(t, ev.baro_off):
            alt = HOME[2] - p[2] + baro_off + rng.normal(0.0, lv.baro)
            baro = BaroSample(101325.0, 25.0, math.nan if bad else alt)
        if k % 5 == 2 and not _in(t, ev.mag_off):
            m = R1.T @ np.array(FIELD) + rng.normal(0.0, lv.mag, 3)
            mag = MagSample((math.nan, 1e9, 0.0) if bad else tuple(m))
        if k % 25 == 0 and not _in(t, ev.gps_off):
            pd, vd, _, _ = traj(max(t - lv.gps_delay, 0.0))
            pn = np.array(pd) + rng.normal(0.0, 1.0, 3) * (lv.gps_h, lv.gps_h, lv.gps_v)
            for g0, g1, off in ev.glitch:
                if g0 <= t < g1:
                    pn[0] += off
            pn[2] -= ev.gps_alt_offset
            vn = np.array(vd) + rng.normal(0.0, lv.gps_vel, 3)
            lat, lon, alt = ned_to_geodetic(HOME, tuple(pn))
            if bad:
                gps = GpsSample(3, 12, math.nan, 1e300, math.inf, (math.nan, 0.0, 0.0), 0.5, 0.7, 0.3)
            else:
                poor = _in(t, ev.gps_poor)
                gps = GpsSample(3, 5 if poor else 12, lat, lon, alt, tuple(vn), 5.0 if poor else lv.gps_h,
                                lv.gps_v, lv.gps_vel)
        yield t, SensorFrame(imu, baro, mag, gps), (np.array(p), np.array(v), quat_of(R1), bg.copy(), ba.copy())


def fly(traj, seconds, seed, lv: Levels = Levels(), ev: Events = Events(), settings=None):
    """Run the EKF over a generated flight: (times, estimates, truths)."""
    from autopilot.estimation import Ekf, EkfSettings

    ekf = Ekf(settings or EkfSettings(), HOME)
    ts, ests, truths = [], [], []
    for t, fr, truth in frames(traj, seconds, seed, lv, ev):
        ests.append(ekf.step(t, fr))
        ts.append(t)
        truths.append(truth)
    return np.array(ts), ests, truths


def att_error(q_est, q_true) -> np.ndarray:
    """The rotation vector (NED) taking the true attitude to the estimate [rad]."""
    w1, x1, y1, z1 = q_est
    w2, x2, y2, z2 = q_true[0], -q_true[1], -q_true[2], -q_true[3]  # conjugate
    # q_est * conj(q_true): the error in the navigation frame
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    ang = 2.0 * math.atan2(s, w)
    return np.zeros(3) if s < 1e-12 else np.array((x, y, z)) * ang / s
