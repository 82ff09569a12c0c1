"""``sil``: start and supervise the SIL stack (one simulator and one autopilot process).

``sil up`` starts ``python -m simulator`` and ``python -m autopilot`` as separate OS processes
(never forked after importing zenoh), prints where to connect, and supervises them: if either
exits, the other is stopped and ``sil`` exits non-zero with the reason. Ctrl-C or SIGTERM
stops both cleanly (SIGTERM, then SIGKILL after a grace period).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time

from sil import __version__, cli
from sil import airframe as airframe_mod

GRACE_S = 5.0  # seconds a child gets to exit after SIGTERM before SIGKILL


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sil",
        description="MAVLink software-in-the-loop quadcopter: the paper's Newton-Euler plant "
                    "flown by a backstepping cascade, simulator and autopilot over Zenoh.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    up = sub.add_parser("up", help="start the simulator and the autopilot, supervise them",
                        description="Start one simulator and one autopilot (peer-to-peer Zenoh "
                                    "on loopback) and supervise them until Ctrl-C.")
    up.add_argument("--speed", type=cli.non_negative_float, default=1.0,
                    help="sim seconds per wall second: 1 = real time (QGC), 0 = as fast as "
                         "possible (default: 1)")
    up.add_argument("--gcs-port", type=cli.port, default=cli.DEFAULT_GCS_PORT,
                    help="UDP port the GCS link sends to, where QGroundControl listens "
                         "(default: %(default)s)")
    up.add_argument("--api-port", type=cli.port, default=cli.DEFAULT_API_PORT,
                    help="UDP port the API link sends to, where MAVSDK/scripts listen "
                         "(default: %(default)s)")
    up.add_argument("--truth-port", type=cli.port, default=cli.DEFAULT_TRUTH_PORT,
                    help="UDP port the simulator's ground-truth stream sends to (default: %(default)s)")
    up.add_argument("--zenoh-port", type=cli.port, default=cli.DEFAULT_ZENOH_PORT,
                    help="TCP port the simulator's Zenoh peer listens on, 127.0.0.1 "
                         "(default: %(default)s)")
    up.add_argument("--gcs-bind-port", type=cli.port, default=cli.DEFAULT_GCS_BIND_PORT,
                    help="local UDP port of the GCS link (default: %(default)s; 0 = any free)")
    up.add_argument("--api-bind-port", type=cli.port, default=cli.DEFAULT_API_BIND_PORT,
                    help="local UDP port of the API link (default: %(default)s; 0 = any free)")
    up.add_argument("--airframe", default=None, metavar="FILE",
                    help="airframe TOML for plant and controller (default: shipped os4)")
    up.add_argument("--seed", type=int, default=0, help="seed of the world's random sources (default: 0)")
    up.add_argument("--physics-rate", type=cli.positive_float, default=1000.0,
                    help="RK4 steps per sim second [Hz] (default: 1000)")
    up.add_argument("--control-rate", type=cli.positive_float, default=250.0,
                    help="control steps per sim second [Hz] (default: 250)")
    up.add_argument("--world", default=None, metavar="FILE",
                    help="simulator world TOML or shipped name: calm (default) or moderate "
                         "(noise + 5 m/s wind + light turbulence)")
    up.add_argument("--controller", choices=["backstepping", "pid"], default="backstepping",
                    help="flight controller (default: backstepping)")
    cli.add_logging(up)
    from sil.lab import cli as lab_cli  # light: heavy imports only when a lab command runs
    lab_cli.register(sub)
    return p


def child_commands(args) -> dict[str, list[str]]:
    """The exact command lines of the two processes ``sil up`` starts."""
    py = sys.executable
    common = ["--vehicle-id", "1", "--zenoh-port", str(args.zenoh_port), "--log-level", args.log_level]
    if args.airframe:
        common += ["--airframe", args.airframe]
    sim = [py, "-m", "simulator", *common, "--speed", repr(args.speed),
           "--truth-port", str(args.truth_port), "--seed", str(args.seed),
           "--physics-rate", repr(args.physics_rate), "--control-rate", repr(args.control_rate)]
    if getattr(args, "world", None):
        sim += ["--world", args.world]
    ap = [py, "-m", "autopilot", *common, "--controller", getattr(args, "controller", "backstepping"),
          "--gcs-port", str(args.gcs_port),
          "--api-port", str(args.api_port), "--gcs-bind-port", str(args.gcs_bind_port),
          "--api-bind-port", str(args.api_bind_port)]
    return {"simulator": sim, "autopilot": ap}


def banner(args) -> str:
    speed = "as fast as possible" if args.speed == 0 else f"{args.speed:g}x real time"
    return "\n".join([
        f"SIL stack up ({speed}); vehicle sysid 1, PX4-compatible, modes via QGC/MAVSDK/MAVProxy.",
        f"  QGroundControl : listens on UDP {args.gcs_port} (default comm link), nothing to configure",
        f"  MAVSDK/scripts : udpin://0.0.0.0:{args.api_port}  e.g. "
        f"python gcs_scripts/fly_waypoints.py --connect udpin:0.0.0.0:{args.api_port} 2,0,-2.5",
        f"  ground truth   : udpin:127.0.0.1:{args.truth_port} (simulator, compid 197)",
        f"  zenoh          : tcp/127.0.0.1:{args.zenoh_port}, keys sil/1/state, sil/1/actuators",
        "Ctrl-C stops both processes.",
    ])


def _stop_all(procs: dict[str, subprocess.Popen]) -> None:
    for p in procs.values():
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    end = time.monotonic() + GRACE_S
    for p in procs.values():
        try:
            p.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def up(args) -> int:
    try:
        airframe_mod.load(args.airframe)  # fail fast, once, before starting anything
    except airframe_mod.AirframeError as e:
        cli.fail("sil up", str(e))
    if args.world:
        from simulator import worldconfig
        try:
            worldconfig.load(args.world)
        except worldconfig.WorldError as e:
            cli.fail("sil up", str(e))
    stop = cli.StopFlag()
    procs: dict[str, subprocess.Popen] = {}
    try:
        for name, argv in child_commands(args).items():
            procs[name] = subprocess.Popen(argv)
        print(banner(args), flush=True)
        while not stop:
            for name, p in procs.items():
                rc = p.poll()
                if rc is not None:
                    print(f"sil: {name} exited unexpectedly with code {rc}; stopping the stack",
                          file=sys.stderr, flush=True)
                    return 1
            stop.event.wait(0.2)
        print("sil: stopping", flush=True)
        return 0
    finally:
        _stop_all(procs)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if args.command == "up":
        return up(args)
    if args.command == "lab":
        from sil.lab import cli as lab_cli
        return lab_cli.main(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
