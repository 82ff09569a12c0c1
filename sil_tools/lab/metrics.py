"""Flight-quality metrics, computed from the simulator's truth (pure numpy).

- :func:`tracking`: RMS and max 3D error, per-axis RMS and max, time motors spend saturated;
- :func:`step_response`: rise time (10-90 %), 2 % settling time, overshoot of a step;
- :func:`min_step_time`: the shortest time the airframe's limits allow for the same step
  (bang-bang point mass with linear drag), the bound the paper's claims are held against.
"""

from __future__ import annotations

import math

import numpy as np

from sil_contract.airframe import Airframe
from sil_tools.lab.inprocess import Flight
from autopilot.guidance.trajectories import HOVER, STEP, T0

SAT_TOL = 0.5  # a rotor within this of w_min or w_max counts as saturated [rad/s]


def saturated_time(f: Flight, mask: np.ndarray) -> float:
    """Sim seconds in ``mask`` during which any rotor sat at a speed limit [s]."""
    if len(f.t) < 2:
        return 0.0
    dt = float(np.median(np.diff(f.t)))
    w = f.w[mask]
    sat = np.any((w >= f.w_max - SAT_TOL) | (w <= f.w_min + SAT_TOL), axis=1)
    return float(sat.sum() * dt)


def crashed(f: Flight) -> bool:
    """Diverged, tilted beyond 80 deg, or touched the ground after the takeoff."""
    X = f.X
    if not np.all(np.isfinite(X)) or np.any(np.abs(X) > 1e3):
        return True
    airborne = f.t >= T0 - 3.0
    return bool(np.any(np.abs(X[:, 6]) > math.radians(80)) or np.any(np.abs(X[:, 8]) > math.radians(80))
                or np.any(X[airborne, 4] < 0.05))


def tracking(f: Flight) -> dict:
    m = f.t >= T0
    e = f.pos[m] - f.ref[m]
    n = np.linalg.norm(e, axis=1)
    out = {"rms": float(np.sqrt(np.mean(n * n))), "max": float(n.max()),
           "saturated_s": saturated_time(f, m), "crashed": crashed(f)}
    for i, a in enumerate("xyz"):
        out[f"rms_{a}"] = float(np.sqrt(np.mean(e[:, i] ** 2)))
        out[f"max_{a}"] = float(np.abs(e[:, i]).max())
    return out


def step_response(f: Flight, axis: int) -> dict:
    """Metrics of the response to the 1 m step at T0 along ``axis`` (0 x, 1 y, 2 z)."""
    m = f.t >= T0
    t = f.t[m] - T0
    y = (f.pos[m, axis] - HOVER[axis]) / STEP
    def first(cond):
        idx = np.flatnonzero(cond)
        return float(t[idx[0]]) if len(idx) else math.nan
    t10, t90 = first(y >= 0.1), first(y >= 0.9)
    outside = np.flatnonzero(np.abs(y - 1.0) > 0.02)
    settle = math.nan if len(outside) and outside[-1] == len(y) - 1 else \
        (float(t[outside[-1] + 1]) if len(outside) else 0.0)
    return {"rise_s": t90 - t10, "settling_s": settle,
            "overshoot_pct": float(max(0.0, y.max() - 1.0) * 100.0),
            "saturated_s": saturated_time(f, m), "crashed": crashed(f)}


def _bang_bang(d: float, a1: float, a2: float, k: float) -> float:
    """Time to move ``d`` from rest to rest: accelerate at a1, brake at a2, drag k = Cd/m."""
    def travel(t1: float) -> tuple[float, float]:
        if k == 0.0:
            v1 = a1 * t1
            x1 = 0.5 * a1 * t1 * t1
            ts = v1 / a2
            return x1 + v1 * ts - 0.5 * a2 * ts * ts, t1 + ts
        e = math.exp(-k * t1)
        v1 = a1 / k * (1.0 - e)
        x1 = a1 / k * (t1 - (1.0 - e) / k)
        c = a2 / k
        ts = math.log((v1 + c) / c) / k
        x2 = (v1 + c) * (1.0 - math.exp(-k * ts)) / k - c * ts
        return x1 + x2, t1 + ts
    lo, hi = 0.0, 10.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if travel(mid)[0] < d:
            lo = mid
        else:
            hi = mid
    return travel(hi)[1]


def min_step_time(af: Airframe, axis: int, d: float = STEP, max_tilt: float = math.radians(35.0)) -> float:
    """Lower bound on the time of a ``d`` [m] rest-to-rest move along ``axis`` [s].

    z (up): full thrust (all rotors at w_max) up, idle thrust (w_min) to brake, against
    gravity and drag. x/y: the tilt limit bounds the horizontal acceleration to
    g tan(max_tilt) at level flight, both ways (attitude assumed to rotate instantly, so the
    real bound is a little longer).
    """
    if axis == 2:
        a_up = af.thrust_max / af.m - af.g
        a_brake = af.g - af.thrust_min / af.m
        return _bang_bang(d, a_up, a_brake, af.Cdz / af.m)
    a = af.g * math.tan(max_tilt)
    cd = af.Cdx if axis == 0 else af.Cdy
    return _bang_bang(d, a, a, cd / af.m)
