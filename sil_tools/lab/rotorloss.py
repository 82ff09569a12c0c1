"""The rotor-loss scenario: one rotor lost in flight, the landing dispersion over seeded draws.

Each draw starts airborne at HOVER, flies ``hover-hold`` or ``line`` (in-process: the same
World and FlightStack code as the processes, :mod:`sil_tools.lab.inprocess`), and loses one
rotor completely (efficiency 0, as ``MAV_CMD_INJECT_FAILURE`` motor OFF or the campaign's
``rotor_fault`` at 1.0) at a drawn time. Drawn per run (seeded): the rotor, the failure
time, the mean wind (speed up to ``wind_max``, any direction), light-to-moderate
turbulence, the motor time constant and the sensor noise of the ``moderate`` world. Judged
from truth: detection delay (the failure to the autopilot's verdict), then at touchdown
(the last truth sample before it comes within ``CONTACT`` of the ground) the tilt and the
vertical speed, and the distance from where the rotor failed. A landing is *controlled* when the right rotor was found
within ``DETECT_MAX`` and the vehicle touched down with tilt <= ``TILT_MAX`` and vertical
speed <= ``VZ_MAX``.

    sil lab rotor-loss --draws 40 --seed 1
    sil lab rotor-loss --draws 40 --controller all --docs docs   # the section of docs/results.md
    sil lab rotor-loss --false-alarms 100   # robustness.toml's Monte Carlo runs

False alarms: the Monte Carlo runs of ``campaigns/robustness.toml`` (partial rotor faults up
to 0.3, weak rotors, motor lag, latency, noise, gusts, ...; no rotor is lost) are flown and a
run counts as a false alarm when the rotor-loss law engaged: a rotor slower than half the
idle speed while airborne (no controller's mixer goes below idle; the law stops the rotor
it found lost).
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from autopilot.control import registry
from autopilot.flight import FlightStack
from autopilot.guidance.commander import Commander
from autopilot.guidance.scripted import pilot
from autopilot.guidance.trajectories import HOVER, scenario
from sil_contract import airframe as airframe_mod
from sil_contract.bus import wire
from simulator.faults import RotorFault
from simulator.world import World
from simulator.worldconfig import Start, load

DETECT_MAX = 0.3  # s: the detection bound
TILT_MAX = 30.0  # deg: upright at touchdown
VZ_MAX = 1.5  # m/s: vertical speed at touchdown
TARGET = 0.95  # issue 17: controlled landings of the hover draws
FIGURE = "results/rotorloss/rotor_loss.png"  # under the --docs directory
CONTACT = 1e-3  # m: touched down. Not z = 0: a vehicle that still lifts on its two side rotors
# rests on the ground within a control period and leaves it by a hair before the period ends
# (simulator.plant.ground), and would be judged at rest, level and still, a moment later
T0 = 3.0  # s: settling before the scenario proper (airborne start)


@dataclass(frozen=True)
class Draw:
    scenario: str
    rotor: int
    t_fail: float  # s
    wind: tuple  # mean wind NWU [m/s]
    w20: float  # Dryden turbulence intensity [m/s]
    tau_m: float  # s


@dataclass(frozen=True)
class Landing:
    draw: Draw
    detected: int  # rotor the autopilot declared lost (0: none)
    delay: float  # s from the failure to the verdict (nan: none)
    tilt: float  # deg at touchdown (nan: never touched down)
    vz: float  # m/s at touchdown (down positive)
    distance: float  # m, horizontal, from where it failed to where it touched down
    text: str  # the STATUSTEXT it said

    @property
    def controlled(self) -> bool:
        return (self.detected == self.draw.rotor and self.delay <= DETECT_MAX
                and self.tilt <= TILT_MAX and self.vz <= VZ_MAX)


def draws(n: int, seed: int, wind_max: float = 5.0, scenarios=("hover-hold", "line")) -> list[Draw]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        speed, heading = rng.uniform(0.0, wind_max), rng.uniform(0.0, 2.0 * math.pi)
        out.append(Draw(scenarios[i % len(scenarios)], int(rng.integers(1, 5)),
                        round(float(T0 + rng.uniform(1.0, 4.0)), 3),
                        (speed * math.cos(heading), speed * math.sin(heading), 0.0),
                        float(rng.uniform(0.0, 7.7)), float(rng.uniform(0.0, 0.05))))
    return out


def fly(d: Draw, seed: int = 0, controller: str = "backstepping", t_after: float = 8.0) -> Landing:
    """One draw, in-process; judged from truth."""
    af = airframe_mod.load()
    config = replace(load("moderate"), wind_mean=d.wind, w20=d.w20, tau_m=d.tau_m,
                     start=Start(HOVER, (0.0, 0.0, 0.0)), fault=RotorFault(d.rotor, d.t_fail, 1.0))
    world = World(af, config=config, seed=seed)
    sc = scenario(d.scenario, t0=T0)
    cmd = Commander()
    stack = FlightStack(cmd, registry.make(controller, af), script=pilot(sc))
    n = int(round((d.t_fail + t_after) * world.control_rate))
    fail_xy, touch, delay, detected, prev = None, None, math.nan, 0, world.X
    for seq in range(n):
        t = world.t
        Xs, ws, landed = world.sense()
        answer = stack.control(wire.StateSample.decode(wire.encode_state(seq, t, Xs, ws, landed)), 0.0)
        if stack.rotor_failure.lost and not detected:
            detected, delay = stack.rotor_failure.lost, t - d.t_fail
        prev = world.X
        world.advance(answer.w)
        if fail_xy is None and world.t >= d.t_fail:
            fail_xy = (prev[0], prev[2])
        if fail_xy is not None and (world.X[4] < CONTACT or world.landed) and prev[4] > 0.0:
            touch = prev  # the last truth sample above the ground
            break
        if not all(abs(v) < 1e4 for v in world.X):
            break
    text = next((e for e in cmd.events if "failure" in e), "")
    if touch is None:
        return Landing(d, detected, delay, math.nan, math.nan, math.nan, text)
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(touch[6]) * math.cos(touch[8])))))
    return Landing(d, detected, delay, tilt, -touch[5],
                   math.hypot(touch[0] - fail_xy[0], touch[2] - fail_xy[1]), text)


def _pct(a, q):
    a = [v for v in a if math.isfinite(v)]
    return float(np.percentile(a, q)) if a else math.nan


def _measures(results: list[Landing]) -> list[str]:
    """The landing dispersion table (median / 95th percentile / max of each measure)."""
    lines = ["| measure | median | 95th pct | max |", "|---|---|---|---|"]
    for name, vals in (("detection delay [s]", [r.delay for r in results]),
                       ("tilt at touchdown [deg]", [r.tilt for r in results]),
                       ("vertical speed at touchdown [m/s]", [r.vz for r in results]),
                       ("distance from the failure [m]", [r.distance for r in results])):
        lines.append(f"| {name} | {_pct(vals, 50):.3f} | {_pct(vals, 95):.3f} | "
                     f"{max((v for v in vals if math.isfinite(v)), default=math.nan):.3f} |")
    return lines


def _headline(results: list[Landing]) -> str:
    n = len(results)
    ok = sum(r.controlled for r in results)
    return (f"rotor loss, {n} draws (hover-hold and line, wind <= 5 m/s): controlled landing "
            f"{ok}/{n} = {100.0 * ok / n:.1f} %")


def _failure(r: Landing) -> str:
    return (f"not controlled: {r.draw} -> detected {r.detected} after {r.delay:.3f} s, "
            f"tilt {r.tilt:.1f} deg, vz {r.vz:.2f} m/s")


def _draw_text(i: int, r: Landing) -> str:
    d = r.draw
    return (f"draw {i} ({d.scenario}, rotor {d.rotor} lost at {d.t_fail:g} s, wind "
            f"{math.hypot(d.wind[0], d.wind[1]):.2f} m/s, W20 {d.w20:.2f} m/s, tau_m {d.tau_m:.3f} s): "
            f"detected rotor {r.detected} after {r.delay:.3f} s, tilt {r.tilt:.1f} deg, vz {r.vz:.2f} m/s")


def report(results: list[Landing]) -> str:
    return "\n".join([_headline(results), *_measures(results), *(_failure(r) for r in results if not r.controlled)])


def machine() -> str:
    """The CPU model (/proc/cpuinfo) and the core count."""
    model = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), "")
    except OSError:
        pass
    return f"{model or platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def docs_section(by_controller: dict[str, list[Landing]], command: str, wall_s: float,
                 fig: str | None = None) -> str:
    """The rotor-loss section of docs/results.md (between its markers)."""
    from sil_tools.lab.campaign.report import ROTOR_BEGIN, ROTOR_END
    from sil_tools.lab.campaign.stats import wilson
    n = len(next(iter(by_controller.values())))
    lines = [ROTOR_BEGIN, "## Rotor loss: detection and the landing dispersion", "",
             f"{n} seeded draws per controller: hover-hold and line from HOVER, one rotor lost "
             "completely at a drawn time, mean wind up to 5 m/s in any direction, turbulence, motor "
             "lag, the `moderate` world's sensor noise; the named controller flies until the loss, "
             "the rotor-loss law after it. Judged from truth: a landing is *controlled* when the "
             f"right rotor was found within {DETECT_MAX:g} s and the vehicle touched down with tilt "
             f"<= {TILT_MAX:g} deg and vertical speed <= {VZ_MAX:g} m/s. Command: `{command}`; "
             f"machine: {machine()}; wall time "
             + (f"{wall_s / 60:.1f} min" if wall_s >= 120 else f"{wall_s:.0f} s") + " (in-process, one core).", ""]
    for ctl, results in by_controller.items():
        ok = sum(r.controlled for r in results)
        per = []
        for sc in dict.fromkeys(r.draw.scenario for r in results):
            sel = [r for r in results if r.draw.scenario == sc]
            per.append(f"{sc} {sum(r.controlled for r in sel)}/{len(sel)}")
        hover = [r for r in results if r.draw.scenario == "hover-hold"]
        verdict = ""
        if hover:
            rate = sum(r.controlled for r in hover) / len(hover)
            verdict = (f" Issue 17's target, a controlled landing in >= {100 * TARGET:g} % of the hover "
                       "draws: " + ("met." if rate >= TARGET else f"not met ({100 * rate:.1f} %)."))
        lo, hi = wilson(ok, len(results))
        lines += [f"**{ctl}**: controlled landing {ok}/{len(results)} = {100.0 * ok / len(results):.1f} % "
                  f"(Wilson 95 % {100 * lo:.1f}-{100 * hi:.1f} %; {', '.join(per)}).{verdict}", "",
                  *_measures(results), ""]
        bad = [(i, r) for i, r in enumerate(results) if not r.controlled]
        if bad:
            lines += [f"- not controlled: {_draw_text(i, r)}" for i, r in bad] + [""]
    if fig:
        lines += [f"![rotor loss: touchdown, drift, detection]({fig})", ""]
    lines.append(ROTOR_END)
    return "\n".join(lines)


def figure(by_controller: dict[str, list[Landing]], out: Path) -> Path:
    """Touchdown tilt against vertical speed (the bounds dashed), the distance from the failure
    and the detection delay (cumulative), per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sil_tools.lab.figures import COLORS
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(11.5, 3.3))
    for i, (ctl, results) in enumerate(by_controller.items()):
        col = COLORS.get(ctl) or f"C{i + 2}"  # C0, C1: backstepping's and pid's
        for ok, mk in ((True, "o"), (False, "x")):
            sel = [r for r in results if r.controlled == ok and math.isfinite(r.tilt)]
            a.scatter([r.vz for r in sel], [r.tilt for r in sel], marker=mk, s=14, color=col,
                      label=ctl if ok else None)
        for ax, vals in ((b, [r.distance for r in results]), (c, [r.delay for r in results])):
            v = np.sort([x for x in vals if math.isfinite(x)])
            if len(v):
                ax.step(v, np.arange(1, len(v) + 1) / len(results), where="post", color=col, label=ctl)
    a.axhline(TILT_MAX, color="r", lw=0.8, ls="--")
    a.axvline(VZ_MAX, color="r", lw=0.8, ls="--")
    c.axvline(DETECT_MAX, color="r", lw=0.8, ls="--")
    a.set(xlabel="vertical speed at touchdown [m/s]", ylabel="tilt at touchdown [deg]",
          title="touchdown (x: not controlled)")
    b.set(xlabel="distance from the failure [m]", ylabel="fraction of draws", title="drift")
    c.set(xlabel="detection delay [s]", title="detection")
    for ax in (a, b, c):
        ax.grid(alpha=0.3)
    a.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def write_docs(docs: Path, section: str) -> Path:
    """Put ``section`` into DOCS/results.md between the rotor-loss markers (the rest untouched)."""
    from sil_tools.lab.campaign.report import ROTOR_BEGIN, ROTOR_END, replace_section
    docs.mkdir(parents=True, exist_ok=True)
    md = docs / "results.md"
    text = md.read_text(encoding="utf-8") if md.exists() else "# Flight-quality results\n"
    md.write_text(replace_section(text, section, ROTOR_BEGIN, ROTOR_END), encoding="utf-8")
    return md


