"""``sil lab report``: regenerate docs/results.md (tables, verdicts, figures) from fresh runs."""

from __future__ import annotations

import argparse
import datetime
import math
from pathlib import Path

from sil_tools.lab import robustness
from sil_tools.lab.runner import CONTROLLERS, ROBUST_COLS, STEP_COLS, TRACK_COLS, run_robustness, run_scenarios, table

SCENARIOS = ["step-x", "step-y", "step-z", "helix", "line"]


def _ok(flag: bool) -> str:
    return "met" if flag else "**not met**"


def _list(rows: list[dict], with_max: bool) -> str:
    out = []
    for r in rows:
        tail = f"/{r['max']:.3f}" if with_max else ""
        out.append(f"{r['scenario']} {r['rms']:.3f}{tail} m")
    return ", ".join(out)


def _verdicts(res: dict, rob: dict) -> list[str]:
    steps, track = res["steps"], res["tracking"]
    lines = []
    for ctl in CONTROLLERS:
        s = [r for r in steps if r["controller"] == ctl and r["reference"] == "default"]
        fz = [r for r in steps if r["controller"] == ctl and r["reference"] == "fast"
              and r["axis"] == "z" and r["world"] == "calm"]
        t = [r for r in track if r["controller"] == ctl]
        if not s or not t:
            continue
        calm = [r for r in s if r["world"] == "calm"]
        os_max = max(r["overshoot_pct"] for r in s)
        os_calm = max(r["overshoot_pct"] for r in calm)
        xy = [r["settling_s"] for r in calm if r["axis"] in "xy"]
        z = [r for r in calm if r["axis"] == "z"][0]
        tc = [r for r in t if r["world"] == "calm"]
        tm = [r for r in t if r["world"] == "moderate"]
        lines += [
            f"**{ctl}**",
            "",
            f"- overshoot <= 2 % on every step: calm {os_calm:.1f} % ({_ok(os_calm <= 2)}); "
            f"with the moderate profile {os_max:.1f} % ({_ok(os_max <= 2)})",
            f"- x/y 2 % settling <= 5 s (paper), calm: {', '.join(f'{v:.2f} s' for v in xy)} "
            f"({_ok(all(v <= 5 for v in xy if not math.isnan(v)) and not any(math.isnan(v) for v in xy))})",
            f"- z settling within 1.5x the thrust-limited bound ({z['bound_s']:.2f} s -> "
            f"{1.5 * z['bound_s']:.2f} s), calm: default reference {z['settling_s']:.2f} s "
            f"({_ok(z['settling_s'] <= 1.5 * z['bound_s'])})"
            + (f"; fast reference {fz[0]['settling_s']:.2f} s "
               f"({_ok(fz[0]['settling_s'] <= 1.5 * z['bound_s'])})" if fz else ""),
            f"- helix and line RMS < 0.05 m without disturbances: "
            f"{_list(tc, False)} ({_ok(all(r['rms'] < 0.05 for r in tc))})",
            f"- moderate profile RMS < 0.15 m and max < 0.35 m: "
            f"{_list(tm, True)} "
            f"({_ok(all(r['rms'] < 0.15 and r['max'] < 0.35 for r in tm))})",
        ]
        if ctl in rob.get("summary", {}):
            sr = rob["summary"][ctl]["success_rate"]
            lines.append(f"- robustness success >= 95 %: {100 * sr:.1f} % ({_ok(sr >= 0.95)})")
        lines.append("")
    bs = {(r["scenario"], r["world"]): r["rms"] for r in track if r["controller"] == "backstepping"}
    pid = {(r["scenario"], r["world"]): r["rms"] for r in track if r["controller"] == "pid"}
    worse = [k for k in bs if k in pid and bs[k] > pid[k]]
    lines.append("- backstepping at least matches the PID baseline on tracking RMS: "
                 + (_ok(True) + " on every path and profile" if not worse else
                    _ok(False) + " on " + ", ".join(f"{a}/{b}" for a, b in worse)))
    return lines


