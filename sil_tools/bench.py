"""``sil bench``: every performance target of the stack measured side by side in one run,
each judged against the floor of the same machine, measured in the same run.

- the floor (sil_tools.bench_floor): the bare Zenoh lockstep exchange between two processes
  placed as the pair (the wire's payload sizes, the stack's session settings, Zenoh's own
  blocking receive, no work), before and after the full stack; the stack's receiver beside
  it; the compiled work of one period (plant period + controller step); the UDP round trip;
- the full stack at the defaults (``sil up --speed 0``, 1 kHz physics, 250 Hz control, the
  pair pinned as ``sil up`` pins it), flown from outside: a ground-station process reads
  every message of the GCS and API links and the truth stream; real-time factor in 5
  consecutive windows, the CPU both processes used per period, and the same with the pair
  unpinned and split over two CPUs; judged as a fraction of 4 ms / (floor exchange +
  compiled work);
- the lockstep exchange (the simulator's put -> the matching answer): median and p99;
- the in-process loop (what ``sil lab`` and the Monte Carlo campaigns fly), compiled and
  plain Python, with the per-step costs of the plant, state filter, controller and codecs;
- ``sil up --speed 1``, one vehicle hovering (and disarmed): CPU of both processes and of
  the whole process tree, against the bare exchange paced the same way;
- vehicles at ``--speed 1`` within 1 % of the wall clock, disarmed and hovering;
- raw round trips: UDP, and Zenoh default vs low-latency, blocking vs spinning, on one CPU,
  unpinned and split, peer to peer and through a router;
- startup: ``sil up`` to the first HEARTBEAT (warm cache), and the cold compile.

Each measurement records the machine's load and steal time while it ran (these machines
are shared: a busy neighbour shows there). A verdict per target is printed (the targets and
their arithmetic: sil_tools.bench_targets); ``--json FILE`` keeps the run in a bench file,
one run per machine label (sil_tools.bench_runs); ``sil bench report FILE`` renders
docs/performance.md from it, every machine against its own floor.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sil_contract import runconfig
from sil_runtime import jit, placement
from sil_tools import bench_floor, bench_runs, perfdoc, procs
from sil_tools.bench_targets import floor as floor_of
from sil_tools.bench_targets import show, verdicts

os.environ.setdefault("MAVLINK20", "1")
PY = sys.executable
DEFAULT_ESTIMATOR = next(o for o in runconfig.options.OPTIONS if o.name == "estimator").default_for(runconfig.UP)




def _progress(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


# --- the machine ------------------------------------------------------------------------------

def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _virtualization() -> str:
    kinds = []
    try:
        flags = next((ln for ln in Path("/proc/cpuinfo").read_text().splitlines() if ln.startswith("flags")), "")
        if " hypervisor" in flags:
            kinds.append("VM (cpuinfo hypervisor flag)")
    except OSError:
        pass
    tool = shutil.which("systemd-detect-virt")
    if tool:
        r = subprocess.run([tool], capture_output=True, text=True)
        if r.stdout.strip() and r.stdout.strip() != "none":
            kinds.append(f"systemd-detect-virt: {r.stdout.strip()}")
    if Path("/.dockerenv").exists():
        kinds.append("container (docker)")
    return ", ".join(kinds) or "none detected (bare metal?)"


def _version(dist: str) -> str | None:
    from importlib import metadata
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine() -> dict:
    allowed = placement.allowed_cpus()
    return {
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "cpu_model": _cpu_model(), "cpus": os.cpu_count(),
        "cpus_allowed": placement.format_cpus(allowed), "cpu_quota": placement.cpu_quota(),
        "kernel": platform.release(), "platform": platform.platform(),
        "virtualization": _virtualization(), "python": platform.python_version(),
        "eclipse_zenoh": _version("eclipse-zenoh"), "numba": _version("numba"),
        "hot_path": jit.describe(), "load_avg_at_start": list(os.getloadavg()),
    }


def _proc_stat() -> list[int]:
    try:
        return [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except OSError:
        return []


class Probe:
    """How busy the machine was while a measurement ran: load average, steal, busy CPUs."""

    def __enter__(self) -> "Probe":
        self.s0, self.t0 = _proc_stat(), time.monotonic()
        return self

    def __exit__(self, *exc) -> None:
        s1 = _proc_stat()
        self.result = {"load_avg_1m": round(os.getloadavg()[0], 2), "wall_s": round(time.monotonic() - self.t0, 1)}
        if self.s0 and s1:
            d = [b - a for a, b in zip(self.s0, s1)]
            total = sum(d) or 1
            idle = d[3] + (d[4] if len(d) > 4 else 0)
            self.result["steal_pct"] = round(100.0 * (d[7] if len(d) > 7 else 0) / total, 1)
            self.result["busy_pct"] = round(100.0 * (total - idle) / total, 1)


_summary = bench_floor.summary
_cpus_for, _echo, _ping = bench_floor.cpus_for, bench_floor.echo, bench_floor.ping


# --- raw round trips -------------------------------------------------------------------------

def round_trip(transport: str, n: int, how: str, lowlatency: bool = True, spin_us: float = 0.0,
               router: bool = False) -> dict:
    """One raw round-trip measurement between two processes placed ``how``."""
    ping_cpus, echo_cpus = _cpus_for(how)
    row = {"transport": transport, "placement": how, "lowlatency": lowlatency, "spin_us": spin_us,
           "link": "router" if router else "peer"}
    helpers = []
    with Probe() as probe:
        try:
            if transport == "udp":
                port = procs.free_port()
                helpers.append(_echo("udp-echo", str(port), cpus=echo_cpus))
                res = _ping("udp-ping", str(port), str(n), cpus=ping_cpus)
            else:
                ep = f"tcp/127.0.0.1:{procs.free_port(socket.SOCK_STREAM)}"
                ll = ["--spin", repr(spin_us * 1e-6), "--lowlatency", "1" if lowlatency else "0"]
                if router:  # the router shares the pair's placement (the ping's CPU)
                    helpers.append(_echo("zenoh-router", ep, "--lowlatency", "1" if lowlatency else "0",
                                         cpus=ping_cpus, stdin=subprocess.PIPE))
                    time.sleep(0.5)
                    helpers.append(_echo("zenoh-echo", ep, "--client", *ll, cpus=echo_cpus))
                    res = _ping("zenoh-ping", ep, str(n), "--client", *ll, cpus=ping_cpus)
                else:
                    helpers.append(_echo("zenoh-echo", ep, "--listen", *ll, cpus=echo_cpus))
                    res = _ping("zenoh-ping", ep, str(n), *ll, cpus=ping_cpus)
        finally:
            for h in helpers:
                if h.stdin:
                    h.stdin.close()
            procs.stop_processes(helpers, grace=10.0)
    return {**row, **_summary(res["round_trips_s"]), "cpu_per_round_trip_us": res["cpu_per_round_trip_s"] * 1e6,
            "machine": probe.result}


def paced_floor(seconds: float) -> dict:
    """The bare lockstep exchange at --speed 1 (250 Hz, 20 ms quantum, one CPU, low-latency,
    blocking): two processes that only exchange. CPU of both [% of one core]: the floor
    under the idle-CPU targets, with no physics, control or MAVLink at all."""
    with Probe() as probe:
        r = bench_floor.paced(seconds)
    return {**r, "machine": probe.result}


def floor_exchange(n: int, receive: str = "bare", spin_us: float = 0.0) -> dict:
    """The lockstep exchange with no work (bench_floor.exchange), with the machine's load."""
    with Probe() as probe:
        r = bench_floor.exchange(n, receive, spin_us)
    return {**r, "machine": probe.result}


