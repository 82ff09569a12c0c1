"""The error-state EKF, stepped once per control period on a :class:`SensorFrame`, and its
aiding-source logic as PX4's EKF2 has it (docs/estimator.md).

The arithmetic is in :mod:`.kernels` (compiled by the hot-path rule); this module decides
what to fuse, when to start, stop and reset an aiding source, and what the flags say.
Pure: time only through ``t`` (sim time), no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.estimation import kernels as K
from autopilot.estimation.estimate import (
    ESTIMATOR_ACCEL_ERROR, ESTIMATOR_ATTITUDE, ESTIMATOR_CONST_POS_MODE, ESTIMATOR_GPS_GLITCH,
    ESTIMATOR_POS_HORIZ_ABS, ESTIMATOR_POS_HORIZ_REL, ESTIMATOR_POS_VERT_ABS,
    ESTIMATOR_PRED_POS_HORIZ_ABS, ESTIMATOR_PRED_POS_HORIZ_REL, ESTIMATOR_VELOCITY_HORIZ,
    ESTIMATOR_VELOCITY_VERT, REJECT_BARO, REJECT_GPS, REJECT_IMU, REJECT_MAG, Estimate, uninitialised)
from autopilot.estimation.settings import EkfSettings
from sil_contract.frames import geodetic_to_ned
from sil_contract.sensing import GPS_FIX_3D, SensorFrame

# PX4 EKF2's fixed timings (its estimator parameters that are not MAVLink parameters)
ALIGN_TIME = 0.2  # IMU averaged at rest for the tilt alignment [s]
MAG_WAIT = 1.0  # how long the alignment waits for a magnetometer before aligning without [s]
GPS_HEALTH_TIME = 10.0  # GPS checks passing this long before aiding starts (_min_gps_health_time_us)
GPS_FAIL_TIME = 5.0  # GPS checks failing this long stop the aiding
GNSS_TIMEOUT = 1.0  # no GPS data this long: aiding stops (2 x GNSS_MAX_INTERVAL)
BARO_TIMEOUT = 0.4  # no baro data this long: baro height stops (2 x BARO_MAX_INTERVAL)
MAG_TIMEOUT = 0.5  # no magnetometer data this long: heading fusion stops
NO_AID_TIMEOUT = 1.0  # no horizontal fusion this long: dead reckoning (no_aid_timeout_max)
RESET_TIMEOUT = 7.0  # an aiding source rejected this long is reset to (reset_timeout_max)
FAKE_POS_PERIOD = 0.2  # the last known position is fused at 5 Hz without aiding
FAKE_POS_GATE = 3.0
BARO_OFFSET_NSD = 0.005  # random walk of the barometer offset [m/sqrt(s)] (ours; PX4 has a bias filter)
GPS_HGT_NOISE = 1.5  # GPS height noise floor, in EKF2_GPS_P_NOISE (PX4: 1.5 x gps_pos_noise)
MAX_RATE = 35.0  # IMU sample beyond this is garbage [rad/s] (a 2000 deg/s gyro's range)
MAX_ACCEL = 160.0  # [m/s^2] (a 16 g accelerometer's range)
FIELD_MEAN_GAIN = 0.01  # per reading (50 Hz: a 2 s mean)
INF = math.inf


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


class Ekf:
    """``Ekf(settings, home)``; ``step(t, frame) -> Estimate`` once per control period."""

    def __init__(self, settings: EkfSettings, home: tuple[float, float, float]):
        self.settings = settings
        self.home = (float(home[0]), float(home[1]), float(home[2]))
        self.reset()

    def reset(self) -> None:
        """Back to uninitialised: the next frames align the filter again."""
        self.x = np.zeros(K.NX)
        self.x[6] = 1.0
        self.P = np.zeros((K.N, K.N))
        self.hist = np.zeros((K.H, 7))
        self.ih = np.zeros(2, dtype=np.int64)
        self.out = np.zeros(8)
        self.rep = np.zeros(17)
        self._aligned = False
        self._yaw_aligned = False
        self._align_t0: float | None = None
        self._align_sum = [0.0, 0.0, 0.0, 0]
        self._last_mag = None
        self._last_imu = None
        self._baro_init = False
        self._gps_on = False
        self._ever_aided = False
        inf = -INF
        self._t_gps_data = self._t_baro_data = self._t_mag_data = inf
        self._t_hpos_fuse = self._t_vel_fuse = self._t_hgt_fuse = self._t_hor_aid = inf
        self._t_baro_fuse = self._t_mag_fuse = self._t_fake = inf
        self._gps_fail_t: float | None = None
        self._gps_pass_t = inf
        self._ratios = [0.0, 0.0, 0.0, 0.0, 0.0]  # gps hpos, gps vpos, gps vel, baro, heading
        self._glitch = False
        self._last_known = (0.0, 0.0)
        self._last_baro_h = 0.0
        self._field = None  # the mean Earth field, navigation frame [gauss]

    # --- the step ---------------------------------------------------------------------

    def step(self, t: float, frame: SensorFrame) -> Estimate:
        """One control period: predict on the IMU, fuse what is new, decide, report."""
        rejected = 0
        imu = _imu_values(frame.imu)
        if imu is None:
            rejected |= REJECT_IMU
            imu = self._last_imu
        else:
            self._last_imu = imu
        mag = _mag_values(frame.mag) if frame.mag is not None else None
        if frame.mag is not None and mag is None:
            rejected |= REJECT_MAG
        if not self._aligned:
            self._align(t, imu, mag)
            if not self._aligned:
                return uninitialised(t)._replace(rejected=rejected)
        s = self.settings
        if imu is not None:
            dt, dang, dvel = imu
            K.predict(self.x, self.P, dang, dvel, dt,
                      (s.gyr_noise, s.acc_noise, s.gyr_b_noise, s.acc_b_noise, BARO_OFFSET_NSD),
                      self.hist, self.ih, t)
        if frame.baro is not None:
            rejected |= self._checked(self._baro, t, frame.baro, REJECT_BARO)
        if frame.gps is not None:
            rejected |= self._checked(self._gps, t, frame.gps, REJECT_GPS)
        if self._gps_on and t - self._t_gps_data > GNSS_TIMEOUT:
            self._gps_on = False  # no data: dead reckoning
        if mag is not None:
            self._mag(t, mag)
        self._no_aiding(t)
        if not K.all_finite(self.x, self.P):  # cannot happen on checked inputs; never fly on NaN
            self.reset()
            return uninitialised(t)._replace(rejected=rejected | REJECT_IMU)
        return self._estimate(t, imu, rejected, frame.imu)

    def _checked(self, fuse, t: float, sample, flag: int) -> int:
        """A sample whose fields are not numbers at all (a wrong type) is refused like NaN."""
        try:
            return fuse(t, sample)
        except (TypeError, ValueError, AttributeError):
            if flag == REJECT_GPS:
                self._gps_fail_t = t
            return flag

    # --- alignment --------------------------------------------------------------------

    def _align(self, t: float, imu, mag) -> None:
        """Tilt from the mean specific force at rest, heading from the magnetometer."""
        if mag is not None:
            self._last_mag = mag
        if imu is None:
            return
        dt, _, dvel = imu
        a = self._align_sum
        if self._align_t0 is None:
            self._align_t0 = t
        a[0] += dvel[0] / dt
        a[1] += dvel[1] / dt
        a[2] += dvel[2] / dt
        a[3] += 1
        if t - self._align_t0 < ALIGN_TIME:
            return
        fx, fy, fz = a[0] / a[3], a[1] / a[3], a[2] / a[3]
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if not (0.9 * K.G < norm < 1.1 * K.G):  # not at rest: start the average again
            self._align_t0, self._align_sum = None, [0.0, 0.0, 0.0, 0]
            return
        if self._last_mag is None and t - self._align_t0 < MAG_WAIT:
            return
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
        s = self.settings
        yaw = 0.0
        if self._last_mag is not None:
            yaw = _mag_yaw(self._last_mag, roll, pitch, s.mag_decl)
            self._yaw_aligned = True
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        self.x[6:10] = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                        cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
        var = (s.gps_p_noise ** 2,) * 2 + (s.baro_noise ** 2,) + (s.gps_v_noise ** 2,) * 2 + \
            ((GPS_HGT_NOISE * s.gps_v_noise) ** 2,) + (s.angerr_init ** 2,) * 2 + \
            ((s.head_noise ** 2) if self._yaw_aligned else 1.0,) + (s.gbias_init ** 2,) * 3 + \
            (s.abias_init ** 2,) * 3 + (s.baro_noise ** 2,)
        for i, v in enumerate(var):
            self.P[i, i] = v
        self._aligned = True
        if self._yaw_aligned:  # the heading read at the estimated tilt shares its error
            self._align_yaw(t, self._last_mag)

    # --- aiding sources ---------------------------------------------------------------

    def _baro(self, t: float, b) -> int:
        s = self.settings
        if not (_finite(b.alt) and -1000.0 < b.alt < 20000.0):
            return REJECT_BARO
        h = b.alt - self.home[2]
        self._t_baro_data = t
        self._last_baro_h = h
        if not self._baro_init or t - self._t_baro_fuse > RESET_TIMEOUT:
            self._sync_baro(h)  # first sample, or rejected for long: the offset follows
        K.fuse_nav(self.x, self.P, self.hist, self.ih, t, (0.0, 0.0, -h, 0.0, 0.0, 0.0),
                   (1.0, 1.0, s.baro_noise ** 2, 1.0, 1.0, 1.0), (1.0, s.baro_gate, 1.0),
                   (0.0, 1.0, 0.0), 1.0, s.abl_lim, self.out)
        self._ratios[3] = self.out[1]
        if self.out[4] > 0.5:
            self._t_baro_fuse = self._t_hgt_fuse = t
        return 0

    def _sync_baro(self, h: float) -> None:
        self.x[16] = h + self.x[2]
        self.P[15, :] = 0.0
        self.P[:, 15] = 0.0
        self.P[15, 15] = self.settings.baro_noise ** 2
        self._baro_init = True
        self._t_baro_fuse = self._t_baro_data

    def _gps(self, t: float, g) -> int:
        s = self.settings
        if not (_finite(g.lat, g.lon, g.alt, *g.vel, g.eph, g.epv, g.sacc) and abs(g.lat) <= 90.0
                and abs(g.lon) <= 180.0 and all(abs(v) < 1000.0 for v in g.vel)):
            self._gps_fail_t = t
            return REJECT_GPS
        self._t_gps_data = t
        good = (g.fix >= GPS_FIX_3D and g.satellites >= s.req_nsats and g.eph <= s.req_eph
                and g.epv <= s.req_epv and g.sacc <= s.req_sacc)
        if self._gps_fail_t is None:
            self._gps_fail_t = t  # the checks must pass GPS_HEALTH_TIME from the first sample
        if good:
            self._gps_pass_t = t
        else:
            self._gps_fail_t = t
        if g.fix < GPS_FIX_3D:
            return 0
        n, e, d = geodetic_to_ned(self.home, g.lat, g.lon, g.alt)
        if not (abs(n) < 1e6 and abs(e) < 1e6 and abs(d) < 1e5):
            return REJECT_GPS
        ph, vv = max(g.eph, s.gps_p_noise), max(g.sacc, s.gps_v_noise)
        pv = max(g.epv, GPS_HGT_NOISE * s.gps_p_noise)
        z = (n, e, d, g.vel[0], g.vel[1], g.vel[2])
        var = (ph * ph, ph * ph, pv * pv, vv * vv, vv * vv, vv * vv)
        t_meas = t - s.gps_delay
        if not self._gps_on:
            if good and t - self._gps_fail_t >= GPS_HEALTH_TIME:
                self._start_gps(t, t_meas, z, var)
            return 0
        if t - self._gps_pass_t > GPS_FAIL_TIME:
            self._gps_on = False  # the receiver's own accuracy says it is no longer usable
            return 0
        K.fuse_nav(self.x, self.P, self.hist, self.ih, t_meas, z, var,
                   (s.gps_p_gate, s.gps_p_gate, s.gps_v_gate),
                   (1.0, 1.0 if self._gps_height() else 0.0, 1.0), 0.0, s.abl_lim, self.out)
        o = self.out
        self._ratios[0:3] = (o[0], o[1], o[2])
        self._glitch = bool(o[0] > 1.0 or o[2] > 1.0)
        if o[3] > 0.5:
            self._t_hpos_fuse = self._t_hor_aid = t
        if o[5] > 0.5:
            self._t_vel_fuse = self._t_hor_aid = t
        if o[4] > 0.5:
            self._t_hgt_fuse = t
        if o[3] > 0.5 or o[5] > 0.5:
            self._last_known = (float(self.x[0]), float(self.x[1]))
        # PX4 shouldResetGpsFusion: no horizontal fusion for long, or no position for longer
        stale_pos, stale_vel = t - self._t_hpos_fuse, t - self._t_vel_fuse
        if (stale_pos > RESET_TIMEOUT and stale_vel > RESET_TIMEOUT) or stale_pos > 2 * RESET_TIMEOUT:
            K.reset_nav(self.x, self.P, self.hist, self.ih, t_meas, z, var, (1.0, 1.0, 0.0, 1.0, 1.0, 1.0))
            self._t_hpos_fuse = self._t_vel_fuse = self._t_hor_aid = t
        if t - self._t_hgt_fuse > RESET_TIMEOUT:  # no height source fused for long: GPS height
            K.reset_nav(self.x, self.P, self.hist, self.ih, t_meas, z, var, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
            self._t_hgt_fuse = t
        return 0

    def _gps_height(self) -> bool:
        """GPS height is fused: it is the reference (EKF2_HGT_REF 1), or there is no barometer."""
        baro_on = self._baro_init and self._t_baro_data >= self._t_gps_data - BARO_TIMEOUT
        return self.settings.hgt_ref == 1 or not baro_on

    def _start_gps(self, t: float, t_meas: float, z: tuple, var: tuple) -> None:
        """GPS aiding starts: position and velocity reset to it (PX4 startGpsFusion); the
        height too when the GPS is the height reference (and the barometer's offset follows)."""
        hgt = self._gps_height()
        K.reset_nav(self.x, self.P, self.hist, self.ih, t_meas, z, var,
                    (1.0, 1.0, 1.0 if hgt else 0.0, 1.0, 1.0, 1.0))
        if self._baro_init and hgt:
            self._sync_baro(self._last_baro_h)
        self._gps_on = self._ever_aided = True
        self._t_hpos_fuse = self._t_vel_fuse = self._t_hgt_fuse = self._t_hor_aid = t
        self._last_known = (float(self.x[0]), float(self.x[1]))
        self._glitch = False

    def _mag(self, t: float, m) -> None:
        s = self.settings
        self._t_mag_data = t
        if not self._yaw_aligned or t - self._t_mag_fuse > RESET_TIMEOUT:
            self._align_yaw(t, m)
            return
        cn, ce = self._tilt_coupling()
        K.fuse_heading(self.x, self.P, self.hist, self.ih, m, s.mag_decl, cn, ce, s.head_noise ** 2,
                       s.hdg_gate, s.abl_lim, self.out)
        self._ratios[4] = self.out[0]
        self._field_mean()
        if self.out[1] > 0.5:
            self._t_mag_fuse = t

    def _field_mean(self) -> None:
        """The Earth's field in the navigation frame, averaged over the readings (~2 s)."""
        o, f = self.out, self._field
        if o[5] == 0.0 and o[6] == 0.0:
            return
        if f is None:
            self._field = [float(o[5]), float(o[6]), float(o[7])]
        else:
            for i in range(3):
                f[i] += FIELD_MEAN_GAIN * (float(o[5 + i]) - f[i])

    def _tilt_coupling(self) -> tuple[float, float]:
        f = self._field
        hh = f[0] * f[0] + f[1] * f[1] if f is not None else 0.0
        if not hh > 1e-6:
            return 0.0, 0.0
        return f[0] * f[2] / hh, f[1] * f[2] / hh

    def _align_yaw(self, t: float, m) -> None:
        """Heading (re)set from the magnetometer (PX4 resetMagHeading)."""
        s = self.settings
        if self._field is None:  # the first reading: its field is the mean so far
            K.fuse_heading(self.x, self.P, self.hist, self.ih, m, s.mag_decl, 0.0, 0.0,
                           s.head_noise ** 2, -1.0, s.abl_lim, self.out)
            self._field_mean()
        cn, ce = self._tilt_coupling()
        K.fuse_heading(self.x, self.P, self.hist, self.ih, m, s.mag_decl, cn, ce, s.head_noise ** 2,
                       -1.0, s.abl_lim, self.out)
        if math.isfinite(self.out[2]):
            K.reset_yaw(self.x, self.P, float(self.out[2]), s.head_noise ** 2, cn, ce)
            self._yaw_aligned = True
            self._t_mag_fuse = t

    def _no_aiding(self, t: float) -> None:
        """Without horizontal aiding past EKF2_NOAID_TOUT, fuse the last known position
        (PX4 controlFakePosFusion): at rest before any aiding tightly (it levels the filter),
        else with EKF2_NOAID_NOISE (it bounds the covariance, not the drift)."""
        s = self.settings
        if self._gps_on or t - self._t_hor_aid <= s.noaid_tout or t - self._t_fake < FAKE_POS_PERIOD:
            return
        self._t_fake = t
        sd = 0.5 if self._ever_aided else 0.01
        sd = max(s.noaid_noise, 1.0) if self._ever_aided else sd
        lk = self._last_known
        K.fuse_nav(self.x, self.P, self.hist, self.ih, t, (lk[0], lk[1], 0.0, 0.0, 0.0, 0.0),
                   (sd * sd, sd * sd, 1.0, 1.0, 1.0, 1.0), (FAKE_POS_GATE, 1.0, 1.0), (1.0, 0.0, 0.0),
                   0.0, s.abl_lim, self.out)

    # --- the report -------------------------------------------------------------------

    def _estimate(self, t: float, imu, rejected: int, raw) -> Estimate:
        s = self.settings
        x = self.x.tolist()
        if imu is not None:
            K.report(self.x, self.P, imu[1], imu[2], imu[0], self.rep)
        else:
            K.report(self.x, self.P, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, self.rep)
        e = self.rep.tolist()
        baro_on = self._baro_init and t - self._t_baro_data <= BARO_TIMEOUT
        gps_on = self._gps_on
        flags = ESTIMATOR_ATTITUDE if self._yaw_aligned else 0
        if gps_on:
            flags |= (ESTIMATOR_VELOCITY_HORIZ | ESTIMATOR_POS_HORIZ_REL | ESTIMATOR_POS_HORIZ_ABS
                      | ESTIMATOR_PRED_POS_HORIZ_REL | ESTIMATOR_PRED_POS_HORIZ_ABS)
        else:
            flags |= ESTIMATOR_CONST_POS_MODE
        if baro_on or gps_on:
            flags |= ESTIMATOR_VELOCITY_VERT | ESTIMATOR_POS_VERT_ABS
        glitch = gps_on and self._glitch
        if glitch:
            flags |= ESTIMATOR_GPS_GLITCH
        if rejected & REJECT_IMU or raw.clipping != (0, 0, 0):
            flags |= ESTIMATOR_ACCEL_ERROR
        xy_valid = t - self._t_hor_aid <= s.noaid_tout
        z_valid = t - self._t_hgt_fuse <= s.noaid_tout
        gps_present = t - self._t_gps_data <= GNSS_TIMEOUT
        mag_on = (self._yaw_aligned and t - self._t_mag_data <= MAG_TIMEOUT
                  and t - self._t_mag_fuse <= RESET_TIMEOUT)
        r = self._ratios
        return Estimate(
            t, (x[0], x[1], x[2]), (x[3], x[4], x[5]), (x[6], x[7], x[8], x[9]), (e[0], e[1], e[2]),
            (e[3], e[4], e[5]), (x[10], x[11], x[12]), (x[13], x[14], x[15]), (e[9], e[10], e[11]),
            (e[12], e[13], e[14]), (e[6], e[7], e[8]), flags, math.sqrt(r[2]), math.sqrt(r[0]),
            math.sqrt(max(r[1], r[3])), math.sqrt(r[4]), e[15], e[16], gps_on, baro_on, mag_on,
            xy_valid, z_valid, xy_valid, z_valid, True, self._yaw_aligned and (gps_on or not gps_present),
            glitch, rejected, x[16], t - self._t_hor_aid > NO_AID_TIMEOUT)


def _imu_values(imu):
    """(dt, dang, dvel) of a sane IMU sample (finite, within a real sensor's range), else None.
    Chained comparisons are False for NaN, so one test rejects NaN, infinities and the huge."""
    try:
        dt = float(imu.dt)
        ax, ay, az = imu.dang
        vx, vy, vz = imu.dvel
        la, lv = MAX_RATE * dt, MAX_ACCEL * dt
        if not (0.0 < dt <= 0.1 and -la <= ax <= la and -la <= ay <= la and -la <= az <= la
                and -lv <= vx <= lv and -lv <= vy <= lv and -lv <= vz <= lv):
            return None
        return dt, (float(ax), float(ay), float(az)), (float(vx), float(vy), float(vz))
    except (TypeError, ValueError, AttributeError):
        return None


def _mag_values(m):
    try:
        f = (float(m.field[0]), float(m.field[1]), float(m.field[2]))
    except (TypeError, ValueError, IndexError, AttributeError):
        return None
    n2 = f[0] * f[0] + f[1] * f[1] + f[2] * f[2]
    if not (_finite(*f) and 0.05 ** 2 < n2 < 2.0 ** 2):  # the Earth's field is 0.25..0.65 gauss
        return None
    return f


def _mag_yaw(m, roll: float, pitch: float, decl: float) -> float:
    """The heading a body-frame field reading gives at this tilt (yaw from North, East +)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    hx = cp * m[0] + sp * sr * m[1] + sp * cr * m[2]
    hy = cr * m[1] - sr * m[2]
    return (decl - math.atan2(hy, hx) + math.pi) % (2.0 * math.pi) - math.pi
