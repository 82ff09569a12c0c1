"""The laws of the PX4-style baseline (:mod:`autopilot.control.px4`), each a pure function.

Written from the structure of PX4-Autopilot's multicopter modules (read, not copied):
``mc_pos_control`` PositionControl (:func:`thrust_vector`, :func:`thrust_limits`),
``ControlMath::bodyzToAttitude`` (:func:`attitude_from_thrust`), ``mc_att_control``
AttitudeControl (:func:`attitude_rates`), ``mc_rate_control`` RateControl (:func:`rate_torque`,
:func:`rate_integral`), ``ControlAllocator`` with sequential desaturation (:func:`allocate_airmode`)
and the motor thrust curve ``THR_MDL_FAC`` (:func:`thrust_to_output`), and the sensor hub's
second-order Butterworth low-pass (:class:`LowPass2`).

Frames are the paper's (NWU world, FLU body), not PX4's NED/FRD: the quaternion laws are
frame-free, and the thrust points along +body z here (up) where PX4's points along -z.
Quaternions are (w, x, y, z), Hamilton, body -> world. Torques and thrusts are PX4's
normalised ones (see docs/controllers.md for what a unit is on this airframe).
"""

from __future__ import annotations

import math

# --- quaternions (w, x, y, z), body -> world ---------------------------------------------------


def q_mul(a: tuple, b: tuple) -> tuple:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def q_conj(q: tuple) -> tuple:
    return (q[0], -q[1], -q[2], -q[3])


def q_normalized(q: tuple) -> tuple:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def q_canonical(q: tuple) -> tuple:
    """The same rotation with w >= 0 (the short way round)."""
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def q_from_euler(phi: float, theta: float, psi: float) -> tuple:
    """ZYX Euler angles (R = Rz(psi) Ry(theta) Rx(phi)) -> quaternion."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def q_to_euler(q: tuple) -> tuple:
    """Inverse of :func:`q_from_euler` -> (phi, theta, psi)."""
    w, x, y, z = q
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (phi, theta, psi)


def q_z_axis(q: tuple) -> tuple:
    """The body z axis in the world frame (third column of the rotation matrix)."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def q_between(u: tuple, v: tuple) -> tuple:
    """The shortest rotation taking unit vector ``u`` onto unit vector ``v``."""
    cx, cy, cz = u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]
    dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    if dot < -1.0 + 1e-9 and cx * cx + cy * cy + cz * cz < 1e-12:  # opposite: any perpendicular axis
        ax = (0.0, -u[2], u[1]) if abs(u[0]) < 0.9 else (-u[2], 0.0, u[0])
        return q_normalized((0.0, *ax))
    return q_normalized((1.0 + dot, cx, cy, cz))


# --- position control (PositionControl) --------------------------------------------------------


def limit_tilt(d: tuple, max_tilt: float) -> tuple:
    """Unit vector ``d`` turned toward world up until it is at most ``max_tilt`` off it
    (its horizontal direction kept)."""
    tilt = math.acos(max(-1.0, min(1.0, d[2])))
    if tilt <= max_tilt:
        return d
    h = math.hypot(d[0], d[1])
    if h < 1e-12:
        return d
    s = math.sin(max_tilt)
    return (d[0] / h * s, d[1] / h * s, math.cos(max_tilt))


def thrust_vector(acc: tuple, g: float, hover: float, max_tilt: float, thr_min: float) -> tuple:
    """Acceleration setpoint [m/s^2] (NWU) -> normalised thrust vector (PX4's acceleration
    control): the direction is (ax, ay, g) tilted at most ``max_tilt``, the collective
    ``hover (1 + az/g)`` over the cosine of that tilt, at least ``thr_min``."""
    n = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + g * g)
    d = limit_tilt((acc[0] / n, acc[1] / n, g / n), max_tilt)
    collective = max(hover * (1.0 + acc[2] / g) / d[2], thr_min)
    return (d[0] * collective, d[1] * collective, d[2] * collective)