def round_trips(n: int) -> list[dict]:
    rows = []
    for how in ("same", "none", "split"):
        _progress(f"raw round trips, placement {how}: UDP, Zenoh default/low-latency x blocking/spin")
        rows.append(round_trip("udp", n, how))
        for ll in (False, True):
            for spin in (0.0, runconfig.DEFAULT_SPIN_US):
                rows.append(round_trip("zenoh", n, how, ll, spin))
    _progress("raw round trips through a router (all three on one CPU), default and low-latency")
    for ll in (False, True):
        rows.append(round_trip("zenoh", n, "same", ll, 0.0, router=True))
    return rows


# --- the stack --------------------------------------------------------------------------------

_STATE: list[str] = []


def _env() -> dict:
    """The bench's vehicles keep parameters and tlogs in a directory of their own (the user's
    saved parameters must not change what is measured)."""
    if not _STATE:
        _STATE.append(tempfile.mkdtemp(prefix="sil-bench-state-"))
    return {**os.environ, "XDG_STATE_HOME": _STATE[0]}


def _up_argv(options: dict) -> list[str]:
    """``sil up`` with ``options`` (by dest), written by the run configuration."""
    return [PY, "-m", "sil_tools", "up", *runconfig.argv(runconfig.UP, {
        "gcs_bind_port": 0, "api_bind_port": 0, "log_level": "WARNING", **options})]


