"""The error-state EKF's arithmetic: prediction, fusion, resets (docs/estimator.md).

One source for both paths (:mod:`sil_runtime.jit`): numpy arrays indexed element by element
in explicit loops, so numba and plain Python do the same IEEE operations in the same order
and give the same floats bit for bit (tests/test_ekf_jit.py). The filter's memory lives in
three arrays the caller owns (:class:`autopilot.estimation.ekf.Ekf`):

- ``x`` (NX floats), the nominal state: position NED [m] 0..2, velocity NED [m/s] 3..5,
  quaternion (w, x, y, z) body FRD -> NED 6..9, gyro bias [rad/s] 10..12, accelerometer bias
  [m/s^2] 13..15, barometer offset [m] 16 (baro height = -down + offset);
- ``P`` (N x N), the covariance of the error state: position 0..2, velocity 3..5, rotation
  vector in the navigation frame 6..8 (``q_true = Exp(dtheta) * q``), gyro bias 9..11,
  accelerometer bias 12..14, barometer offset 15;
- ``hist`` (H x 7) with ``ih`` = (head, count): the ring of past (t, position, velocity),
  so that a delayed measurement is compared with the state at its own time.

Pure: time only through the arguments.
"""

from __future__ import annotations

import math

import numpy as np

from sil_runtime.jit import hot

N = 16  # error states
NX = 17  # nominal states
H = 128  # history ring: 0.5 s at 250 Hz (EKF2_GPS_DELAY <= 300 ms)
G = 9.80665  # standard gravity [m/s^2] (PX4's CONSTANTS_ONE_G)
GYR_B_LIM = 0.4  # gyro bias limit [rad/s] (PX4: gyro_bias_lim)
# variance floors and ceilings per error state (PX4: constrainStateVariances)
_VAR_MIN = (1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-9, 1e-9, 1e-9,
            1e-12, 1e-12, 1e-12, 1e-10, 1e-10, 1e-10, 1e-6)
_VAR_MAX = (1e6, 1e6, 1e6, 1e6, 1e6, 1e6, 1.0, 1.0, 1.0,
            0.04, 0.04, 0.04, 0.25, 0.25, 0.25, 1e4)

_VEC = "float64[::1]"
_MAT = "float64[:, ::1]"
_IDX = "int64[::1]"
_T3 = "UniTuple(float64, 3)"
_T6 = "UniTuple(float64, 6)"


@hot
def _rot(x):
    """The rotation matrix body -> NED of ``x``'s quaternion, as 9 floats (rows)."""
    w, a, b, c = x[6], x[7], x[8], x[9]
    return (1.0 - 2.0 * (b * b + c * c), 2.0 * (a * b - w * c), 2.0 * (a * c + w * b),
            2.0 * (a * b + w * c), 1.0 - 2.0 * (a * a + c * c), 2.0 * (b * c - w * a),
            2.0 * (a * c - w * b), 2.0 * (b * c + w * a), 1.0 - 2.0 * (a * a + b * b))


@hot
def _normalise_q(x):
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    if n > 1e-9:
        x[6] = x[6] / n
        x[7] = x[7] / n
        x[8] = x[8] / n
        x[9] = x[9] / n


@hot
def _condition(P):
    """Symmetric, variances within their floors and ceilings (a variance below its floor
    also loses its correlations: the state is then known to the floor, and nothing else)."""
    for i in range(N):
        for j in range(i + 1, N):
            s = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = s
            P[j, i] = s
    for i in range(N):
        lo, hi = _VAR_MIN[i], _VAR_MAX[i]
        if not (P[i, i] >= lo):
            for j in range(N):
                P[i, j] = 0.0
                P[j, i] = 0.0
            P[i, i] = lo
        elif P[i, i] > hi:
            P[i, i] = hi


@hot
def _half_angle(ang):
    """(sin(ang/2)/ang, cos(ang/2)) of a rotation by ``ang``: the quaternion's parts. Not a
    number or beyond any real step (refused upstream): no rotation, never an exception."""
    if not (ang <= 1e3):
        return 0.0, 1.0
    if ang > 1e-12:
        return math.sin(0.5 * ang) / ang, math.cos(0.5 * ang)
    return 0.5, 1.0


