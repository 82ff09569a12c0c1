"""``sil bench report``: docs/performance.md rendered from a ``sil bench --json`` run.

Every number on the page comes from the run's JSON (the machine, the date, the load while
each measurement ran); the text around them says how to read them and what was decided.
"""

from __future__ import annotations

from sil_tools.bench_targets import TARGETS, measured

# The numbers that opened issue 10 (2-core x86_64 VM, quiet), next to comparable stacks.
ISSUE_ANCHORS = [
    ("full stack, `sil bench --quick`, GCS connected (three runs)", "4.7x, 4.4x, 3.4x", "full_stack_rtf"),
    ("raw Zenoh round trip (spin 300 us), median", "669, 198, 231 us", "zenoh_spin_none"),
    ("`sil up --speed 0` flown from outside, hovering, 8 s", "5.8x default; 11.7x `--pin same`; 4.5x "
     "`--pin split`; 3.2x `--spin-us 0`", "full_stack_placements"),
    ("two-process ping-pong, plain UDP, blocking", "110 us unpinned, 8 us on one CPU", "udp"),
    ("Zenoh ping-pong, blocking", "428 us unpinned; 205 us lowlatency; 66 us one CPU; 36 us (p99 113) "
     "one CPU + lowlatency", "zenoh_blocking"),
    ("`sil up --speed 1`, disarmed", "45 % of one core (sim 23 %, autopilot 21 %)", "idle_disarmed"),
    ("`sil up --vehicles N --speed 1`, slowest sim clock / wall", "N = 6: 1.000; N = 8: 0.86-0.94", "vehicles"),
    ("plant RK4 step, numba `@njit(cache=True)` from Python", "1.4 us (plain floats: 8-9 us)", "plant"),
]
EXTERNAL_ANCHORS = [
    ("PX4 SITL with Gazebo (two processes, lockstep)", "6-10x real time"),
    ("PX4 SIH in SITL (the plant inside the autopilot process)", "30-50x real time"),
    ("ArduPilot autotest (requests 100x)", "~25x on average"),
]


def _f(v, nd: int = 1, unit: str = "") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v}{unit}"
    return f"{v:.{nd}f}{unit}"


def _load(m: dict | None) -> str:
    if not m:
        return "-"
    parts = [f"load {m.get('load_avg_1m', '-')}"]
    if "steal_pct" in m:
        parts.append(f"steal {m['steal_pct']} %")
    if "busy_pct" in m:
        parts.append(f"busy {m['busy_pct']} %")
    return ", ".join(parts)


def _rt(res: dict, transport: str, how: str, ll: bool | None = None, spin: float | None = None,
        link: str = "peer") -> dict | None:
    for r in res.get("round_trips", []):
        if (r["transport"] == transport and r["placement"] == how and r["link"] == link
                and (ll is None or r["lowlatency"] == ll) and (spin is None or (r["spin_us"] > 0) == (spin > 0))):
            return r
    return None


def _this_run(res: dict, key: str) -> str:
    fs = res.get("full_stack", {})
    if key == "full_stack_rtf":
        s = fs.get("same")
        secs = res.get("settings", {}).get("seconds", 8.0)
        return "-" if not s else ", ".join(f"{w:.1f}x" for w in s["windows_rtf"]) + f" (`--pin same`, {secs:g} s windows)"
    if key == "zenoh_spin_none":
        r = _rt(res, "zenoh", "none", True, 300.0)
        return "-" if not r else f"{r['median_us']:.0f} us unpinned (low-latency)"
    if key == "full_stack_placements":
        parts = [f"{fs[h]['median_rtf']:.1f}x `--pin {h}`" for h in ("same", "none", "split") if h in fs]
        if "same-spin0" in fs:
            parts.append(f"{fs['same-spin0']['median_rtf']:.1f}x `--spin-us 0`")
        return "; ".join(parts) or "-"
    if key == "udp":
        a, b = _rt(res, "udp", "none"), _rt(res, "udp", "same")
        return "-" if not (a and b) else f"{a['median_us']:.0f} us unpinned, {b['median_us']:.0f} us on one CPU"
    if key == "zenoh_blocking":
        d, lw, s, ls = (_rt(res, "zenoh", "none", False, 0.0), _rt(res, "zenoh", "none", True, 0.0),
                        _rt(res, "zenoh", "same", False, 0.0), _rt(res, "zenoh", "same", True, 0.0))
        if not all((d, lw, s, ls)):
            return "-"
        return (f"{d['median_us']:.0f} us unpinned; {lw['median_us']:.0f} us lowlatency; {s['median_us']:.0f} us "
                f"one CPU; {ls['median_us']:.0f} us (p99 {ls['p99_us']:.0f}) one CPU + lowlatency")
    if key == "idle_disarmed":
        d = res.get("idle_cpu", {}).get("disarmed")
        return "-" if not d else (f"{d['total_pct']:.1f} % (sim {d['simulator_pct']:.1f} %, "
                                  f"autopilot {d['autopilot_pct']:.1f} %)")
    if key == "vehicles":
        cap = res.get("capacity")
        if not cap:
            return "-"
        return "; ".join(f"N = {r['vehicles']}: {r['min_sim_over_wall']:.3f}" for r in cap["runs"])
    if key == "plant":
        hp = res.get("hot_path", {})
        c, p = hp.get("compiled", {}), hp.get("plain", {})
        return (f"one control period (4 RK4 steps + motors + ground): {_f(c.get('plant_period_us'))} us compiled, "
                f"{_f(p.get('plant_period_us'))} us plain")
    return "-"