def _up(options: dict, ports: dict, log: Path | None = None) -> subprocess.Popen:
    argv = _up_argv({"gcs_port": ports["gcs"], "api_port": ports["api"], "truth_port": ports["truth"],
                     "zenoh_port": ports["zenoh"], **options})
    out = open(log, "wb") if log else subprocess.DEVNULL
    return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT if log else None,
                            env=_env())


def _ports() -> dict:
    return {"gcs": procs.free_port(), "api": procs.free_port(), "truth": procs.free_port(),
            "zenoh": procs.free_port(socket.SOCK_STREAM)}


def _children(up: subprocess.Popen, timeout: float = 30.0) -> tuple[int, int]:
    """Pids of the (simulator, autopilot) ``sil up`` started."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        found = {}
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except (OSError, IndexError, ValueError):
                continue
            if ppid == up.pid and b"-m" in cmd:
                found[cmd[cmd.index(b"-m") + 1].decode()] = int(d.name)
        if "simulator" in found and "autopilot" in found:
            return found["simulator"], found["autopilot"]
        time.sleep(0.05)
    raise RuntimeError("sil up did not start its processes")


def _gcs(ports: dict, *argv: str) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "sil_tools.bench_gcs", "--api", str(ports["api"]), "--gcs", str(ports["gcs"]),
                             "--truth", str(ports["truth"]), *argv], stdout=subprocess.PIPE, text=True)


def full_stack(pin: str, windows: int, seconds: float, physics: float = runconfig.PHYSICS_RATE_HZ,
               control: float = runconfig.CONTROL_RATE_HZ, climb: float = 4.0,
               spin_us: float = runconfig.DEFAULT_SPIN_US, estimator: str | None = None) -> dict:
    """``sil up --speed 0`` flown by an external ground station: RTF per window, exchange, and
    the CPU both processes used per control period over the windows (all threads, /proc):
    what the stack spends beside the floor's exchange and work, whatever else the machine runs."""
    ports = _ports()
    fd, stats_name = tempfile.mkstemp(suffix=".json")
    os.close(fd)
    stats = Path(stats_name)
    ext = {"speed": 0.0, "pin": pin, "physics_rate": physics, "control_rate": control,
           "stats_file": str(stats), "spin_us": spin_us, **({"estimator": estimator} if estimator else {})}
    hz = os.sysconf("SC_CLK_TCK")
    cpu, out = None, ""
    with Probe() as probe:
        up = _up(ext, ports)
        gcs = _gcs(ports, "--windows", str(windows), "--seconds", repr(seconds), "--climb", repr(climb))
        try:
            kids = _children(up)
            gcs.stdout.readline()  # measuring from here: the CPU of both processes over the windows
            c0, th0, t0 = {p: _cpu_ticks(p) for p in kids}, {p: _thread_ticks(p) for p in kids}, time.monotonic()
            out, _ = gcs.communicate(timeout=120 + windows * seconds * 2)
            c1, th1, t1 = {p: _cpu_ticks(p) for p in kids}, {p: _thread_ticks(p) for p in kids}, time.monotonic()
            cpu = (c0, c1, th0, th1, t1 - t0)
        except (OSError, IndexError, ValueError):  # a process gone (/proc): no CPU figures
            pass
        finally:
            if gcs.poll() is None:
                gcs.kill()
            procs.stop_processes([up], grace=20.0)
    res = json.loads(out.strip().splitlines()[-1]) if gcs.returncode == 0 and out.strip() else None
    st = json.loads(stats.read_text()) if stats.exists() and stats.stat().st_size else {}
    stats.unlink(missing_ok=True)
    if res is None:
        raise RuntimeError(f"full stack ({pin}): the ground station failed")
    w = res["windows"]
    per_period = None
    if cpu is not None and res.get("rtf_all_windows"):
        c0, c1, th0, th1, dt = cpu
        periods = res["rtf_all_windows"] * control * dt  # control periods flown while the CPU was counted
        per_period = {"periods": periods}
        for role, p in zip(("simulator", "autopilot"), kids):
            per_period[role + "_us"] = (c1[p] - c0[p]) / hz / periods * 1e6
            per_period[role + "_threads_us"] = {k: round((v - th0[p].get(k, 0)) / hz / periods * 1e6, 1)
                                                 for k, v in th1[p].items() if v > th0[p].get(k, 0)}
        per_period["both_us"] = per_period["simulator_us"] + per_period["autopilot_us"]
    return {"placement": pin, "spin_us": spin_us, "physics_hz": physics, "control_hz": control, "windows_rtf": w,
            "estimator": estimator or DEFAULT_ESTIMATOR,
            "cpu_per_period": per_period,
            "median_rtf": sorted(w)[len(w) // 2], "worst_rtf": min(w),
            "messages_per_s": res["messages_per_s"],
            "exchange_median_us": st.get("exchange_wait_median_us"),
            "exchange_p99_us": st.get("exchange_wait_p99_us"), "machine": probe.result}


def _cpu_ticks(pid: int) -> int:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(f[11]) + int(f[12])  # utime + stime of every thread [clock ticks]


def _thread_ticks(pid: int) -> dict[str, int]:
    out: dict[str, int] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            raw = (task / "stat").read_text()
        except OSError:
            continue
        name = raw[raw.index("(") + 1:raw.rindex(")")]
        f = raw.rsplit(")", 1)[1].split()
        out[name] = out.get(name, 0) + int(f[11]) + int(f[12])
    return out


def _tree(pid: int) -> list[int]:
    """``pid`` and every process descended from it."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += [c for c, pp in parent.items() if pp == p]
    return out


def _tree_ticks(pids: list[int]) -> dict[int, int]:
    out = {}
    for p in pids:
        with contextlib.suppress(OSError, IndexError, ValueError):
            out[p] = _cpu_ticks(p)
    return out


def idle_cpu(seconds: float, armed: bool, estimator: str | None = None) -> dict:
    """``sil up --speed 1``: CPU of both processes, and of the whole process tree (``sil up``
    itself and every child), [% of one core] while a GCS reads along."""
    ports = _ports()
    hz = os.sysconf("SC_CLK_TCK")
    with Probe() as probe:
        up = _up({"speed": 1.0, **({"estimator": estimator} if estimator else {})}, ports)
        gcs = _gcs(ports, "--hold", repr(seconds + 30.0), *([] if armed else ["--no-takeoff", "--climb", "1"]))
        try:
            kids = _children(up)
            line = gcs.stdout.readline()  # ready: taken off and climbed (or just connected)
            if not line:
                raise RuntimeError("idle CPU: the ground station failed")
            time.sleep(1.0)
            tree = _tree(up.pid)
            c0 = {p: _cpu_ticks(p) for p in kids}
            th0 = {p: _thread_ticks(p) for p in kids}
            tr0 = _tree_ticks(tree)
            t0 = time.monotonic()
            time.sleep(seconds)
            dt = time.monotonic() - t0
            c1 = {p: _cpu_ticks(p) for p in kids}
            th1 = {p: _thread_ticks(p) for p in kids}
            tr1 = _tree_ticks(tree)
        finally:
            gcs.kill()
            gcs.wait()
            procs.stop_processes([up], grace=20.0)
    pct = {p: 100.0 * (c1[p] - c0[p]) / hz / dt for p in kids}
    threads = {}
    for role, p in zip(("simulator", "autopilot"), kids):
        threads[role] = {k: round(100.0 * (v - th0[p].get(k, 0)) / hz / dt, 2) for k, v in th1[p].items()
                         if v - th0[p].get(k, 0) > 0}
    tree_pct = 100.0 * sum(tr1[p] - tr0[p] for p in tr1 if p in tr0) / hz / dt
    return {"armed": armed, "estimator": estimator or DEFAULT_ESTIMATOR, "seconds": seconds,
            "simulator_pct": pct[kids[0]], "autopilot_pct": pct[kids[1]],
            "total_pct": sum(pct.values()), "tree_pct": tree_pct, "tree_processes": len(tree),
            "threads_pct": threads, "machine": probe.result}


def startup() -> dict:
    """Wall seconds from starting ``sil up`` to the autopilot's first HEARTBEAT (warm cache)."""
    from pymavlink import mavutil

    ports = _ports()
    link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['api']}", source_system=255)
    with Probe() as probe:
        t0 = time.monotonic()
        up = _up({"speed": 1.0}, ports)
        try:
            hb = None
            while hb is None and time.monotonic() - t0 < 60:
                hb = link.recv_match(type="HEARTBEAT", blocking=True, timeout=0.05)
                if hb is not None and hb.get_srcComponent() != 1:
                    hb = None
            s = time.monotonic() - t0
        finally:
            procs.stop_processes([up], grace=20.0)
            link.close()
    if hb is None:
        raise RuntimeError("startup: no heartbeat")
    return {"first_heartbeat_s": s, "machine": probe.result}


