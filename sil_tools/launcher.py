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
from sil_contract import runconfig
from sil_runtime import jit, placement
from sil_tools import procs

GRACE_S = 5.0  # seconds a child gets to exit after SIGTERM before SIGKILL


SUPPLIED = {"controller": (registry.NAMES, registry.DEFAULT)}  # choices the autopilot declares


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``sil up``, generated from the run configuration (sil_contract.runconfig)."""
    runconfig.add_arguments(p, runconfig.UP, SUPPLIED)


def register(sub) -> None:
    up = sub.add_parser("up", help="start the simulator and the autopilot, supervise them",
                        description="Start one simulator and one autopilot (peer-to-peer Zenoh "
                                    "on loopback) and supervise them until Ctrl-C.")
    add_arguments(up)
    up.set_defaults(run=up_main)


def up_options(argv: list[str]) -> argparse.Namespace:
    """``sil up`` options parsed from ``argv`` (as the command line would give them)."""
    p = runconfig.Parser(prog="sil up")
    add_arguments(p)
    return p.parse_args(argv)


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
        raise runconfig.CliError(f"{args.vehicles} vehicles need distinct UDP ports below 65536; with these base "
                           f"ports {dup or 'some'} would collide or overflow: move --api-port/--truth-port/"
                           "--gcs-bind-port/--api-bind-port apart")
    return out


# the `sil up` options the launcher turns into per-vehicle values (the others that a child
# takes are forwarded unchanged: Option.forward in sil_contract/runconfig/options.py)
PER_VEHICLE = frozenset({"gcs_port", "api_port", "gcs_bind_port", "api_bind_port", "truth_port", "zenoh_port",
                         "zenoh_connect", "seed", "stats_file", "data_dir"})


def child_commands(args) -> dict[str, list[str]]:
    """The exact command lines of the processes ``sil up`` starts, by name: the options
    declared ``forward`` as given, the per-vehicle ones (ports, seed, data dir, CPUs) here."""
    py = sys.executable
    cmds = {}
    ports = vehicle_ports(args)
    cpus = placement.plan(len(ports), args.pin)
    for v, (sim_cpus, ap_cpus) in zip(ports, cpus):
        # through a router nobody listens, everybody connects; else the pair's own peer port
        zenoh = {"zenoh_connect": args.zenoh_connect} if args.zenoh_connect else {"zenoh_port": v.zenoh}
        sim = {"vehicle_id": v.sysid, **zenoh, "truth_port": v.truth, "seed": args.seed + v.sysid - 1,
               **runconfig.forwarded(runconfig.SIM, args),
               "stats_file": args.stats_file if v.sysid == 1 else None, "cpus": sim_cpus}
        data_dir = os.path.join(args.data_dir, f"vehicle-{v.sysid}") if args.data_dir else None
        ap = {"vehicle_id": v.sysid, **zenoh, **runconfig.forwarded(runconfig.AUTOPILOT, args),
              "gcs_port": v.gcs, "api_port": v.api, "gcs_bind_port": v.gcs_bind, "api_bind_port": v.api_bind,
              "data_dir": data_dir, "cpus": ap_cpus}  # --cpus: set by the child, before Zenoh starts a thread
        suffix = "" if args.vehicles == 1 else f"-{v.sysid}"
        cmds["simulator" + suffix] = [py, "-m", runconfig.MODULES[runconfig.SIM], *runconfig.argv(runconfig.SIM, sim)]
        cmds["autopilot" + suffix] = [py, "-m", runconfig.MODULES[runconfig.AUTOPILOT],
                                      *runconfig.argv(runconfig.AUTOPILOT, ap)]
    return cmds


def view_command(args) -> list[str]:
    """The command line of the ``--view`` process: ``sil view`` on this stack's Zenoh."""
    if args.zenoh_connect:
        zen = [a for ep in args.zenoh_connect for a in ("--zenoh-connect", ep)]
    else:
        zen = ["--zenoh-port", str(args.zenoh_port), "--vehicles", str(args.vehicles)]
    return [sys.executable, "-m", "sil_tools", "view", *zen, "--wait", "30",
            "--web-port", str(args.view_port)]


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
    except (airframe_mod.AirframeError, runconfig.CliError) as e:
        runconfig.fail("sil up", str(e))
    if args.world:
        from simulator import worldconfig
        try:
            worldconfig.load(args.world)
        except worldconfig.WorldError as e:
            runconfig.fail("sil up", str(e))
    if args.view:
        from sil_tools.view.cli import check_extra
        check_extra("sil up", "--view")  # a missing [view] extra: one line before anything starts
    stop = runconfig.StopFlag()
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
        if args.view:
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
