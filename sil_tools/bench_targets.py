"""The performance targets ``sil bench`` judges (issue 10), and their values in a run."""

from __future__ import annotations

TARGETS = {  # key: (what, target text, test on the measured value)
    "full_stack_rtf": ("full stack at the defaults, GCS and observer reading (median of 5 windows)",
                       ">= 30x", lambda v: v >= 30.0),
    "full_stack_worst_rtf": ("worst of 5 consecutive windows", ">= 25x", lambda v: v >= 25.0),
    "in_process_rtf": ("in-process loop (sil lab, Monte Carlo): helix, moderate world",
                       ">= 200x", lambda v: v >= 200.0),
    "exchange_p99_over_median": ("lockstep exchange p99 / median", "<= 3", lambda v: v <= 3.0),
    "idle_cpu_pct": ("sil up --speed 1, one vehicle hovering: CPU of both processes",
                     "<= 5 % of one core", lambda v: v <= 5.0),
    "vehicles_at_speed_1": ("vehicles at --speed 1 within 1 % of wall time", ">= 30", lambda v: v >= 30),
    "startup_s": ("sil up to the first HEARTBEAT, warm cache", "< 3 s", lambda v: v < 3.0),
}


def measured(res: dict) -> dict:
    """The value of every target, from a run's results (None: not measured)."""
    fs = res.get("full_stack", {}).get("same", {})
    hp = res.get("hot_path", {})
    best = hp.get("compiled") or hp.get("plain") or {}
    med, p99 = fs.get("exchange_median_us"), fs.get("exchange_p99_us")
    cap = res.get("capacity")
    return {
        "full_stack_rtf": fs.get("median_rtf"),
        "full_stack_worst_rtf": fs.get("worst_rtf"),
        "in_process_rtf": best.get("in_process_helix_moderate_rtf"),
        "exchange_p99_over_median": p99 / med if med and p99 else None,
        "idle_cpu_pct": res.get("idle_cpu", {}).get("hovering", {}).get("total_pct"),
        "vehicles_at_speed_1": cap["largest_on_time"] if cap else None,
        "startup_s": res.get("startup", {}).get("first_heartbeat_s"),
    }


def verdicts(res: dict) -> list[dict]:
    out = []
    for key, value in measured(res).items():
        what, target, ok = TARGETS[key]
        out.append({"target": key, "what": what, "wanted": target, "value": value,
                    "reached": None if value is None else bool(ok(value))})
    return out