@hot
def _clamp(v, lim):
    """``v`` within +-``lim`` by comparisons only (NaN stays NaN the same way on both paths)."""
    if v > lim:
        return lim
    if v < -lim:
        return -lim
    return v


@hot
def _limit_biases(x, abl_lim):
    for i in range(10, 13):
        x[i] = _clamp(x[i], GYR_B_LIM)
    for i in range(13, 16):
        x[i] = _clamp(x[i], abl_lim)


@hot("void(float64[::1], float64[:, ::1], UniTuple(float64, 3), UniTuple(float64, 3), float64, "
     "UniTuple(float64, 5), float64[:, ::1], int64[::1], float64)")
def predict(x, P, dang, dvel, dt, noise, hist, ih, t):
    """One IMU period: the nominal state by strapdown integration of the bias-corrected delta
    angle / delta velocity, the covariance by ``F P F^T + Q``; then (t, p, v) into the ring.
    ``noise`` = (gyro, accel, gyro bias, accel bias noise, baro offset density)."""
    dax = dang[0] - x[10] * dt
    day = dang[1] - x[11] * dt
    daz = dang[2] - x[12] * dt
    dvx = dvel[0] - x[13] * dt
    dvy = dvel[1] - x[14] * dt
    dvz = dvel[2] - x[15] * dt
    # the delta velocity at the period's mid rotation (first-order rotation correction)
    cx = dvx + 0.5 * (day * dvz - daz * dvy)
    cy = dvy + 0.5 * (daz * dvx - dax * dvz)
    cz = dvz + 0.5 * (dax * dvy - day * dvx)
    r = _rot(x)
    ax = r[0] * cx + r[1] * cy + r[2] * cz
    ay = r[3] * cx + r[4] * cy + r[5] * cz
    az = r[6] * cx + r[7] * cy + r[8] * cz
    v0x, v0y, v0z = x[3], x[4], x[5]
    x[3] = v0x + ax
    x[4] = v0y + ay
    x[5] = v0z + az + G * dt
    x[0] = x[0] + 0.5 * (v0x + x[3]) * dt
    x[1] = x[1] + 0.5 * (v0y + x[4]) * dt
    x[2] = x[2] + 0.5 * (v0z + x[5]) * dt
    ang = math.sqrt(dax * dax + day * day + daz * daz)
    s, c = _half_angle(ang)
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    rw, rx, ry, rz = c, dax * s, day * s, daz * s
    x[6] = qw * rw - qx * rx - qy * ry - qz * rz
    x[7] = qw * rx + qx * rw + qy * rz - qz * ry
    x[8] = qw * ry - qx * rz + qy * rw + qz * rx
    x[9] = qw * rz + qx * ry - qy * rx + qz * rw
    _normalise_q(x)
    # F = I + B: B[p, v] = dt I, B[v, theta] = -[a]x, B[v, ba] = -R dt, B[theta, bg] = -R dt
    B = np.zeros((9, N))
    for i in range(3):
        B[i, 3 + i] = dt
        for j in range(3):
            B[3 + i, 12 + j] = -r[3 * i + j] * dt
            B[6 + i, 9 + j] = -r[3 * i + j] * dt
    B[3, 7] = az
    B[3, 8] = -ay
    B[4, 6] = -az
    B[4, 8] = ax
    B[5, 6] = ay
    B[5, 7] = -ax
    M = np.empty((N, N))
    for i in range(N):
        for j in range(N):
            M[i, j] = P[i, j]
    for i in range(9):  # M = F P
        for j in range(N):
            acc = P[i, j]
            for k in range(3, N):
                if B[i, k] != 0.0:
                    acc += B[i, k] * P[k, j]
            M[i, j] = acc
    for i in range(N):  # P = M F^T
        for j in range(N):
            acc = M[i, j]
            if j < 9:
                for k in range(3, N):
                    if B[j, k] != 0.0:
                        acc += M[i, k] * B[j, k]
            P[i, j] = acc
    gv = (noise[0] * dt) * (noise[0] * dt)
    av = (noise[1] * dt) * (noise[1] * dt)
    gbv = (noise[2] * dt) * (noise[2] * dt)
    abv = (noise[3] * dt) * (noise[3] * dt)
    for i in range(3):
        P[3 + i, 3 + i] += av
        P[6 + i, 6 + i] += gv
        P[9 + i, 9 + i] += gbv
        P[12 + i, 12 + i] += abv
    P[15, 15] += noise[4] * noise[4] * dt
    _condition(P)
    head = (ih[0] + 1) % H
    ih[0] = head
    ih[1] = min(ih[1] + 1, H)
    hist[head, 0] = t
    for i in range(6):
        hist[head, 1 + i] = x[i]