def render(res: dict, source: str = "docs/bench.json") -> str:
    m = res["machine"]
    hp = res.get("hot_path", {})
    comp, plain = hp.get("compiled", {}), hp.get("plain", {})
    out = [
        "# Performance: what a lockstep step costs, and what bounds it",
        "",
        f"<!-- Generated by `sil bench report {source} -o docs/performance.md` from a "
        f"`sil bench --json {source}` run; do not edit by hand. -->",
        "",
        "`sil bench` measures every target below side by side in one run on one machine and "
        "prints a verdict per target; `--json FILE` keeps the numbers, `sil bench report FILE` "
        "renders this page from them. The machines these run on are shared and noisy: each "
        "measurement carries the load average, steal and busy time of the whole machine while it "
        "ran, and a number taken on a busy machine is a lower bound of what a quiet one gives.",
        "",
        "## The machine",
        "",
        "| date (UTC) | CPU | CPUs (allowed, quota) | kernel | virtualization | Python | Zenoh | hot path |",
        "|---|---|---|---|---|---|---|---|",
        f"| {m['date_utc']} | {m['cpu_model']} | {m['cpus']} ({m['cpus_allowed']}, "
        f"{m['cpu_quota'] if m.get('cpu_quota') else 'no quota'}) | {m['kernel']} | {m['virtualization']} | "
        f"{m['python']} | {m['eclipse_zenoh']} | {m['hot_path']['compiler']} |",
        "",
        f"Load average when the run started: {', '.join(f'{v:.2f}' for v in m['load_avg_at_start'])}.",
        "",
        "## Against the targets",
        "",
        "| target | wanted | measured | reached |",
        "|---|---|---|---|",
    ]
    for key, value in measured(res).items():
        what, wanted, ok = TARGETS[key]
        reached = "-" if value is None else ("**yes**" if ok(value) else "no")
        out.append(f"| {what} | {wanted} | {_f(value, 2 if 'over' in key else 1)} | {reached} |")
    out += [
        "",
        "## Anchors: where this started, and comparable stacks",
        "",
        "| measurement | issue 10 (2-core VM, quiet, before) | this run |",
        "|---|---|---|",
    ]
    for what, before, key in ISSUE_ANCHORS:
        out.append(f"| {what} | {before} | {_this_run(res, key)} |")
    out += ["", "| comparable stack | real-time factor |", "|---|---|"]
    out += [f"| {a} | {b} |" for a, b in EXTERNAL_ANCHORS]

    fs = res.get("full_stack", {})
    if fs:
        out += [
            "",
            "## Full stack: `sil up --speed 0` flown from outside",
            "",
            "A ground-station process reads and parses every message on the GCS link, the API "
            "link and the truth stream (what QGroundControl, a MAVSDK script and an observer "
            "read), arms, takes off and hovers; the real-time factor of a window is the slope of "
            "the truth stream's sim time against the wall time its samples arrived. 1 kHz physics, "
            "250 Hz control.",
            "",
            "| `sil up` | windows [sim s / wall s] | median | worst | exchange median [us] | p99 [us] | "
            "telemetry read [msg/s] | machine |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for how, label in (("same", "defaults (`--pin same`)"), ("none", "`--pin none`"),
                           ("split", "`--pin split`"), ("same-spin0", "`--spin-us 0`")):
            r = fs.get(how)
            if r:
                out.append(f"| {label} | {', '.join(f'{w:.1f}' for w in r['windows_rtf'])} | {r['median_rtf']:.1f} | "
                           f"{r['worst_rtf']:.1f} | {_f(r['exchange_median_us'])} | {_f(r['exchange_p99_us'])} | "
                           f"{r['messages_per_s']:.0f} | {_load(r['machine'])} |")
        best = max((h for h in ("same", "none", "split") if h in fs), key=lambda h: fs[h]["median_rtf"])
        out += [
            "",
            "`same` (the default) puts the simulator and the autopilot, and every Zenoh thread of "
            "both, on one CPU; pairs go round-robin over the CPUs `sil up` may use (its affinity "
            "mask: `taskset`, `docker --cpuset-cpus`, cgroup cpusets; at most as many as a cgroup "
            "CPU quota rounds up to). The exchange is serial (the simulator waits while the "
            "autopilot computes and the other way round), and a wake-up that crosses CPUs costs "
            "~50 us per hop on a VM; what a second CPU can buy is the overlap of each process's "
            "MAVLink work (telemetry, truth stream) with the other's step. On the 2-core VM of "
            "issue 10 (quiet) `same` gave 11.7x against 4.5x `split`; in this run the fastest "
            f"placement was `{best}`.",
        ]
    if comp or plain:
        rows = [("plant: one control period, calm (4 RK4 steps, motors, ground)", "plant_period_us"),
                ("plant: one control period, moderate world (wind, turbulence)", "plant_period_moderate_us"),
                ("state filter step", "state_filter_us"), ("controller step (backstepping cascade)", "controller_step_us")]
        out += [
            "",
            "## Hot path: compiled (numba) against plain Python, the same source",
            "",
            "| measurement | compiled | plain Python | plain / compiled |",
            "|---|---|---|---|",
        ]
        for what, key in rows:
            c, p = comp.get(key), plain.get(key)
            out.append(f"| {what} [us] | {_f(c, 2)} | {_f(p, 2)} | {_f(p / c if c and p else None)} |")
        for k in ("state_encode", "state_decode", "actuator_encode", "actuator_decode"):
            c, p = comp.get("codec_us", {}).get(k), plain.get("codec_us", {}).get(k)
            out.append(f"| codec: {k.replace('_', ' ')} [us] | {_f(c, 2)} | {_f(p, 2)} | - |")
        for w in ("calm", "moderate"):
            key = f"in_process_helix_{w}_rtf"
            c, p = comp.get(key), plain.get(key)
            out.append(f"| in-process loop, helix, {w} world [sim s / wall s] | {_f(c)} | {_f(p)} | "
                       f"{_f(c / p if c and p else None)} (speed-up) |")
        out.append(f"| import of the hot modules (numba, cache load) [s] | {_f(comp.get('import_s'), 2)} | "
                   f"{_f(plain.get('import_s'), 2)} | - |")
        cm = res.get("compile", {})
        if cm.get("cold_warm_s"):
            out.append(f"| cold compile of every kernel, empty cache (`sil warm`) [s] | {cm['cold_warm_s']:.1f} | - | - |")
            out.append(f"| compiled-code cache on disk [kB] | {cm['cache_bytes'] / 1024:.0f} | - | - |")
        out += ["", f"Machine while measured: compiled {_load(comp.get('machine'))}; plain {_load(plain.get('machine'))}."]
    idle = res.get("idle_cpu", {})
    if idle:
        out += [
            "",
            "## Idle CPU: `sil up --speed 1`",
            "",
            "CPU time of both processes (all their threads, from /proc) while a ground station "
            "reads along, in % of one core.",
            "",
            "| vehicle | simulator | autopilot | both | busiest threads | machine |",
            "|---|---|---|---|---|---|",
        ]
        for label in ("hovering", "disarmed"):
            r = idle.get(label)
            if not r:
                continue
            th = []
            for role in ("simulator", "autopilot"):
                top = sorted(r["threads_pct"].get(role, {}).items(), key=lambda kv: -kv[1])[:3]
                th.append(f"{role[:3]}: " + ", ".join(f"{k} {v:.1f}" for k, v in top))
            out.append(f"| {label} | {r['simulator_pct']:.1f} % | {r['autopilot_pct']:.1f} % | "
                       f"**{r['total_pct']:.1f} %** | {'; '.join(th)} | {_load(r['machine'])} |")
    cap = res.get("capacity")
    if cap:
        out += ["", "## Vehicles at `--speed 1`", "",
                "`sil up --vehicles N --speed 1`, every vehicle armed and hovering; the slowest "
                "vehicle's sim time against the wall time its truth samples arrived.", "",
                "| vehicles | slowest sim s / wall s | within 1 % | machine |", "|---|---|---|---|"]
        for r in cap["runs"]:
            out.append(f"| {r['vehicles']} | {r['min_sim_over_wall']:.3f} | {_f(r['on_time'])} | {_load(r['machine'])} |")
    rts = res.get("round_trips", [])
    if rts:
        out += ["", "## Raw round trips between two processes", "",
                "A state-sample-sized message and its echo, after a warm-up; `cpu` is the CPU time "
                "the pinging process (all its threads) used per round trip.", "",
                "| transport | link | low-latency | receive | placement | median [us] | p99 [us] | cpu [us] | machine |",
                "|---|---|---|---|---|---|---|---|---|"]
        for r in rts:
            recv = "-" if r["transport"] == "udp" else (f"spin {r['spin_us']:g} us" if r["spin_us"] else "blocking")
            ll = "-" if r["transport"] == "udp" else _f(r["lowlatency"])
            out.append(f"| {r['transport']} | {r['link']} | {ll} | {recv} | {r['placement']} | {r['median_us']:.0f} | "
                       f"{r['p99_us']:.0f} | {r['cpu_per_round_trip_us']:.0f} | {_load(r['machine'])} |")
    st = res.get("startup")
    if st:
        out += ["", f"Startup: `sil up` to the autopilot's first HEARTBEAT on a warm cache: "
                f"**{st['first_heartbeat_s']:.2f} s** ({_load(st['machine'])})."]
    out += bounds(res)
    out += ["", *WHAT_WAS_DONE, ""]
    return "\n".join(out)


