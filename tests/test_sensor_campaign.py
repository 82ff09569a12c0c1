"""Campaigns on the sensor models (issue 20): the sensor axes write the [imu], [gps], [baro] and
[mag] terms they name, a campaign's estimator decides which axes it may turn on (a mismatch is
one line), the timed events follow the scenario's clock (the EKF path starts it after the
alignment), and the sensors smoke campaign flies on the EKF without an error or a crash
(campaigns/sensors-smoke.toml)."""

from __future__ import annotations

import inspect
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from sil_tools.lab.campaign import axes, engines, runs, spec
from sil_tools.lab.campaign.spec import CampaignError
from sil_tools.lab.inprocess import fly
from simulator import worldconfig
from tests import ROOT

SENSOR_AXES = ("imu_sensor_noise", "gps_noise", "baro_noise", "mag_noise", "mag_interference", "gps_latency",
               "gps_glitch", "gps_glitch_duration")
TRUTH_AXES = ("imu_noise", "pos_noise", "imu_bias", "gyro_bias", "pos_bias", "sense_latency")
MOD, _ = worldconfig.load_mapping("moderate")
SMOKE = (ROOT / "campaigns" / "sensors-smoke.toml").read_text()


def ctx(world: dict | None = None, epoch: float = 0.0) -> axes.Context:
    import copy
    return axes.Context(copy.deepcopy(MOD if world is None else world), {}, 8.0, 20.0, epoch=epoch)


def test_every_axis_says_which_estimator_reads_it():
    assert {n for n, a in axes.AXES.items() if a.estimator == "ekf"} == set(SENSOR_AXES)
    assert {n for n, a in axes.AXES.items() if a.estimator == "truth"} == set(TRUTH_AXES)
    assert {n for n, a in axes.AXES.items() if a.timed} == {"gust_amplitude", "rotor_fault", "gps_glitch"}
    table = axes.table()
    for name in SENSOR_AXES:
        assert name in table


@pytest.mark.parametrize("name, section, keys", [
    ("imu_sensor_noise", "imu", ("gyro_noise_density", "gyro_bias_walk", "accel_noise_density", "accel_bias_walk")),
    ("gps_noise", "gps", ("noise_h", "noise_v", "drift_h", "drift_v", "vel_noise_h", "vel_noise_v")),
    ("baro_noise", "baro", ("noise", "drift_walk")),
    ("mag_noise", "mag", ("noise", "bias_walk")),
    ("mag_interference", "mag", ("motor_interference",)),
])
def test_noise_factors_scale_the_base_worlds_sensor_terms_and_nothing_else(name, section, keys):
    c = ctx()
    axes.AXES[name].apply(2.5, (), c)
    for sec, body in MOD.items():
        for k, v in body.items():
            got = c.world[sec][k]
            if sec == section and k in keys:
                assert got == ([2.5 * a for a in v] if isinstance(v, list) else pytest.approx(2.5 * v)), k
                assert got != v
            else:
                assert got == v, (sec, k)
    cfg = worldconfig.from_mapping(c.world, "x")  # the world the models read accepts it
    got = getattr(cfg.sensors, section)
    base = getattr(worldconfig.from_mapping(MOD, "m").sensors, section)
    for k in keys:
        a, b = getattr(got, k), getattr(base, k)
        assert (tuple(2.5 * x for x in b) == pytest.approx(a)) if isinstance(b, tuple) else a == pytest.approx(2.5 * b)


def test_a_factor_on_a_world_without_the_term_scales_the_models_default():
    c = axes.Context({}, {}, 8.0, 20.0)  # calm: no [imu] and no [mag] section
    axes.AXES["mag_interference"].apply(3.0, (), c)
    axes.AXES["imu_sensor_noise"].apply(3.0, (), c)
    assert c.world["mag"]["motor_interference"] == [0.0, 0.0, 0.0] and c.world["imu"]["gyro_noise_density"] == 0.0
    worldconfig.from_mapping(c.world, "calm-scaled")


def test_gps_latency_is_written_in_seconds():
    c = ctx()
    axes.AXES["gps_latency"].apply(180.0, (), c)
    assert worldconfig.from_mapping(c.world, "x").sensors.gps.latency == pytest.approx(0.18)