@hot
def _delayed(hist, ih, t_meas):
    """The ring index whose time is nearest ``t_meas``."""
    best, best_d = ih[0], math.inf
    for n in range(ih[1]):
        k = (ih[0] - n) % H
        d = abs(hist[k, 0] - t_meas)
        if d < best_d:
            best, best_d = k, d
    return best


@hot
def _inject(x, P, hist, ih, dx, abl_lim):
    """Add the error estimate ``dx`` to the nominal state (and the same position and
    velocity correction to the ring: the past states were as wrong as the present)."""
    for i in range(6):
        x[i] = x[i] + dx[i]
    for n in range(ih[1]):
        k = (ih[0] - n) % H
        for i in range(6):
            hist[k, 1 + i] = hist[k, 1 + i] + dx[i]
    ex, ey, ez = dx[6], dx[7], dx[8]
    ang = math.sqrt(ex * ex + ey * ey + ez * ez)
    s, c = _half_angle(ang)
    rw, rx, ry, rz = c, ex * s, ey * s, ez * s
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    x[6] = rw * qw - rx * qx - ry * qy - rz * qz
    x[7] = rw * qx + rx * qw + ry * qz - rz * qy
    x[8] = rw * qy - rx * qz + ry * qw + rz * qx
    x[9] = rw * qz + rx * qy - ry * qx + rz * qw
    _normalise_q(x)
    for i in range(9, N):
        x[i + 1] = x[i + 1] + dx[i]
    _limit_biases(x, abl_lim)


@hot
def _fuse_scalar(x, P, hist, ih, hrow, y, var, abl_lim):
    """Fuse one scalar: innovation ``y`` (measured - predicted), observation row ``hrow``,
    noise variance ``var``. False (nothing changed) if the innovation variance is not positive."""
    PH = np.zeros(N)
    for i in range(N):
        acc = 0.0
        for k in range(N):
            if hrow[k] != 0.0:
                acc += P[i, k] * hrow[k]
        PH[i] = acc
    S = var
    for k in range(N):
        if hrow[k] != 0.0:
            S += hrow[k] * PH[k]
    if not (S > 0.0) or not math.isfinite(y):
        return False
    dx = np.empty(N)
    for i in range(N):
        dx[i] = PH[i] / S * y
    for i in range(N):
        ki = PH[i] / S
        for j in range(N):
            P[i, j] = P[i, j] - ki * PH[j]
    _condition(P)
    _inject(x, P, hist, ih, dx, abl_lim)
    return True


@hot("void(float64[::1], float64[:, ::1], float64[:, ::1], int64[::1], float64, UniTuple(float64, 6), "
     "UniTuple(float64, 6), UniTuple(float64, 3), UniTuple(float64, 3), float64, float64, float64[::1])")