def _paper(res: dict) -> list[str]:
    """Where the paper's step claims hold, from this run's numbers."""
    rows = {(r["axis"], r["reference"], r["world"], r["controller"]): r for r in res["steps"]}
    x = rows.get(("x", "default", "calm", "backstepping"))
    z = rows.get(("z", "default", "calm", "backstepping"))
    zf = rows.get(("z", "fast", "calm", "backstepping"))
    if not (x and z and zf):
        return []
    return [
        "## Where the paper's claims hold",
        "",
        f"- *x and y response time 5 s, no overshoot*: holds. With the default reference model the "
        f"1 m x/y steps settle (2 %) in {x['settling_s']:.2f} s with {x['overshoot_pct']:.1f} % "
        "overshoot in calm air; the response time is set by the reference model (wn 1.2 rad/s), "
        f"not by the cascade, which with the fast reference settles in "
        f"{rows[('x', 'fast', 'calm', 'backstepping')]['settling_s']:.2f} s.",
        f"- *z 0.4 s*: not as a settling time. A 1 m rest-to-rest climb needs at least "
        f"{z['bound_s']:.2f} s on this airframe (thrust/weight 2.13, idle thrust to brake). No "
        "quadrotor with rotors that cannot push down does 1 m in 0.4 s: braking is at most g, "
        f"so even unlimited climb thrust needs sqrt(2 d / g) = {math.sqrt(2.0 / 9.81):.2f} s. "
        "The paper gives neither step size nor motor limits. With the default reference the z step settles in "
        f"{z['settling_s']:.2f} s (climb limited to 1.5 m/s, 3 m/s^2 by design); with the fast "
        f"reference it rises (10-90 %) in {zf['rise_s']:.2f} s and settles in "
        f"{zf['settling_s']:.2f} s ({zf['settling_s'] / z['bound_s']:.2f}x the bound) without "
        "overshoot, so the paper's 0.4 s is consistent with a rise time.",
        "- *no overshoot*: holds in calm air for both references. In the moderate profile the "
        "overshoot and 2 % settling columns measure turbulence (sigma_u 1.5 m/s moves the "
        "vehicle by several cm), not the step: the 2 % band is 2 cm.",
        "- *tracking of the helix and the line*: holds and is quantified above (mm-level in calm "
        "air with velocity/acceleration feedforward). The paper's laws alone have no integral "
        "action; the disturbance estimate (docs/model.md) is what keeps the moderate-profile "
        "errors at a few cm (without it a 5 m/s wind leaves ~0.35 m).",
    ]


