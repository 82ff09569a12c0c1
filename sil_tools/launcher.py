"""``sil up``: start and supervise the SIL stack (simulator and autopilot processes).

``sil up`` starts ``python -m simulator`` and ``python -m autopilot`` as separate OS processes
(never forked after importing zenoh), prints where to connect, and supervises them: if either
exits, the other is stopped and ``sil`` exits non-zero with the reason. Ctrl-C or SIGTERM
stops both cleanly (SIGTERM, then SIGKILL after a grace period).

:func:`child_commands` is the one place that turns ``sil up`` options into the children's
command lines; the benchmark and the tests use it too (through :func:`up_options`).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from dataclasses import dataclass

from autopilot.control import registry
from sil_contract import airframe as airframe_mod
from sil_contract import cli
from sil_runtime import jit, placement
from sil_tools import procs

GRACE_S = 5.0  # seconds a child gets to exit after SIGTERM before SIGKILL


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``sil up``."""
    p.add_argument("--speed", type=cli.non_negative_float, default=1.0,
                   help="sim seconds per wall second: 1 = real time (QGC), 0 = as fast as "
                        "possible (default: 1)")
    p.add_argument("--gcs-port", type=cli.port, default=cli.DEFAULT_GCS_PORT,
                   help="UDP port the GCS link sends to, where QGroundControl listens "
                        "(default: %(default)s)")
    p.add_argument("--api-port", type=cli.port, default=cli.DEFAULT_API_PORT,
                   help="UDP port the API link sends to, where MAVSDK/scripts listen "
                        "(default: %(default)s)")
    p.add_argument("--truth-port", type=cli.port, default=cli.DEFAULT_TRUTH_PORT,
                   help="UDP port the simulator's ground-truth stream sends to (default: %(default)s)")
    p.add_argument("--zenoh-port", type=cli.port, default=cli.DEFAULT_ZENOH_PORT,
                   help="TCP port the simulator's Zenoh peer listens on, 127.0.0.1 "
                        "(default: %(default)s)")
    p.add_argument("--gcs-bind-port", type=cli.port, default=cli.DEFAULT_GCS_BIND_PORT,
                   help="local UDP port of the GCS link (default: %(default)s; 0 = any free)")
    p.add_argument("--api-bind-port", type=cli.port, default=cli.DEFAULT_API_BIND_PORT,
                   help="local UDP port of the API link (default: %(default)s; 0 = any free)")
    p.add_argument("--airframe", default=None, metavar="FILE",
                   help="airframe TOML for plant and controller (default: shipped os4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the world's random sources (default: 0)")
    p.add_argument("--physics-rate", type=cli.positive_float, default=1000.0,
                   help="RK4 steps per sim second [Hz] (default: 1000)")
    p.add_argument("--control-rate", type=cli.positive_float, default=250.0,
                   help="control steps per sim second [Hz] (default: 250)")
    p.add_argument("--world", default=None, metavar="FILE",
                   help="simulator world TOML or shipped name: calm (default) or moderate "
                        "(noise + 5 m/s wind + light turbulence)")
    p.add_argument("--controller", choices=registry.NAMES, default=registry.DEFAULT,
                   help="flight controller (default: backstepping)")
    p.add_argument("--vehicles", type=_vehicle_count, default=1,
                   help="number of simulator/autopilot pairs, sysid 1..N; API and truth ports "
                        "and Zenoh ports count up from their bases (default: 1)")
    p.add_argument("--zenoh-connect", action="append", metavar="ENDPOINT",
                   help="connect every process to this Zenoh router (e.g. tcp/host:7447, see "
                        "`sil router`) instead of peer to peer (repeatable)")
    p.add_argument("--data-dir", default=None, metavar="DIR",
                   help="keep each autopilot's parameters, mission and flight logs in "
                        "DIR/vehicle-<sysid> (default: each autopilot's own default, "
                        "$XDG_STATE_HOME/sil-quad/vehicle-<sysid>)")
    p.add_argument("--pin", choices=list(placement.HOWS), default="same",
                   help="CPU placement of each simulator/autopilot pair, Zenoh threads included: "
                        "same (both on one CPU, pairs round-robin over the CPUs this process may "
                        "use: lockstep is serial, and a wake-up across CPUs costs ~50 us), split "
                        "(one CPU each), none (the kernel decides); see docs/performance.md "
                        "(default: same)")
    p.add_argument("--gated", action="store_true",
                   help="each simulator's clock advances only as far as a client grants on "
                        "sil/<id>/clock/grant (what the pytest plugin's stacks do, for runs that "
                        "depend on the test's decisions alone; docs/testing.md \"Determinism\"); "
                        "without a client granting, sim time stays at 0")
    cli.add_spin(p)
    cli.add_pace_quantum(p)
    p.add_argument("--stats-file", default=None, metavar="FILE",
                   help="vehicle 1's simulator writes its lockstep statistics (exchange wait median "
                        "and p99, real-time factor) as JSON to FILE at exit (used by `sil bench`)")
    cli.add_logging(p)
    p.add_argument("--view", action="store_true",
                   help="also start `sil view` (a live 3D view in Rerun's web viewer on 127.0.0.1, "
                        "the [view] extra): it prints the URL to open; its exit does not stop the "
                        "stack")
    p.add_argument("--view-port", type=cli.port, default=9090,
                   help="with --view: HTTP port of the web viewer; 0 = any free port (default: %(default)s)")


