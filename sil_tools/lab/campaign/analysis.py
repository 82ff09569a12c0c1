"""Issue 17's verdicts on a campaign and its crash analysis, computed from the rows.

:func:`targets`: per controller the Monte Carlo crash and success rates (Wilson 95 %), and for
the robust default a verdict per target (crashes, success ahead of the baselines, the
single-axis margins of the per-axis margin table). :func:`crashes`: which dispersion axes
drive the crashes, per controller over the Monte Carlo draws: the mean of each axis in the
crashed runs against the other runs, ranked by the standardised difference
(mean crashed - mean others) / pooled standard deviation (Cohen's d: the two groups'
squared deviations from their own means over n - 2).
"""

from __future__ import annotations

import math

import numpy as np

from sil_tools.lab.campaign.stats import wilson

ROBUST = "backstepping"  # the robust default
PAPER = "backstepping-paper"  # the paper's laws pure: "before"
BASELINES = ("pid", "px4")
CRASH_MAX = 0.01
SUCCESS_MIN = 0.85
MARGIN_TARGETS = (("tau_m", 0.12), ("act_latency", 60.0), ("sense_latency", 60.0),
                  ("com_offset", 0.04), ("rotor_fault", 0.6))
TOP = 5


def rates(groups: list[dict], controllers) -> dict:
    """controller -> n, crash and success rates with Wilson 95 % intervals (scenario "all")."""
    out = {}
    for g in groups:
        if g["scenario"] != "all" or g["controller"] not in controllers:
            continue
        n, k, cr = g["n"], g["ok"], g["crashes"]
        out[g["controller"]] = {"n": n, "crashes": cr, "ok": k,
                                "crash_rate": cr / n if n else math.nan, "crash_ci": wilson(cr, n),
                                "rate": k / n if n else math.nan, "ci": wilson(k, n)}
    return out