@pytest.mark.parametrize("epoch", [0.0, 10.36])
def test_the_gps_glitch_is_its_size_toward_its_heading_inside_the_judged_window(epoch):
    ax = axes.AXES["gps_glitch"]
    for draw in range(50):
        size, aux = axes.sample(ax, 3, draw, 0.0, 20.0, "uniform")
        c = ctx(epoch=epoch)
        axes.AXES["gps_glitch_duration"].apply(2.0, (), c)
        ax.apply(size, aux, c)
        axes.finish(c)
        g = worldconfig.from_mapping(c.world, "x").sensors.gps
        n, e = g.glitch_north, g.glitch_east
        assert math.hypot(n, e) == pytest.approx(size) and g.glitch_down == 0.0
        if size > 1e-9:
            assert math.degrees(math.atan2(e, n)) % 360.0 == pytest.approx(aux[0] % 360.0)
        # 1 s into the window at the earliest, over 3 s before its end at the latest
        assert epoch + 8.0 + 1.0 - 1e-9 <= g.glitch_time <= epoch + 8.0 + 20.0 - 3.0 - 2.0 + 1e-9
        assert g.glitch_time == pytest.approx(epoch + 9.0 + aux[1] * (20.0 - 2.0 - 4.0))
        assert g.glitch_duration == 2.0
    c = ctx()
    axes.finish(c)
    assert worldconfig.from_mapping(c.world, "x").sensors.gps.glitch is None  # off: no glitch


def test_timed_events_move_with_the_scenarios_clock():
    c = spec.parse(SMOKE.replace('"hover-hold", "helix", "step-z"', '"hover-hold"')
                   .replace("[dispersions]", "[dispersions]\ngust_amplitude = {}\nrotor_fault = {}"), "t")
    a, b = runs.build(c, 2, epoch=0.0), runs.build(c, 2, epoch=12.5)
    assert b.world["gps"]["glitch_time"] - a.world["gps"]["glitch_time"] == pytest.approx(12.5)
    assert b.world["gust"]["start"] - a.world["gust"]["start"] == pytest.approx(12.5)
    assert b.world["rotors"]["fault_time"] - a.world["rotors"]["fault_time"] == pytest.approx(12.5)
    strip = ("glitch_time", "start", "fault_time")
    assert ({s: {k: v for k, v in body.items() if k not in strip} for s, body in a.world.items()}
            == {s: {k: v for k, v in body.items() if k not in strip} for s, body in b.world.items()})
    assert (a.epoch, b.epoch) == (0.0, 12.5)


def test_the_truth_path_starts_the_scenario_at_0_without_flying_anything(monkeypatch):
    c = spec.load("robust-smoke")
    monkeypatch.setattr(runs, "fly_world", lambda *a, **k: pytest.fail("nothing to measure on the truth path"))
    assert runs.alignment(c, 3) == 0.0 and runs.build(c, 3).epoch == 0.0
    e = spec.parse(SMOKE.replace("gps_glitch = {", "gps_glitch = { on = false,"), "no-timed")
    assert runs.alignment(e, 0) is None  # the EKF path without a timed axis: nothing depends on it
    assert runs.build(e, 0).epoch is None


@pytest.mark.parametrize("edit, message", [
    (('estimator = "ekf"', 'estimator = "truth"'),
     'dispersions.imu_sensor_noise acts on the sensor models, which only an estimator reads: it needs '
     'campaign.estimator = "ekf" (this campaign\'s is "truth")'),
    (("[dispersions]", "[dispersions]\npos_noise = {}"),
     'dispersions.pos_noise acts on the state sample, which the EKF does not read: it needs '
     'campaign.estimator = "truth"'),
    (("[dispersions]", "[dispersions]\nsense_latency = {}"), "dispersions.sense_latency acts on the state sample"),
    (('estimator = "ekf"', 'estimator = "kalman"'), "campaign.estimator must be one of truth, ekf, got 'kalman'"),
    (('start = "ground"', 'start = "hover"\nt0 = 3.0'), 'campaign.estimator = "ekf" needs campaign.start = "ground"'),
    (("gps_glitch = { range = [0.0, 20.0] }", "gps_glitch = { range = [0.0, 600.0] }"), "outside 0..500 m"),
])
def test_an_axis_its_estimator_does_not_read_is_refused_in_one_line(edit, message):
    text = SMOKE.replace(*edit)
    assert text != SMOKE
    with pytest.raises(CampaignError) as e:
        spec.parse(text, "bad.toml")
    assert message in str(e.value) and "\n" not in str(e.value)


