"""One campaign run from its index alone: plan, build, fly, judge (pure; both engines and replay).

Run i flies draw j = i // len(controllers) with controller i % len(controllers), so every
controller flies the same draws (paired). The mode decides what a draw varies:
``monte-carlo`` draws every axis on, ``sweep`` one axis (the others nominal: the curves where
success drops), ``both`` alternates (even draws Monte Carlo, odd draws sweep). Scenarios cycle
over the draws of each kind; sweep axes cycle over the axes that apply to the scenario.
Raising ``--runs`` extends the same campaign: index i means the same flight for any N.

Every flight goes through :func:`fly_world`, the one call site of the in-process loop, with the
campaign's estimator. On the EKF path the vehicle waits on the ground until its estimator lets
it arm, and the scenario's clock starts there (``Flight.epoch``, world sim time): the world's
own timed events (a gust, a rotor failing, a GPS glitch) are written in world time, so a run
with one of those axes is first flown up to that moment (the same world with the events moved
out of reach: nothing differs before them) and then built with its events placed after it.
"""

from __future__ import annotations

import copy
import math
import os
import socket
import time
import zlib
from dataclasses import dataclass

import numpy as np

from autopilot.guidance.trajectories import scenario as make_scenario
from sil_contract import airframe as airframe_mod
from sil_contract.runconfig import CONTROL_PERIOD_S
from sil_tools.lab import metrics
from sil_tools.lab.campaign import axes as axes_mod
from sil_tools.lab.campaign import estimates
from sil_tools.lab.campaign.spec import CRITERIA, Campaign, kind
from sil_tools.lab.inprocess import Flight, fly
from simulator import worldconfig

METRICS = ("rms", "max", "overshoot_pct", "settle10_s", "max_dev", "recover_s", "complete_s",
           "xtrack_max", "saturated_s")
INT_COLS = ("index", "draw", "attempt")
BOOL_COLS = ("crashed", "success")
STR_COLS = ("mode", "sweep_axis", "scenario", "controller", "reason", "error", "worker")
VOLATILE = ("attempt", "wall_s", "worker")  # differ between two flights of the same run


@dataclass(frozen=True)
class Plan:
    index: int
    draw: int
    controller: str
    scenario: str
    mode: str  # "mc" or "sweep"
    axis: str  # the swept axis ("" for Monte Carlo)


