"""``sil bench``'s floor: what the lockstep costs with nothing else running, measured in the
same run as the stack (before and after it), so every target is a ratio on one machine.

- **the floor exchange**: two processes placed as ``sil up --pin same`` places the pair,
  the simulator's side listening and the autopilot's connecting with the stack's session
  settings (``link.session_config``: low latency, QoS off), state-sample and
  actuator-command payloads of the wire's layouts, the stack's lockstep publishers, a
  blocking wait in Zenoh's own FIFO ``recv()`` on the loop's thread (what the stack's
  receive does once it blocks, without its timeout watchdog), and no work between a
  receive and the answer; the same pair with the stack's receiver
  (``link.LockstepReceiver``, blocking and spinning) is measured beside it, so what the
  receiver itself costs shows;
- **the compiled work per period**: one plant period and one controller step, in-process
  (``sil_tools.bench_hot --work``);
- the same exchange **paced** at 250 Hz as at ``--speed 1`` (a quantum ahead, then sleep),
  for the CPU the idle targets are judged against.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys

from sil_contract import runconfig
from sil_runtime import placement
from sil_tools import procs

PY = sys.executable


def cpus_for(how: str) -> tuple[str | None, str | None]:
    """(first, second) process's CPU list for a pair placed ``how`` (None: unpinned)."""
    pair = placement.plan(1, how)[0]
    return tuple(placement.format_cpus(c) if c else None for c in pair)


def echo(*argv: str, cpus: str | None, **kw) -> subprocess.Popen:
    """Start the answering end of a round trip (its stdout: one JSON line at the end)."""
    kw.setdefault("stdout", subprocess.DEVNULL)
    return subprocess.Popen([PY, "-m", "sil_tools.bench_echo", *argv, *(["--cpus", cpus] if cpus else [])],
                            text=True, **kw)


def ping(*argv: str, cpus: str | None) -> dict:
    """Run the asking end of a round trip to completion; its JSON line."""
    r = subprocess.run([PY, "-m", "sil_tools.bench_echo", *argv, *(["--cpus", cpus] if cpus else [])],
                       capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        raise RuntimeError(f"round trip failed: {r.stderr.strip().splitlines()[-1:] or r.returncode}")
    return json.loads(r.stdout)


def summary(samples: list[float]) -> dict:
    s = sorted(samples)
    n = len(s)
    return {"n": n, "median_us": s[n // 2] * 1e6, "p99_us": s[min(n - 1, int(n * 0.99))] * 1e6}


def exchange(n: int, receive: str = "bare", spin_us: float = 0.0, how: str = "same", pace_hz: float = 0.0) -> dict:
    """The lockstep exchange with no work, ``n`` times after a warm-up: round trip median
    and p99 [us], CPU of each side per exchange [us] (all its threads), and, paced, the CPU
    of both in % of one core. ``receive``: "bare" (Zenoh's blocking ``recv()``: the floor)
    or "link" (the stack's ``LockstepReceiver``, spinning ``spin_us`` first)."""
    sim_cpus, ap_cpus = cpus_for(how)
    ep = f"tcp/127.0.0.1:{procs.free_port(socket.SOCK_STREAM)}"
    spin = ["--spin", repr(spin_us * 1e-6), "--lowlatency", "1", *(["--bare"] if receive == "bare" else [])]
    pace = ["--pace-hz", f"{pace_hz:g}"] if pace_hz > 0 else []
    ap = echo("zenoh-echo", ep, *spin, "--answer", "actuator", cpus=ap_cpus, stdout=subprocess.PIPE)
    try:
        res = ping("zenoh-ping", ep, str(n), "--listen", *spin, *pace, cpus=sim_cpus)
        out, _ = ap.communicate(timeout=30)
    finally:
        procs.stop_processes([ap], grace=10.0)
    ap = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    ap_cpu = ap.get("cpu_s") if ap.get("answers") == n else None  # from the mark after the warm-up
    row = {**summary(res["round_trips_s"]), "receive": receive, "placement": how, "spin_us": spin_us,
           "pace_hz": pace_hz,
           "cpu_sim_per_exchange_us": res["cpu_per_round_trip_s"] * 1e6,
           "cpu_autopilot_per_exchange_us": None if ap_cpu is None else ap_cpu / n * 1e6, "wall_s": res["wall_s"]}
    if ap_cpu is not None:
        row["cpu_per_exchange_us"] = row["cpu_sim_per_exchange_us"] + row["cpu_autopilot_per_exchange_us"]
    if pace_hz > 0:
        row["sim_pct"] = res["cpu_s"] / res["wall_s"] * 100.0
        row["autopilot_pct"] = None if ap_cpu is None else ap_cpu / res["wall_s"] * 100.0
    return row


def compiled_work(quick: bool) -> dict:
    """One plant period, one state-filter step, one controller step, and the EKF path's plant
    period with its sensor models and estimator step [us], compiled (plain Python where numba
    is missing: ``hot_path`` says which)."""
    r = subprocess.run([PY, "-m", "sil_tools.bench_hot", "--work", *(["--quick"] if quick else [])],
                       capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        raise RuntimeError(f"compiled work: {r.stderr.strip().splitlines()[-1:]}")
    res = json.loads(r.stdout)
    return {k: res[k] for k in ("hot_path", "plant_period_us", "plant_period_moderate_us", "state_filter_us",
                                "controller_step_us", "plant_period_sensors_us", "ekf_step_us")}


def paced(seconds: float) -> dict:
    """The bare exchange paced at the control rate as ``sil up --speed 1`` paces it (every
    receive blocks: a paced stack does not spin): CPU of both processes [% of one core]."""
    r = exchange(int(seconds * runconfig.CONTROL_RATE_HZ), pace_hz=runconfig.CONTROL_RATE_HZ)
    total = r["sim_pct"] + (r["autopilot_pct"] or 0.0)
    return {"total_pct": total, "ping_pct": r["sim_pct"], "echo_pct": r["autopilot_pct"], "exchange": r}

