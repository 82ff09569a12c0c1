"""Robustness campaigns (issue 13): campaign files, dispersion axes, the new scenarios, the
local engine (a killed worker costs only its run), resume after an interruption, replay by
index. Ray: tests/test_campaign_ray.py. Runs are the shipped 20-run smoke campaign (short
hover-hold and z-step flights, ~0.3 s each)."""

from __future__ import annotations

import csv
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from autopilot.guidance.trajectories import HOVER, scenario
from sil_tools.lab import metrics
from sil_tools.lab.campaign import axes, engines, runs, spec
from sil_tools.lab.campaign.spec import CampaignError
from sil_tools.lab.campaign.stats import margin, wilson
from sil_tools.lab.campaign.store import Store
from sil_tools.lab.inprocess import fly
from simulator import worldconfig
from simulator.worldconfig import Start
from tests import ROOT

SMOKE = spec.load("smoke")
COLS = runs.columns(SMOKE)


def stable(row: dict) -> dict:
    """A row as stored, without what differs between two flights of one run (time, pid)."""
    enc = runs.encode(row, COLS) if not all(isinstance(v, str) for v in row.values()) else row
    return {k: v for k, v in enc.items() if k not in runs.VOLATILE}


@pytest.fixture(scope="module")
def reference():
    """The smoke campaign flown locally on 2 processes: index -> stored row."""
    got = {}
    engines.run_local(SMOKE, list(range(SMOKE.runs)), 2, lambda r: got.__setitem__(r["index"], r))
    assert sorted(got) == list(range(20)) and not any(r["error"] for r in got.values())
    return {i: stable(r) for i, r in got.items()}


# --- campaign files -------------------------------------------------------------------------

GOOD = (ROOT / "campaigns" / "smoke.toml").read_text()


@pytest.mark.parametrize("edit, message", [
    (("mass = {", "mas = {"), "unknown dispersion 'mas'"),
    (("range = [0.8, 1.2]", "range = [1.2, 0.8]"), "dispersions.mass.range [1.2, 0.8] is reversed"),
    (("act_latency = { range = [0, 20] }", "act_latency = { range = [0, 200] }"), "outside 0..100 ms"),
    (("runs = 20", "runs = -5"), "campaign.runs must be a whole number >= 1, got -5"),
    (('"step-z"]', '"step-q"]'), "unknown scenario 'step-q'"),
    (('"pid"]', '"lqr"]'), "unknown controller 'lqr'"),
    (('start = "hover"', 'start = "ground"'), "t0 must be"),
    (("[success.step]", "[success.helix]"), "success.helix: no such scenario"),
    (("max_dev_max", "max_devmax"), "unknown key(s) in success.hover-hold"),
    (("rotor_loss = { range", "rotor_loss = { dist = \"loguniform\", range"), "dist 'loguniform' is not allowed"),
    (("[dispersions]", "[dispersions]\ninit_tilt = {}\n[x]"), "unknown section"),
    (("seed = 7", "seed = 7 7"), "not valid TOML"),
])
def test_bad_campaign_files_are_one_clear_error(edit, message):
    text = GOOD.replace(*edit)
    assert text != GOOD
    with pytest.raises(CampaignError) as e:
        spec.parse(text, "bad.toml")
    assert message in str(e.value) and "\n" not in str(e.value)
    assert str(e.value).startswith("campaign bad.toml: ")


def test_initial_errors_need_an_airborne_start():
    text = GOOD.replace('start = "hover"\nt0 = 1.0', 'start = "ground"').replace("[dispersions]", "[dispersions]\ninit_tilt = {}")
    with pytest.raises(CampaignError, match='needs campaign.start = "hover"'):
        spec.parse(text, "x")