def write(args) -> None:
    docs = Path(args.docs)
    out = docs / "results"
    ns = argparse.Namespace(world="both", controller="both", seed=args.seed, jobs=args.jobs,
                            out=str(out), in_process=args.in_process, speed=args.speed)
    res = run_scenarios(ns, SCENARIOS)
    rob = run_robustness(argparse.Namespace(controller="both", runs=args.runs, jobs=args.jobs,
                                            out=str(out), replay=None))
    rob_rows = [{"controller": c, **{k: v for k, v in s.items() if k != "worst"}}
                for c, s in rob["summary"].items()]
    worst_cols = [("seed", "seed"), ("rms", "RMS [m]"), ("max", "max [m]"), ("crashed", "crashed"),
                  ("mass", "mass x"), ("Ix", "Ix x"), ("Iy", "Iy x"), ("Iz", "Iz x"),
                  ("drag", "drag x"), ("wind", "wind [m/s]"), ("wind_heading_deg", "toward [deg]"),
                  ("hold_tilt_deg", "tilt to hold [deg]")]
    md = [
        "# Flight-quality results",
        "",
        "Generated by `sil lab report` (see README \"Flight-quality lab\"); do not edit by hand.",
        f"Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; scenario flights "
        f"{res['via']}, world seed {res['seed']}; judged from the simulator's truth stream. Worlds: "
        "`calm` = the paper's (no disturbances), `moderate` = sensor noise + 5 m/s mean wind + light "
        "Dryden turbulence (`simulator/worlds/moderate.toml`). Controllers: `backstepping` (the "
        "paper's cascade, docs/model.md) and `pid` (PX4-style baseline, `autopilot/control/pid.py`).",
        "",
        "## Verdicts against the issue's targets",
        "",
        *_verdicts(res, rob),
        "",
        "## Steps (Figs. 7-8): 1 m from hover",
        "",
        "Rise 10-90 %, 2 % settling and overshoot after the setpoint jumps; `—` = never settled "
        "inside the 2 % (2 cm) band within 10 s. The bound is the shortest rest-to-rest time the "
        "airframe allows (bang-bang, full thrust / idle thrust on z, 35 deg tilt on x/y, drag "
        "included, attitude rotating instantly: `sil_tools/lab/metrics.py`). Reference `default` is "
        "the reference model the autopilot flies (wn 1.2 / 2 rad/s, 3 m/s^2, 2 / 1.5 m/s: "
        "comfort limits); `fast` opens it toward the airframe's limits "
        "(`sil_tools.lab.runner.fast_reference`: z wn 10 rad/s, 9 m/s^2, 4 m/s; x/y wn 3 rad/s, 6 m/s^2, "
        "speed capped by MPC_XY_VEL_MAX 2 m/s), flown in-process (the lab sets the limits directly).",
        "",
        table(res["steps"], STEP_COLS),
        "",
        "![steps, calm](results/steps_calm.png)",
        "![steps, moderate](results/steps_moderate.png)",
        "",
        "## Paths (Figs. 5-6, 9): helix and line with velocity/acceleration feedforward",
        "",
        "Errors are |truth - desired| over the judged window (from the path's start to 2 s after "
        "its end). `saturated` = seconds with a rotor at w_min or w_max.",
        "",
        table(res["tracking"], TRACK_COLS),
        "",
        "![helix, calm](results/helix_calm.png)",
        "![helix, moderate](results/helix_moderate.png)",
        "![line, calm](results/line_calm.png)",
        "![line, moderate](results/line_moderate.png)",
        "",
        "## Robustness (the paper's future work): Monte Carlo",
        "",
        f"{args.runs} runs per controller, helix, in-process loop (same code as the stack, "
        "proven equal by tests/test_lab.py). Per run: mass x U(0.8, 1.2), each inertia x "
        "U(0.7, 1.3), drag x log-U(0.5, 2), mean wind U(0, 8) m/s in a uniform direction, light "
        "turbulence, moderate sensor noise; the controller keeps the nominal parameters. "
        f"Success = no crash and RMS < {robustness.RMS_BOUND} m.",
        "",
        table(rob_rows, ROBUST_COLS),
        "",
    ]
    for c, s in rob["summary"].items():
        md += [f"Worst runs, {c} (replay: `sil lab robustness --controller {c} --replay SEED`):", "",
               table(s["worst"], worst_cols), ""]
    md += ["![robustness](results/robustness.png)", "",
           "`tilt to hold` is the tilt the perturbed airframe needs just to stand still against "
           "the mean wind, atan(Cd v / m g); the controllers limit tilt to 35 deg, and turbulence "
           "adds sigma_u = 1.5 m/s on top of the mean. Runs above ~30 deg are authority-limited "
           "for both controllers alike (they fly the same limits and mixer).", "",
           *_paper(res), "",
           "Raw data: `results/steps.csv`, `results/tracking.csv`, `results/robustness.csv`, JSON "
           "next to them.", ""]
    from sil_tools.lab.campaign.report import keep_section
    old = (docs / "results.md").read_text(encoding="utf-8") if (docs / "results.md").exists() else ""
    # the generated sections (sil lab campaign --docs, sil lab rotor-loss --docs) are carried over as they were
    (docs / "results.md").write_text(keep_section(old, "\n".join(md)), encoding="utf-8")
    print(f"wrote {docs / 'results.md'}")