def fuse_nav(x, P, hist, ih, t_meas, z, var, gates, use, baro, abl_lim, out):
    """Fuse position NED ``z[0:3]`` and velocity NED ``z[3:6]`` measured at ``t_meas``, in
    three groups (``use``/``gates``: horizontal position, vertical position, velocity), each
    fused whole or not at all, as PX4 gates them: test ratio ``y^2 / (gate^2 S)`` per axis,
    rejected if any axis's is above 1 (or not a number). ``baro`` 1.0: the vertical
    measurement is the barometer's (down - offset). ``out`` <- (test ratio per group, fused
    per group as 1.0/0.0)."""
    k = _delayed(hist, ih, t_meas)
    hrow = np.zeros(N)
    order = (2, 1, 0)  # velocity first, then horizontal position, then height (PX4's order)
    for g in range(3):
        out[g] = 0.0
        out[3 + g] = 0.0
    for g in range(3):
        if use[g] < 0.5:
            continue
        lo, hi = (0, 2) if g == 0 else ((2, 3) if g == 1 else (3, 6))
        worst = 0.0
        for a in range(lo, hi):
            b = baro if a == 2 else 0.0
            pred = (hist[k, 1 + a] if ih[1] > 0 else x[a]) - b * x[16]
            S = P[a, a] - 2.0 * b * P[a, 15] + b * b * P[15, 15] + var[a]
            y = z[a] - pred
            den = gates[g] * gates[g] * S
            ratio = y * y / den if den > 0.0 else math.inf
            if not (ratio <= worst):
                worst = ratio if math.isfinite(ratio) else math.inf
        out[g] = worst
    for g in order:
        if use[g] < 0.5 or not (out[g] <= 1.0):
            continue
        lo, hi = (0, 2) if g == 0 else ((2, 3) if g == 1 else (3, 6))
        ok = True
        for a in range(lo, hi):
            b = baro if a == 2 else 0.0
            pred = (hist[k, 1 + a] if ih[1] > 0 else x[a]) - b * x[16]
            for i in range(N):
                hrow[i] = 0.0
            hrow[a] = 1.0
            hrow[15] = -b
            ok = _fuse_scalar(x, P, hist, ih, hrow, z[a] - pred, var[a], abl_lim) and ok
        out[3 + g] = 1.0 if ok else 0.0


@hot("void(float64[::1], float64[:, ::1], float64[:, ::1], int64[::1], UniTuple(float64, 3), float64, "
     "float64, float64, float64, float64, float64, float64[::1])")
def fuse_heading(x, P, hist, ih, mag, decl, cn, ce, var, gate, abl_lim, out):
    """Fuse the magnetometer's heading (tilt-compensated with the estimated tilt, ``decl`` the
    declination East [rad]); ``cn``/``ce``: the heading's sensitivity to the north and east
    tilt errors, ``F_n F_d / |F_ne|^2`` and ``F_e F_d / |F_ne|^2`` of the Earth's field ``F``
    (from the field's mean, not this reading: a noisy Jacobian would make information up).
    ``out`` <- (test ratio, fused 1.0/0.0, innovation [rad], 0, 0, the reading in the
    navigation frame 5..7)."""
    r = _rot(x)
    mx = r[0] * mag[0] + r[1] * mag[1] + r[2] * mag[2]
    my = r[3] * mag[0] + r[4] * mag[1] + r[5] * mag[2]
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    for i in range(3, 8):
        out[i] = 0.0
    if not (mx * mx + my * my > 1e-6):  # no horizontal field to read a heading from
        out[0] = math.inf
        return
    y = (decl - math.atan2(my, mx) + math.pi) % (2.0 * math.pi) - math.pi
    out[5] = mx
    out[6] = my
    out[7] = r[6] * mag[0] + r[7] * mag[1] + r[8] * mag[2]
    # the reading's heading depends on the tilt it is compensated with: with the field F in
    # the navigation frame and the error dtheta, heading(R m) = decl - dtheta_z + (F_n F_d
    # dtheta_n + F_e F_d dtheta_e) / |F_ne|^2, so the innovation is H dtheta with this H
    hrow = np.zeros(N)
    hrow[6] = -cn
    hrow[7] = -ce
    hrow[8] = 1.0
    S = var
    for a in range(6, 9):
        for b in range(6, 9):
            S += hrow[a] * P[a, b] * hrow[b]
    den = gate * gate * S
    ratio = y * y / den if den > 0.0 else math.inf
    out[0] = ratio if math.isfinite(ratio) else math.inf
    out[2] = y
    if gate > 0.0 and out[0] <= 1.0:  # gate <= 0: the innovation only (a heading reset)
        out[1] = 1.0 if _fuse_scalar(x, P, hist, ih, hrow, y, var, abl_lim) else 0.0


