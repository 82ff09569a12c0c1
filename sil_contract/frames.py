"""The one place where frames convert (docs/model.md "Frames").

Inside the stack everything is in the paper's frames: world NWU (x North, y West, z Up),
body FLU (x forward, y left, z up), ZYX Euler angles (psi, theta, phi) with Euler-angle
rates in the state. MAVLink speaks world NED and body FRD. Both pairs are related by
``T = diag(1, -1, -1)``, which is its own inverse, so every conversion here works both ways.

Under ``T``: ``roll_frd = phi``, ``pitch_frd = -theta``, ``yaw_frd = -psi`` and body rates
``(p, q, r)_FLU -> (p, -q, -r)_FRD``.
"""

from __future__ import annotations

import math

from sil_runtime.jit import hot

Vec3 = tuple[float, float, float]


def nwu_to_ned(v: Vec3) -> Vec3:
    """World vector NWU -> NED (positions, velocities, accelerations). Self-inverse."""
    return (v[0], -v[1], -v[2])


ned_to_nwu = nwu_to_ned
flu_to_frd = nwu_to_ned  # body vectors: same diag(1, -1, -1)
frd_to_flu = nwu_to_ned


def euler_paper_to_ned(phi: float, theta: float, psi: float) -> Vec3:
    """Paper (phi, theta, psi) in NWU/FLU -> MAVLink (roll, pitch, yaw) in NED/FRD [rad]."""
    return (phi, -theta, wrap_pi(-psi))


def euler_ned_to_paper(roll: float, pitch: float, yaw: float) -> Vec3:
    """MAVLink (roll, pitch, yaw) in NED/FRD -> paper (phi, theta, psi) in NWU/FLU [rad]."""
    return (roll, -pitch, wrap_pi(-yaw))


def yaw_ned_to_paper(yaw: float) -> float:
    """MAVLink yaw (from North, clockwise seen from above) -> paper psi [rad]."""
    return wrap_pi(-yaw)


def yaw_paper_to_ned(psi: float) -> float:
    """Paper psi (from North, counter-clockwise seen from above) -> MAVLink yaw [rad]."""
    return wrap_pi(-psi)


def euler_rates_to_body_rates(phi: float, theta: float,
                              dphi: float, dtheta: float, dpsi: float) -> Vec3:
    """ZYX Euler-angle rates -> body rates (p, q, r) in the same body frame (FLU here).

    ``p = phi' - psi' s(theta)``, ``q = theta' c(phi) + psi' c(theta) s(phi)``,
    ``r = -theta' s(phi) + psi' c(theta) c(phi)``.
    """
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    return (dphi - dpsi * sth,
            dtheta * cphi + dpsi * cth * sphi,
            -dtheta * sphi + dpsi * cth * cphi)


def body_rates_to_euler_rates(phi: float, theta: float,
                              p: float, q: float, r: float) -> Vec3:
    """Inverse of :func:`euler_rates_to_body_rates` (singular at theta = +-pi/2)."""
    sphi, cphi = math.sin(phi), math.cos(phi)
    cth, tth = math.cos(theta), math.tan(theta)
    dphi = p + (q * sphi + r * cphi) * tth
    dtheta = q * cphi - r * sphi
    dpsi = (q * sphi + r * cphi) / cth
    return (dphi, dtheta, dpsi)


def body_rates_flu_to_frd(p: float, q: float, r: float) -> Vec3:
    """Body rates FLU -> FRD (self-inverse)."""
    return (p, -q, -r)


@hot
def hypot2(a: float, b: float) -> float:
    """sqrt(a^2 + b^2), the same in the compiled and the plain path (``math.hypot`` is not:
    CPython's is more exact than libm's, so the two would differ in the last bit)."""
    return math.sqrt(a * a + b * b)


@hot("float64(float64)")
def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def rotation_zyx(phi: float, theta: float, psi: float) -> tuple[Vec3, Vec3, Vec3]:
    """Rotation matrix body -> world, ``R = Rz(psi) Ry(theta) Rx(phi)``, as rows."""
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    return (
        (cpsi * cth, cpsi * sth * sphi - spsi * cphi, cpsi * sth * cphi + spsi * sphi),
        (spsi * cth, spsi * sth * sphi + cpsi * cphi, spsi * sth * cphi - cpsi * sphi),
        (-sth, cth * sphi, cth * cphi),
    )


