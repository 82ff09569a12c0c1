"""Runs the lab's scenarios and studies, writes metrics, figures, tables and the report."""

from __future__ import annotations

import csv
import json
import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from autopilot.control import registry
from sil_contract import airframe as airframe_mod
from sil_tools.lab import metrics, robustness
from sil_tools.lab.inprocess import Flight, fly
from autopilot.guidance.trajectories import scenario
from simulator import worldconfig

WORLDS = ("calm", "moderate")
CONTROLLERS = registry.NAMES
PAPER_STEP = {"x": "5 s, no overshoot", "y": "5 s, no overshoot", "z": "0.4 s, no overshoot"}


def fast_reference():
    """The reference model opened up toward the airframe's limits (default: comfort limits).

    z: wn 10 rad/s, 9 m/s^2 (the airframe gives 11.2 up), 4 m/s; x/y: wn 3 rad/s, 6 m/s^2
    (35 deg tilt gives 6.9), the speed capped by MPC_XY_VEL_MAX (2 m/s) as in every mode.
    Shows how close the cascade itself gets to the min-time bound; the default reference
    (wn 1.2 / 2 rad/s, 3 m/s^2) is what a user's step flies.
    """
    from autopilot.control.cascade import Limits
    return Limits(wn_xy=3.0, a_xy_max=6.0, wn_z=10.0, a_z_max=9.0, v_up_max=4.0, v_down_max=4.0)


class LabFailure(RuntimeError):
    """A flight that could not be flown; reported in one line."""


def _sel(value: str, all_: tuple) -> tuple:
    return all_ if value in ("both", "all") else (value,)


def flights(names: list[str], worlds: tuple, controllers: tuple, seed: int, in_process: bool,
            speed: float, jobs: int) -> dict[tuple, Flight]:
    """Fly every (scenario, world, controller); through the real stack unless ``in_process``."""
    from sil_tools.lab.mavflight import LabError, fly_mavlink
    work = [(n, w, c) for n in names for w in worlds for c in controllers]

    def one(job):
        n, w, c = job
        if in_process:
            return fly(scenario(n), worldconfig.load(w), seed, c)
        try:
            return fly_mavlink(scenario(n), w, seed, c, speed)
        except LabError as e:
            raise LabFailure(f"{n} / {w} / {c}: {e}") from None
    if in_process or jobs <= 1:
        return {j: one(j) for j in work}
    with ThreadPoolExecutor(max_workers=jobs) as ex:
        return dict(zip(work, ex.map(one, work)))


def step_rows(fl: dict[tuple, Flight], via: str, fast: dict[tuple, Flight] | None = None) -> list[dict]:
    af = airframe_mod.load()
    rows = []
    for label, flights_, how in (("default", fl, via), ("fast", fast or {}, "in-process")):
        for (n, w, c), f in flights_.items():
            if not n.startswith("step-"):
                continue
            axis = "xyz".index(n[-1])
            r = metrics.step_response(f, axis)
            rows.append({"axis": n[-1], "world": w, "controller": c, "reference": label, **r,
                         "bound_s": metrics.min_step_time(af, axis), "paper": PAPER_STEP[n[-1]],
                         "via": how})
    return sorted(rows, key=lambda r: (r["axis"], r["reference"], r["world"], r["controller"]))


def tracking_rows(fl: dict[tuple, Flight]) -> list[dict]:
    return [{"scenario": n, "world": w, "controller": c, **metrics.tracking(f)}
            for (n, w, c), f in fl.items() if not n.startswith("step-")]


def _fmt(v, nd=3) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "—" if math.isnan(v) else f"{v:.{nd}f}"
    return str(v)


