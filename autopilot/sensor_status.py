"""What the autopilot knows about its sensors: the last readings, PX4's vibration metrics,
and whether each sensor is alive (for HIGHRES_IMU, SCALED_PRESSURE, GPS_RAW_INT, VIBRATION
and SYS_STATUS's sensor bits; docs/mavlink.md "Telemetry").

Fed once per control step with that step's :class:`~sil_contract.sensing.SensorFrame`
(``--estimator ekf``); :meth:`SensorStatus.view` hands telemetry an immutable
:class:`SensorView`. The vibration metrics are PX4's (``vehicle_imu``, reported by its
VIBRATION stream): per IMU sample, a first-order filter (0.99 / 0.01) of

- the accelerometer's high-frequency vibration: ``|a_k - a_{k-1}|`` [m/s^2];
- the gyro's: ``|w_k - w_{k-1}|`` [rad/s];
- the gyro's coning: ``|dang_k x dang_{k-1}|`` [rad^2];

and the accelerometer's clipping, counted per axis since start. Pure: sim time only
through the ``t`` passed in.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from sil_contract.sensing import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame

# a sensor whose last reading is older than this is not producing (PX4's sensor timeouts:
# the IMU at 0.1 s of vehicle_imu, the others as EKF2's 1 s GPS and 0.5 s baro/mag timeouts)
IMU_TIMEOUT, BARO_TIMEOUT, MAG_TIMEOUT, GPS_TIMEOUT = 0.1, 0.5, 0.5, 1.0
_ALPHA = 0.01  # PX4's vibration metric filter: m = 0.99 m + 0.01 x


def _finite(v) -> bool:
    return all(math.isfinite(x) for x in v)


def _norm(a, b) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def _cross_norm(a, b) -> float:
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    return math.sqrt(cx * cx + cy * cy + cz * cz)


class SensorView(NamedTuple):
    """The sensors at one step, as telemetry reports them (times are sim times [s], None =
    never seen)."""

    imu: Optional[ImuSample] = None
    baro: Optional[BaroSample] = None
    mag: Optional[MagSample] = None
    gps: Optional[GpsSample] = None
    t_imu: Optional[float] = None
    t_baro: Optional[float] = None
    t_mag: Optional[float] = None
    t_gps: Optional[float] = None
    vibration: tuple = (0.0, 0.0, 0.0)  # (gyro coning, gyro, accel): VIBRATION x, y, z
    clipping: tuple = (0, 0, 0)  # accelerometer samples at its range since start, per axis

    @staticmethod
    def _fresh(t_last: Optional[float], t: float, timeout: float) -> bool:
        return t_last is not None and -1e-9 <= t - t_last <= timeout

    def gyro_ok(self, t: float) -> bool:
        """The gyro produces finite readings."""
        imu = self.imu
        return self._fresh(self.t_imu, t, IMU_TIMEOUT) and _finite(imu.gyro) and _finite(imu.dang)

    def accel_ok(self, t: float) -> bool:
        imu = self.imu
        return self._fresh(self.t_imu, t, IMU_TIMEOUT) and _finite(imu.accel) and _finite(imu.dvel)

    def baro_ok(self, t: float) -> bool:
        return self._fresh(self.t_baro, t, BARO_TIMEOUT) and math.isfinite(self.baro.pressure)

    def mag_ok(self, t: float) -> bool:
        return self._fresh(self.t_mag, t, MAG_TIMEOUT) and _finite(self.mag.field)

    def gps_fix(self, t: float) -> int:
        """The fix type GPS_RAW_INT reports: the receiver's, NO_FIX (1) once it is silent."""
        if self.gps is None:
            return 0  # GPS_FIX_TYPE_NO_GPS
        return self.gps.fix if self._fresh(self.t_gps, t, GPS_TIMEOUT) else 1

    def gps_ok(self, t: float) -> bool:
        """A live 3D fix (or better)."""
        return self.gps_fix(t) >= 3 and math.isfinite(self.gps.lat) and math.isfinite(self.gps.lon)

    def updated_since(self, t0: float) -> tuple:
        """(imu, mag, baro) produced a reading after ``t0`` (HIGHRES_IMU's fields_updated)."""
        return tuple(t_last is not None and t_last > t0 for t_last in (self.t_imu, self.t_mag, self.t_baro))


class SensorStatus:
    """The last reading of each sensor and the IMU's vibration metrics, step by step."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Nothing seen (a new world)."""
        self._view = SensorView()
        self._accel_prev: tuple | None = None
        self._gyro_prev: tuple | None = None
        self._dang_prev: tuple | None = None
        self._vibe = [0.0, 0.0, 0.0]
        self._clip = [0, 0, 0]

    def update(self, t: float, frame: SensorFrame) -> None:
        """One control step's sensor frame at sim time ``t``."""
        imu = frame.imu
        v = self._view
        changes = {"imu": imu, "t_imu": t}
        if _finite(imu.accel) and _finite(imu.gyro) and _finite(imu.dang):
            vibe = self._vibe
            if self._accel_prev is not None:
                vibe[2] += _ALPHA * (_norm(imu.accel, self._accel_prev) - vibe[2])
                vibe[1] += _ALPHA * (_norm(imu.gyro, self._gyro_prev) - vibe[1])
                vibe[0] += _ALPHA * (_cross_norm(imu.dang, self._dang_prev) - vibe[0])
            self._accel_prev, self._gyro_prev, self._dang_prev = imu.accel, imu.gyro, imu.dang
        for i, n in enumerate(imu.clipping[:3]):
            self._clip[i] += int(n)
        changes["vibration"] = tuple(self._vibe)
        changes["clipping"] = tuple(self._clip)
        if frame.baro is not None:
            changes.update(baro=frame.baro, t_baro=t)
        if frame.mag is not None:
            changes.update(mag=frame.mag, t_mag=t)
        if frame.gps is not None:
            changes.update(gps=frame.gps, t_gps=t)
        self._view = v._replace(**changes)

    def view(self) -> SensorView:
        return self._view