def test_a_sensor_axis_turned_off_is_allowed_on_the_truth_path_and_the_cli_refuses_a_mismatch(tmp_path):
    off = SMOKE.replace('estimator = "ekf"', 'estimator = "truth"').replace('start = "ground"', 'start = "hover"')
    for name in SENSOR_AXES:
        off = off.replace(f"{name} = {{", f"{name} = {{ on = false,")
    assert spec.parse(off, "off").estimator == "truth"
    (tmp_path / "bad.toml").write_text(SMOKE.replace('estimator = "ekf"', 'estimator = "truth"'))
    p = subprocess.run([sys.executable, "-m", "sil_tools", "lab", "campaign", str(tmp_path / "bad.toml")],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert 'needs campaign.estimator = "ekf"' in p.stderr


def test_shipped_sensor_campaigns_fly_on_the_ekf_with_the_three_controllers():
    c = spec.load("sensors")
    assert c.estimator == "ekf" and c.controllers == ("backstepping", "pid", "px4") and c.mode == "both"
    names = {d.axis for d in c.dispersions}
    assert set(SENSOR_AXES) <= names and not names & set(TRUTH_AXES)
    s = spec.load("sensors-smoke")
    assert s.estimator == "ekf" and s.runs <= 10 and s.max_duration is not None


# --- flown: needs the EKF and the flight stack's estimator choice -----------------------------

def _ekf_loop() -> str | None:
    """Why the in-process loop cannot fly on the EKF yet (None: it can)."""
    try:
        import autopilot.estimation  # noqa: F401
    except ImportError:
        return "no autopilot/estimation on this branch yet (issue 20's EKF)"
    if "estimator" not in inspect.signature(fly).parameters:
        return "the in-process loop has no estimator choice yet (FlightStack's, issue 20's vehicle part)"
    return None


BOUND_S = 600.0  # wall seconds the 6 runs may take on a loaded machine


@pytest.mark.skipif(_ekf_loop() is not None, reason=str(_ekf_loop()))
def test_the_sensors_smoke_campaign_flies_on_the_ekf_without_an_error_or_a_crash():
    c = spec.load("sensors-smoke")
    rows = {}
    start = time.monotonic()
    engines.run_local(c, list(range(c.runs)), 1, lambda r: rows.__setitem__(r["index"], r))
    assert time.monotonic() - start < BOUND_S
    assert sorted(rows) == list(range(c.runs))
    assert not [r["error"] for r in rows.values() if r["error"]]
    crashed = sorted(i for i, r in rows.items() if r["crashed"])
    assert not crashed, f"crashed runs: {crashed} (sil lab replay sensors-smoke --run N)"
    assert all(r["gps_glitch"] > 0.0 for r in rows.values())  # every draw glitched the GPS


@pytest.mark.skipif(_ekf_loop() is not None, reason=str(_ekf_loop()))
def test_an_ekf_run_places_its_glitch_after_the_alignment_and_replays_bit_for_bit():
    c = spec.load("sensors-smoke")
    run, f = runs.flight(c, 0)
    assert run.epoch > 1.0 and f.epoch == run.epoch  # the EKF aligned on the ground first
    assert run.world["gps"]["glitch_time"] > run.epoch + c.t0
    a, b = runs.fly_run(c, 0), runs.fly_run(c, 0)
    assert {k: v for k, v in a.items() if k not in runs.VOLATILE} == {k: v for k, v in b.items()
                                                                     if k not in runs.VOLATILE}


def test_the_ekf_paths_alignment_is_measured_with_the_events_out_of_reach(monkeypatch):
    """The plumbing around the loop (the loop itself is flown above): the first flight of a
    timed run sees its events beyond reach and flies one period of the scenario; its epoch
    places the events of the run; a loop that does not report its epoch is an error."""
    c = spec.load("sensors-smoke")
    seen = []

    class Flown:
        def __init__(self, epoch):
            self.epoch = epoch

    def fake(scenario, cfg, seed, controller, plant, nominal, t_end, estimator):
        seen.append((cfg.sensors.gps.glitch_time, t_end, estimator))
        return Flown(10.412)

    monkeypatch.setattr(runs, "fly", fake)
    assert runs.alignment(c, 1) == 10.412
    assert seen[0][0] > runs.FAR and seen[0][1:] == (0.004, "ekf")
    run = runs.build(c, 1)
    assert run.epoch == 10.412 and run.world["gps"]["glitch_time"] > 10.412 + c.t0 + 1.0 - 1e-9
    monkeypatch.setattr(runs, "fly", lambda *a, **k: Flown(0.0))
    with pytest.raises(RuntimeError, match=r"did not report when the scenario's clock started"):
        runs.alignment(c, 1)
    monkeypatch.setattr(runs, "fly", lambda *a, **k: Flown(11.0))  # a loop that starts elsewhere
    with pytest.raises(RuntimeError, match=r"the scenario started at 11.000 s of sim time, not at 10.412 s"):
        runs.fly_world(c, run)


def test_estimator_errors_against_truth_by_hand():
    from types import SimpleNamespace

    from sil_contract import frames
    from sil_tools.lab.campaign import estimates
    t = np.arange(0.0, 10.0, 0.004)
    X = np.zeros((len(t), 12))
    X[:, 0], X[:, 2], X[:, 4], X[:, 10] = 1.0, 2.0, 3.0, 0.3  # NWU (1, 2, 3), psi 0.3 rad
    log = estimates.Log()
    for k, tk in enumerate(t):
        glitched = 6.0 <= tk < 7.0
        pos = (1.0 + 0.3 + (5.0 if glitched else 0.0), -2.0 - 0.4, -3.0 + 0.1)  # NED: (0.3, -0.4, 0.1) off
        q = frames.euler_ned_to_quat(math.radians(1.0), math.radians(-2.0), -0.3 + math.radians(0.5))
        log(tk, SimpleNamespace(navigation=SimpleNamespace(est=SimpleNamespace(pos=pos, q=q))))
    log(1.0, SimpleNamespace(navigation=SimpleNamespace(est=None)))  # not yet estimating: nothing kept
    m = estimates.errors(t, X, 4.0, log, (6.0, 7.0))
    n = np.sum(t >= 4.0 - 1e-9)
    n_g = np.sum((t >= 6.0 - 1e-9) & (t < 7.0 - 1e-9))
    h2 = ((n - n_g) * 0.25 + n_g * (5.3 ** 2 + 0.16)) / n
    assert m["est_h_rms"] == pytest.approx(math.sqrt(h2)) and m["est_v_rms"] == pytest.approx(0.1)
    assert m["est_tilt_rms_deg"] == pytest.approx(math.sqrt(2.5)) and m["est_yaw_rms_deg"] == pytest.approx(0.5)
    assert m["glitch_moved"] == pytest.approx(math.hypot(5.3, 0.4))
    assert math.isnan(estimates.errors(t, X, 4.0, log)["glitch_moved"])
    assert estimates.glitch_window({"gps": {"glitch_east": 3.0, "glitch_time": 20.0, "glitch_duration": 2.0}},
                                   11.5) == (8.5, 10.5)
    assert estimates.glitch_window({"gps": {"glitch_time": 20.0}}, 0.0) is None
    assert set(estimates.METRICS) <= set(runs.columns(spec.load("sensors-smoke")))
    assert not set(estimates.METRICS) & set(runs.columns(spec.load("robust-smoke")))


@pytest.mark.filterwarnings("ignore:No artists with labels")  # the second campaign's figures have no rows
def test_the_report_of_an_ekf_campaign_has_the_estimator_table_and_its_own_docs_section(tmp_path):
    from sil_tools.lab.campaign import report
    c = spec.load("ekf-targets")
    rows = []
    for i in range(c.runs):
        run = runs.build(c, i, epoch=10.0)
        hover = run.plan.scenario == "hover-hold"
        rows.append({"index": i, "draw": i, "mode": "mc", "sweep_axis": "", "scenario": run.plan.scenario,
                     "controller": "backstepping", "gps_glitch": run.values["gps_glitch"][0],
                     "gps_glitch_heading_deg": 0.0, "gps_glitch_phase": 0.5,
                     "rms": math.nan if hover else 0.05 + 0.001 * i, "est_h_rms": 0.1 + 0.001 * i, "est_v_rms": 0.05,
                     "est_tilt_rms_deg": 0.4, "est_yaw_rms_deg": 0.6, "glitch_moved": 0.2 if hover else math.nan,
                     "crashed": False, "severity": 0.5, "success": True, "reason": "", "error": "", "wall_s": 1.0})
    s = report.summarize(c, rows)
    md = report.markdown(c, s)
    assert "estimator `ekf`" in md and "The estimator against truth" in md
    assert "Issue 17's targets" not in md  # the robustness targets belong to the truth-fed section
    helix = next(e for e in s["estimator_errors"] if e["scenario"] == "helix")
    assert helix["n"] == 10 and helix["rms"]["p50"] == pytest.approx(np.median([0.05 + 0.001 * i for i in range(1, 20, 2)]))
    assert "| backstepping | hover-hold | 10 | — | " in md and "0.200 / 0.200 |" in md
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "results.md").write_text("# Flight-quality results\n\n" + report.MARK_BEGIN + "\ntruth-fed\n"
                                     + report.MARK_END + "\n")
    report.write_docs(c, rows, s, docs, "sil lab campaign ekf-targets")
    text = (docs / "results.md").read_text()
    assert "truth-fed" in text and "## With the estimator in the loop: campaign ekf-targets" in text  # side by side
    assert (docs / "results" / "campaign-ekf-targets" / "summary.json").exists()
    other = spec.parse(SMOKE, "sensors-smoke.toml")  # a second EKF campaign: its own section
    report.write_docs(other, [], report.summarize(other, []), docs)
    text = (docs / "results.md").read_text()
    assert "campaign ekf-targets" in text and "campaign sensors-smoke" in text and "truth-fed" in text
    kept = report.keep_section(text, "# new\n")
    assert kept.count("## With the estimator in the loop") == 2 and "truth-fed" in kept