def thrust_limits(thr: tuple, thr_max: float, xy_margin: float) -> tuple:
    """Vertical thrust first, keeping ``xy_margin`` of horizontal thrust, and the whole
    vector within ``thr_max`` (PX4's saturation of the thrust setpoint)."""
    xy = math.hypot(thr[0], thr[1])
    kept_xy = min(xy, xy_margin)
    z = min(thr[2], math.sqrt(max(thr_max * thr_max - kept_xy * kept_xy, 0.0)))
    xy_max = math.sqrt(max(thr_max * thr_max - z * z, 0.0))
    if xy > xy_max:
        k = xy_max / xy
        return (thr[0] * k, thr[1] * k, z)
    return (thr[0], thr[1], z)


def attitude_from_thrust(thr: tuple, psi: float) -> tuple:
    """The attitude quaternion whose body z is along ``thr`` and whose body x lies in the
    vertical plane of heading ``psi`` (bodyzToAttitude; for a tilt under 90 deg this is the
    ZYX attitude with yaw ``psi``)."""
    n = math.sqrt(thr[0] ** 2 + thr[1] ** 2 + thr[2] ** 2)
    zb = (thr[0] / n, thr[1] / n, thr[2] / n) if n > 1e-9 else (0.0, 0.0, 1.0)
    yc = (-math.sin(psi), math.cos(psi), 0.0)
    xb = (yc[1] * zb[2] - yc[2] * zb[1], yc[2] * zb[0] - yc[0] * zb[2], yc[0] * zb[1] - yc[1] * zb[0])
    if zb[2] < 0.0:
        xb = (-xb[0], -xb[1], -xb[2])
    nx = math.sqrt(xb[0] ** 2 + xb[1] ** 2 + xb[2] ** 2)
    xb = (xb[0] / nx, xb[1] / nx, xb[2] / nx)
    yb = (zb[1] * xb[2] - zb[2] * xb[1], zb[2] * xb[0] - zb[0] * xb[2], zb[0] * xb[1] - zb[1] * xb[0])
    return q_from_matrix(((xb[0], yb[0], zb[0]), (xb[1], yb[1], zb[1]), (xb[2], yb[2], zb[2])))


