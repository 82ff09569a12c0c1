"""Mixer: (u1, u2, u3, u4) -> rotor speeds, the exact inverse of eq. 17, with saturation.

Inside the motor limits the result is exact (docs/model.md "Mixer"):

    w1^2 = u1/(4b) - u3/(2lb) + u4/(4d)      w2^2 = u1/(4b) - u2/(2lb) - u4/(4d)
    w3^2 = u1/(4b) + u3/(2lb) + u4/(4d)      w4^2 = u1/(4b) + u2/(2lb) - u4/(4d)

Outside them, priority is thrust and roll/pitch first, yaw last (as PX4's mixer): yaw is
scaled down until everything fits; if roll/pitch alone do not fit around the demanded
thrust, the collective is shifted (then roll/pitch scaled) so attitude authority is kept.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sil_contract.airframe import B, D, L, W_MAX, W_MIN
from sil_runtime.jit import hot


class MixerResult(NamedTuple):
    w: tuple  # rotor speeds w1..w4 [rad/s], each within [w_min, w_max]
    saturated: bool  # the demand did not fit and was reduced
    yaw_scale: float  # fraction of the yaw torque kept (1 = all)


@hot
def _max4(a: float, b: float, c: float, d: float) -> float:
    """max((a, b, c, d)) exactly as Python's (first of equals; NaN order as Python's)."""
    r = a
    if b > r:
        r = b
    if c > r:
        r = c
    if d > r:
        r = d
    return r


@hot
def _min4(a: float, b: float, c: float, d: float) -> float:
    r = a
    if b < r:
        r = b
    if c < r:
        r = c
    if d < r:
        r = d
    return r


@hot
def _yaw_limit(scale: float, s0: float, yaw: float, lo: float, hi: float) -> float:
    if yaw > 0.0:
        return min(scale, (hi - s0) / yaw)
    if yaw < 0.0:
        return min(scale, (lo - s0) / yaw)
    return scale


@hot
def _fit(s: float, lo: float, hi: float) -> float:
    return math.sqrt(min(max(s, lo), hi))


@hot
def allocate(u1: float, u2: float, u3: float, u4: float, P: tuple) -> MixerResult:
    """Rotor speeds for the demanded thrust [N] and torques [N m]; ``P`` = Airframe.vector."""
    lo = P[W_MIN] ** 2
    hi = P[W_MAX] ** 2
    b = P[B]
    base = u1 / (4.0 * b)
    kr = u2 / (2.0 * P[L] * b)
    kp = u3 / (2.0 * P[L] * b)
    ky = u4 / (4.0 * P[D])
    # signs of (roll, pitch, yaw) per motor, from the inverse above:
    # roll (0, -1, 0, 1), pitch (-1, 0, 1, 0), yaw (1, -1, 1, -1)
    r0 = 0.0 * kr + -1.0 * kp
    r1 = -1.0 * kr + 0.0 * kp
    r2 = 0.0 * kr + 1.0 * kp
    r3 = 1.0 * kr + 0.0 * kp
    y0, y1, y2, y3 = 1.0 * ky, -1.0 * ky, 1.0 * ky, -1.0 * ky
    f0, f1, f2, f3 = base + r0 + y0, base + r1 + y1, base + r2 + y2, base + r3 + y3
    if lo <= f0 <= hi and lo <= f1 <= hi and lo <= f2 <= hi and lo <= f3 <= hi:
        return MixerResult((math.sqrt(f0), math.sqrt(f1), math.sqrt(f2), math.sqrt(f3)), False, 1.0)

    # 1) roll/pitch around the collective; shift the collective if they do not fit
    span = _max4(r0, r1, r2, r3) - _min4(r0, r1, r2, r3)
    if span > hi - lo:  # not even attitude fits: scale it, centre it
        k = (hi - lo) / span
        r0, r1, r2, r3 = r0 * k, r1 * k, r2 * k, r3 * k
        base = lo - _min4(r0, r1, r2, r3)
    else:
        base = min(max(base, lo - _min4(r0, r1, r2, r3)), hi - _max4(r0, r1, r2, r3))
    # 2) as much yaw as still fits
    scale = _yaw_limit(1.0, base + r0, y0, lo, hi)
    scale = _yaw_limit(scale, base + r1, y1, lo, hi)
    scale = _yaw_limit(scale, base + r2, y2, lo, hi)
    scale = _yaw_limit(scale, base + r3, y3, lo, hi)
    scale = max(0.0, scale)
    w = (_fit(base + r0 + scale * y0, lo, hi), _fit(base + r1 + scale * y1, lo, hi),
         _fit(base + r2 + scale * y2, lo, hi), _fit(base + r3 + scale * y3, lo, hi))
    return MixerResult(w, True, scale)