@pytest.mark.skipif(_ekf_loop() is not None, reason=str(_ekf_loop()))
def test_an_ekf_run_through_the_two_processes_is_the_in_process_flight(tmp_path):
    """Both processes on --estimator ekf, the world file with its glitch placed after the
    alignment: the recorded truth from the scenario's start is the in-process flight's."""
    p = subprocess.run([sys.executable, "-m", "sil_tools", "lab", "replay", "sensors-smoke", "--run", "1", "--stack",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "max state difference 0" in p.stdout, p.stdout
    world = (tmp_path / "replay-1" / "world.toml").read_text()
    assert "glitch_time" in world


def test_a_plant_that_cannot_hover_is_a_failed_row_on_the_ekf_path_too(monkeypatch):
    c = spec.parse(SMOKE.replace("mass = { range = [0.9, 1.1] }", "mass = { range = [2.9, 3.0] }"), "heavy")
    monkeypatch.setattr(runs, "fly", lambda *a, **k: pytest.fail("a plant that cannot hover is not flown"))
    row = runs.fly_run(c, 0)
    assert row["error"] == "" and row["crashed"] and not row["success"] and row["reason"].startswith("plant: ")


def test_the_truth_fed_twin_has_its_own_section_beside_the_ekf_campaign(tmp_path):
    from sil_tools.lab.campaign import report
    twin, ekf = spec.load("ekf-targets-truth"), spec.load("ekf-targets")
    assert (twin.estimator, twin.beside) == ("truth", "ekf-targets") and twin.seed == ekf.seed
    assert [runs.build(twin, i).seed for i in range(4)] == [runs.build(ekf, i).seed for i in range(4)]
    begin, _, title, sub = report.section_of(twin)
    assert "ekf-targets-truth" in begin and title.startswith("Truth-fed, beside campaign ekf-targets")
    assert report.section_of(spec.load("robustness"))[0] == report.MARK_BEGIN  # the robustness section stays
    rows = [{"index": i, "draw": i, "mode": "mc", "sweep_axis": "", "scenario": twin.scenarios[i % 2],
             "controller": "backstepping", "rms": 0.03, "crashed": False, "severity": 0.2, "success": True,
             "reason": "", "error": "", "wall_s": 1.0} for i in range(4)]
    s = report.summarize(twin, rows)
    md = report.markdown(twin, s)
    assert "the twin of campaign `ekf-targets`" in md and "Issue 17's targets" not in md
    assert "| backstepping | helix | 2 | 0.030 / 0.030 | — |" in md and "| axis | range |" not in md
    assert "success_by_axis" not in md  # no axis, no figure of them
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "results.md").write_text("# Flight-quality results\n")
    report.write_docs(twin, rows, s, docs)
    kept = report.keep_section((docs / "results.md").read_text(), "# new\n")
    assert "## Truth-fed, beside campaign ekf-targets" in kept
    with pytest.raises(spec.CampaignError, match="campaign.beside .* needs campaign.estimator"):
        spec.parse(SMOKE.replace('[campaign]', '[campaign]\nbeside = "ekf-targets"'), "bad")
