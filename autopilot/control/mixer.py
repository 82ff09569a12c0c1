"""Mixer: (u1, u2, u3, u4) -> rotor speeds, the exact inverse of eq. 17, with saturation.

Inside the motor limits the result is exact (PAPER.md "Mixer"):

    w1^2 = u1/(4b) - u3/(2lb) + u4/(4d)      w2^2 = u1/(4b) - u2/(2lb) - u4/(4d)
    w3^2 = u1/(4b) + u3/(2lb) + u4/(4d)      w4^2 = u1/(4b) + u2/(2lb) - u4/(4d)

Outside them, priority is thrust and roll/pitch first, yaw last (as PX4's mixer): yaw is
scaled down until everything fits; if roll/pitch alone do not fit around the demanded
thrust, the collective is shifted (then roll/pitch scaled) so attitude authority is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sil_contract.airframe import Airframe

# signs of (roll, pitch, yaw) terms per motor, from the inverse above
_ROLL = (0.0, -1.0, 0.0, 1.0)
_PITCH = (-1.0, 0.0, 1.0, 0.0)
_YAW = (1.0, -1.0, 1.0, -1.0)


@dataclass(frozen=True, slots=True)
class MixerResult:
    w: tuple  # rotor speeds w1..w4 [rad/s], each within [w_min, w_max]
    saturated: bool  # the demand did not fit and was reduced
    yaw_scale: float  # fraction of the yaw torque kept (1 = all)


def allocate(u1: float, u2: float, u3: float, u4: float, af: Airframe,
             w_min: float | None = None) -> MixerResult:
    """Rotor speeds for the demanded thrust [N] and torques [N m]."""
    lo = (af.w_min if w_min is None else w_min) ** 2
    hi = af.w_max ** 2
    base = u1 / (4.0 * af.b)
    kr = u2 / (2.0 * af.l * af.b)
    kp = u3 / (2.0 * af.l * af.b)
    ky = u4 / (4.0 * af.d)
    rp = [_ROLL[i] * kr + _PITCH[i] * kp for i in range(4)]
    yaw = [_YAW[i] * ky for i in range(4)]
    full = [base + rp[i] + yaw[i] for i in range(4)]
    if all(lo <= s <= hi for s in full):
        return MixerResult(tuple(math.sqrt(s) for s in full), False, 1.0)

    # 1) roll/pitch around the collective; shift the collective if they do not fit
    span = max(rp) - min(rp)
    if span > hi - lo:  # not even attitude fits: scale it, centre it
        k = (hi - lo) / span
        rp = [r * k for r in rp]
        base = lo - min(rp)
    else:
        base = min(max(base, lo - min(rp)), hi - max(rp))
    # 2) as much yaw as still fits
    yaw_scale = 1.0
    for i in range(4):
        s0 = base + rp[i]
        if yaw[i] > 0.0:
            yaw_scale = min(yaw_scale, (hi - s0) / yaw[i])
        elif yaw[i] < 0.0:
            yaw_scale = min(yaw_scale, (lo - s0) / yaw[i])
    yaw_scale = max(0.0, yaw_scale)
    w = tuple(math.sqrt(min(max(base + rp[i] + yaw_scale * yaw[i], lo), hi)) for i in range(4))
    return MixerResult(w, True, yaw_scale)