def compile_times() -> dict:
    """Cold compile of the hot path (an empty cache), then a warm start's import."""
    if not jit.ENABLED:
        return {"skipped": jit.REASON}
    with tempfile.TemporaryDirectory(prefix="sil-bench-jit-") as d, Probe() as probe:
        env = {**os.environ, "SIL_JIT_CACHE": d}
        t0 = time.monotonic()
        subprocess.run([PY, "-m", "sil_tools", "warm"], env=env, check=True, capture_output=True)
        cold = time.monotonic() - t0
        size = sum(f.stat().st_size for f in Path(d).rglob("*") if f.is_file())
    return {"cold_warm_s": cold, "cache_bytes": size, "machine": probe.result}


def hot_path(quick: bool) -> dict:
    out = {}
    for label, env in (("compiled", {}), ("plain", {"SIL_JIT": "0"})):
        if label == "compiled" and not jit.ENABLED:
            continue
        with Probe() as probe:
            r = subprocess.run([PY, "-m", "sil_tools.bench_hot", *(["--quick"] if quick else [])],
                               env={**os.environ, **env}, capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            raise RuntimeError(f"hot path ({label}): {r.stderr.strip().splitlines()[-1:]}")
        out[label] = {**json.loads(r.stdout), "machine": probe.result}
    return out


class _NotOnTime(Exception):
    """A capacity run that could not even start every vehicle."""


def vehicles_at_real_time(n: int, wall_seconds: float, armed: bool = True, estimator: str | None = None) -> dict:
    """N vehicles at --speed 1, hovering (or disarmed on the ground): does every sim clock
    keep within 1 % of the wall?"""
    from pymavlink import mavutil

    from sil_tools.bench_gcs import arm_and_take_off

    _progress(f"vehicles: {n} at --speed 1, {'hovering' if armed else 'disarmed'} {wall_seconds:g} s"
              + (f", --estimator {estimator}" if estimator else ""))
    api, truth = procs.free_port_range(n), procs.free_port_range(n)
    zen = procs.free_port_range(n, socket.SOCK_STREAM)
    failed = None
    with contextlib.suppress(_NotOnTime), Probe() as probe:
        proc = subprocess.Popen(_up_argv({"vehicles": n, "speed": 1.0, "api_port": api, "truth_port": truth,
                                          "zenoh_port": zen, "gcs_port": procs.free_port(),
                                          **({"estimator": estimator} if estimator else {})}),
                                stdout=subprocess.DEVNULL, env=_env())
        links = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{api + k}", source_system=255) for k in range(n)]
        obs = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{truth + k}", source_system=254) for k in range(n)]
        try:
            for k, link in enumerate(links):
                if link.wait_heartbeat(timeout=120) is None:
                    raise RuntimeError(f"vehicle {k + 1} sent no heartbeat")
            try:
                for k, link in enumerate(links if armed else ()):
                    arm_and_take_off(link, k + 1)
            except RuntimeError as e:  # too many for this machine: some never got going
                _progress(f"  {e}: these vehicles do not keep up")
                failed = str(e)
                raise _NotOnTime from None
            # the climb; disarmed, the start's load over (every vehicle's Python imports on the
            # same CPUs: a quiescent clock that fell behind then catches up, faster than the wall)
            time.sleep(4.0 if armed else 10.0)

            def newest(o):
                """Drain the truth socket; (wall, time_boot_ms) of its newest sample, or None.
                Read after a full drain, a clock is never a stale sample of a backlog (a
                starved reader would otherwise see sim time leap when it catches up)."""
                ms = None
                for m in iter(o.recv_msg, None):
                    if m.get_type() == "LOCAL_POSITION_NED":
                        ms = m.time_boot_ms
                return None if ms is None else (time.monotonic(), ms)

            def drain_links() -> None:
                for link in links:
                    while link.recv_msg() is not None:
                        pass

            # every stream drained and its backlog dropped first: a socket left unread while the
            # vehicles started holds old samples (a full buffer drops the new ones); then each
            # vehicle's clock as its samples arrive over the window, (arrival wall time, sim
            # time), and the rate is the least-squares slope through them all: two end points
            # alone would move it by their own jitter (a quiescent vehicle's truth comes in
            # bursts, every vehicle's reader is late by what the others' draining took)
            for o in obs:
                newest(o)
            drain_links()
            clocks: list[list] = [[] for _ in range(n)]
            t0 = time.monotonic()
            while time.monotonic() - t0 < wall_seconds:
                for k, o in enumerate(obs):
                    c = newest(o)
                    if c is not None:
                        clocks[k].append(c)
                drain_links()
                time.sleep(0.005)
            if any(len(c) < 10 or c[-1][0] - c[0][0] < 0.5 * wall_seconds for c in clocks):
                raise RuntimeError("a truth stream stopped")
        finally:
            proc.terminate()
            proc.wait(timeout=60)
            for c in links + obs:
                c.close()
    if failed is not None:
        return {"vehicles": n, "armed": armed, "min_sim_over_wall": 0.0, "max_sim_over_wall": None,
                "on_time": False, "failed": failed, "machine": probe.result}
    ratios = [_slope(c) for c in clocks]
    _progress(f"  sim s per wall s: slowest vehicle {min(ratios):.3f}, fastest {max(ratios):.3f}")
    return {"vehicles": n, "armed": armed, "estimator": estimator or DEFAULT_ESTIMATOR,
            "min_sim_over_wall": min(ratios), "max_sim_over_wall": max(ratios),
            "sim_over_wall": [round(r, 4) for r in ratios],
            "on_time": 0.99 <= min(ratios) and max(ratios) <= 1.01,
            "machine": probe.result}


def _slope(clock: list) -> float:
    """Sim seconds per wall second: the least-squares slope of (wall s, time_boot_ms) pairs."""
    w = [a for a, _ in clock]
    s = [b / 1000.0 for _, b in clock]
    mw, ms = sum(w) / len(w), sum(s) / len(s)
    return sum((a - mw) * (b - ms) for a, b in zip(w, s)) / sum((a - mw) ** 2 for a in w)


def capacity(target: int, wall_seconds: float, quick: bool, armed: bool = True,
             estimator: str | None = None) -> dict:
    """The target count; if it falls behind, halve the interval down to the largest that keeps up."""
    runs = [vehicles_at_real_time(target, wall_seconds, armed, estimator)]
    if not runs[0]["on_time"] and not quick:
        lo, hi = 0, target
        for _ in range(3):
            mid = (lo + hi) // 2
            if mid <= lo:
                break
            r = vehicles_at_real_time(mid, wall_seconds, armed, estimator)
            runs.append(r)
            lo, hi = (mid, hi) if r["on_time"] else (lo, mid)
    ok = [r["vehicles"] for r in runs if r["on_time"]]
    return {"runs": runs, "largest_on_time": max(ok) if ok else 0, "tried": target, "armed": armed,
            "estimator": estimator or DEFAULT_ESTIMATOR}


# --- the run ----------------------------------------------------------------------------------

def run(args) -> dict:
    quick = args.quick
    seconds = 2.0 if quick else args.seconds
    windows = 2 if quick else 5
    m = machine()
    if getattr(args, "label", None):
        m["label"] = args.label
    m["label"] = bench_runs.label(m)
    res: dict = {"machine": m,
                 "settings": {"quick": quick, "seconds": seconds, "windows": windows, "estimator": DEFAULT_ESTIMATOR,
                              "spin_us": runconfig.DEFAULT_SPIN_US, "pace_quantum_ms": runconfig.PACE_QUANTUM_MS}}
    _progress(f"machine: {res['machine']['cpu_model']}, {res['machine']['cpus']} CPUs, "
              f"{res['machine']['virtualization']}; {jit.summary()}")
    if jit.ENABLED and not jit.is_warm():
        _progress("warming the hot path's cache first (sil warm)")
        subprocess.run([PY, "-m", "sil_tools", "warm"], check=True, capture_output=True)
    _progress("startup: sil up -> first HEARTBEAT")
    res["startup"] = startup()
    n_floor = 2000 if quick else 10000
    _progress(f"floor: the bare lockstep exchange ({n_floor} exchanges), before the full stack")
    floor = {"exchange_runs": [floor_exchange(n_floor)]}
    _progress(f"full stack at the defaults (--pin same), {windows} windows of {seconds:g} s")
    res["full_stack"] = {"same": full_stack("same", windows, seconds)}
    _progress("floor: the bare exchange again, after the full stack; the compiled work; UDP; the stack's receiver")
    floor["exchange_runs"].append(floor_exchange(n_floor))
    with Probe() as probe:
        floor["work"] = bench_floor.compiled_work(quick)
    floor["work"]["machine"] = probe.result
    floor["udp"] = round_trip("udp", n_floor, "same")
    floor["link_runs"] = [floor_exchange(n_floor, "link", 0.0), floor_exchange(n_floor, "link", runconfig.DEFAULT_SPIN_US)]
    res["floor"] = floor
    for how in ("none", "split"):
        _progress(f"full stack, --pin {how}")
        res["full_stack"][how] = full_stack(how, 2 if not quick else 1, seconds)
    _progress(f"full stack at the defaults but --estimator truth (the default is {DEFAULT_ESTIMATOR}), "
              f"{windows} windows of {seconds:g} s")
    res["full_stack"]["truth"] = full_stack("same", windows, seconds, estimator="truth")
    _progress("full stack, --pin same --spin-us 0 (every receive blocks)")
    res["full_stack"]["same-spin0"] = full_stack("same", 2 if not quick else 1, seconds, spin_us=0.0)
    _progress("hot path: per-step costs and the in-process loop, compiled and plain Python")
    res["hot_path"] = hot_path(quick)
    _progress("sil up --speed 1: CPU while hovering, and while disarmed")
    idle_s = 5.0 if quick else 20.0
    bare = paced_floor(idle_s)  # the floor of the idle targets, just before them
    res["idle_cpu"] = {"bare_exchange": bare, "hovering": idle_cpu(idle_s, True), "disarmed": idle_cpu(idle_s, False),
                       "disarmed_truth": idle_cpu(idle_s, False, "truth")}
    res["round_trips"] = round_trips(300 if quick else 2000)
    if not quick:
        _progress("cold compile of the hot path (empty cache)")
        res["compile"] = compile_times()
    if args.vehicles:
        n_v, wall_v = (min(args.vehicles, 4), 4.0) if quick else (args.vehicles, 8.0)
        res["capacity_disarmed"] = capacity(n_v, wall_v, quick, armed=False, estimator="truth")  # quiescent
        res["capacity"] = capacity(n_v, wall_v, quick, armed=True)
    res["ceiling"] = floor_of(res)  # derived (the report recomputes it from the floor): exchange, work, ceiling
    res["verdicts"] = verdicts(res)
    return res


def format_summary(res: dict) -> str:
    fl = floor_of(res)
    lines = []
    if fl:
        lines += [f"floor ({res['machine']['label']}): exchange {fl['exchange_us']:.0f} us + compiled work "
                  f"{fl['work_us']:.1f} us per period -> ceiling {fl['ceiling_rtf']:.1f}x real time", ""]
    lines += ["| target | wanted | measured | reached |", "|---|---|---|---|"]
    for v in res["verdicts"]:
        lines.append(f"| {v['what']} | {v['wanted']} | {show(v['target'], v['value'])} | "
                     f"{'-' if v['reached'] is None else ('**yes**' if v['reached'] else 'no')} |")
    return "\n".join(lines)


def register(sub) -> None:
    p = sub.add_parser("bench", help="measure every performance target of the stack side by side",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", metavar="FILE",
                   help="also keep the results in the bench file FILE (e.g. docs/bench.json): this machine's "
                        "run replaces the run of the same machine label there, other machines' runs stay")
    p.add_argument("--label", metavar="TEXT", default=None,
                   help="this machine's label in the bench file (default: CPU model, CPU count, VM or not, kernel)")
    p.add_argument("--quick", action="store_true", help="short runs, few repeats (a smoke test)")
    p.add_argument("--seconds", type=runconfig.positive_float, default=8.0,
                   help="wall seconds per full-stack window (default: 8)")
    p.add_argument("--vehicles", type=runconfig.whole_number(0, 254, "vehicle count"), default=30,
                   help="vehicles to run at --speed 1 (if they fall behind, fewer are tried to find "
                        "how many keep up); 0 = skip (default: 30)")
    p.set_defaults(run=main)
    bsub = p.add_subparsers(dest="bench_command", metavar="COMMAND")
    r = bsub.add_parser("report", help="render docs/performance.md from a `sil bench --json` file",
                        description="Render the performance page from a bench file: every machine's run.")
    r.add_argument("results", metavar="FILE", help="the bench file `sil bench --json FILE` keeps")
    r.add_argument("-o", "--output", default=None, metavar="FILE",
                   help="write the page here (default: stdout), e.g. docs/performance.md")
    r.set_defaults(run=report_main)


def main(args) -> int:
    if args.json:  # a file that is there but is no bench file: refuse before measuring anything
        try:
            bench_runs.load(args.json, missing_ok=True)
        except bench_runs.BenchFileError as e:
            runconfig.fail("sil bench", str(e))
        if not Path(args.json).resolve().parent.is_dir():
            runconfig.fail("sil bench", f"cannot write {args.json}: no such directory")
    if args.label is not None and not args.label.strip():
        runconfig.fail("sil bench", "--label: empty")
    try:
        res = run(args)
    except (RuntimeError, subprocess.CalledProcessError, subprocess.TimeoutExpired) as e:
        print(f"sil bench: error: {e}", file=sys.stderr)
        return 1
    print(format_summary(res))
    if args.json:
        try:
            data = bench_runs.merge(bench_runs.load(args.json, missing_ok=True), res)
        except bench_runs.BenchFileError as e:  # changed under us while measuring: keep the run
            data = {"runs": [res]}
            args.json = args.json + ".new"
            print(f"sil bench: {e}; this run written to {args.json}", file=sys.stderr)
        try:
            Path(args.json).write_text(json.dumps(data, indent=1))
        except OSError as e:  # the measurements are not lost: written beside the temp files
            fallback = Path(tempfile.mkstemp(prefix="sil-bench-", suffix=".json")[1])
            fallback.write_text(json.dumps(data, indent=1))
            print(f"sil bench: error: cannot write {args.json}: {e.strerror or e}; written to {fallback}",
                  file=sys.stderr)
            return 1
        _progress(f"{args.json}: {len(data['runs'])} machine(s), this one labelled {res['machine']['label']!r}")
    return 0


def report_main(args) -> int:
    try:
        res = bench_runs.load(args.results)
    except bench_runs.BenchFileError as e:
        runconfig.fail("sil bench report", str(e))
    text = perfdoc.render(res, args.results)
    if args.output:
        Path(args.output).write_text(text)
    else:
        sys.stdout.write(text)
    return 0
