"""The campaign report's issue-17 tables (targets verdict, crash analysis) on hand-made rows
with known crashes, and the rotor-loss section of docs/results.md (sil lab rotor-loss --docs)."""

from __future__ import annotations

import math
import re

import numpy as np

from sil_tools import command
from sil_tools.lab import rotorloss
from sil_tools.lab.campaign import analysis, report, spec

TOML = """
[campaign]
name = "synthetic"
runs = 400
seed = 1
world = "moderate"
start = "hover"
t0 = 1.0
mode = "both"
scenarios = ["hover-hold"]
controllers = ["backstepping", "backstepping-paper", "pid", "px4"]

[dispersions]
mass = { range = [0.8, 1.2], sweep = [0.5, 1.6] }
tau_m = { range = [0.0, 0.05], sweep = [0.0, 0.15] }
act_latency = { range = [0, 20], sweep = [0, 60] }
sense_latency = { range = [0, 20], sweep = [0, 40] }
com_offset = { range = [0.0, 0.02], sweep = [0.0, 0.06] }
rotor_fault = { range = [0.0, 0.3], sweep = [0.0, 1.0] }

[success.hover-hold]
max_dev_max = 0.5
recover_s_max = 3.0
"""
C = spec.parse(TOML, "synthetic.toml")
NOMINAL = {"mass": 1.0, "tau_m": 0.0, "act_latency": 0.0, "sense_latency": 0.0, "com_offset": 0.0,
           "rotor_fault": 0.0}


def _row(i, ctl, mode, axis, crashed, success, vals):
    return {"index": i, "draw": i, "mode": mode, "sweep_axis": axis, "scenario": "hover-hold",
            "controller": ctl, **NOMINAL, **vals, "crashed": crashed, "success": success and not crashed,
            "severity": math.inf if crashed else (0.5 if success else 2.0),
            "reason": "crashed" if crashed else ("" if success else "max_dev"), "error": "", "wall_s": 0.3}


def mc_values(j: int) -> dict:
    f = lambda k: ((j * k) % 100) / 99  # noqa: E731 - a spread of 0..1 per axis, decorrelated
    return {"tau_m": 0.05 * j / 99, "act_latency": 20 * f(37), "mass": 0.8 + 0.4 * f(61),
            "com_offset": 0.02 * f(13), "rotor_fault": 0.3 * f(71), "sense_latency": 20 * f(29)}


def rows(robust_crashes=()):
    """100 Monte Carlo draws per controller with known outcomes, and the robust default's sweeps.

    backstepping-paper crashes where tau_m > 0.04 (20 runs); backstepping crashes nowhere (but at
    ``robust_crashes``) and succeeds in 95 %; pid crashes where mass > 1.1; px4 once, and succeeds
    in 74 %. Sweeps of backstepping: unsafe from tau_m 0.09, act_latency never, sense_latency
    never (range ends at 40), com_offset from 0.042, rotor_fault from 0.5."""
    out, i = [], 0
    for j in range(100):
        v = mc_values(j)
        for ctl, crashed, success in (
                ("backstepping", j in robust_crashes, j % 20 != 0),
                ("backstepping-paper", v["tau_m"] > 0.04, j % 10 != 0),
                ("pid", v["mass"] > 1.1, True),
                ("px4", j == 50, j % 4 != 0)):
            out.append(_row(i, ctl, "mc", "", crashed, success, v))
            i += 1
    for axis, hi, ok in (("tau_m", 0.15, lambda x: x < 0.09), ("act_latency", 60, lambda x: True),
                         ("sense_latency", 40, lambda x: True), ("com_offset", 0.06, lambda x: x < 0.0425),
                         ("rotor_fault", 1.0, lambda x: x < 0.5)):
        for x in np.linspace(0.0, hi, 50):
            out.append(_row(i, "backstepping", "sweep", axis, False, ok(x), {axis: float(x)}))
            i += 1
    return out


def verdicts(s):
    return {v["target"]: (v["met"], v["verdict"]) for v in s["targets"]["verdicts"]}


