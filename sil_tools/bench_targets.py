"""The performance targets ``sil bench`` judges, and their values in a run (pure arithmetic
on a run's JSON: no process, no clock).

Absolute figures move 2-3x between machines (issue 19), so the lockstep's targets are ratios
to the floor measured in the same run on the same machine:

- the **ceiling** is what the serial lockstep could reach with nothing but its exchange and
  its compiled arithmetic: ``4 ms / (floor exchange + compiled work)`` in sim seconds per
  wall second, where the floor exchange is the median round trip of two bare processes
  exchanging state-sample and actuator-command payloads over the stack's own Zenoh session
  settings and receive (``sil_tools.bench_echo``), and the compiled work is one plant
  period plus one controller step (``sil_tools.bench_hot --work``), and when the defaults fly
  on the EKF the sensor models' share of the plant period and one estimator step;
- the full stack at the defaults is judged as its real-time factor over that ceiling;
- the hovering CPU at ``--speed 1`` over the CPU of the bare exchange paced the same way.
"""

from __future__ import annotations

from sil_contract.runconfig import CONTROL_RATE_HZ

PERIOD_US = 1e6 / CONTROL_RATE_HZ  # one control period [sim us]

# key: (what, wanted, test on the value, how the value reads: "%" a fraction shown in
# percent, "x" a ratio, "" a plain number with its unit in ``what``)
TARGETS = {
    "full_stack_over_floor": (
        "full stack at the defaults (median window) over the floor's ceiling, 4 ms / (floor exchange + "
        "compiled work)", ">= 80 %", lambda v: v >= 0.80, "%"),
    "worst_window_over_floor": ("worst of the full stack's windows over the floor's ceiling", ">= 70 %",
                                lambda v: v >= 0.70, "%"),
    "hovering_cpu_over_bare": ("sil up --speed 1 hovering, CPU of both processes, over the bare paced exchange's",
                               "<= 1.5x", lambda v: v <= 1.5, "x"),
    "disarmed_tree_cpu_pct": ("sil up --speed 1 disarmed, CPU of the whole process tree (sil up included) "
                              "[% of one core]", "<= 1 %", lambda v: v <= 1.0, ""),
    "disarmed_truth_tree_cpu_pct": ("the same on --estimator truth (the quiescent lockstep) [% of one core]",
                                    "<= 1 %", lambda v: v <= 1.0, ""),
    "vehicles_disarmed_at_speed_1": ("vehicles at --speed 1, disarmed, --estimator truth (quiescent), within "
                                     "1 % of wall time", ">= 30", lambda v: v >= 30, ""),
    "exchange_p99_over_median": ("lockstep exchange p99 / median (full stack)", "<= 3", lambda v: v <= 3.0, "x"),
    "startup_s": ("sil up to the first HEARTBEAT, warm cache [s]", "< 3", lambda v: v < 3.0, ""),
    "ekf_step_us": ("estimator step (the EKF), compiled [us]", "<= 20", lambda v: v <= 20.0, ""),
    "ekf_stack_over_truth": ("full stack at the defaults (--estimator ekf) over the same on --estimator truth, "
                             "median windows, same run", ">= 90 %", lambda v: v >= 0.90, "%"),
}


def _median(values: list[float]) -> float:
    s = sorted(values)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def floor(res: dict) -> dict | None:
    """The floor of a run: its exchange [us] (the median of the runs' medians, measured
    before and after the full stack), the compiled work per period [us], the ceiling they
    allow [sim s / wall s], and the UDP round trip beside it [us]. None: not measured."""
    fl = res.get("floor")
    if not fl or not fl.get("exchange_runs") or not fl.get("work"):
        return None
    exchange = _median([r["median_us"] for r in fl["exchange_runs"]])
    wk = fl["work"]
    work = wk["plant_period_us"] + wk["controller_step_us"]
    if res.get("settings", {}).get("estimator") == "ekf" and "ekf_step_us" in wk:
        # the defaults fly on the EKF: the sensor models and the estimator step are work too
        work += wk["plant_period_sensors_us"] - wk["plant_period_moderate_us"] + wk["ekf_step_us"]
    out = {"exchange_us": exchange, "work_us": work, "ceiling_rtf": PERIOD_US / (exchange + work),
           "udp_us": (fl.get("udp") or {}).get("median_us")}
    cpu = [r.get("cpu_per_exchange_us") for r in fl["exchange_runs"]]
    out["cpu_per_exchange_us"] = _median(cpu) if all(c is not None for c in cpu) else None
    return out


def measured(res: dict) -> dict:
    """The value of every target, from a run's results (None: not measured)."""
    fs = res.get("full_stack", {}).get("same", {})
    fl = floor(res)
    med, p99 = fs.get("exchange_median_us"), fs.get("exchange_p99_us")
    idle = res.get("idle_cpu", {})
    hover, bare = idle.get("hovering", {}).get("total_pct"), idle.get("bare_exchange", {}).get("total_pct")
    cap = res.get("capacity_disarmed")
    truth = res.get("full_stack", {}).get("truth")
    hot = (res.get("hot_path") or {}).get("compiled") or {}
    return {
        "full_stack_over_floor": fs["median_rtf"] / fl["ceiling_rtf"] if fl and fs else None,
        "worst_window_over_floor": fs["worst_rtf"] / fl["ceiling_rtf"] if fl and fs else None,
        "hovering_cpu_over_bare": hover / bare if hover is not None and bare else None,
        "disarmed_tree_cpu_pct": idle.get("disarmed", {}).get("tree_pct"),
        "disarmed_truth_tree_cpu_pct": idle.get("disarmed_truth", {}).get("tree_pct"),
        "vehicles_disarmed_at_speed_1": cap["largest_on_time"] if cap else None,
        "exchange_p99_over_median": p99 / med if med and p99 else None,
        "startup_s": res.get("startup", {}).get("first_heartbeat_s"),
        "ekf_step_us": hot.get("ekf_step_us"),
        "ekf_stack_over_truth": fs["median_rtf"] / truth["median_rtf"] if fs and truth else None,
    }


def show(key: str, value) -> str:
    """A target's value as the reports print it."""
    if value is None:
        return "-"
    unit = TARGETS[key][3]
    if unit == "%":
        return f"{100.0 * value:.0f} %"
    if unit == "x":
        return f"{value:.2f}x"
    return str(value) if isinstance(value, int) else f"{value:.2f}"


def verdicts(res: dict) -> list[dict]:
    out = []
    for key, value in measured(res).items():
        what, target, ok, _ = TARGETS[key]
        out.append({"target": key, "what": what, "wanted": target, "value": value, "shown": show(key, value),
                    "reached": None if value is None else bool(ok(value))})
    return out
