"""`sil bench` (issue 10): its pieces measure real processes, its report renders every
target with the machine it ran on. No timing is asserted (these machines are shared)."""

from __future__ import annotations

import json
import subprocess
import sys

from sil_tools import bench, bench_targets, perfdoc
from tests import ROOT


def test_raw_round_trips_run_between_placed_processes():
    rows = [bench.round_trip("udp", 50, "none"), bench.round_trip("zenoh", 50, "same", True, 0.0),
            bench.round_trip("zenoh", 50, "split", False, 300.0),
            bench.round_trip("zenoh", 50, "same", True, 0.0, router=True)]
    for r in rows:
        assert r["n"] == 50 and 0 < r["median_us"] <= r["p99_us"] and r["cpu_per_round_trip_us"] >= 0
        assert "load_avg_1m" in r["machine"]
    assert rows[3]["link"] == "router"
    floor = bench.paced_floor(0.5)  # the bare 250 Hz exchange, paced as at --speed 1
    assert floor["total_pct"] > 0 and floor["ping_pct"] > 0 and floor["echo_pct"] >= 0


def test_the_floor_is_measured_between_processes_placed_as_the_stack():
    bare = bench.floor_exchange(200)  # Zenoh's own blocking receive
    stack = bench.floor_exchange(200, "link", 300.0)  # the stack's receiver, spinning
    for r in (bare, stack):
        assert r["n"] == 200 and 0 < r["median_us"] <= r["p99_us"] and r["placement"] == "same"
        assert r["cpu_sim_per_exchange_us"] > 0 and r["cpu_autopilot_per_exchange_us"] > 0  # counted from the mark
        assert r["cpu_per_exchange_us"] == r["cpu_sim_per_exchange_us"] + r["cpu_autopilot_per_exchange_us"]
    assert (bare["receive"], stack["receive"], stack["spin_us"]) == ("bare", "link", 300.0)
    work = bench.bench_floor.compiled_work(True)
    assert work["plant_period_us"] > 0 and work["controller_step_us"] > 0 and "compiler" in work["hot_path"]
    assert work["plant_period_sensors_us"] > 0 and work["ekf_step_us"] > 0  # the EKF path's work


def test_full_stack_and_idle_measurements_fly_the_real_stack():
    fs = bench.full_stack("same", 1, 1.0, climb=0.5)
    assert fs["estimator"] == "ekf"  # the defaults fly on the EKF (the ground station waits until it may arm)
    assert fs["windows_rtf"][0] > 0 and fs["exchange_median_us"] > 0 and fs["messages_per_s"] > 0
    cpu = fs["cpu_per_period"]  # both processes, every thread, over the windows
    assert cpu["periods"] > 0 and cpu["both_us"] == cpu["simulator_us"] + cpu["autopilot_us"] and cpu["both_us"] > 0
    assert "python" in cpu["simulator_threads_us"] and "python" in cpu["autopilot_threads_us"]
    idle = bench.idle_cpu(1.0, armed=False, estimator="truth")
    assert idle["estimator"] == "truth"
    assert idle["total_pct"] > 0 and "simulator" in idle["threads_pct"]
    assert idle["tree_pct"] >= idle["total_pct"] - 3.0 and idle["tree_processes"] >= 3  # sil up + both (1 tick each: 1 %)
    res = {"machine": bench.machine(), "full_stack": {"same": fs}, "idle_cpu": {"disarmed": idle},
           "round_trips": [bench.round_trip("udp", 20, "same")]}
    res["verdicts"] = bench.verdicts(res)
    text = perfdoc.render(res)
    for must in ("## The machines", res["machine"]["cpu_model"], res["machine"]["kernel"], "## Against the floor",
                 ">= 80 %", "PX4 SIH", "### Full stack", "### Idle CPU", "### Raw round trips", "sil bench report"):
        assert must in text
    assert bench.format_summary(res).count("\n") == len(bench_targets.TARGETS) + 1  # no floor line: not measured


def test_bench_report_renders_a_json_file(tmp_path):
    res = {"machine": bench.machine(), "round_trips": [bench.round_trip("udp", 20, "none")]}
    res["verdicts"] = bench.verdicts(res)
    src = tmp_path / "bench.json"
    src.write_text(json.dumps(res))
    out = tmp_path / "performance.md"
    r = subprocess.run([sys.executable, "-m", "sil_tools", "bench", "report", str(src), "-o", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("# Performance") and res["machine"]["date_utc"] in out.read_text()
    bad = subprocess.run([sys.executable, "-m", "sil_tools", "bench", "report", str(tmp_path / "none.json")],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