def test_bad_campaign_on_the_command_line_is_one_line_exit_2(tmp_path):
    (tmp_path / "bad.toml").write_text(GOOD.replace("mass = {", "mas = {"))
    cases = [["campaign", str(tmp_path / "bad.toml")], ["campaign", "smoke", "--runs", "-5"],
             ["campaign", "no-such-campaign"], ["replay", "smoke", "--run", "x"]]
    procs = [subprocess.Popen([sys.executable, "-m", "sil_tools", "lab", *c], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in cases]
    errs = []
    for c, p in zip(cases, procs):
        _, err = p.communicate(timeout=60)
        assert p.returncode == 2, (c, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (c, err)
        errs.append(err)
    assert "unknown dispersion 'mas'" in errs[0] and "no shipped campaign" in errs[2]


def test_shipped_campaigns_parse_and_are_found_by_name_and_path():
    assert {"smoke", "robustness"} <= set(spec.shipped())
    for name in spec.shipped():
        c = spec.load(name)
        assert c.sha == spec.load(ROOT / "campaigns" / f"{name}.toml").sha
    rob = spec.load("robustness")
    assert rob.mode == "both" and len(rob.dispersions) >= 15


# --- dispersion axes ------------------------------------------------------------------------

def test_axis_keys_are_distinct():
    assert len({a.key for a in axes.AXES.values()}) == len(axes.AXES)


@pytest.mark.parametrize("name", sorted(axes.AXES))
def test_sampled_values_stay_in_range_and_reproduce(name):
    ax = axes.AXES[name]
    lo, hi = ax.default
    dist = ax.dists[0]
    vals = [axes.sample(ax, 11, d, lo, hi, dist) for d in range(1000)]
    v = np.array([x[0] for x in vals])
    assert v.min() >= lo and v.max() <= hi
    assert v.max() - v.min() > 0.5 * (hi - lo)  # it really spreads over the range
    assert vals[17] == axes.sample(ax, 11, 17, lo, hi, dist)
    assert vals[17] != axes.sample(ax, 12, 17, lo, hi, dist)  # another campaign seed


def test_samples_reproduce_in_a_fresh_process():
    code = ("from sil_tools.lab.campaign import axes\n"
            "print(repr([axes.sample(axes.AXES[n], 5, 123, *axes.AXES[n].default, axes.AXES[n].dists[0])"
            " for n in sorted(axes.AXES)]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONHASHSEED": "12345"}).stdout
    here = [axes.sample(axes.AXES[n], 5, 123, *axes.AXES[n].default, axes.AXES[n].dists[0])
            for n in sorted(axes.AXES)]
    assert out.strip() == repr(here)


def test_switching_one_axis_leaves_the_others_values_unchanged():
    a = spec.parse(GOOD, "a")
    b = spec.parse(GOOD.replace("mass = { range = [0.8, 1.2] }\n", ""), "b")
    c = spec.parse(GOOD.replace("mass = { range = [0.8, 1.2] }", "mass = { range = [0.8, 1.2], on = false }"), "c")
    for i in range(0, 20, 2):  # Monte Carlo draws (mode both: even draws)
        pa, pb = runs.plan(a, i), runs.plan(b, i)
        if pa.mode != "mc":
            continue
        va, vb, vc = runs.values(a, pa), runs.values(b, pb), runs.values(c, runs.plan(c, i))
        assert va["mass"][0] != 1.0 and vc["mass"] == (1.0, ())
        for k in vb:
            assert va[k] == vb[k] == vc[k], k


def test_plan_pairs_controllers_and_alternates_monte_carlo_and_sweeps():
    p = [runs.plan(SMOKE, i) for i in range(8)]
    assert [x.controller for x in p[:4]] == ["backstepping", "pid"] * 2
    assert p[0].draw == p[1].draw == 0 and p[2].draw == 1
    assert [x.mode for x in p[::2]] == ["mc", "sweep", "mc", "sweep"]
    assert p[2].axis in {d.axis for d in SMOKE.dispersions}
    sweep = runs.values(SMOKE, p[2])  # a sweep draw: one axis off nominal
    assert sum(v != (axes.AXES[k].nominal, axes.AXES[k].nominal_aux()) for k, v in sweep.items()) <= 1


def test_every_controller_of_the_robustness_campaign_flies_the_same_draws():
    """The shipped study lists the robust default, the paper's laws pure and the PID baseline
    (and the PX4-style baseline once registered); run i flies draw i // N with controller
    i % N, so the N runs of a draw get the same dispersion values and world seed."""
    c = spec.load("robustness")
    assert {"backstepping", "backstepping-paper", "pid"} <= set(c.controllers)
    n = len(c.controllers)
    for draw in (0, 1, 7):  # Monte Carlo, sweep, Monte Carlo
        ps = [runs.plan(c, draw * n + k) for k in range(n)]
        assert [p.controller for p in ps] == list(c.controllers) and {p.draw for p in ps} == {draw}
        built = [runs.build(c, p.index) for p in ps]
        assert all(b.values == built[0].values and b.seed == built[0].seed for b in built)

        def plant(b):  # the world and airframe mappings without the run's name
            world = {**b.world, "world": {k: v for k, v in b.world["world"].items() if k != "name"}}
            return world, {k: v for k, v in b.airframe.items() if k != "name"}
        assert all(plant(b) == plant(built[0]) for b in built)


def test_wilson_and_margin():
    lo, hi = wilson(198, 200)
    assert (round(lo, 3), round(hi, 3)) == (0.964, 0.997)
    assert wilson(0, 20)[1] == pytest.approx(0.161, abs=1e-3)
    x = np.linspace(0.0, 0.7, 1400, endpoint=False)
    ok = x < 0.42
    m = margin(x, ok, 0.0, 0.7, 0.0, False, n_bins=14)
    assert m["high"] == pytest.approx(0.40) and m["low"] is None
    f = np.linspace(0.5, 1.5, 1000)
    m2 = margin(f, (f > 0.72) & (f < 1.31), 0.5, 1.5, 1.0, True)
    assert m2["low"] == pytest.approx(0.8) and m2["high"] == pytest.approx(1.3)


# --- the new scenarios ----------------------------------------------------------------------

def test_square_mission_completes_and_tracks_its_sides():
    calm = worldconfig.WorldConfig(start=Start(HOVER))
    sc = scenario("square", 2.0)
    f = fly(sc, calm, 0, "backstepping")
    m = metrics.mission(f, sc.path)
    assert not m["crashed"]
    assert 8.0 < m["complete_s"] < 20.0  # 16 m at the 2 m/s cruise speed, corners included
    assert m["xtrack_max"] < 0.35


def test_airborne_start_is_force_armed_and_holds_hover():
    tilt = worldconfig.WorldConfig(start=Start(HOVER, (0.2, -0.1, 0.3)))
    f = fly(scenario("hover-hold", 3.0), tilt, 0, "pid")
    assert f.airborne_start and f.X[0, 4] == 2.0
    m = metrics.hold(f)
    assert not m["crashed"] and m["max_dev"] < 0.05  # recovered from the tilt by t0
    assert np.abs(f.pos[-1] - np.array(HOVER)).max() < 0.01


def test_step_reports_the_10_percent_settling_time():
    f = fly(scenario("step-z"), worldconfig.load("calm"), 0, "backstepping", t_end=14.0)
    r = metrics.step_response(f, 2)
    assert 0.0 < r["settle10_s"] < r["settling_s"] < 4.0


# --- engines, store, resume, replay ---------------------------------------------------------

def test_local_worker_killed_mid_campaign_costs_only_its_run(reference):
    got, killed = {}, []

    def on_start(i, pid):
        if i == 5 and not killed:
            killed.append(pid)
            os.kill(pid, signal.SIGKILL)  # it has the job: mid-run, or about to start it

    engines.run_local(SMOKE, list(range(20)), 2, lambda r: got.__setitem__(r["index"], r), on_start=on_start)
    assert killed and sorted(got) == list(range(20))
    assert got[5]["attempt"] == 2 and sum(r["attempt"] > 1 for r in got.values()) == 1
    assert {i: stable(r) for i, r in got.items()} == reference


def test_interrupted_campaign_resumes_by_index(tmp_path, reference):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sil_tools", "lab", "campaign", "smoke", "--out", str(out), "--jobs", "2"]
    p = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    csv_path = out / "runs.csv"
    end = time.monotonic() + 120
    while time.monotonic() < end and p.poll() is None:
        if csv_path.exists() and csv_path.read_text().count("\n") >= 9:  # header + 8 rows
            p.send_signal(signal.SIGINT)
            break
        time.sleep(0.05)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    first = Store(out, SMOKE, create=False).rows()
    assert 8 <= len(first) < 20
    with open(csv_path, "a") as fh:  # a row torn by a kill mid-write
        fh.write("21,10,mc,,hover")
    p2 = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p2.returncode == 0, p2.stderr
    assert f"{20 - len(first)} to fly" in p2.stderr
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(int(r["index"]) for r in rows) == list(range(20))  # no duplicate, none lost
    assert {int(r["index"]): stable(r) for r in rows} == reference
    for name in ("summary.json", "report.md", "success_by_axis.png", "severity_cdf.png"):
        assert (out / name).stat().st_size > 0
    # every run replays from its index alone, bit for bit, and says so
    r = subprocess.run([sys.executable, "-m", "sil_tools", "lab", "replay", str(out), "--run", "13"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "identical to the stored row, bit for bit" in r.stdout, r.stdout + r.stderr


def test_replay_equals_the_campaign_row(reference):
    assert stable(runs.fly_run(SMOKE, 13)) == reference[13]


def test_a_run_that_raises_is_a_row_with_its_error(monkeypatch):
    monkeypatch.setattr(runs, "fly", lambda *a, **k: 1 / 0)
    row = runs.fly_run(SMOKE, 0)
    assert row["error"].startswith("ZeroDivisionError") and row["success"] is False


def test_outputs_of_another_campaign_are_refused(tmp_path):
    Store(tmp_path, SMOKE).close()
    other = spec.parse(GOOD.replace("seed = 7", "seed = 8"), "other")
    with pytest.raises(CampaignError, match="another campaign"):
        Store(tmp_path, other)
    assert math.isfinite(SMOKE.t0)
