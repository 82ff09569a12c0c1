"""``sil bench``: where the time of a lockstep step goes, measured side by side in one run.

(a) raw UDP round trip between two Python processes; (b) raw Zenoh round trip with this
project's session, publisher and receiver settings; (c) the real stack's lockstep exchange
(simulator + autopilot processes, MAVLink streams on, a ground station connected);
(d) the same loop in-process without IPC; (e) per-step cost of the plant (one RK4 step)
and of the controller. Then the real-time factor (sim seconds per wall second) of the full
stack against physics and control rates. Ratios, not absolute numbers, are the result:
these machines are shared and noisy.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sil_contract import bus, cli
from sil_tools import procs

os.environ.setdefault("MAVLINK20", "1")


def _progress(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


def _summary(samples: list[float]) -> dict:
    s = sorted(samples)
    n = len(s)
    return {"n": n, "median_us": s[n // 2] * 1e6, "p99_us": s[min(n - 1, int(n * 0.99))] * 1e6}


def _echo_peer(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sil_tools.bench_echo", *argv])


def udp_round_trip(n: int) -> dict:
    port = procs.free_port()
    peer = _echo_peer("udp", str(port))
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(5.0)
            payload = bytes(bus.StateSample(0, 0.0, (0.0,) * 12, (0.0,) * 4).encode())
            for _ in range(100):  # until the peer is bound
                try:
                    s.sendto(payload, ("127.0.0.1", port))
                    s.settimeout(0.1)
                    s.recvfrom(2048)
                    break
                except OSError:
                    time.sleep(0.05)
            s.settimeout(5.0)
            out = []
            for _ in range(n):
                t0 = time.perf_counter()
                s.sendto(payload, ("127.0.0.1", port))
                s.recvfrom(2048)
                out.append(time.perf_counter() - t0)
            s.sendto(b"stop", ("127.0.0.1", port))
        return _summary(out)
    finally:
        peer.wait(timeout=10)


def zenoh_round_trip(n: int, spin: float) -> dict:
    import zenoh

    from sil_tools.bench_echo import PING, PONG

    ep = f"tcp/127.0.0.1:{procs.free_port(socket.SOCK_STREAM)}"
    peer = _echo_peer("zenoh", ep, repr(spin))
    try:
        time.sleep(0.3)
        with zenoh.open(bus.session_config(connect=[ep])) as session:
            pub = bus.lockstep_publisher(session, PING)
            rx = bus.LockstepReceiver(session, PONG, spin=spin)
            try:
                if not bus.wait_matching(pub, 10.0):
                    raise RuntimeError("zenoh echo peer did not come up")
                payload = bus.StateSample(0, 0.0, (0.0,) * 12, (0.0,) * 4).encode()
                for _ in range(50):  # warm-up, and the peer's subscriber must match too
                    pub.put(payload)
                    if rx.recv(0.2) is not None:
                        break
                out = []
                for _ in range(n):
                    t0 = time.perf_counter()
                    pub.put(payload)
                    if rx.recv(5.0) is None:
                        raise RuntimeError("zenoh echo peer stopped answering")
                    out.append(time.perf_counter() - t0)
                pub.put(b"stop")
            finally:
                rx.close()
                pub.undeclare()
        return _summary(out)
    finally:
        try:
            peer.wait(timeout=10)
        except subprocess.TimeoutExpired:
            peer.kill()


def step_costs(n: int) -> dict:
    from autopilot.control.cascade import BacksteppingCascade
    from sil_contract.airframe import load
    from sil_contract.state import State
    from simulator.plant import rk4_step

    af = load()
    X = State.of((0.1, 0.2, 0.3, 0.1, 2.0, 0.1, 0.05, 0.1, -0.04, 0.2, 0.3, 0.1))
    w = (226.0, 227.0, 225.0, 226.0)
    out = {}
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        rk4_step(X, w, 0.001, af)
        samples.append(time.perf_counter() - t0)
    out["plant_rk4_step"] = _summary(samples)
    ctl = BacksteppingCascade(af)
    ctl.reset(X)
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        ctl.update(X, w, (1.0, 2.0, 3.0), None, 0.004)
        samples.append(time.perf_counter() - t0)
    out["controller_step"] = _summary(samples)
    return out


def in_process_rtf(physics_rate: float, control_rate: float, sim_seconds: float) -> float:
    """Real-time factor of plant + autopilot step (with the wire codec), no IPC, hovering."""
    from autopilot.guidance.commander import Commander
    from autopilot.control.cascade import BacksteppingCascade
    from autopilot.flight import FlightStack
    from sil_contract.airframe import load
    from simulator.world import World

    af = load()
    world = World(af, physics_rate=physics_rate, control_rate=control_rate)
    stack = FlightStack(Commander(), BacksteppingCascade(af))
    cmd = stack.commander
    seq = 0

    def step() -> None:
        nonlocal seq
        sample = bus.StateSample.decode(bus.StateSample(seq, world.t, world.X, world.w, world.landed).encode())
        answer = bus.ActuatorCommand.decode(stack.control(sample, 0.0).encode())
        world.advance(answer.w)
        seq += 1

    step()
    cmd.arm()
    cmd.takeoff(None)
    while world.t < 4.0:  # climb to the takeoff altitude first: measure a flying vehicle
        step()
    t0, s0 = time.perf_counter(), world.t
    while world.t - s0 < sim_seconds:
        step()
    return (world.t - s0) / (time.perf_counter() - t0)


def _drain(conn) -> None:
    """Read (and drop) everything waiting, as a ground station reading its link would."""
    while conn.recv_match(blocking=False) is not None:
        pass


def _truth_ms(observer) -> int:
    """Sim time [ms] of the newest truth sample."""
    _drain(observer)
    m = observer.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=5)
    if m is None:
        raise RuntimeError("no truth stream")
    return m.time_boot_ms


def _arm_and_take_off(link, sysid: int) -> None:
    """Arm (retrying until the state stream is live) and take off to MIS_TAKEOFF_ALT."""
    end = time.monotonic() + 30
    while time.monotonic() < end:
        link.mav.command_long_send(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack and ack.command == 400 and ack.result == 0:
            break
    else:
        raise RuntimeError(f"could not arm vehicle {sysid}")
    nan = math.nan
    link.mav.command_long_send(sysid, 1, 22, 0, nan, nan, nan, nan, nan, nan, nan)


def stack_rtf(physics_rate: float, control_rate: float, wall_seconds: float, spin_us: float,
              gcs: bool = True, pin: str = "none") -> dict:
    """Start the real stack at --speed 0, take off, hover; measure from the truth stream."""
    from pymavlink import mavutil

    from sil_tools.launcher import child_commands, up_options

    ports = {k: procs.free_port() for k in ("gcs", "api", "truth")}
    zport = procs.free_port(socket.SOCK_STREAM)
    args = up_options([
        "--speed", "0", "--gcs-port", str(ports["gcs"]), "--api-port", str(ports["api"]),
        "--truth-port", str(ports["truth"]), "--zenoh-port", str(zport), "--gcs-bind-port", "0",
        "--api-bind-port", "0", "--physics-rate", repr(physics_rate),
        "--control-rate", repr(control_rate), "--spin-us", repr(spin_us), "--log-level", "WARNING"])
    cmds = child_commands(args)
    stats_path = Path(tempfile.mkstemp(suffix=".json")[1])
    cmds["simulator"] += ["--stats-file", str(stats_path)]
    from sil_tools.launcher import pin as place

    children = {name: subprocess.Popen(argv) for name, argv in cmds.items()}
    for name, p in children.items():
        place(p.pid, name, pin)
    api = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['api']}", source_system=255)
    truth = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['truth']}", source_system=254)
    try:
        hb = api.wait_heartbeat(timeout=30)
        if hb is None:
            raise RuntimeError("no heartbeat from the autopilot")

        _arm_and_take_off(api, 1)
        start = _truth_ms(truth)
        while _truth_ms(truth) - start < 4000:  # climb to the takeoff altitude
            _drain(api)
            time.sleep(0.05)
        t0, ms0 = time.monotonic(), _truth_ms(truth)
        next_hb = 0.0
        while time.monotonic() - t0 < wall_seconds:
            now = time.monotonic()
            if gcs:
                _drain(api)  # a connected ground station reads everything it is sent
                if now >= next_hb:
                    api.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS, MAV_AUTOPILOT_INVALID
                    next_hb = now + 1.0
            time.sleep(0.02)
        ms1 = _truth_ms(truth)
        rtf = (ms1 - ms0) / 1000.0 / (time.monotonic() - t0)
    finally:
        procs.stop_processes(children.values())
        api.close()
        truth.close()
    stats = json.loads(stats_path.read_text()) if stats_path.stat().st_size else {}
    stats_path.unlink()
    return {"real_time_factor": rtf, "exchange_wait_median_us": stats.get("exchange_wait_median_us"),
            "exchange_wait_p99_us": stats.get("exchange_wait_p99_us")}


def vehicles_at_real_time(counts: list[int], wall_seconds: float) -> list[dict]:
    """For each N: N hovering vehicles at --speed 1; does every sim clock keep up (>= 99 %)?"""
    from pymavlink import mavutil

    out = []
    for n in counts:
        _progress(f"capacity: {n} vehicle(s) at --speed 1, hovering {wall_seconds:g} s")
        api, truth = procs.free_port_range(n), procs.free_port_range(n)
        zen = procs.free_port_range(n, socket.SOCK_STREAM)
        proc = subprocess.Popen([sys.executable, "-m", "sil_tools", "up", "--vehicles", str(n), "--speed", "1",
                                 "--api-port", str(api), "--truth-port", str(truth), "--zenoh-port", str(zen),
                                 "--gcs-port", str(procs.free_port()), "--gcs-bind-port", "0",
                                 "--api-bind-port", "0", "--log-level", "WARNING"], stdout=subprocess.DEVNULL)
        links = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{api + k}", source_system=255) for k in range(n)]
        obs = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{truth + k}", source_system=254) for k in range(n)]
        try:
            for k, link in enumerate(links):
                if link.wait_heartbeat(timeout=30) is None:
                    raise RuntimeError(f"vehicle {k + 1} sent no heartbeat")
            for k, link in enumerate(links):
                _arm_and_take_off(link, k + 1)
            time.sleep(4.0)  # climb

            # slope of sim time against the wall time each truth sample arrived: the first
            # and the last sample of the window, per vehicle (no waiting between the two)
            first: list = [None] * n
            last: list = [None] * n
            for o in obs:
                _drain(o)
            t0 = time.monotonic()
            while time.monotonic() - t0 < wall_seconds:
                for k, o in enumerate(obs):
                    for m in iter(lambda: o.recv_match(type="LOCAL_POSITION_NED", blocking=False), None):
                        sample = (time.monotonic(), m.time_boot_ms)
                        first[k] = first[k] or sample
                        last[k] = sample
                for link in links:
                    _drain(link)
                time.sleep(0.002)
            if None in first or None in last:
                raise RuntimeError("a truth stream stopped")
            ratios = [(b[1] - a[1]) / 1000.0 / (b[0] - a[0]) for a, b in zip(first, last)]
            out.append({"vehicles": n, "min_sim_over_wall": min(ratios), "on_time": min(ratios) >= 0.99})
            _progress(f"  slowest vehicle: {min(ratios):.3f} sim s per wall s")
        finally:
            proc.terminate()
            proc.wait(timeout=30)
            for c in links + obs:
                c.close()
    return out


def run(args) -> dict:
    quick = args.quick
    n_rt = 500 if quick else 5000
    hover = 2.0 if quick else args.seconds
    spin = args.spin_us
    res: dict = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                             "python": platform.python_version(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())},
                 "settings": {"spin_us": spin, "round_trips": n_rt, "hover_wall_s": hover}}
    _progress(f"(a) raw UDP round trip, {n_rt} exchanges")
    res["a_udp_round_trip"] = udp_round_trip(n_rt)
    _progress(f"(b) raw Zenoh round trip (project settings, spin {spin:g} us), {n_rt} exchanges")
    res["b_zenoh_round_trip"] = zenoh_round_trip(n_rt, spin * 1e-6)
    _progress("(b') raw Zenoh round trip, blocking receive")
    res["b_zenoh_round_trip_blocking"] = zenoh_round_trip(n_rt, 0.0)
    _progress(f"(c) full stack, 1 kHz physics / 250 Hz control, GCS connected, hovering {hover:g} s")
    res["c_stack_250hz"] = stack_rtf(1000.0, 250.0, hover, spin)
    _progress("(c) full stack, 1 kHz control")
    res["c_stack_1khz"] = stack_rtf(1000.0, 1000.0, hover, spin)
    for how in ("same", "split"):
        _progress(f"(c) full stack, 250 Hz control, pair pinned: {how}")
        res[f"c_stack_250hz_pin_{how}"] = stack_rtf(1000.0, 250.0, hover, spin, pin=how)
    _progress("(d) in-process loop (same code, no IPC)")
    res["d_in_process_250hz_rtf"] = in_process_rtf(1000.0, 250.0, 5.0 if quick else 20.0)
    res["d_in_process_1khz_rtf"] = in_process_rtf(1000.0, 1000.0, 5.0 if quick else 20.0)
    _progress("(e) per-step costs")
    res["e_step_costs"] = step_costs(2000 if quick else 20000)
    b = res["b_zenoh_round_trip"]["median_us"]
    c = res["c_stack_250hz"]["exchange_wait_median_us"]
    res["ratios"] = {"c_over_b": c / b if c else None,
                     "b_over_a": b / res["a_udp_round_trip"]["median_us"]}
    scaling = {"physics_rate": [], "control_rate": []}
    if not quick:
        for pr in (500.0, 2000.0, 4000.0):
            _progress(f"scaling: physics {pr:g} Hz, control 250 Hz")
            scaling["physics_rate"].append({"physics_hz": pr, "control_hz": 250.0,
                                            **stack_rtf(pr, 250.0, hover, spin)})
        for cr in (100.0, 500.0):
            _progress(f"scaling: physics 1000 Hz, control {cr:g} Hz")
            scaling["control_rate"].append({"physics_hz": 1000.0, "control_hz": cr,
                                            **stack_rtf(1000.0, cr, hover, spin)})
    res["scaling"] = scaling
    if args.capacity:
        res["capacity_speed_1"] = vehicles_at_real_time(args.capacity, hover)
    return res


def format_table(res: dict) -> str:
    c, c1 = res["c_stack_250hz"], res["c_stack_1khz"]
    e = res["e_step_costs"]
    lines = [
        "| measurement | median [us] | p99 [us] |",
        "|---|---|---|",
        f"| (a) raw UDP round trip | {res['a_udp_round_trip']['median_us']:.1f} | {res['a_udp_round_trip']['p99_us']:.1f} |",
        f"| (b) raw Zenoh round trip, project settings (spin {res['settings']['spin_us']:g} us) | "
        f"{res['b_zenoh_round_trip']['median_us']:.1f} | {res['b_zenoh_round_trip']['p99_us']:.1f} |",
        f"| (b') raw Zenoh round trip, blocking receive | {res['b_zenoh_round_trip_blocking']['median_us']:.1f} | "
        f"{res['b_zenoh_round_trip_blocking']['p99_us']:.1f} |",
        f"| (c) stack lockstep exchange (put -> answer), 250 Hz | {c['exchange_wait_median_us']:.1f} | {c['exchange_wait_p99_us']:.1f} |",
        f"| (c) stack lockstep exchange, 1 kHz control | {c1['exchange_wait_median_us']:.1f} | {c1['exchange_wait_p99_us']:.1f} |",
        f"| (e) plant RK4 step | {e['plant_rk4_step']['median_us']:.1f} | {e['plant_rk4_step']['p99_us']:.1f} |",
        f"| (e) controller step | {e['controller_step']['median_us']:.1f} | {e['controller_step']['p99_us']:.1f} |",
        "",
        "| real-time factor (sim s / wall s) | 250 Hz control | 1 kHz control |",
        "|---|---|---|",
        f"| (c) full stack, GCS connected | {c['real_time_factor']:.1f} | {c1['real_time_factor']:.1f} |",
        f"| (c) same, pair pinned to one CPU | {res['c_stack_250hz_pin_same']['real_time_factor']:.1f} | |",
        f"| (c) same, pair pinned to two CPUs | {res['c_stack_250hz_pin_split']['real_time_factor']:.1f} | |",
        f"| (d) in-process, no IPC | {res['d_in_process_250hz_rtf']:.1f} | {res['d_in_process_1khz_rtf']:.1f} |",
        "",
        f"ratios: (c)/(b) = {res['ratios']['c_over_b']:.2f}, (b)/(a) = {res['ratios']['b_over_a']:.2f}",
    ]
    rows = res["scaling"]["physics_rate"] + res["scaling"]["control_rate"]
    if rows:
        lines += ["", "| physics [Hz] | control [Hz] | full-stack RTF | exchange median [us] |", "|---|---|---|---|"]
        for r in sorted(rows + [{"physics_hz": 1000.0, "control_hz": 250.0, **c},
                                {"physics_hz": 1000.0, "control_hz": 1000.0, **c1}],
                        key=lambda r: (r["control_hz"], r["physics_hz"])):
            lines.append(f"| {r['physics_hz']:g} | {r['control_hz']:g} | {r['real_time_factor']:.1f} | "
                         f"{r['exchange_wait_median_us']:.1f} |")
    if res.get("capacity_speed_1"):
        lines += ["", "| vehicles at --speed 1 | slowest sim s / wall s | on time (>= 0.99) |", "|---|---|---|"]
        for r in res["capacity_speed_1"]:
            lines.append(f"| {r['vehicles']} | {r['min_sim_over_wall']:.3f} | {'yes' if r['on_time'] else 'no'} |")
    return "\n".join(lines)


def register(sub) -> None:
    p = sub.add_parser("bench", help="measure the lockstep path against raw UDP and Zenoh round trips",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON to FILE")
    p.add_argument("--quick", action="store_true", help="short runs, no scaling table (a smoke test)")
    p.add_argument("--seconds", type=cli.positive_float, default=5.0,
                   help="wall seconds of hovering per full-stack measurement (default: 5)")
    cli.add_spin(p)
    p.add_argument("--capacity", type=int, nargs="+", metavar="N",
                   help="also run N hovering vehicles at --speed 1 for each N given, and report "
                        "whether every sim clock keeps within 1 %% of the wall clock")
    p.set_defaults(run=main)


def main(args) -> int:
    try:
        res = run(args)
    except RuntimeError as e:
        print(f"sil bench: error: {e}", file=sys.stderr)
        return 1
    print(format_table(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0
