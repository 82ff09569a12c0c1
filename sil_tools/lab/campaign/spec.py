"""A campaign file (TOML): runs, seed, scenarios, controllers, dispersions, success criteria.

    [campaign]
    name = "robustness"
    runs = 10000              # flights; run i flies draw i // len(controllers) with controller
    seed = 20261219           #   i % len(controllers): every controller flies the same draws
    world = "moderate"        # base world (shipped name or file) the dispersions perturb
    airframe = "os4"          # the plant's base airframe; the controller keeps it as its model
    start = "hover"           # "ground" (take off, t0 8 s) | "hover" (airborne at HOVER, t0 3 s)
    t0 = 3.0                  # optional: when the scenario proper starts [s]
    mode = "both"             # monte-carlo (every axis at once) | sweep (one axis per draw,
                              #   the others nominal: where success drops) | both (alternating)
    scenarios = ["helix", "line", "step-x", "step-z", "hover-hold", "square"]
    controllers = ["backstepping", "pid"]
    max_duration = 4.0        # optional: cap each scenario's judged time [s] (smoke tests)
    estimator = "truth"       # what the autopilot flies on: "truth" (the state sample: the paper's
                              #   reproduction path) | "ekf" (its EKF on the sensor models); the
                              #   sensor axes need "ekf", the [noise] axes "truth"
    beside = "ekf-targets"    # optional, truth only: the EKF campaign this one is the truth-fed twin
                              #   of; --docs writes its own section beside that one's

    [dispersions]             # axis = { range = [lo, hi], sweep = [lo, hi], dist = "...", on = true,
                              #          only = [scenarios] }; sweep: the range of sweep draws
    mass = { range = [0.8, 1.2] }
    act_latency = {}          # the axis' default range

    [success.helix]           # per scenario ("step" covers step-x/y/z); "no crash" always applies
    rms_max = 0.15

Every problem is a :class:`CampaignError` with one line naming the file and the key.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from autopilot.control.registry import NAMES as CONTROLLERS
from autopilot.guidance.trajectories import SCENARIOS
from sil_contract import airframe as airframe_mod
from simulator import worldconfig
from sil_tools.lab.campaign.axes import AXES

MODES = ("monte-carlo", "sweep", "both")
ESTIMATORS = ("truth", "ekf")  # the run option --estimator's choices
STARTS = {"ground": 8.0, "hover": 3.0}  # start -> default t0 [s]
SHIPPED = "sil_tools.lab.campaigns"

# per scenario kind: criterion -> (metric, default limit); a run fails when metric > limit
CRITERIA = {
    "path": {"rms_max": ("rms", 0.15), "max_max": ("max", 0.5)},
    "step": {"overshoot_pct_max": ("overshoot_pct", 25.0), "settle10_s_max": ("settle10_s", 6.0)},
    "hover-hold": {"max_dev_max": ("max_dev", 0.5), "recover_s_max": ("recover_s", 3.0)},
    "square": {"complete_s_max": ("complete_s", 20.0), "xtrack_max_max": ("xtrack_max", 0.5)},
}
PARAMS = {"hover-hold": {"recover_band": 0.2}, "square": {"accept": 0.35}}  # metric settings [m]


def kind(scenario: str) -> str:
    if scenario.startswith("step-"):
        return "step"
    return "path" if scenario in ("helix", "line") else scenario


class CampaignError(ValueError):
    """A campaign file or option that cannot be used (one line)."""


@dataclass(frozen=True)
class Dispersion:
    axis: str
    lo: float
    hi: float
    dist: str
    on: bool = True
    only: tuple = ()  # scenarios it applies to; () = all
    sweep_lo: float | None = None  # range of the sweep draws (default: the range)
    sweep_hi: float | None = None

    def bounds_for(self, mode: str) -> tuple[float, float]:
        if mode == "sweep" and self.sweep_lo is not None:
            return self.sweep_lo, self.sweep_hi
        return self.lo, self.hi

    def applies(self, scenario: str) -> bool:
        return self.on and (not self.only or scenario in self.only)


@dataclass(frozen=True)
class Campaign:
    name: str
    runs: int
    seed: int
    world: str
    airframe: str
    start: str
    t0: float
    mode: str
    scenarios: tuple
    controllers: tuple
    dispersions: tuple  # of Dispersion, in the file's order
    success: dict  # scenario -> {criterion: limit} (filled with defaults)
    params: dict  # scenario -> {param: value}
    max_duration: float | None = None
    estimator: str = "truth"  # what the autopilot flies on (the run option --estimator)
    source: str = ""  # the file's text
    label: str = "campaign"
    sha: str = field(default="")
    beside: str = ""  # a truth-fed twin: the EKF campaign whose docs section it stands beside

    def dispersion(self, axis: str) -> Dispersion | None:
        for d in self.dispersions:
            if d.axis == axis:
                return d
        return None


def _err(label: str, text: str) -> CampaignError:
    return CampaignError(f"campaign {label}: {text}")


def _int(label, where, v, lo=None):
    if isinstance(v, bool) or not isinstance(v, int) or (lo is not None and v < lo):
        raise _err(label, f"{where} must be a whole number{f' >= {lo}' if lo is not None else ''}, got {v!r}")
    return v


def _num(label, where, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(label, f"{where} must be a finite number, got {v!r}")
    return float(v)


def _names(label, where, v, known, noun) -> tuple:
    if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
        raise _err(label, f"{where} must be a non-empty list of names, got {v!r}")
    for x in v:
        if x not in known:
            raise _err(label, f"unknown {noun} {x!r} in {where} (known: {', '.join(known)})")
    if len(set(v)) != len(v):
        raise _err(label, f"{where} names one twice: {v!r}")
    return tuple(v)


def _dispersion(label: str, name: str, v, scenarios: tuple, start: str, estimator: str) -> Dispersion:
    if name not in AXES:
        raise _err(label, f"unknown dispersion {name!r} (known: {', '.join(AXES)}; see "
                          "sil lab campaign --list-axes)")
    ax = AXES[name]
    if v is True:
        v = {}
    if not isinstance(v, dict):
        raise _err(label, f"dispersions.{name} must be a table like {{ range = [lo, hi] }}, got {v!r}")
    bad = sorted(set(v) - {"range", "sweep", "dist", "on", "only"})
    if bad:
        raise _err(label, f"unknown key(s) in dispersions.{name}: {', '.join(bad)} (range, sweep, dist, on, only)")
    dist = v.get("dist", ax.dists[0])
    if dist not in ax.dists:
        raise _err(label, f"dispersions.{name}.dist {dist!r} is not allowed (one of {', '.join(ax.dists)})")

    def get_range(key, default):
        rng = v.get(key, default)
        if (not isinstance(rng, list) or len(rng) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                           for x in rng)):
            raise _err(label, f"dispersions.{name}.{key} must be [low, high], got {rng!r}")
        lo, hi = float(rng[0]), float(rng[1])
        if lo > hi:
            raise _err(label, f"dispersions.{name}.{key} [{rng[0]}, {rng[1]}] is reversed (low must be <= high)")
        if lo < ax.bounds[0] or hi > ax.bounds[1]:
            raise _err(label, f"dispersions.{name}.{key} [{rng[0]}, {rng[1]}] is outside "
                              f"{ax.bounds[0]:g}..{ax.bounds[1]:g} {ax.unit}".rstrip())
        if dist == "loguniform" and lo <= 0:
            raise _err(label, f"dispersions.{name}.{key}: a loguniform range must be > 0, got [{rng[0]}, {rng[1]}]")
        if dist == "integer" and math.ceil(lo) > math.floor(hi):
            raise _err(label, f"dispersions.{name}.{key} [{rng[0]}, {rng[1]}] holds no whole {ax.unit}")
        return lo, hi

    lo, hi = get_range("range", list(ax.default))
    slo, shi = get_range("sweep", v["sweep"]) if "sweep" in v else (None, None)
    on = v.get("on", True)
    if not isinstance(on, bool):
        raise _err(label, f"dispersions.{name}.on must be true or false, got {on!r}")
    only = v.get("only", [])
    if only:
        only = _names(label, f"dispersions.{name}.only", only, scenarios, "scenario")
    if ax.airborne and on and start != "hover":
        raise _err(label, f"dispersions.{name} needs campaign.start = \"hover\" (an initial error on "
                          "the ground is levelled by the ground)")
    if ax.estimator and on and estimator != ax.estimator:
        what = ("the sensor models, which only an estimator reads" if ax.estimator == "ekf"
                else "the state sample, which the EKF does not read")
        raise _err(label, f"dispersions.{name} acts on {what}: it needs campaign.estimator = "
                          f"\"{ax.estimator}\" (this campaign's is \"{estimator}\")")
    return Dispersion(name, lo, hi, dist, on, tuple(only), slo, shi)


def parse(text: str, label: str = "campaign") -> Campaign:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise _err(label, f"not valid TOML: {e}") from None
    bad = sorted(set(data) - {"campaign", "dispersions", "success"})
    if bad:
        raise _err(label, f"unknown section(s) {', '.join(bad)} (campaign, dispersions, success)")
    c = data.get("campaign")
    if not isinstance(c, dict):
        raise _err(label, "missing [campaign] table")
    keys = {"name", "runs", "seed", "world", "airframe", "start", "t0", "mode", "scenarios",
            "controllers", "max_duration", "estimator", "beside"}
    bad = sorted(set(c) - keys)
    if bad:
        raise _err(label, f"unknown key(s) in [campaign]: {', '.join(bad)} ({', '.join(sorted(keys))})")
    for k in ("runs", "seed", "scenarios", "controllers"):
        if k not in c:
            raise _err(label, f"campaign.{k} is missing")
    runs = _int(label, "campaign.runs", c["runs"], 1)
    seed = _int(label, "campaign.seed", c["seed"], 0)
    name = c.get("name", label)
    if not isinstance(name, str) or not name:
        raise _err(label, f"campaign.name must be a text, got {name!r}")
    start = c.get("start", "ground")
    if start not in STARTS:
        raise _err(label, f"campaign.start must be one of {', '.join(STARTS)}, got {start!r}")
    t0 = _num(label, "campaign.t0", c.get("t0", STARTS[start]))
    if not 1.0 <= t0 <= 60.0 or (start == "ground" and t0 < 6.0):
        raise _err(label, f"campaign.t0 must be 1..60 s (>= 6 s for a ground start: the takeoff), got {t0:g}")
    mode = c.get("mode", "monte-carlo")
    if mode not in MODES:
        raise _err(label, f"campaign.mode must be one of {', '.join(MODES)}, got {mode!r}")
    scenarios = _names(label, "campaign.scenarios", c["scenarios"], SCENARIOS, "scenario")
    controllers = _names(label, "campaign.controllers", c["controllers"], CONTROLLERS, "controller")
    estimator = c.get("estimator", "truth")
    if estimator not in ESTIMATORS:
        raise _err(label, f"campaign.estimator must be one of {', '.join(ESTIMATORS)}, got {estimator!r}")
    if estimator == "ekf" and start != "ground":
        raise _err(label, "campaign.estimator = \"ekf\" needs campaign.start = \"ground\" (the EKF aligns "
                          "on the ground before the vehicle may arm)")
    beside = c.get("beside", "")
    if not isinstance(beside, str):
        raise _err(label, f"campaign.beside must be a campaign's name, got {beside!r}")
    if beside and estimator != "truth":
        raise _err(label, "campaign.beside names the EKF campaign a truth-fed one stands beside in "
                          f"docs/results.md: it needs campaign.estimator = \"truth\" (this one's is \"{estimator}\")")
    maxd = c.get("max_duration")
    if maxd is not None:
        maxd = _num(label, "campaign.max_duration", maxd)
        if maxd <= 0:
            raise _err(label, f"campaign.max_duration must be > 0 s, got {maxd:g}")
    world = c.get("world", "moderate")
    af = c.get("airframe", "os4")
    for what, v in (("world", world), ("airframe", af)):
        if not isinstance(v, str):
            raise _err(label, f"campaign.{what} must be a name or a file, got {v!r}")
    try:
        worldconfig.load(world)
        airframe_mod.load(af)
    except (worldconfig.WorldError, airframe_mod.AirframeError) as e:
        raise _err(label, str(e)) from None
    disp = data.get("dispersions", {})
    if not isinstance(disp, dict):
        raise _err(label, "[dispersions] must be a table")
    dispersions = tuple(_dispersion(label, k, v, scenarios, start, estimator) for k, v in disp.items())
    success, params = {}, {}
    given = data.get("success", {})
    if not isinstance(given, dict):
        raise _err(label, "[success] must be a table")
    kinds = {kind(s) for s in scenarios}
    for key, crit in given.items():
        names = [key] if key in scenarios else [s for s in scenarios if kind(s) == key] if key == "step" else []
        if not names:
            raise _err(label, f"success.{key}: no such scenario in campaign.scenarios "
                              f"({', '.join(scenarios)}{', step' if 'step' in kinds else ''})")
        if not isinstance(crit, dict):
            raise _err(label, f"success.{key} must be a table, got {crit!r}")
        allowed = {**CRITERIA[kind(names[0])], **PARAMS.get(kind(names[0]), {})}
        bad = sorted(set(crit) - set(allowed))
        if bad:
            raise _err(label, f"unknown key(s) in success.{key}: {', '.join(bad)} ({', '.join(allowed)})")
        for k, v in crit.items():
            v = _num(label, f"success.{key}.{k}", v)
            if v <= 0:
                raise _err(label, f"success.{key}.{k} must be > 0, got {v:g}")
            for s in names:
                (success if k in CRITERIA[kind(s)] else params).setdefault(s, {})[k] = v
    for s in scenarios:
        success[s] = {**{k: lim for k, (_, lim) in CRITERIA[kind(s)].items()}, **success.get(s, {})}
        params[s] = {**PARAMS.get(kind(s), {}), **params.get(s, {})}
    return Campaign(name, runs, seed, world, af, start, t0, mode, scenarios, controllers, dispersions,
                    success, params, maxd, estimator, text, label, hashlib.sha256(text.encode()).hexdigest(),
                    beside)


def shipped() -> list[str]:
    return sorted(r.name[:-5] for r in resources.files(SHIPPED).iterdir() if r.name.endswith(".toml"))


def load(path: str | Path) -> Campaign:
    """A campaign file, a run directory holding one (campaign.toml), or a shipped name."""
    p = Path(path)
    if p.is_dir() and (p / "campaign.toml").is_file():
        p = p / "campaign.toml"
    if not p.exists() and "/" not in str(path) and not str(path).endswith(".toml"):
        res = resources.files(SHIPPED) / f"{path}.toml"
        if not res.is_file():
            raise CampaignError(f"no campaign file {str(path)!r} and no shipped campaign of that "
                                f"name ({', '.join(shipped())})")
        return parse(res.read_text(encoding="utf-8"), str(path))
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise CampaignError(f"cannot read campaign file {str(path)!r}: {e.strerror}") from None
    return parse(text, p.name if p.name != "campaign.toml" else str(p))