def register(sub) -> None:
    up = sub.add_parser("up", help="start the simulator and the autopilot, supervise them",
                        description="Start one simulator and one autopilot (peer-to-peer Zenoh "
                                    "on loopback) and supervise them until Ctrl-C.")
    add_arguments(up)
    up.set_defaults(run=up_main)


def up_options(argv: list[str]) -> argparse.Namespace:
    """``sil up`` options parsed from ``argv`` (as the command line would give them)."""
    p = cli.Parser(prog="sil up")
    add_arguments(p)
    return p.parse_args(argv)


_vehicle_count = cli.whole_number(1, 254, "vehicles")


@dataclass(frozen=True)
class VehiclePorts:
    """Where vehicle ``sysid`` (1-based) talks, by PX4 multi-vehicle SITL conventions."""

    sysid: int
    gcs: int  # the GCS link sends here: the same port for every vehicle (QGC tells by sysid)
    api: int  # API link sends here: api_port + index
    gcs_bind: int  # GCS link's own port: gcs_bind_port + index (0 stays "any free")
    api_bind: int  # API link's own port: api_bind_port + index
    truth: int  # truth stream: truth_port + index
    zenoh: int  # this pair's simulator listens here (peer to peer): zenoh_port + index


def vehicle_ports(args) -> list[VehiclePorts]:
    """Ports of every vehicle; raises CliError when two roles would share a port."""
    out = []
    for k in range(args.vehicles):
        out.append(VehiclePorts(
            sysid=k + 1, gcs=args.gcs_port, api=args.api_port + k,
            gcs_bind=args.gcs_bind_port + k if args.gcs_bind_port else 0,
            api_bind=args.api_bind_port + k if args.api_bind_port else 0,
            truth=args.truth_port + k, zenoh=args.zenoh_port + k))
    udp = [p.gcs for p in out[:1]] + [x for p in out for x in (p.api, p.gcs_bind, p.api_bind, p.truth) if x]
    dup = sorted({x for x in udp if udp.count(x) > 1})
    if dup or any(x > 65535 for x in udp + [p.zenoh for p in out]):
        raise cli.CliError(f"{args.vehicles} vehicles need distinct UDP ports below 65536; with these base "
                           f"ports {dup or 'some'} would collide or overflow: move --api-port/--truth-port/"
                           "--gcs-bind-port/--api-bind-port apart")
    return out


def child_commands(args) -> dict[str, list[str]]:
    """The exact command lines of the processes ``sil up`` starts, by name."""
    py = sys.executable
    cmds = {}
    ports = vehicle_ports(args)
    cpus = placement.plan(len(ports), getattr(args, "pin", "none"))
    for v, (sim_cpus, ap_cpus) in zip(ports, cpus):
        common = ["--vehicle-id", str(v.sysid), "--log-level", args.log_level, "--spin-us", repr(args.spin_us)]
        if args.zenoh_connect:  # through a router: nobody listens, everybody connects
            sim_zenoh = [a for ep in args.zenoh_connect for a in ("--zenoh-connect", ep)]
            ap_zenoh = sim_zenoh
        else:
            sim_zenoh = ["--zenoh-port", str(v.zenoh)]
            ap_zenoh = ["--zenoh-port", str(v.zenoh)]
        if args.airframe:
            common += ["--airframe", args.airframe]
        suffix = "" if args.vehicles == 1 else f"-{v.sysid}"
        cmds["simulator" + suffix] = [
            py, "-m", "simulator", *common, *sim_zenoh, "--speed", repr(args.speed),
            "--truth-port", str(v.truth), "--seed", str(args.seed + v.sysid - 1),
            "--physics-rate", repr(args.physics_rate), "--control-rate", repr(args.control_rate),
            "--pace-quantum", repr(getattr(args, "pace_quantum", 20.0))]
        if getattr(args, "world", None):
            cmds["simulator" + suffix] += ["--world", args.world]
        if getattr(args, "gated", False):
            cmds["simulator" + suffix] += ["--gated"]
        if getattr(args, "stats_file", None) and v.sysid == 1:
            cmds["simulator" + suffix] += ["--stats-file", args.stats_file]
        cmds["autopilot" + suffix] = [
            py, "-m", "autopilot", *common, *ap_zenoh, "--controller", getattr(args, "controller", "backstepping"),
            "--gcs-port", str(v.gcs), "--api-port", str(v.api),
            "--gcs-bind-port", str(v.gcs_bind), "--api-bind-port", str(v.api_bind)]
        if getattr(args, "data_dir", None):
            cmds["autopilot" + suffix] += ["--data-dir", os.path.join(args.data_dir, f"vehicle-{v.sysid}")]
        for name, c in (("simulator", sim_cpus), ("autopilot", ap_cpus)):
            if c is not None:  # set by the child itself, before Zenoh starts a thread
                cmds[name + suffix] += ["--cpus", placement.format_cpus(c)]
    return cmds