def bounds(res: dict) -> list[str]:
    """What stands in the way of each target, computed from this run's numbers."""
    lines = []
    period_us = 4000.0  # one control period at 250 Hz [sim us]
    fs = res.get("full_stack", {}).get("same")
    rt = _rt(res, "zenoh", "same", True, 300.0) or _rt(res, "zenoh", "same", True, 0.0)
    if fs:
        per = period_us / fs["median_rtf"]
        lines.append(f"- **Full stack**: {fs['median_rtf']:.1f}x is {per:.0f} us of wall time per 4 ms "
                     f"period, for both processes on one CPU; 30x needs {period_us / 30:.0f} us.")
        if rt:
            lines.append(f"  The bare Zenoh round trip on one CPU (two processes doing nothing else) took "
                         f"{rt['median_us']:.0f} us median here, {rt['cpu_per_round_trip_us']:.0f} us of CPU on "
                         f"the pinging side alone: the exchange by itself allows at most "
                         f"{period_us / rt['median_us']:.0f}x, before any physics, control or MAVLink.")
    idle = res.get("idle_cpu", {}).get("hovering")
    if idle:
        per = idle["total_pct"] / 100.0 * 1e6 / 250.0
        lines.append(f"- **Idle CPU**: {idle['total_pct']:.1f} % of a core at --speed 1 is {per:.0f} us of CPU "
                     f"per period for both processes (run cold, between sleeps); 5 % needs 200 us, i.e. "
                     f"the same work that runs the full stack at 20x.")
        bare = res.get("idle_cpu", {}).get("bare_exchange")
        if bare:
            lines.append(f"  The bare exchange alone (two processes that only ping and echo at 250 Hz, paced the "
                         f"same way, on one CPU) costs {bare['total_pct']:.1f} % here: that much of the target is "
                         f"Zenoh's, before any physics, control or MAVLink.")
        lines.append(f"- **Vehicles at --speed 1**: one hovering pair costs {idle['total_pct']:.1f} % of a core, so "
                     f"the CPUs of this machine ({res['machine']['cpus']}) hold about "
                     f"{100.0 * res['machine']['cpus'] / max(idle['total_pct'], 0.1):.0f} pairs at best; 30 on 2 "
                     f"cores needs <= 6.7 % each.")
    hp = res.get("hot_path", {})
    c = hp.get("compiled", {})
    if c.get("in_process_helix_moderate_rtf"):
        per = period_us / c["in_process_helix_moderate_rtf"]
        body = c.get("plant_period_moderate_us", 0) + c.get("state_filter_us", 0) + c.get("controller_step_us", 0)
        lines.append(f"- **In-process**: {c['in_process_helix_moderate_rtf']:.0f}x is {per:.0f} us per period; the "
                     f"compiled arithmetic (plant, filter, cascade) is {body:.0f} us of it, the rest is the Python "
                     f"around it (commander, scripted pilot, wind and noise draws, codecs, recording).")
    if lines:
        lines = ["", "## What stands in the way (from this run's numbers)", ""] + lines
    return lines


