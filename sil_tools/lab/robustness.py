"""Robustness (the paper's future work): Monte Carlo over the airframe and the air.

Each run draws, from its own seed, a plant that differs from the controller's nominal model
(mass x U(0.8, 1.2), each inertia x U(0.7, 1.3), every drag coefficient x a log-uniform
factor in [0.5, 2]) and a world: mean wind 0-8 m/s (uniform speed, uniform horizontal
direction) with light Dryden turbulence and the moderate sensor noise. The controller keeps
the nominal parameters. Every run flies the helix in-process (same simulator and autopilot
code as the stack, :mod:`sil_tools.lab.inprocess`). A run succeeds when it does not crash and its
RMS 3D tracking error stays below ``RMS_BOUND``. ``replay(seed)`` flies one run again.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from sil_contract import airframe as airframe_mod
from sil_tools.lab import metrics
from sil_tools.lab.inprocess import Flight, fly
from autopilot.guidance.trajectories import scenario
from simulator import worldconfig

RMS_BOUND = 0.15  # success bound on the helix RMS error [m] (the moderate target)
SCENARIO = "helix"


def draw(seed: int) -> dict:
    """The perturbation of run ``seed`` (factors and wind), reproducible from the seed alone."""
    rng = np.random.default_rng([seed, 0x5EED])
    speed = float(rng.uniform(0.0, 8.0))
    heading = float(rng.uniform(0.0, 2.0 * math.pi))
    return {"seed": seed, "mass": float(rng.uniform(0.8, 1.2)),
            "Ix": float(rng.uniform(0.7, 1.3)), "Iy": float(rng.uniform(0.7, 1.3)),
            "Iz": float(rng.uniform(0.7, 1.3)), "drag": float(np.exp(rng.uniform(math.log(0.5), math.log(2.0)))),
            "wind": speed, "wind_heading_deg": math.degrees(heading)}


def perturbed(p: dict):
    nominal = airframe_mod.load()
    k = p["drag"]
    plant = dataclasses.replace(nominal, name="perturbed", m=nominal.m * p["mass"],
                                Ix=nominal.Ix * p["Ix"], Iy=nominal.Iy * p["Iy"], Iz=nominal.Iz * p["Iz"],
                                Cdx=nominal.Cdx * k, Cdy=nominal.Cdy * k, Cdz=nominal.Cdz * k).validate()
    h = math.radians(p["wind_heading_deg"])
    wind_nwu = (p["wind"] * math.cos(h), p["wind"] * math.sin(h), 0.0)
    cfg = dataclasses.replace(worldconfig.load("moderate"), name=f"mc-{p['seed']}",
                              wind_mean=wind_nwu)
    return nominal, plant, cfg


def replay(seed: int, controller: str = "backstepping") -> tuple[dict, Flight]:
    p = draw(seed)
    nominal, plant, cfg = perturbed(p)
    return p, fly(scenario(SCENARIO), cfg, seed, controller, plant=plant, nominal=nominal)


def hold_tilt_deg(p: dict) -> float:
    """Tilt the perturbed plant needs just to hold still against the mean wind [deg]."""
    _, plant, _ = perturbed(p)
    return math.degrees(math.atan(plant.Cdx * p["wind"] / (plant.m * plant.g)))


def _one(job: tuple[int, str]) -> dict:
    seed, controller = job
    p, f = replay(seed, controller)
    m = metrics.tracking(f)
    ok = (not m["crashed"]) and m["rms"] < RMS_BOUND
    return {**p, "hold_tilt_deg": hold_tilt_deg(p), "controller": controller, **m,
            "success": bool(ok)}


def run(n: int, controller: str = "backstepping", jobs: int = 2, first_seed: int = 1) -> list[dict]:
    work = [(s, controller) for s in range(first_seed, first_seed + n)]
    if jobs <= 1:
        return [_one(w) for w in work]
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        return list(ex.map(_one, work, chunksize=4))


def summary(results: list[dict]) -> dict:
    rms = np.array([r["rms"] for r in results])
    mx = np.array([r["max"] for r in results])
    worst = sorted(results, key=lambda r: (not r["crashed"], -r["rms"]))[:5]
    return {"runs": len(results), "success_rate": float(np.mean([r["success"] for r in results])),
            "crashes": int(sum(r["crashed"] for r in results)),
            "rms_p50": float(np.percentile(rms, 50)), "rms_p90": float(np.percentile(rms, 90)),
            "rms_p95": float(np.percentile(rms, 95)), "rms_p99": float(np.percentile(rms, 99)),
            "max_p50": float(np.percentile(mx, 50)), "max_p95": float(np.percentile(mx, 95)),
            "worst": [{k: r[k] for k in ("seed", "rms", "max", "crashed", "mass", "Ix", "Iy", "Iz",
                                         "drag", "wind", "wind_heading_deg", "hold_tilt_deg")}
                      for r in worst]}