def test_targets_verdict_from_the_rows():
    s = report.summarize(C, rows())
    r = s["targets"]["rates"]
    assert r["backstepping-paper"]["crashes"] == 20 and r["backstepping-paper"]["n"] == 100
    assert math.isclose(r["backstepping"]["rate"], 0.95) and r["backstepping"]["crash_rate"] == 0.0
    lo, hi = r["backstepping-paper"]["crash_ci"]
    assert lo < 0.2 < hi and (lo, hi) == analysis.wilson(20, 100)
    v = verdicts(s)
    assert v["Monte Carlo crashes <= 1 %"] == (True, "met")
    assert v["Monte Carlo success >= 85 %, ahead of pid and px4"] == (True, "met")
    measured = {x["target"]: x["value"] for x in s["targets"]["verdicts"]}
    assert measured["Monte Carlo success >= 85 %, ahead of pid and px4"] == "95.0 %, pid 75.0 %, px4 74.0 %"
    # the per-axis margin table's own text, for the same axis and controller
    assert measured["safe (>= 95 %) alone up to tau_m 0.12 s"].startswith("unsafe at >= 0.09 s")
    assert v["safe (>= 95 %) alone up to tau_m 0.12 s"] == (False, "not met (unsafe from 0.09 s)")
    assert v["safe (>= 95 %) alone up to act_latency 60 ms"] == (True, "met")
    assert v["safe (>= 95 %) alone up to sense_latency 60 ms"] == (None, "not shown (range ends at 40 ms)")
    assert v["safe (>= 95 %) alone up to com_offset 0.04 m"] == (True, "met")
    assert v["safe (>= 95 %) alone up to rotor_fault 0.6"] == (False, "not met (unsafe from 0.5)")
    md = report.markdown(C, s)
    assert "| safe (>= 95 %) alone up to tau_m 0.12 s | not met (unsafe from 0.09 s) | unsafe at >= 0.09 s" in md
    assert "| backstepping-paper | 100 | 20.0 % (20) | " in md
    assert md.index("Issue 17's targets") < md.index("| controller | scenario | runs |")


def test_targets_not_met_when_the_robust_default_crashes_or_falls_behind():
    s = report.summarize(C, rows(robust_crashes=(3, 7)))
    v = verdicts(s)
    assert v["Monte Carlo crashes <= 1 %"] == (False, "not met (2.0 %)")
    # 95 % success less the two crashed runs: 93 %, still ahead; now make pid better than it
    better_pid = [dict(r, success=True) if r["controller"] == "pid" else r for r in rows()]
    better_pid = [dict(r, crashed=False) if r["controller"] == "pid" else r for r in better_pid]
    met, verdict = verdicts(report.summarize(C, better_pid))["Monte Carlo success >= 85 %, ahead of pid and px4"]
    assert (met, verdict) == (False, "not met (95.0 %, behind pid)")


def test_crash_analysis_ranks_the_axes_that_drive_the_crashes():
    s = report.summarize(C, rows())
    cr = s["crash_analysis"]
    assert cr["backstepping"] == {"n": 100, "crashes": 0, "axes": []}
    paper = cr["backstepping-paper"]
    assert paper["crashes"] == 20 and len(paper["axes"]) == 5
    top = paper["axes"][0]
    assert top["axis"] == "tau_m" and top["d"] > 2.0
    crashed = [mc_values(j)["tau_m"] for j in range(100) if mc_values(j)["tau_m"] > 0.04]
    assert math.isclose(top["crashed"], np.mean(crashed)) and top["n_crashed"] == 20
    x = np.array([mc_values(j)["tau_m"] for j in range(100)])
    c = x > 0.04
    sd = math.sqrt((x[c].var() * c.sum() + x[~c].var() * (~c).sum()) / 98)  # pooled, by hand
    assert math.isclose(top["d"], (x[c].mean() - x[~c].mean()) / sd)
    assert all(abs(a["d"]) <= abs(top["d"]) for a in paper["axes"])
    assert cr["pid"]["axes"][0]["axis"] == "mass" and cr["pid"]["axes"][0]["d"] > 2.0
    md = report.markdown(C, s)
    assert "- **backstepping** (after): no crash in 100 Monte Carlo runs." in md
    assert "**backstepping-paper** (before): 20 crashes in 100 Monte Carlo runs." in md
    assert md.index("(before)") < md.index("(after)")
    assert "**px4**: 1 crash in 100 Monte Carlo runs." in md
    assert "| tau_m | " in md and md.index("Which axes drive the crashes") > md.index("Where each controller")


def _landing(rotor=2, detected=2, delay=0.02, tilt=8.0, vz=0.7, dist=2.0):
    return rotorloss.Landing(rotorloss.Draw("hover-hold", rotor, 4.0, (1.0, 0.0, 0.0), 3.0, 0.02),
                             detected, delay, tilt, vz, dist, "")


