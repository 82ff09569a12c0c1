"""Nonlinear decoupling (eqs. 38-41): the x/y loops' (ux, uy) -> desired roll and pitch.

From eq. 17, ``ux s(psi) - uy c(psi) = s(phi)`` and ``ux c(psi) + uy s(psi) = s(theta) c(phi)``.
The asin arguments are clamped to [-1, 1] and both angles to the tilt limit (docs/model.md
"Choices the paper leaves open": saturations).
"""

from __future__ import annotations

import math

from sil_contract.frames import hypot2
from sil_runtime.jit import hot


@hot
def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


@hot
def desired_attitude(ux: float, uy: float, psi: float, max_tilt: float) -> tuple[float, float]:
    """(phi_d, theta_d) [rad] for direction commands (ux, uy) at heading psi.

    The horizontal command is first scaled so that the tilt it implies stays within
    ``max_tilt`` (keeping its direction), then eqs. 40-41 give the two angles.
    """
    s = math.sin(max_tilt)
    mag = hypot2(ux, uy)
    if mag > s:  # |(ux, uy)| = sin(tilt) for the unit thrust direction
        ux, uy = ux * s / mag, uy * s / mag
    spsi, cpsi = math.sin(psi), math.cos(psi)
    phi_d = math.asin(_clamp(ux * spsi - uy * cpsi, -1.0, 1.0))
    theta_d = math.asin(_clamp((ux * cpsi + uy * spsi) / math.cos(phi_d), -1.0, 1.0))
    return _clamp(phi_d, -max_tilt, max_tilt), _clamp(theta_d, -max_tilt, max_tilt)