def plan(c: Campaign, i: int) -> Plan:
    nc, ns = len(c.controllers), len(c.scenarios)
    j = i // nc
    if c.mode == "monte-carlo":
        sweep, s = False, j
    elif c.mode == "sweep":
        sweep, s = True, j
    else:
        sweep, s = j % 2 == 1, j // 2
    sc = c.scenarios[s % ns]
    axis = ""
    if sweep:
        cand = [d.axis for d in c.dispersions if d.applies(sc)]
        if cand:
            axis = cand[(s // ns) % len(cand)]
    return Plan(i, j, c.controllers[i % nc], sc, "sweep" if sweep else "mc", axis)


def world_seed(seed: int, draw: int) -> int:
    """Seed of the world's noise and turbulence streams for a draw."""
    return int(np.random.SeedSequence([seed, draw, zlib.crc32(b"world")]).generate_state(1)[0])


def values(c: Campaign, p: Plan) -> dict:
    """axis -> (value, aux) as this run applies them (nominal where the axis is not drawn)."""
    out = {}
    for d in c.dispersions:
        ax = axes_mod.AXES[d.axis]
        if d.applies(p.scenario) and (p.mode == "mc" or d.axis == p.axis):
            out[d.axis] = axes_mod.sample(ax, c.seed, p.draw, *d.bounds_for(p.mode), d.dist)
        else:
            out[d.axis] = (ax.nominal, ax.nominal_aux())
    return out


@dataclass
class Run:
    plan: Plan
    values: dict
    world: dict  # world TOML mapping
    airframe: dict  # the plant's airframe mapping
    seed: int
    t0: float
    t_end: float
    epoch: float | None = 0.0  # world sim time at which the scenario's clock reads 0 [s]; None:
    #                            not measured (the EKF path without a timed event: nothing depends on it)

    def scenario(self):
        return make_scenario(self.plan.scenario, self.t0)


FAR = 1e5  # world time [s] the timed events are moved to while the EKF's alignment is measured


def applied(c: Campaign, p: Plan) -> list:
    """The dispersions this run draws (Monte Carlo: every one that applies; sweep: its axis)."""
    return [d for d in c.dispersions if d.applies(p.scenario) and (p.mode == "mc" or d.axis == p.axis)]


def build(c: Campaign, i: int, epoch: float | None = None) -> Run:
    """Run ``i``'s world and airframe; ``epoch``: the world time the scenario's clock starts at
    (None: :func:`alignment`'s)."""
    p = plan(c, i)
    if epoch is None:
        epoch = alignment(c, i)
    world, _ = worldconfig.load_mapping(c.world)
    world = copy.deepcopy(world)
    world.setdefault("world", {})["name"] = f"{c.name}-{i}"
    data, label = airframe_mod.read_toml(c.airframe, "sil_contract.airframes", airframe_mod.DEFAULT_AIRFRAME,
                                         "airframe", airframe_mod.AirframeError)
    af = dict(data.get("airframe", data))
    af["name"] = f"{af.get('name', label)}-{c.name}-{i}"
    if c.start == "hover":
        world["initial"] = {"pos_ned": list(axes_mod.HOVER_NED), "attitude_deg": [0.0, 0.0, 0.0]}
    sc = make_scenario(p.scenario, c.t0)
    t_end = sc.t_end if c.max_duration is None else min(sc.t_end, c.t0 + c.max_duration)
    ctx = axes_mod.Context(world, af, c.t0, t_end - c.t0, epoch=epoch or 0.0)
    vals = values(c, p)
    for d in applied(c, p):
        v, aux = vals[d.axis]
        axes_mod.AXES[d.axis].apply(v, aux, ctx)
    axes_mod.finish(ctx)
    return Run(p, vals, world, af, world_seed(c.seed, p.draw), c.t0, t_end, epoch)


def fly_world(c: Campaign, run: Run, t_end: float | None = None, observe=None) -> Flight:
    """Fly ``run`` in-process with the campaign's estimator (the one call site of the loop);
    ``observe(t, stack)`` after each step of the scenario (EKF path only)."""
    cfg = worldconfig.from_mapping(run.world, run.world["world"]["name"])
    plant = airframe_mod.from_mapping(run.airframe, run.airframe["name"])
    kw = {} if c.estimator == "truth" else {"estimator": c.estimator}  # FlightStack's choice (issue 20)
    if observe is not None:
        kw["observe"] = observe
    f = fly(run.scenario(), cfg, run.seed, run.plan.controller, plant=plant,
            nominal=airframe_mod.load(c.airframe), t_end=run.t_end if t_end is None else t_end, **kw)
    if run.epoch is not None and run.epoch < FAR and abs(f.epoch - run.epoch) > 1e-9:
        raise RuntimeError(f"the scenario started at {f.epoch:.3f} s of sim time, not at {run.epoch:.3f} s "
                           "where this run's timed events were placed")
    return f


def alignment(c: Campaign, i: int) -> float | None:
    """World time the scenario's clock starts at in run ``i``: 0 on the truth path; on the EKF
    path, when its estimator let the vehicle arm, measured by flying up to it; None when no
    timed axis is drawn (nothing depends on it)."""
    p = plan(c, i)
    if c.estimator == "truth":
        return 0.0
    if not any(axes_mod.AXES[d.axis].timed for d in applied(c, p)):
        return None
    far = build(c, i, FAR)
    try:
        airframe_mod.from_mapping(far.airframe, far.airframe["name"])
    except airframe_mod.AirframeError:
        return None  # a plant that cannot fly (too heavy to hover): fly_run's row says so
    epoch = fly_world(c, far, t_end=CONTROL_PERIOD_S).epoch  # one period of the scenario
    if not epoch > 0.0:  # no estimator aligns in no time: the loop did not say when it started
        raise RuntimeError("the in-process loop did not report when the scenario's clock started "
                           "(Flight.epoch): the timed events cannot be placed")
    return epoch


def columns(c: Campaign) -> list[str]:
    names = [d.axis for d in c.dispersions]
    aux = [a for d in c.dispersions for a in axes_mod.AXES[d.axis].aux]
    est = estimates.METRICS if c.estimator != "truth" else ()
    return ["index", "draw", "mode", "sweep_axis", "scenario", "controller", *names, *aux, *METRICS, *est,
            "crashed", "severity", "success", "reason", "error", "attempt", "wall_s", "worker"]


def judge(c: Campaign, scenario: str, f: Flight, run: Run, cfg) -> dict:
    """Metrics of one flight, success against the campaign's criteria, and the severity
    (largest metric / limit: > 1 fails; inf for a crash or a metric that never came)."""
    k = kind(scenario)
    sc = run.scenario()
    prm = c.params.get(scenario, {})
    if k == "path":
        m = metrics.tracking(f)
    elif k == "step":
        m = metrics.step_response(f, "xyz".index(scenario[-1]))
    elif k == "hover-hold":
        g = cfg.gust
        m = metrics.hold(f, prm.get("recover_band", 0.2), None if g is None else g.start + g.duration - f.epoch)
    else:
        m = metrics.mission(f, sc.path, prm.get("accept", 0.35))
    out = {name: float(m.get(name, math.nan)) for name in METRICS}
    crashed = bool(m["crashed"])
    severity, reason = (math.inf, "crashed") if crashed else (0.0, "")
    for crit, limit in c.success[scenario].items():
        metric = CRITERIA[k][crit][0]
        v = out[metric]
        r = v / limit if math.isfinite(v) else math.inf
        if r > severity:
            severity = r
        if not crashed and not reason and not (v <= limit):
            reason = f"{metric} {v:.3g} > {limit:g}" if math.isfinite(v) else f"{metric} never reached"
    return {**out, "crashed": crashed, "severity": float(severity), "success": not crashed and not reason,
            "reason": reason}


def fly_run(c: Campaign, i: int, attempt: int = 1) -> dict:
    """Fly run ``i`` in-process and return its row (never raises: errors go in the row)."""
    t_start = time.perf_counter()
    row = {"index": i, "attempt": attempt, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        run = build(c, i)
        p = run.plan
        row.update(draw=p.draw, mode=p.mode, sweep_axis=p.axis, scenario=p.scenario, controller=p.controller)
        for d in c.dispersions:
            v, aux = run.values[d.axis]
            row[d.axis] = v
            row.update(zip(axes_mod.AXES[d.axis].aux, aux))
        cfg = worldconfig.from_mapping(run.world, run.world["world"]["name"])
        try:
            airframe_mod.from_mapping(run.airframe, run.airframe["name"])
        except airframe_mod.AirframeError as e:  # e.g. too heavy to hover: a failure, not an error
            row.update({m: math.nan for m in METRICS}, crashed=True, severity=math.inf, success=False,
                       reason=f"plant: {e}", error="")
            return row
        if c.estimator == "truth":
            f = fly_world(c, run)
        else:  # the estimate against truth too (issue 20's estimator targets)
            log = estimates.Log()
            f = fly_world(c, run, observe=log)
            row.update(estimates.errors(f.t, f.X, run.t0, log, estimates.glitch_window(run.world, f.epoch)))
        row.update(judge(c, p.scenario, f, run, cfg), error="")
    except Exception as e:  # a bug or a bad combination: this run's row says so, the campaign goes on
        row.setdefault("success", False)
        row["error"] = f"{type(e).__name__}: {e}".replace("\n", " ")[:300]
    finally:
        row["wall_s"] = time.perf_counter() - t_start
    return row


def flight(c: Campaign, i: int) -> tuple[Run, Flight]:
    """Fly run ``i`` and return the run and the whole flight (replay, figures)."""
    run = build(c, i)
    return run, fly_world(c, run)


def encode(row: dict, cols: list[str]) -> dict:
    """A row as the CSV stores it: floats as repr (exact), bools 1/0, missing empty."""
    out = {}
    for k in cols:
        v = row.get(k, "")
        if isinstance(v, bool):
            out[k] = "1" if v else "0"
        elif isinstance(v, float):
            out[k] = repr(v)
        else:
            out[k] = str(v)
    return out


def decode(text: dict) -> dict:
    """A CSV row back to values (the inverse of :func:`encode`)."""
    out = {}
    for k, v in text.items():
        if k in STR_COLS:
            out[k] = v
        elif v == "":
            out[k] = None
        elif k in INT_COLS:
            out[k] = int(v)
        elif k in BOOL_COLS:
            out[k] = v == "1"
        else:
            out[k] = float(v)
    return out