def test_rotor_loss_section_replaces_itself_and_keeps_the_rest(tmp_path):
    (tmp_path / "results.md").write_text("# Results\n\nhand-written text\n", encoding="utf-8")
    good = [_landing(), _landing(tilt=12.0, dist=3.0)]
    sec = rotorloss.docs_section({"backstepping": good, "pid": [_landing(), _landing(detected=0, delay=math.nan)]},
                                 "sil lab rotor-loss --draws 2", 30.0)
    md = rotorloss.write_docs(tmp_path, sec)
    text = md.read_text(encoding="utf-8")
    assert text.startswith("# Results\n\nhand-written text\n")
    assert "**backstepping**: controlled landing 2/2 = 100.0 % (Wilson 95 % 34.2-100.0 %; hover-hold 2/2). " \
        "Issue 17's target, " \
        "a controlled landing in >= 95 % of the hover draws: met." in text
    assert "**pid**: controlled landing 1/2 = 50.0 % (Wilson 95 % 9.5-90.5 %; hover-hold 1/2). " \
        "Issue 17's target, a controlled landing in >= 95 % of the hover draws: not met (50.0 %)." in text
    assert "- not controlled: draw 1 (hover-hold, rotor 2 lost at 4 s, wind 1.00 m/s, W20 3.00 m/s, " \
        "tau_m 0.020 s): detected rotor 0 after nan s, tilt 8.0 deg, vz 0.70 m/s" in text
    assert "| tilt at touchdown [deg] | 10.000 | 11.800 | 12.000 |" in text
    assert "Command: `sil lab rotor-loss --draws 2`" in text and "wall time 30 s" in text
    rotorloss.write_docs(tmp_path, rotorloss.docs_section({"px4": good}, "again", 1.0))
    again = md.read_text(encoding="utf-8")
    assert again.count(report.ROTOR_BEGIN) == 1 and "**pid**" not in again and "**px4**" in again
    assert again.startswith("# Results\n\nhand-written text\n")
    # sil lab report regenerates results.md and carries both generated sections over
    both = report.replace_section(again, f"{report.MARK_BEGIN}\ncampaign\n{report.MARK_END}")
    kept = report.keep_section(both, "# Regenerated\n")
    assert "campaign" in kept and "**px4**" in kept and kept.startswith("# Regenerated\n")


def test_rotor_loss_docs_from_the_command_line(tmp_path, capsys):
    (tmp_path / "results.md").write_text("# Results\n\nkeep\n", encoding="utf-8")
    assert command.main(["lab", "rotor-loss", "--draws", "2", "--seed", "3", "--docs", str(tmp_path)]) == 0
    text = (tmp_path / "results.md").read_text(encoding="utf-8")
    assert text.startswith("# Results\n\nkeep\n") and text.count(report.ROTOR_BEGIN) == 1
    head = capsys.readouterr().out.splitlines()[0]
    ok = head.split("controlled landing ")[1].split(" ")[0]  # as printed, e.g. 2/2
    assert f"**backstepping**: controlled landing {ok} = " in text
    assert re.search(r"\(Wilson 95 % [0-9.]+-[0-9.]+ %; hover-hold [01]/1, line [01]/1\)\. Issue 17's target", text)
    assert "--draws 2 --seed 3 --controller backstepping --docs" in text and " cores; wall time " in text
    assert (tmp_path / rotorloss.FIGURE).stat().st_size > 1000 and f"]({rotorloss.FIGURE})" in text
    assert command.main(["lab", "rotor-loss", "--false-alarms", "1", "--docs", str(tmp_path)]) == 2


def test_touchdown_is_judged_at_the_contact_not_at_rest():
    """Draw 0 of seed 7: the vehicle rests within a control period and leaves the ground by a
    hair before it ends; judged at z = 0 it read level and still (0.002 deg, 0.001 m/s)."""
    d = rotorloss.Draw("hover-hold", 3, 4.676, (2.496, -1.881, 0.0), 2.311, 0.0437)
    r = rotorloss.fly(d, seed=7)
    assert r.controlled and r.vz > 0.3 and r.tilt > 1.0, r


def test_a_resumed_campaign_says_its_timing_is_the_last_invocations():
    from sil_tools.lab.campaign.report import _flown
    assert _flown({"flown": 10}, 10) == "Flown" and _flown({}, 10) == "Flown"
    assert _flown({"flown": 6}, 10) == "Resumed: the last invocation flew 6 of them"
