"""What the simulator's sensor models measure and the autopilot's estimator fuses.

The types both processes agree on when the autopilot flies on its sensors
(``--estimator ekf``): one :class:`SensorFrame` per lockstep sample, carrying the IMU
integrated over the control period (every sample) and a barometer, magnetometer and GPS
reading when that sensor produced a new one during the period (each at its own rate).
The codec is :mod:`sil_contract.bus.wire` (the state sample's sensor block).

Frames and units are the sensors' own, as PX4 and MAVLink have them: the body frame is FRD
(x forward, y right, z down), the navigation frame NED, SI units except where a MAVLink
convention is named (gauss, degrees of latitude and longitude). The conversion to the
paper's NWU/FLU happens in one place, :mod:`sil_contract.frames`.

A part with no sample in the period (a failed or dropped sensor, docs/sensors.md "Failure
injection") is NaN in the IMU (``dang`` and ``gyro`` for the gyro, ``dvel`` and ``accel`` for
the accelerometer) and None for the others. Pure data: no I/O, no clock. Times are sim times [s].
"""

from __future__ import annotations

from typing import NamedTuple, Optional

Vec3 = tuple[float, float, float]

# GPS_FIX_TYPE (MAVLink common.xml)
GPS_FIX_NONE, GPS_FIX_2D, GPS_FIX_3D = 1, 2, 3
GPS_FIX_NO_GPS = 0


class ImuSample(NamedTuple):
    """The IMU over one control period, as PX4's ``vehicle_imu`` hands it to EKF2.

    ``dt``: the integration period [s]. ``dang``: delta angle, the integral of the measured
    body rate over ``dt`` [rad], FRD. ``dvel``: delta velocity, the integral of the measured
    specific force (acceleration minus gravity, what an accelerometer senses) over ``dt``
    [m/s], FRD. ``gyro`` [rad/s] and ``accel`` [m/s^2]: the last raw sample of the period
    (the physics rate), FRD, for HIGHRES_IMU and the vibration metrics. ``temperature`` [degC].
    ``clipping``: accelerometer samples of the period at the sensor's range, per axis.
    """

    dt: float
    dang: Vec3
    dvel: Vec3
    gyro: Vec3
    accel: Vec3
    temperature: float = 25.0
    clipping: tuple = (0, 0, 0)


class BaroSample(NamedTuple):
    """One barometer reading: static ``pressure`` [Pa], ``temperature`` [degC] and the
    pressure altitude it gives [m AMSL] (the ISA standard atmosphere, as PX4 converts it)."""

    pressure: float
    temperature: float
    alt: float


class MagSample(NamedTuple):
    """One magnetometer reading: the field in the body frame, FRD [gauss]."""

    field: Vec3


class GpsSample(NamedTuple):
    """One GNSS fix as the receiver reports it (GPS_RAW_INT's content, SI units).

    ``fix`` (GPS_FIX_TYPE), ``satellites``; ``lat``/``lon`` [deg], ``alt`` [m AMSL];
    ``vel`` NED [m/s]; ``eph``/``epv``: horizontal/vertical position accuracy (1 sigma) [m];
    ``sacc``: speed accuracy (1 sigma) [m/s]. A receiver does not say how old its fix is:
    the latency is the estimator's parameter, as on PX4 (EKF2_GPS_DELAY).
    """

    fix: int
    satellites: int
    lat: float
    lon: float
    alt: float
    vel: Vec3
    eph: float
    epv: float
    sacc: float


class SensorFrame(NamedTuple):
    """Everything measured during one control period: the IMU always, the others when new."""

    imu: ImuSample
    baro: Optional[BaroSample] = None
    mag: Optional[MagSample] = None
    gps: Optional[GpsSample] = None