def ned_to_frd(X: tuple, v: Vec3) -> Vec3:
    """A world vector NED -> the body frame FRD of a vehicle in paper state ``X`` (eq. 15):
    ``R^T v`` with ``R`` the body FRD -> NED rotation of its MAVLink attitude."""
    R = rotation_zyx(*euler_paper_to_ned(X[6], X[8], X[10]))
    return (R[0][0] * v[0] + R[1][0] * v[1] + R[2][0] * v[2],
            R[0][1] * v[0] + R[1][1] * v[1] + R[2][1] * v[2],
            R[0][2] * v[0] + R[1][2] * v[1] + R[2][2] * v[2])


def euler_from_rotation(rot: tuple[Vec3, Vec3, Vec3]) -> Vec3:
    """ZYX Euler angles (phi, theta, psi) of a rotation matrix given as rows."""
    theta = -math.asin(max(-1.0, min(1.0, rot[2][0])))
    phi = math.atan2(rot[2][1], rot[2][2])
    psi = math.atan2(rot[1][0], rot[0][0])
    return (phi, theta, psi)


def quat_to_euler_ned(q: tuple) -> Vec3:
    """MAVLink quaternion (w, x, y, z; Hamilton, body FRD -> world NED) -> ZYX Euler angles
    (roll, pitch, yaw) in NED/FRD [rad]. ``q`` must be a unit quaternion."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def euler_ned_to_quat(roll: float, pitch: float, yaw: float) -> tuple:
    """Inverse of :func:`quat_to_euler_ned`: (w, x, y, z)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def state_to_mavlink(X: tuple) -> tuple[Vec3, Vec3, Vec3, Vec3]:
    """Paper state (eq. 15) -> what MAVLink ATTITUDE / LOCAL_POSITION_NED carry.

    Returns ``(pos_ned, vel_ned, (roll, pitch, yaw)_frd, (p, q, r)_frd)``.
    """
    x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi = X
    rates_flu = euler_rates_to_body_rates(phi, theta, dphi, dtheta, dpsi)
    return (nwu_to_ned((x, y, z)), nwu_to_ned((dx, dy, dz)),
            euler_paper_to_ned(phi, theta, psi), body_rates_flu_to_frd(*rates_flu))


EARTH_RADIUS = 6378137.0  # WGS-84 equatorial radius [m]


def ned_to_geodetic(home: tuple, ned: Vec3) -> tuple[float, float, float]:
    """Local NED offset from ``home`` (lat deg, lon deg, alt m AMSL) -> (lat, lon, alt AMSL).

    Flat-earth (local tangent plane) approximation, accurate to millimetres over the few
    kilometres a SIL flight covers.
    """
    lat0, lon0, alt0 = home
    lat = lat0 + math.degrees(ned[0] / EARTH_RADIUS)
    lon = lon0 + math.degrees(ned[1] / (EARTH_RADIUS * math.cos(math.radians(lat0))))
    return lat, lon, alt0 - ned[2]


def geodetic_to_ned(home: tuple, lat: float, lon: float, alt: float) -> Vec3:
    """Inverse of :func:`ned_to_geodetic`."""
    lat0, lon0, alt0 = home
    n = math.radians(lat - lat0) * EARTH_RADIUS
    e = math.radians(lon - lon0) * EARTH_RADIUS * math.cos(math.radians(lat0))
    return (n, e, alt0 - alt)


def body_ned_to_nwu(v: Vec3, psi: float) -> Vec3:
    """A vector in MAVLink's MAV_FRAME_BODY_NED (x forward, y right, z down, rotated by the
    vehicle's heading only) -> world NWU, for a vehicle with paper heading ``psi`` [rad]."""
    fx, fy, fz = v[0], -v[1], -v[2]  # FRD-like heading frame -> FLU-like heading frame
    c, s = math.cos(psi), math.sin(psi)
    return (c * fx - s * fy, s * fx + c * fy, fz)


def yaw_rate_ned_to_paper(rate: float) -> float:
    """MAVLink yaw rate (clockwise seen from above) -> paper psi rate [rad/s]."""
    return -rate
