"""`sil bench`'s report machinery (issue 19): targets as ratios to the floor of the same run,
the runs of each machine kept by label, docs/performance.md regenerated from the bench file.
Pure: hand-written runs, no process, no timing."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import pytest

from sil_tools import bench_runs, bench_targets, perfdoc
from tests import ROOT

MACHINE = {"date_utc": "2026-12-24T10:00:00Z", "cpu_model": "Test CPU 9000", "cpus": 2, "cpus_allowed": "0-1",
           "cpu_quota": None, "kernel": "7.0.0-test", "platform": "Linux-7.0.0-test-x86_64",
           "virtualization": "VM (cpuinfo hypervisor flag)", "python": "3.11.7", "eclipse_zenoh": "1.10.2",
           "numba": "0.68.1", "hot_path": {"compiler": "numba 0.68.1", "reason": "", "cache_dir": "/x"},
           "load_avg_at_start": [0.5, 0.4, 0.3]}
LOAD = {"load_avg_1m": 0.5, "wall_s": 1.0, "steal_pct": 0.0, "busy_pct": 50.0}


def _exchange(median_us: float) -> dict:
    return {"n": 10000, "median_us": median_us, "p99_us": 2 * median_us, "receive": "bare", "placement": "same",
            "spin_us": 0.0, "pace_hz": 0.0, "cpu_sim_per_exchange_us": 20.0, "cpu_autopilot_per_exchange_us": 22.0,
            "cpu_per_exchange_us": 42.0, "wall_s": 1.0, "machine": LOAD}


def a_run(machine: dict | None = None, rtf=(30.0, 20.0, 31.0)) -> dict:
    """A run with a floor: exchanges of 100 and 120 us, 6 + 4 us of compiled work."""
    rtf = list(rtf)
    return {
        "machine": dict(machine or MACHINE),
        "settings": {"quick": False, "seconds": 8.0, "windows": len(rtf), "spin_us": 300.0, "pace_quantum_ms": 20.0},
        "floor": {"exchange_runs": [_exchange(100.0), _exchange(120.0)],
                  "link_runs": [_exchange(130.0), {**_exchange(90.0), "receive": "link", "spin_us": 300.0}],
                  "work": {"hot_path": MACHINE["hot_path"], "plant_period_us": 6.0, "plant_period_moderate_us": 7.0,
                           "state_filter_us": 3.0, "controller_step_us": 4.0, "machine": LOAD},
                  "udp": {"transport": "udp", "placement": "same", "median_us": 20.0, "p99_us": 30.0, "n": 10000,
                          "cpu_per_round_trip_us": 5.0, "machine": LOAD}},
        "full_stack": {"same": {"placement": "same", "spin_us": 300.0, "physics_hz": 1000.0, "control_hz": 250.0,
                                "windows_rtf": rtf, "median_rtf": sorted(rtf)[len(rtf) // 2], "worst_rtf": min(rtf),
                                "messages_per_s": 5000.0, "exchange_median_us": 100.0, "exchange_p99_us": 250.0,
                                "cpu_per_period": {"periods": 1000.0, "simulator_us": 50.0, "autopilot_us": 70.0,
                                                   "both_us": 120.0, "simulator_threads_us": {"python": 45.0},
                                                   "autopilot_threads_us": {"python": 65.0}},
                                "machine": LOAD}},
        "idle_cpu": {
            "bare_exchange": {"total_pct": 8.0, "ping_pct": 4.0, "echo_pct": 4.0, "machine": LOAD},
            "hovering": {"armed": True, "seconds": 20.0, "simulator_pct": 5.0, "autopilot_pct": 7.0, "total_pct": 12.0,
                         "tree_pct": 12.5, "tree_processes": 3, "threads_pct": {"simulator": {"python": 4.0},
                                                                                 "autopilot": {"python": 6.0}},
                         "machine": LOAD},
            "disarmed": {"armed": False, "seconds": 20.0, "simulator_pct": 0.4, "autopilot_pct": 0.4, "total_pct": 0.8,
                         "tree_pct": 0.9, "tree_processes": 3, "threads_pct": {"simulator": {}, "autopilot": {}},
                         "machine": LOAD}},
        "capacity_disarmed": {"runs": [{"vehicles": 30, "armed": False, "min_sim_over_wall": 0.995,
                                        "max_sim_over_wall": 1.0, "on_time": True, "machine": LOAD}],
                              "largest_on_time": 30, "tried": 30, "armed": False},
        "startup": {"first_heartbeat_s": 1.5, "machine": LOAD},
    }


def test_the_ceiling_is_the_period_over_floor_exchange_plus_compiled_work():
    fl = bench_targets.floor(a_run())
    assert fl["exchange_us"] == pytest.approx(110.0)  # the median of the runs before and after the stack
    assert fl["work_us"] == pytest.approx(10.0)  # plant period + controller step (the filter is not counted)
    assert fl["ceiling_rtf"] == pytest.approx(4000.0 / 120.0)
    assert fl["udp_us"] == 20.0 and fl["cpu_per_exchange_us"] == 42.0
    three = a_run()
    three["floor"]["exchange_runs"].append(_exchange(500.0))
    assert bench_targets.floor(three)["exchange_us"] == pytest.approx(120.0)
    assert bench_targets.floor({"full_stack": {}}) is None


def test_each_target_is_judged_on_its_ratio():
    ceiling = 4000.0 / 120.0
    m = bench_targets.measured(a_run())
    assert m["full_stack_over_floor"] == pytest.approx(30.0 / ceiling)  # 90 %
    assert m["worst_window_over_floor"] == pytest.approx(20.0 / ceiling)  # 60 %
    assert m["hovering_cpu_over_bare"] == pytest.approx(1.5)
    assert m["disarmed_tree_cpu_pct"] == 0.9 and m["vehicles_disarmed_at_speed_1"] == 30
    assert m["exchange_p99_over_median"] == pytest.approx(2.5)
    reached = {v["target"]: v["reached"] for v in bench_targets.verdicts(a_run())}
    assert reached == {"full_stack_over_floor": True, "worst_window_over_floor": False,
                       "hovering_cpu_over_bare": True, "disarmed_tree_cpu_pct": True,
                       "disarmed_truth_tree_cpu_pct": None, "vehicles_disarmed_at_speed_1": True,
                       "exchange_p99_over_median": True, "startup_s": True, "ekf_step_us": None,
                       "ekf_stack_over_truth": None}
    shown = {v["target"]: v["shown"] for v in bench_targets.verdicts(a_run())}
    assert shown["full_stack_over_floor"] == "90 %" and shown["worst_window_over_floor"] == "60 %"
    assert shown["hovering_cpu_over_bare"] == "1.50x" and shown["vehicles_disarmed_at_speed_1"] == "30"
    slow = a_run(rtf=(20.0, 25.0, 26.0))  # 75 % of the ceiling: below 80 %
    assert not next(v for v in bench_targets.verdicts(slow) if v["target"] == "full_stack_over_floor")["reached"]


def test_on_the_ekf_the_sensor_models_and_the_estimator_step_are_work_and_the_truth_stack_is_beside():
    run = a_run()
    run["settings"]["estimator"] = "ekf"
    run["floor"]["work"].update(plant_period_sensors_us=9.5, ekf_step_us=8.0)
    assert bench_targets.floor(run)["work_us"] == pytest.approx(10.0 + 2.5 + 8.0)
    assert bench_targets.floor(a_run())["work_us"] == pytest.approx(10.0)  # a truth default: not counted
    run["full_stack"]["truth"] = {**run["full_stack"]["same"], "windows_rtf": [40.0], "median_rtf": 40.0}
    run["hot_path"] = {"compiled": {"ekf_step_us": 8.0}}
    run["idle_cpu"]["disarmed_truth"] = {**run["idle_cpu"]["disarmed"], "tree_pct": 0.7, "estimator": "truth"}
    m = bench_targets.measured(run)
    assert m["ekf_stack_over_truth"] == pytest.approx(30.0 / 40.0) and m["ekf_step_us"] == 8.0
    assert m["disarmed_truth_tree_cpu_pct"] == 0.7
    reached = {v["target"]: v["reached"] for v in bench_targets.verdicts(run)}
    assert reached["ekf_stack_over_truth"] is False and reached["ekf_step_us"] is True
    page = "\n".join(perfdoc.render_run(run))
    assert "EKF step 8.00" in page and "defaults but `--estimator truth`" in page and "(quiescent)" in page


def test_a_run_without_the_floor_is_not_judged_on_it():
    old = a_run()
    del old["floor"], old["idle_cpu"]["bare_exchange"], old["capacity_disarmed"]
    v = {x["target"]: x for x in bench_targets.verdicts(old)}
    for key in ("full_stack_over_floor", "worst_window_over_floor", "hovering_cpu_over_bare",
                "vehicles_disarmed_at_speed_1"):
        assert v[key]["value"] is None and v[key]["reached"] is None and v[key]["shown"] == "-"
    assert v["startup_s"]["reached"] is True


def test_machine_labels():
    assert bench_runs.label(MACHINE) == "Test CPU 9000, 2 CPUs, VM, Linux 7.0.0-test"
    assert bench_runs.label({**MACHINE, "virtualization": "none detected (bare metal?)"}).endswith(
        "2 CPUs, bare metal, Linux 7.0.0-test")
    assert bench_runs.label({**MACHINE, "label": "the lead's quiet VM"}) == "the lead's quiet VM"


def test_a_run_replaces_its_machines_run_and_others_stay():
    a, b = a_run(), a_run({**MACHINE, "cpu_model": "Other CPU"})
    data = bench_runs.merge(None, a)
    data = bench_runs.merge(data, b)
    assert [r["machine"]["label"] for r in data["runs"]] == [bench_runs.label(a["machine"]),
                                                             bench_runs.label(b["machine"])]
    newer = a_run({**MACHINE, "date_utc": "2026-12-25T09:00:00Z"})
    data = bench_runs.merge(data, newer)
    assert len(data["runs"]) == 2 and data["runs"][0]["machine"]["date_utc"] == "2026-12-25T09:00:00Z"
    assert data["runs"][1]["machine"]["cpu_model"] == "Other CPU"
    legacy = a_run()  # a file from before runs were kept per machine: one run, no list
    assert bench_runs.runs(legacy)[0]["machine"]["label"] == bench_runs.label(MACHINE)
    assert len(bench_runs.merge(legacy, b)["runs"]) == 2


def test_bench_files_that_are_not_refused_in_one_line(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(bench_runs.BenchFileError, match="not JSON"):
        bench_runs.load(bad)
    bad.write_text(json.dumps({"runs": [{"no": "machine"}]}))
    with pytest.raises(bench_runs.BenchFileError, match="every run needs its machine"):
        bench_runs.load(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(bench_runs.BenchFileError, match="expected a JSON object"):
        bench_runs.load(bad)
    assert bench_runs.load(tmp_path / "none.json", missing_ok=True) is None
    with pytest.raises(bench_runs.BenchFileError, match="cannot read"):
        bench_runs.load(tmp_path / "none.json")


def test_the_page_shows_every_machine_against_its_own_floor():
    a = a_run()
    old = a_run({**MACHINE, "cpu_model": "Older CPU"})
    del old["floor"]
    text = perfdoc.render(bench_runs.merge(bench_runs.merge(None, a), old))
    la, lo = bench_runs.label(a["machine"]), bench_runs.label(old["machine"])
    assert f"| target | wanted | {la} | {lo} |" in text  # one column per machine
    assert "| >= 80 % | 90 % (**yes**) | - |" in text  # judged on its own floor; the older run is not
    assert "| >= 70 % | 60 % (no) | - |" in text
    assert f"## {la}" in text and f"## {lo}" in text
    assert "not measured (the run predates the floor)" in text
    assert "| 110 (100, 120) |" in text and "| 33.3 |" in text  # the floor row: exchange, ceiling
    assert "| 20 | 90 |" in text  # UDP beside it, and Zenoh's share above it
    assert "| 50 + 70 = 120 |" in text  # the pair's CPU per period in the full stack
    assert "against 42 us for the bare exchange and 10 us of compiled work: 68 us per period" in text
    for must in ("## The machines", "Test CPU 9000", "7.0.0-test", "## Against the floor", "PX4 SIH",
                 "### The floor, measured beside the stack", "### Full stack", "### Idle CPU",
                 "### Vehicles at `--speed 1`, disarmed on the ground", "sil bench report"):
        assert must in text


def test_the_report_regenerates_from_a_bench_file(tmp_path):
    src = tmp_path / "bench.json"
    src.write_text(json.dumps(bench_runs.merge(None, a_run())))
    out = tmp_path / "performance.md"
    r = subprocess.run([sys.executable, "-m", "sil_tools", "bench", "report", str(src), "-o", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert out.read_text() == perfdoc.render(json.loads(src.read_text()), str(src))
    src.write_text(json.dumps({"runs": "nope"}))
    bad = subprocess.run([sys.executable, "-m", "sil_tools", "bench", "report", str(src)],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "not a bench file" in bad.stderr


def test_bench_refuses_a_json_file_that_is_no_bench_file_before_measuring(tmp_path):
    bad = tmp_path / "results.json"
    bad.write_text("{}garbage")
    r = subprocess.run([sys.executable, "-m", "sil_tools", "bench", "--quick", "--json", str(bad)],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not JSON" in r.stderr
    assert bad.read_text() == "{}garbage"  # untouched
    r = subprocess.run([sys.executable, "-m", "sil_tools", "bench", "--quick", "--json", str(tmp_path / "no" / "x.json")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "no such directory" in r.stderr
    r = subprocess.run([sys.executable, "-m", "sil_tools", "bench", "--quick", "--label", " "],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1


def test_docs_performance_is_the_page_of_docs_bench_json():
    data = bench_runs.load(ROOT / "docs" / "bench.json")
    assert (ROOT / "docs" / "performance.md").read_text() == perfdoc.render(copy.deepcopy(data), "docs/bench.json")


def test_a_vehicles_rate_is_the_slope_through_all_its_samples_not_two_end_points():
    from sil_tools import bench
    steady = [(w * 0.1, 1000 * w * 0.1) for w in range(100)]
    assert bench._slope(steady) == pytest.approx(1.0)
    bursty = [(w, s + (200 if k in (0, 99) else 0) * (1 if k == 99 else -1)) for k, (w, s) in enumerate(steady)]
    ends = (bursty[-1][1] - bursty[0][1]) / 1000 / (bursty[-1][0] - bursty[0][0])
    assert ends == pytest.approx(1.0 + 0.4 / 9.9) and abs(bench._slope(bursty) - 1.0) < 0.01