@hot("void(float64[::1], float64[:, ::1], float64[:, ::1], int64[::1], float64, UniTuple(float64, 6), "
     "UniTuple(float64, 6), UniTuple(float64, 6))")
def reset_nav(x, P, hist, ih, t_meas, z, var, which):
    """Reset the components ``which`` (1.0) of position/velocity to the measurement ``z``
    taken at ``t_meas``: the present state moves by (measurement - state at ``t_meas``), the
    ring with it; those states lose their correlations and get the measurement's variance."""
    k = _delayed(hist, ih, t_meas)
    for a in range(6):
        if which[a] < 0.5 or not math.isfinite(z[a]):
            continue
        d = z[a] - (hist[k, 1 + a] if ih[1] > 0 else x[a])
        x[a] = x[a] + d
        for n in range(ih[1]):
            j = (ih[0] - n) % H
            hist[j, 1 + a] = hist[j, 1 + a] + d
        for i in range(N):
            P[a, i] = 0.0
            P[i, a] = 0.0
        P[a, a] = var[a]


@hot("void(float64[::1], float64[:, ::1], float64, float64, float64, float64)")
def reset_yaw(x, P, dyaw, var, cn, ce):
    """Turn the attitude by ``dyaw`` about the navigation frame's down axis (a heading reset
    to the magnetometer). The heading error is then the tilt error's image in the reading
    (``cn dtheta_n + ce dtheta_e``, the magnetic inclination's coupling) plus the reading's
    noise ``var``: its row of ``P`` says so."""
    if not (abs(dyaw) <= 1e3):
        return
    c, s = math.cos(0.5 * dyaw), math.sin(0.5 * dyaw)
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    x[6] = c * qw - s * qz
    x[7] = c * qx - s * qy
    x[8] = c * qy + s * qx
    x[9] = c * qz + s * qw
    _normalise_q(x)
    for i in range(N):
        if i != 8:
            v = cn * P[6, i] + ce * P[7, i]
            P[8, i] = v
            P[i, 8] = v
    P[8, 8] = cn * cn * P[6, 6] + 2.0 * cn * ce * P[6, 7] + ce * ce * P[7, 7] + var
    _condition(P)


@hot("boolean(float64[::1], float64[:, ::1])")
def all_finite(x, P):
    """Every nominal state and covariance entry is a finite number."""
    for i in range(NX):
        if not math.isfinite(x[i]):
            return False
    for i in range(N):
        for j in range(N):
            if not math.isfinite(P[i, j]):
                return False
    return True


@hot("void(float64[::1], float64[:, ::1], UniTuple(float64, 3), UniTuple(float64, 3), float64, "
     "float64[::1])")
def report(x, P, dang, dvel, dt, rep):
    """What the estimate reports beyond ``x``: ``rep`` <- (bias-corrected rates FRD 0..2,
    specific force FRD 3..5, roll/pitch/yaw variance 6..8, position variance 9..11, velocity
    variance 12..14, horizontal accuracy 15, vertical accuracy 16)."""
    k = 1.0 / dt if dt > 0.0 else 0.0
    for i in range(3):
        rep[i] = dang[i] * k - x[10 + i]
        rep[3 + i] = dvel[i] * k - x[13 + i]
        rep[9 + i] = P[i, i]
        rep[12 + i] = P[3 + i, 3 + i]
    r = _rot(x)
    # the rotation error about the body x and y axes (roll, pitch), about down (yaw)
    for c in range(2):
        acc = 0.0
        for i in range(3):
            for j in range(3):
                acc += r[3 * i + c] * P[6 + i, 6 + j] * r[3 * j + c]
        rep[6 + c] = acc
    rep[8] = P[8, 8]
    h, v = P[0, 0] + P[1, 1], P[2, 2]
    rep[15] = math.sqrt(h) if h > 0.0 else 0.0
    rep[16] = math.sqrt(v) if v > 0.0 else 0.0
