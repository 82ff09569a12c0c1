"""Flight-quality metrics, computed from the simulator's truth (pure numpy).

- :func:`tracking`: RMS and max 3D error, per-axis RMS and max, time motors spend saturated;
- :func:`step_response`: rise time (10-90 %), 2 % and 10 % settling time, overshoot of a step;
- :func:`hold`: largest deviation from a held point and the time back inside a band after a gust;
- :func:`mission`: cross-track error to a polyline and when its last corner was reached;
- :func:`min_step_time`: the shortest time the airframe's limits allow for the same step
  (bang-bang point mass with linear drag), the bound the paper's claims are held against.
"""

from __future__ import annotations

import math

import numpy as np

from sil_contract.airframe import Airframe
from sil_tools.lab.inprocess import Flight
from autopilot.guidance.trajectories import HOVER, STEP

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
    """Diverged, tilted beyond 80 deg, or touched the ground after the takeoff (3 s before
    the scenario's start; from the start when the world started the vehicle in the air)."""
    X = f.X
    if not np.all(np.isfinite(X)) or np.any(np.abs(X) > 1e3):
        return True
    airborne = f.t >= (0.0 if f.airborne_start else f.t0 - 3.0)
    return bool(np.any(np.abs(X[:, 6]) > math.radians(80)) or np.any(np.abs(X[:, 8]) > math.radians(80))
                or np.any(X[airborne, 4] < 0.05))


def tracking(f: Flight) -> dict:
    m = f.t >= f.t0
    e = f.pos[m] - f.ref[m]
    n = np.linalg.norm(e, axis=1)
    out = {"rms": float(np.sqrt(np.mean(n * n))), "max": float(n.max()),
           "saturated_s": saturated_time(f, m), "crashed": crashed(f)}
    for i, a in enumerate("xyz"):
        out[f"rms_{a}"] = float(np.sqrt(np.mean(e[:, i] ** 2)))
        out[f"max_{a}"] = float(np.abs(e[:, i]).max())
    return out


def step_response(f: Flight, axis: int) -> dict:
    """Metrics of the response to the 1 m step at t0 along ``axis`` (0 x, 1 y, 2 z).

    ``settling_s``: last entry into the 2 % band; ``settle10_s``: into the 10 % band (the
    one a noisy, windy world can hold: 2 cm is below its noise)."""
    m = f.t >= f.t0
    t = f.t[m] - f.t0
    y = (f.pos[m, axis] - HOVER[axis]) / STEP
    def first(cond):
        idx = np.flatnonzero(cond)
        return float(t[idx[0]]) if len(idx) else math.nan
    t10, t90 = first(y >= 0.1), first(y >= 0.9)
    return {"rise_s": t90 - t10, "settling_s": _settle(t, np.abs(y - 1.0), 0.02),
            "settle10_s": _settle(t, np.abs(y - 1.0), 0.10),
            "overshoot_pct": float(max(0.0, y.max() - 1.0) * 100.0),
            "saturated_s": saturated_time(f, m), "crashed": crashed(f)}


def _settle(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """Time of the last entry into ``err <= band`` (NaN: outside at the end, 0: never left)."""
    outside = np.flatnonzero(err > band)
    if len(outside) and outside[-1] == len(err) - 1:
        return math.nan
    return float(t[outside[-1] + 1]) if len(outside) else 0.0


def hold(f: Flight, band: float = 0.2, gust_end: float | None = None) -> dict:
    """Holding ``HOVER`` from t0: largest 3D deviation, and seconds after ``gust_end`` (sim
    time; t0 without a gust) until the deviation stays inside ``band`` (NaN: never)."""
    m = f.t >= f.t0
    e = np.linalg.norm(f.pos[m] - np.array(HOVER), axis=1)
    t = f.t[m]
    after = t >= (f.t0 if gust_end is None else gust_end)
    rec = _settle(t[after] - t[after][0], e[after], band) if after.any() else math.nan
    return {"max_dev": float(e.max()), "rms": float(np.sqrt(np.mean(e * e))), "recover_s": rec,
            "saturated_s": saturated_time(f, m), "crashed": crashed(f)}


def _to_polyline(p: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance of each point of ``p`` (N, 3) to the polyline ``path`` (K, 3)."""
    best = np.full(len(p), np.inf)
    for a, b in zip(path[:-1], path[1:]):
        d = b - a
        u = np.clip(((p - a) @ d) / float(d @ d), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(p - (a + u[:, None] * d), axis=1))
    return best


def mission(f: Flight, path: tuple, accept: float = 0.35) -> dict:
    """A mission along ``path`` (start, corners...) from t0: ``complete_s`` = seconds until the
    truth has come within ``accept`` of every corner in order (NaN: not completed), cross-track
    error to the polyline until then (or to the end)."""
    m = f.t >= f.t0
    t, p = f.t[m], f.pos[m]
    pts = np.array(path, dtype=float)
    i, done = 0, math.nan
    for c in pts[1:]:
        near = np.flatnonzero(np.linalg.norm(p[i:] - c, axis=1) <= accept)
        if not len(near):
            break
        i += int(near[0])
    else:
        done = float(t[i] - f.t0)
    upto = slice(0, i + 1) if not math.isnan(done) else slice(None)
    x = _to_polyline(p[upto], pts)
    return {"complete_s": done, "xtrack_max": float(x.max()), "xtrack_rms": float(np.sqrt(np.mean(x * x))),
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