def view_command(args) -> list[str]:
    """The command line of the ``--view`` process: ``sil view`` on this stack's Zenoh."""
    if args.zenoh_connect:
        zen = [a for ep in args.zenoh_connect for a in ("--zenoh-connect", ep)]
    else:
        zen = ["--zenoh-port", str(args.zenoh_port), "--vehicles", str(args.vehicles)]
    return [sys.executable, "-m", "sil_tools", "view", *zen, "--wait", "30",
            "--web-port", str(getattr(args, "view_port", 9090))]


def banner(args) -> str:
    speed = "as fast as possible" if args.speed == 0 else f"{args.speed:g}x real time"
    vs = vehicle_ports(args)
    zen = (f"via router {', '.join(args.zenoh_connect)}" if args.zenoh_connect
           else "peer to peer, " + ", ".join(f"tcp/127.0.0.1:{v.zenoh}" for v in vs))
    lines = [f"SIL stack up ({speed}): {len(vs)} vehicle(s), PX4-compatible; zenoh {zen}.",
             f"  QGroundControl : listens on UDP {args.gcs_port} (default comm link), nothing to configure"]
    for v in vs:
        lines.append(f"  sysid {v.sysid}: MAVSDK/scripts udpin://0.0.0.0:{v.api}, "
                     f"ground truth udpin:127.0.0.1:{v.truth}, zenoh keys sil/{v.sysid}/...")
    lines.append("  " + placement_text(args))
    lines.append(f"  e.g. python gcs_scripts/fly_waypoints.py --connect udpin:0.0.0.0:{vs[0].api} 2,0,-2.5")
    lines.append("Ctrl-C stops every process.")
    return "\n".join(lines)


def placement_text(args) -> str:
    """One line: where the pairs run (``--pin``)."""
    pairs = placement.plan(args.vehicles, args.pin)
    if pairs[0][0] is None:
        why = "--pin none" if args.pin == "none" else "not supported on this platform"
        return f"CPUs: not pinned ({why})"
    shown = [f"{i + 1}: sim {placement.format_cpus(a)}, autopilot {placement.format_cpus(b)}"
             if a != b else f"{i + 1}: CPU {placement.format_cpus(a)}" for i, (a, b) in enumerate(pairs[:4])]
    more = f", ... ({len(pairs)} pairs round-robin over CPUs {placement.format_cpus(placement.allowed_cpus())})" \
        if len(pairs) > 4 else ""
    return f"CPUs (--pin {args.pin}): pair " + "; ".join(shown) + more


def up_main(args) -> int:
    try:
        airframe_mod.load(args.airframe)  # fail fast, once, before starting anything
        vehicle_ports(args)
    except (airframe_mod.AirframeError, cli.CliError) as e:
        cli.fail("sil up", str(e))
    if args.world:
        from simulator import worldconfig
        try:
            worldconfig.load(args.world)
        except worldconfig.WorldError as e:
            cli.fail("sil up", str(e))
    if getattr(args, "view", False):
        from sil_tools.view.cli import check_extra
        check_extra("sil up", "--view")  # a missing [view] extra: one line before anything starts
    stop = cli.StopFlag()
    if jit.ENABLED and not jit.is_warm():  # compile once here, not in every process at once
        print("sil: compiling the hot path once (numba, about 10-20 s; `sil warm` does it ahead)",
              flush=True)
        subprocess.run([sys.executable, "-m", "sil_tools", "warm"], stdout=subprocess.DEVNULL, check=False)
    children: dict[str, subprocess.Popen] = {}
    extras: dict[str, subprocess.Popen] = {}  # not critical: their exit does not stop the stack
    try:
        for name, argv in child_commands(args).items():
            children[name] = subprocess.Popen(argv)
        print(banner(args), flush=True)
        if getattr(args, "view", False):
            extras["view"] = subprocess.Popen(view_command(args))
        while not stop:
            for name, p in children.items():
                rc = p.poll()
                if rc is not None:
                    print(f"sil: {name} exited unexpectedly with code {rc}; stopping the stack",
                          file=sys.stderr, flush=True)
                    return 1
            for name, p in list(extras.items()):
                if p.poll() is not None:
                    print(f"sil: {name} exited with code {p.returncode}; the stack keeps running",
                          file=sys.stderr, flush=True)
                    del extras[name]
            stop.event.wait(0.2)
        print("sil: stopping", flush=True)
        return 0
    finally:
        procs.stop_processes([*extras.values(), *children.values()], GRACE_S)