def q_from_matrix(m: tuple) -> tuple:
    """Rotation matrix (rows) -> quaternion (Shepperd's method, the largest pivot)."""
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        q = ((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s)
    elif m[1][1] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        q = ((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        q = ((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s)
    return q_canonical(q_normalized(q))


# --- attitude control (AttitudeControl) --------------------------------------------------------


def attitude_rates(q: tuple, qd: tuple, gains: tuple, yaw_weight: float, rates_ff: tuple,
                   rate_max: tuple) -> tuple:
    """Body rate setpoint (FLU) [rad/s] toward the attitude ``qd`` from ``q``.

    Roll/pitch first: the reduced setpoint turns the body z onto the desired one by the
    shortest way; the yaw about it is then blended in at ``yaw_weight`` (and the yaw gain
    divided by it, so that a pure yaw error still sees ``gains[2]``). The error is
    2 vec(q^-1 qd) (sin of half the angle times the axis, the short way), times the P gains;
    ``rates_ff`` [rad/s] (body frame: PX4 feeds the yaw rate about world z forward as
    R^T e_z psi') is added, each axis limited to ``rate_max``.
    """
    ez, ezd = q_z_axis(q), q_z_axis(qd)
    red = q_between(ez, ezd)
    if abs(red[1]) > 1.0 - 1e-5 or abs(red[2]) > 1.0 - 1e-5:
        qd_red = qd  # thrust exactly reversed: the full attitude gives the right turn anyway
    else:
        qd_red = q_mul(red, q)
    mix = q_canonical(q_mul(q_conj(qd_red), qd))
    w = max(-1.0, min(1.0, mix[0]))
    zc = max(-1.0, min(1.0, mix[3]))
    yw = max(0.0, min(1.0, yaw_weight))
    qd = q_mul(qd_red, (math.cos(yw * math.acos(w)), 0.0, 0.0, math.sin(yw * math.asin(zc))))
    qe = q_canonical(q_mul(q_conj(q), qd))
    k = (gains[0], gains[1], gains[2] / yw if yw > 1e-4 else gains[2])
    return tuple(max(-rate_max[i], min(rate_max[i], 2.0 * qe[i + 1] * k[i] + rates_ff[i]))
                 for i in range(3))


# --- rate control (RateControl) ----------------------------------------------------------------


def rate_torque(rate: float, rate_sp: float, accel: float, integral: float, p: float, d: float,
                ff: float, k: float) -> float:
    """Normalised torque of one axis: K (P e + I - D omega' + FF omega_sp), e = sp - omega;
    the D term acts on the measured (filtered) angular acceleration, never on the setpoint."""
    return k * (p * (rate_sp - rate) + integral - d * accel + ff * rate_sp)


def rate_integral(integral: float, error: float, gain_i: float, k: float, limit: float,
                  sat_pos: bool, sat_neg: bool, dt: float) -> float:
    """The rate integrator's next value: frozen in the direction the allocator could not
    deliver (``sat_pos``/``sat_neg``), faded for large errors (factor 1 - (e/400 deg/s)^2, so a
    flip does not wind it up), clamped to +-``limit``."""
    if (sat_pos and error > 0.0) or (sat_neg and error < 0.0):
        error = 0.0
    fade = max(0.0, 1.0 - (error / math.radians(400.0)) ** 2)
    return max(-limit, min(limit, integral + fade * k * gain_i * error * dt))


class LowPass2:
    """Second-order Butterworth low-pass at ``cutoff`` [Hz] (bilinear transform, direct form
    II), its coefficients for the sample period of the step; ``cutoff`` <= 0 or at/above
    Nyquist passes through."""

    def __init__(self, cutoff: float):
        self.cutoff = cutoff
        self.dt = 0.0  # the period the coefficients are for (0: none yet)
        self.c = None  # (b0, b1, b2, a1, a2), None = pass through
        self.d1 = self.d2 = 0.0
        self.settle: float | None = None  # start steady at this output at the next step

    def _coefficients(self, dt: float) -> None:
        self.dt = dt
        fs = 1.0 / dt
        if self.cutoff <= 0.0 or self.cutoff >= 0.5 * fs:
            self.c = None
            return
        ohm = math.tan(math.pi * self.cutoff / fs)
        cq = math.cos(math.pi / 4.0)
        c = 1.0 + 2.0 * cq * ohm + ohm * ohm
        b0 = ohm * ohm / c
        self.c = (b0, 2.0 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * cq * ohm + ohm * ohm) / c)

    def reset(self, x: float) -> None:
        """Start steady at the output ``x`` (its delays are set at the next step, when the
        sample period is known)."""
        self.settle = x

    def apply(self, x: float, dt: float) -> float:
        if dt != self.dt:
            self._coefficients(dt)
        if self.c is None:
            self.settle = None
            return x
        b0, b1, b2, a1, a2 = self.c
        if self.settle is not None:
            self.d1 = self.d2 = self.settle / (b0 + b1 + b2)
            self.settle = None
        d0 = x - self.d1 * a1 - self.d2 * a2
        y = d0 * b0 + self.d1 * b1 + self.d2 * b2
        self.d2, self.d1 = self.d1, d0
        return y


# --- allocation (ControlAllocator, sequential desaturation) and the thrust curve --------------

# normalised effectiveness of this "+" airframe (rotor 1 front, 2 right, 3 back, 4 left; 1 and 3
# spin so that their reaction torque yaws positive): the columns of PX4's normalised mix, one
# unit of roll/pitch puts the two rotors of its axis at +-1, one unit of yaw every rotor at +-1
ROLL = (0.0, -1.0, 0.0, 1.0)
PITCH = (-1.0, 0.0, 1.0, 0.0)
YAW = (1.0, -1.0, 1.0, -1.0)
THRUST = (1.0, 1.0, 1.0, 1.0)
YAW_MARGIN = 0.15  # headroom above full thrust that yaw may use before thrust is cut (PX4's)


def _gain(t: list, vec: tuple, lo: float, hi: float) -> float:
    """How far along ``vec`` the setpoint ``t`` should move to be as little saturated as it
    can: the most negative plus the most positive move that brings a motor back in range."""
    k_min = k_max = 0.0
    for i in range(4):
        if abs(vec[i]) < 1e-9:
            continue
        if t[i] < lo:
            k = (lo - t[i]) / vec[i]
            k_min, k_max = min(k_min, k), max(k_max, k)
        if t[i] > hi:
            k = (hi - t[i]) / vec[i]
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _desaturate(t: list, vec: tuple, lo: float, hi: float, reduce_only: bool = False) -> None:
    """Move ``t`` along ``vec`` out of saturation; a second half step balances a demand that
    exceeds the range on both sides. ``reduce_only``: never along +vec (thrust only cut)."""
    k = _gain(t, vec, lo, hi)
    if reduce_only and k > 0.0:
        return
    for i in range(4):
        t[i] += k * vec[i]
    k = 0.5 * _gain(t, vec, lo, hi)
    if reduce_only and k > 0.0:
        return
    for i in range(4):
        t[i] += k * vec[i]


def allocate_airmode(c: float, roll: float, pitch: float, yaw: float, lo: float, hi: float,
                     airmode: bool) -> tuple:
    """Normalised collective ``c`` and torques -> motor thrusts in [lo, hi] (fractions of one
    rotor's full thrust), and the torques delivered (roll, pitch, yaw).

    Roll and pitch first: with ``airmode`` the collective shifts either way to fit them (PX4
    MC_AIRMODE 1), without it it may only be cut (then roll/pitch are reduced); yaw gets what
    is left (with a small margin above full thrust that cuts the collective), then clipping.
    """
    t = [c * THRUST[i] + roll * ROLL[i] + pitch * PITCH[i] for i in range(4)]
    if airmode:
        _desaturate(t, THRUST, lo, hi)
    else:
        _desaturate(t, THRUST, lo, hi, reduce_only=True)
        _desaturate(t, ROLL, lo, hi)
        _desaturate(t, PITCH, lo, hi)
    for i in range(4):
        t[i] += yaw * YAW[i]
    _desaturate(t, YAW, lo, hi + (hi - lo) * YAW_MARGIN)
    _desaturate(t, THRUST, lo, hi, reduce_only=True)
    t = [max(lo, min(hi, v)) for v in t]
    delivered = ((t[3] - t[1]) / 2.0, (t[2] - t[0]) / 2.0, (t[0] - t[1] + t[2] - t[3]) / 4.0)
    return tuple(t), delivered


def thrust_to_output(t: float, fac: float) -> float:
    """Motor output (0..1) for a thrust fraction ``t``: the inverse of PX4's thrust curve
    t = fac u^2 + (1 - fac) u (THR_MDL_FAC)."""
    t = max(0.0, min(1.0, t))
    if fac < 1e-6:
        return t
    a = (1.0 - fac) / (2.0 * fac)
    return -a + math.sqrt(a * a + t / fac)


def output_to_thrust(u: float, fac: float) -> float:
    """PX4's thrust curve: the thrust fraction an output ``u`` gives, fac u^2 + (1 - fac) u."""
    return fac * u * u + (1.0 - fac) * u


# --- hover thrust estimator (mc_hover_thrust_estimator) ----------------------------------------


def hover_thrust_update(h: float, var: float, thrust_z: float, acc_z: float, g: float, dt: float,
                        noise: float, acc_var: float, gate: float) -> tuple:
    """One step of a one-state Kalman filter on the hover thrust ``h`` (variance ``var``): the
    vertical acceleration [m/s^2] measured under the vertical thrust ``thrust_z`` should be
    g (thrust_z / h - 1). ``noise``: the hover thrust's random walk [1/s] (HTE_HT_NOISE);
    ``acc_var``: the measurement's variance [(m/s^2)^2]; innovations beyond ``gate`` sigmas
    are refused. Returns (h, var), h within PX4's [0.1, 0.9]."""
    var += noise * noise * dt
    H = -g * thrust_z / (h * h)
    innovation = acc_z - g * (thrust_z / h - 1.0)
    S = H * H * var + acc_var
    if innovation * innovation > gate * gate * S:
        return h, var
    K = var * H / S
    return max(0.1, min(0.9, h + K * innovation)), (1.0 - K * H) * var