def table(rows: list[dict], cols: list[tuple[str, str]]) -> str:
    """A Markdown table (also readable in a terminal)."""
    head = "| " + " | ".join(h for _, h in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    body = ["| " + " | ".join(_fmt(r[k]) for k, _ in cols) + " |" for r in rows]
    return "\n".join([head, sep, *body])


STEP_COLS = [("axis", "axis"), ("reference", "reference"), ("world", "world"), ("controller", "controller"),
             ("rise_s", "rise 10-90 % [s]"),
             ("settling_s", "settling 2 % [s]"), ("overshoot_pct", "overshoot [%]"),
             ("saturated_s", "saturated [s]"), ("bound_s", "min-time bound [s]"), ("paper", "paper claims"), ("via", "flown")]
TRACK_COLS = [("scenario", "scenario"), ("world", "world"), ("controller", "controller"), ("rms", "RMS 3D [m]"),
              ("max", "max 3D [m]"), ("rms_x", "RMS x"), ("rms_y", "RMS y"), ("rms_z", "RMS z"),
              ("max_x", "max x"), ("max_y", "max y"), ("max_z", "max z"), ("saturated_s", "saturated [s]"),
              ("crashed", "crashed")]


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def figures(fl: dict[tuple, Flight], out: Path) -> list[Path]:
    from sil_tools.lab import figures as figs
    made = []
    names = sorted({k[0] for k in fl})
    worlds = sorted({k[1] for k in fl})
    for w in worlds:
        steps = {}
        for (n, ww, c), f in fl.items():
            if ww == w and n.startswith("step-"):
                steps.setdefault(c, {})["xyz".index(n[-1])] = f
        if steps:
            made.append(figs.step_figure(steps, f"1 m steps from hover, {w} world", out / f"steps_{w}.png"))
        for n in names:
            if n.startswith("step-"):
                continue
            per = {c: f for (nn, ww, c), f in fl.items() if nn == n and ww == w}
            if per:
                made.append(figs.path_figure(per, f"{n}, {w} world: desired vs real", out / f"{n}_{w}.png"))
    return made


def recordings(fl: dict[tuple, Flight], out: Path, via: str) -> list[Path]:
    """Every flight as a Rerun recording, ``<scenario>_<world>_<controller>.rrd``."""
    from sil_tools.view.record import write_flight
    return [write_flight(out / f"{n}_{w}_{c}.rrd", f.t, f.X, f.w, f.ref,
                         f"**sil lab {n}** · {w} world · {c} · flown {via}")
            for (n, w, c), f in sorted(fl.items())]


def run_scenarios(args, names: list[str]) -> dict:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    fl = flights(names, _sel(args.world, WORLDS), _sel(args.controller, CONTROLLERS), args.seed,
                 args.in_process, args.speed, args.jobs)
    via = "in-process" if args.in_process else f"stack + MAVLink, speed {args.speed:g}"
    fast = {}
    steps = [n for n in names if n.startswith("step-")]
    if steps:  # the same steps with the reference model opened up (in-process: a Limits change)
        lim = fast_reference()
        fast = {(n, w, c): fly(scenario(n), worldconfig.load(w), args.seed, c, limits=lim)
                for n in steps for w in _sel(args.world, WORLDS) for c in _sel(args.controller, CONTROLLERS)}
    result = {"steps": step_rows(fl, via, fast), "tracking": tracking_rows(fl), "via": via,
              "seed": args.seed}
    if result["steps"]:
        print(table(result["steps"], STEP_COLS))
        _write_csv(out / "steps.csv", result["steps"])
    if result["tracking"]:
        print(table(result["tracking"], TRACK_COLS))
        _write_csv(out / "tracking.csv", result["tracking"])
    result["figures"] = [str(p) for p in figures(fl, out)]
    if getattr(args, "rrd", False):
        result["recordings"] = [str(p) for p in recordings(fl, out, via)]
    (out / f"{'-'.join(sorted({n.split('-')[0] for n in names}))}.json").write_text(
        json.dumps(result, indent=1), encoding="utf-8")
    print(f"({len(fl)} flights, {result['via']}, {time.monotonic() - t0:.0f} s wall; metrics and "
          f"figures in {out}/)")
    return result


def run_robustness(args) -> dict:
    from sil_tools.lab import figures as figs
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ctls = _sel(args.controller, CONTROLLERS)
    if args.replay is not None:
        per = {}
        for c in ctls:
            p, f = robustness.replay(args.replay, c)
            m = metrics.tracking(f)
            print(f"seed {args.replay} {c}: rms {m['rms']:.3f} m, max {m['max']:.3f} m, crashed {m['crashed']}; "
                  + ", ".join(f"{k} {v:.3g}" for k, v in p.items() if k != "seed"))
            per[c] = f
        figs.path_figure(per, f"robustness run, seed {args.replay}", out / f"robustness_seed{args.replay}.png")
        return {}
    t0 = time.monotonic()
    results, summaries = {}, {}
    for c in ctls:
        results[c] = robustness.run(args.runs, c, args.jobs)
        summaries[c] = robustness.summary(results[c])
    rows = [{"controller": c, **{k: v for k, v in s.items() if k != "worst"}} for c, s in summaries.items()]
    print(table(rows, ROBUST_COLS))
    for c, s in summaries.items():
        print(f"worst {c}: " + "; ".join(f"seed {w['seed']} rms {w['rms']:.3f}" for w in s["worst"]))
    _write_csv(out / "robustness.csv", [r for c in ctls for r in results[c]])
    figs.robustness_figure(results, robustness.RMS_BOUND, out / "robustness.png")
    doc = {"bound_m": robustness.RMS_BOUND, "summary": summaries}
    (out / "robustness.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
    print(f"({args.runs} runs per controller, {args.jobs} jobs, {time.monotonic() - t0:.0f} s wall; "
          f"in {out}/; replay one with: sil lab robustness --replay SEED)")
    return doc


ROBUST_COLS = [("controller", "controller"), ("runs", "runs"), ("success_rate", "success rate"),
               ("crashes", "crashes"), ("rms_p50", "RMS p50 [m]"), ("rms_p90", "RMS p90"),
               ("rms_p95", "RMS p95"), ("rms_p99", "RMS p99"), ("max_p50", "max p50 [m]"),
               ("max_p95", "max p95")]