def false_alarms(runs: int, campaign: str | None = None) -> tuple[int, int, list[str]]:
    """(runs flown, runs where the rotor-loss law engaged, their descriptions) over the first
    ``runs`` Monte Carlo runs of ``campaign`` (default: the shipped robustness campaign)."""
    from importlib import resources

    from sil_tools.lab.campaign import runs as runs_mod
    from sil_tools.lab.campaign import spec

    path = campaign or str(resources.files("sil_tools.lab.campaigns") / "robustness.toml")
    c = spec.load(path)
    flown, alarms, i = 0, [], 0
    while flown < runs and i < c.runs:
        if runs_mod.plan(c, i).mode == "mc":
            try:
                run, f = runs_mod.flight(c, i)
            except Exception:  # noqa: BLE001 - e.g. a plant that cannot hover: not flown
                i += 1
                continue
            flown += 1
            idle = 0.5 * f.w_min
            airborne = f.X[:, 4] > 0.05
            if (f.w[airborne] < idle).any():
                alarms.append(f"run {i} ({run.plan.controller}, {run.plan.scenario})")
        i += 1
    return flown, len(alarms), alarms


def run(args) -> int:
    """Fly the draws (or the false-alarm runs) and print the report."""
    if args.false_alarms and getattr(args, "docs", None):
        print("sil lab rotor-loss: --docs writes the landing dispersion; it does not go with --false-alarms",
              file=sys.stderr)
        return 2
    if args.false_alarms:
        flown, n, which = false_alarms(args.false_alarms)
        print(f"false alarms: {n} of {flown} Monte Carlo runs" + "".join(f"\n  {w}" for w in which))
        return 0
    controllers = registry.NAMES if args.controller == "all" else (args.controller,)
    t0 = time.monotonic()
    by_controller = {}
    for ctl in controllers:
        results = [fly(d, args.seed + i, ctl) for i, d in enumerate(draws(args.draws, args.seed))]
        by_controller[ctl] = results
        print((f"{ctl}: " if len(controllers) > 1 else "") + report(results), flush=True)
    wall = time.monotonic() - t0
    if getattr(args, "docs", None):
        cmd = (f"sil lab rotor-loss --draws {args.draws} --seed {args.seed} --controller {args.controller} "
               f"--docs {args.docs}")
        figure(by_controller, Path(args.docs) / FIGURE)
        md = write_docs(Path(args.docs), docs_section(by_controller, cmd, wall, FIGURE))
        print(f"wrote {md}")
    return 0