def _pct(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{100 * v:.1f} %"


def margin_verdict(m: dict, ctl: str, target: float) -> tuple[bool | None, str]:
    """(met?, why) for "safe (>= 95 %) alone up to ``target``" from one axis' margin entry."""
    mm = m["controllers"].get(ctl)
    unit = m["unit"]
    if mm is None or not mm["n"]:
        return None, "not shown (no runs)"
    high = mm["high"]
    if high is not None and high < target:
        return False, f"not met (unsafe from {high:g} {unit})".replace(" )", ")")
    if high is None and m["range"][1] < target:
        return None, f"not shown (range ends at {m['range'][1]:g} {unit})".replace(" )", ")")
    return True, "met"


def targets(controllers, groups: list[dict], margins: dict) -> dict:
    """The rates of every controller and, when the robust default flew, its verdicts."""
    r = rates(groups, controllers)
    out = {"rates": r, "verdicts": []}
    if ROBUST not in r or not r[ROBUST]["n"]:
        return out
    me = r[ROBUST]
    v = out["verdicts"]
    met = me["crash_rate"] <= CRASH_MAX
    value = _pct(me["crash_rate"])
    v.append({"target": f"Monte Carlo crashes <= {100 * CRASH_MAX:g} %", "met": met,
              "verdict": "met" if met else f"not met ({value})", "value": value})
    ahead = [b for b in BASELINES if b in r and r[b]["n"]]
    behind = [b for b in ahead if not me["rate"] > r[b]["rate"]]
    ok = me["rate"] >= SUCCESS_MIN and not behind
    value = _pct(me["rate"]) + "".join(f", {b} {_pct(r[b]['rate'])}" for b in ahead)
    target = f"Monte Carlo success >= {100 * SUCCESS_MIN:g} %, ahead of " + (" and ".join(ahead) or "the baselines")
    why = _pct(me["rate"]) + "".join(f", behind {b}" for b in behind)
    v.append({"target": target, "met": ok, "value": value, "verdict": "met" if ok else f"not met ({why})"})
    for axis, t in MARGIN_TARGETS:
        m = margins.get(axis)
        name = f"safe (>= 95 %) alone up to {axis} {t:g} " + (m["unit"] if m else "")
        if m is None:
            v.append({"target": name.strip(), "met": None, "verdict": "not shown (axis off)", "value": "—"})
            continue
        met, why = margin_verdict(m, ROBUST, t)
        mm = m["controllers"].get(ROBUST)
        measured = (margin_text({**mm, "two_sided": m["two_sided"]}, m["unit"]) + f" (n {mm['n']})"
                    if mm and mm["n"] else "—")
        if m["source"] != "sweep":
            measured += "; Monte Carlo bins, not alone"
        v.append({"target": name.strip(), "met": met, "verdict": why, "value": measured, "source": m["source"]})
    return out


def crashes(controllers, axes_on, rows: list[dict], top: int = TOP) -> dict:
    """controller -> {n, crashes, axes: the ``top`` axes by |standardised difference|}."""
    mc = [r for r in rows if r.get("mode") == "mc" and not r.get("error")]
    out = {}
    for ctl in controllers:
        sel = [r for r in mc if r["controller"] == ctl]
        crashed = np.array([bool(r["crashed"]) for r in sel], bool)
        entry = {"n": len(sel), "crashes": int(crashed.sum()), "axes": []}
        if 0 < crashed.sum() < len(sel):
            for axis in axes_on:
                have = np.array([r.get(axis) is not None and math.isfinite(r[axis]) for r in sel], bool)
                x = np.array([r[axis] if h else math.nan for r, h in zip(sel, have)], float)
                a, b = x[have & crashed], x[have & ~crashed]
                if len(a) == 0 or len(b) == 0:
                    continue
                dof = len(a) + len(b) - 2
                sd = math.sqrt((((a - a.mean()) ** 2).sum() + ((b - b.mean()) ** 2).sum()) / dof) if dof > 0 else 0.0
                if not sd > 0.0:
                    continue
                entry["axes"].append({"axis": axis, "crashed": float(a.mean()), "others": float(b.mean()),
                                      "n_crashed": int(len(a)), "n_others": int(len(b)),
                                      "d": float((a.mean() - b.mean()) / sd)})
            entry["axes"].sort(key=lambda e: (-abs(e["d"]), e["axis"]))
            entry["axes"] = entry["axes"][:top]
        out[ctl] = entry
    return out


def markdown_targets(t: dict) -> list[str]:
    lines = ["Issue 17's targets, Monte Carlo draws (every axis on at once), Wilson 95 % intervals:", "",
             "| controller | runs | crashes | 95 % CI | success | 95 % CI |", "|---|---|---|---|---|---|"]
    for ctl, r in t["rates"].items():
        lines.append(f"| {ctl} | {r['n']} | {_pct(r['crash_rate'])} ({r['crashes']}) | "
                     f"{100 * r['crash_ci'][0]:.1f}-{100 * r['crash_ci'][1]:.1f} % | {_pct(r['rate'])} | "
                     f"{100 * r['ci'][0]:.1f}-{100 * r['ci'][1]:.1f} % |")
    if t["verdicts"]:
        lines += ["", f"Verdict for the robust default ({ROBUST}); margins from the per-axis margin table below:", "",
                  "| target | verdict | measured |", "|---|---|---|"]
        for v in t["verdicts"]:
            lines.append(f"| {v['target']} | {v['verdict']} | {v['value']} |")
    return lines


def _crashes(k: int) -> str:
    return f"{k} crash" + ("" if k == 1 else "es")


def markdown_crashes(cr: dict, units: dict) -> list[str]:
    lines = ["Which axes drive the crashes (Monte Carlo draws): the mean of each dispersion axis in "
             "the crashed runs against the other runs, ranked by the standardised difference "
             "d = (mean crashed - mean others) / pooled standard deviation, top "
             f"{TOP}. Before: {PAPER} (the paper's laws pure); after: {ROBUST} (the robust default)."]
    order = [c for c in (PAPER, ROBUST) if c in cr] + [c for c in cr if c not in (PAPER, ROBUST)]
    for ctl in order:
        e = cr[ctl]
        tag = {PAPER: " (before)", ROBUST: " (after)"}.get(ctl, "")
        lines.append("")
        if not e["crashes"]:
            lines.append(f"- **{ctl}**{tag}: no crash in {e['n']} Monte Carlo runs.")
            continue
        if not e["axes"]:
            lines.append(f"- **{ctl}**{tag}: {_crashes(e['crashes'])} in {e['n']} runs, no axis to compare.")
            continue
        lines += [f"**{ctl}**{tag}: {_crashes(e['crashes'])} in {e['n']} Monte Carlo runs.", "",
                  "| axis | mean, crashed | mean, others | d |", "|---|---|---|---|"]
        for a in e["axes"]:
            u = f" {units[a['axis']]}" if units.get(a["axis"]) else ""
            lines.append(f"| {a['axis']} | {a['crashed']:.4g}{u} | {a['others']:.4g}{u} | {a['d']:+.2f} |")
    return lines


def margin_text(m: dict, unit: str) -> str:
    """One controller's margin along an axis, as the tables print it."""
    def side(v, c, op):
        if v is None:
            return None
        return f"{op} {v:g} {unit}".strip() + (f" (CI {c:g})" if c is not None and c != v else "")
    parts = []
    if m.get("two_sided"):
        lo = side(m["low"], m["low_cautious"], "<=")
        parts.append(f"unsafe at {lo}" if lo else "low side safe")
    hi = side(m["high"], m["high_cautious"], ">=")
    if hi:
        parts.append(f"unsafe at {hi}")
    else:
        parts.append("safe over the range" + (f" (CI lower bound < 95 % from {m['high_cautious']:g})"
                                              if m.get("high_cautious") is not None else ""))
    return "; ".join(parts)