WHAT_WAS_DONE = [
    "## What is on the lockstep path, and why",
    "",
    "- **Placement.** `sil up --pin same` (the default) pins each pair to one CPU; the mask is "
    "set by each process as the first thing it does (`--cpus`), so every thread Zenoh starts "
    "later inherits it (Linux's `sched_setaffinity(pid)` moves one thread only: pinning a "
    "running child from outside would miss its Zenoh threads, or race them). `--pin split` and "
    "`--pin none` are there to compare; docker-compose services get `cpuset` (docker/README.md).",
    "- **Zenoh low-latency transport, QoS off**, on both ends of the lockstep link: the "
    "publishing thread writes to the socket itself instead of handing over to a TX thread. The "
    "extension is negotiated per link as an AND: a peer or a router without it silently falls "
    "back to the normal transport, so `sil router` and docker/zenoh-router.json5 set it too. "
    "Through a router it measured no worse, and no clearly better, than without (see the "
    "router rows above): kept for one configuration everywhere. Batching does not apply "
    "(lockstep messages are `express`); FIFO receive on the loop's own thread beat callbacks.",
    "- **Spinning only where it pays.** The receive spins up to `--spin-us` only while the "
    "peer answers within the window; a simulator paced to the wall clock never spins and says "
    "so in each sample (`StateSample.paced`), so its autopilot blocks too. At `--speed 1` both "
    "processes sleep between bursts of periods: the simulator runs up to `--pace-quantum` "
    "(20 ms) ahead of the wall clock, then sleeps until on time; a run is bit-identical at "
    "any speed (tests/test_hot_path.py). The receive watchdog wakes at the wait's deadline, not "
    "every 20 ms.",
    "- **A compiled hot path, one source.** The plant's control period, the state filter and "
    "the cascade (reference model, command filters, backstepping laws, decoupling, mixer) are "
    "plain-float Python marked `@hot` (sil_runtime/jit.py): numba compiles them when it is "
    "installed (`cache=True`, no fastmath), the plain functions run otherwise (`SIL_JIT=0`). "
    "The tests check the laws through the same functions, and a test flies the same scenario "
    "both ways and compares the floats bit for bit. numba was chosen on the numbers in the "
    "hot-path table: the compiled plant is an order of magnitude cheaper, the cache loads in "
    "a fraction of a second, and numba ships wheels (x86_64 and aarch64 Linux, macOS arm64, "
    "Windows) so no compiler is needed; the price is ~200 MB installed (numba + llvmlite) "
    "and a one-off compile (`sil warm`, run by `make install` and the docker image).",
    "- **Wire codecs** are tuples (`StateSample`, `ActuatorCommand` are NamedTuples built with "
    "`tuple.__new__`) over fixed `struct` layouts; numba would not help there (the cost is "
    "Python object construction).",
    "",
    "## Reproduce",
    "",
    "```sh",
    "make install                       # venv, numba, sil warm",
    "sil bench --json docs/bench.json   # ~10 minutes on 2 cores; run it on a quiet machine",
    "sil bench report docs/bench.json -o docs/performance.md",
    "```",
]
