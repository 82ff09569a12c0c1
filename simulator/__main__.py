"""``sil-sim`` / ``python -m simulator``: the simulator process.

Lockstep (docs/lockstep.md "Time: the simulator is the clock"): publish the state sample
for sim time t, wait for the autopilot's actuator message with the same sequence number,
integrate one control period, repeat. The simulator is the clock; ``--speed`` paces it
against the wall clock.

Until an autopilot first answers, the sim clock is paused; an autopilot lost later
(``--peer-timeout`` or its liveliness token) leaves the world free-running with the
motors' failsafe until one answers again: see :mod:`simulator.lockstep`.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

from sil_contract import airframe as airframe_mod
from sil_contract import cli
from sil_contract.bus import keys, link
from sil_contract.mavudp import MavUdpLink
from simulator import worldconfig
from simulator.battery import Battery
from simulator.lockstep import Gate, Lockstep
from simulator.plant import Friction
from simulator.truth import TRUTH_COMPID, TruthStream, ZenohTruth
from simulator.world import World

log = logging.getLogger("simulator")


def build_parser() -> argparse.ArgumentParser:
    p = cli.Parser(
        prog="sil-sim",
        description="Quadrotor simulator (the paper's Newton-Euler plant, RK4) in lockstep with "
                    "the autopilot over Zenoh; streams MAVLink ground truth over UDP.")
    p.add_argument("--vehicle-id", type=cli.vehicle_id, default=1,
                   help="vehicle id = MAVLink sysid; Zenoh keys sil/<id>/... (default: 1)")
    p.add_argument("--speed", type=cli.non_negative_float, default=1.0,
                   help="sim seconds per wall second; 0 = as fast as possible (default: 1)")
    p.add_argument("--physics-rate", type=cli.positive_float, default=1000.0,
                   help="RK4 steps per sim second [Hz] (default: 1000)")
    p.add_argument("--control-rate", type=cli.positive_float, default=250.0,
                   help="lockstep exchanges per sim second [Hz]; must divide the physics rate "
                        "(default: 250)")
    p.add_argument("--truth-host", default="127.0.0.1",
                   help="host the truth stream is sent to (default: 127.0.0.1)")
    p.add_argument("--truth-port", type=cli.port, default=cli.DEFAULT_TRUTH_PORT,
                   help="UDP port the truth stream is sent to, e.g. an observer's "
                        "udpin:127.0.0.1:PORT (default: %(default)s)")
    p.add_argument("--truth-bind-port", type=cli.port, default=0,
                   help="local UDP port of the truth link (default: 0 = any free port)")
    p.add_argument("--truth-rate", type=cli.non_negative_float, default=50.0,
                   help="ATTITUDE + LOCAL_POSITION_NED rate in sim time [Hz]; 0 = off (default: 50)")
    cli.add_observe_rate(p, "true-state samples (sil/<id>/truth)")
    p.add_argument("--zenoh-port", type=cli.port, default=None,
                   help=f"TCP port the Zenoh peer listens on at 127.0.0.1 (default: {cli.DEFAULT_ZENOH_PORT}, "
                        "or the --zenoh-config file's listen endpoints)")
    p.add_argument("--zenoh-listen", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on instead, e.g. tcp/0.0.0.0:7447 "
                        "(repeatable; default: tcp/127.0.0.1:<zenoh-port>, none with --zenoh-connect)")
    p.add_argument("--zenoh-connect", action="append", metavar="ENDPOINT",
                   help="Zenoh router endpoint to connect to, e.g. tcp/zenoh:7447 (repeatable); "
                        "without --zenoh-listen the simulator is then a Zenoh client of that router")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh JSON5 config to start from, e.g. TLS certificates or user/password "
                        "authentication for deployments across hosts (docs/zenoh.md)")
    p.add_argument("--airframe", default=None, metavar="FILE",
                   help="airframe TOML file or shipped name (default: os4)")
    p.add_argument("--friction", choices=[f.value for f in Friction], default=Friction.QUADRATIC.value,
                   help="aerodynamic friction torque: quadratic = -Ca w|w| (default), "
                        "paper = -Ca w^2 as printed in eq. 11")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the world's random sources (sensor noise, turbulence); the same "
                        "seed gives the same run (default: 0)")
    add_world_flags(p)
    p.add_argument("--record", default=None, metavar="FILE",
                   help="write the true state every control period to FILE (CSV: t, the 12 "
                        "paper states, 4 rotor speeds; floats exact) for the lab and its tests")
    p.add_argument("--peer-timeout", type=cli.positive_float, default=0.5,
                   help="wall seconds without an actuator answer before the autopilot is "
                        "reported missing and the sample re-sent (default: 0.5)")
    p.add_argument("--gated", action="store_true",
                   help="advance the sim clock only as far as a client grants on "
                        "sil/<id>/clock/grant, acknowledging each hold on sil/<id>/clock/held "
                        "once the autopilot has sent everything before it: runs that depend on "
                        "the client's decisions alone, not on scheduling (the pytest plugin's "
                        "stacks; docs/testing.md \"Determinism\")")
    cli.add_spin(p)
    cli.add_pace_quantum(p)
    cli.add_cpus(p)
    p.add_argument("--stats-file", default=None, metavar="FILE",
                   help="write lockstep statistics (exchange wait median/p99, real-time factor) "
                        "as JSON to FILE at exit (used by `sil bench`)")
    p.add_argument("--esc-timeout", type=cli.non_negative_float, default=0.25,
                   help="after the autopilot is lost, sim seconds its last command is held "
                        "before the rotors stop (default: 0.25)")
    p.add_argument("--battery-mah", type=cli.non_negative_float, default=2200.0,
                   help="battery capacity (3S LiPo, sags under load, sent to the autopilot) "
                        "[mAh]; 0 = no battery model (default: 2200)")
    p.add_argument("--duration", type=cli.non_negative_float, default=0.0,
                   help="stop after this many sim seconds; 0 = run until stopped (default: 0)")
    cli.add_logging(p)
    return p


def _wind_ned(text: str) -> tuple:
    try:
        v = tuple(float(a) for a in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(abs(a) < 100 for a in v):
        raise argparse.ArgumentTypeError(f"expected N,E,D air velocity in m/s (each below 100), got {text!r}")
    return v


def add_world_flags(p: argparse.ArgumentParser) -> None:
    """Disturbance flags: a world TOML plus single-field overrides (simulator/worlds/)."""
    p.add_argument("--world", default=None, metavar="FILE",
                   help="world TOML file or shipped name: calm (the paper's: no disturbances) "
                        "or moderate (noise + 5 m/s wind + light turbulence) (default: calm)")
    p.add_argument("--noise", choices=["on", "off"], default=None,
                   help="sensor noise on the autopilot's state sample (on = the world's sigmas, "
                        "or moderate's); the truth stream stays exact (default: the world's)")
    p.add_argument("--wind", type=_wind_ned, default=None, metavar="N,E,D",
                   help="mean air velocity in NED [m/s] (default: the world's)")
    p.add_argument("--turbulence", default=None, metavar="LEVEL",
                   help="Dryden turbulence (MIL-F-8785C): none, light, moderate, severe or a W20 "
                        "in m/s (default: the world's)")
    p.add_argument("--tau-m", type=cli.non_negative_float, default=None, metavar="S",
                   help="motor time constant [s]; 0 = instantaneous motors (default: the world's)")


def world_config(args) -> "worldconfig.WorldConfig":
    """The world TOML with the flags applied; raises WorldError on bad input."""
    cfg = worldconfig.load(args.world)
    turb = None if args.turbulence is None else worldconfig.turbulence_w20(args.turbulence)
    noise = None if args.noise is None else args.noise == "on"
    return cfg.with_overrides(noise=noise, wind_ned=args.wind, turbulence=turb, tau_m=args.tau_m)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cli.apply_cpus("sil-sim", args.cpus)  # first: every thread started from here inherits it
    cli.setup_logging(args.log_level, f"sim[{args.vehicle_id}]")
    cli.check_zenoh_config("sil-sim", args.zenoh_config)
    cli.check_file_arg("sil-sim", args.stats_file, "stats file")
    cli.check_file_arg("sil-sim", args.record, "record file")
    try:
        af = airframe_mod.load(args.airframe)
        world = World(af, physics_rate=args.physics_rate, control_rate=args.control_rate,
                      friction=Friction(args.friction), config=world_config(args), seed=args.seed)
    except (airframe_mod.AirframeError, ValueError) as e:
        cli.fail("sil-sim", str(e))
    listen, explicit = zenoh_endpoints(args)
    try:
        truth_link = MavUdpLink("truth", (args.truth_host, args.truth_port),
                                ("0.0.0.0" if args.truth_host not in ("127.0.0.1", "localhost")
                                 else "127.0.0.1", args.truth_bind_port),
                                sysid=args.vehicle_id, compid=TRUTH_COMPID)
    except OSError as e:
        cli.fail("sil-sim", f"cannot open the truth link: {e}")
    stop = cli.StopFlag()
    try:
        record = open(args.record, "w", encoding="utf-8") if args.record else None
    except OSError as e:
        truth_link.close()
        cli.fail("sil-sim", f"cannot write {args.record!r}: {e.strerror}")
    try:
        return run(args, world, truth_link, listen, stop, record, explicit)
    finally:
        truth_link.close()
        if record is not None:
            record.close()


def zenoh_endpoints(args) -> tuple[list[str], frozenset]:
    """Where the simulator listens, and which Zenoh settings the flags gave (they win over a
    --zenoh-config file; the file wins over the defaults)."""
    if args.zenoh_listen is not None:
        return args.zenoh_listen, frozenset({"listen", "connect", "mode"})
    if args.zenoh_port is not None:
        return [f"tcp/127.0.0.1:{args.zenoh_port}"], frozenset({"listen", "connect", "mode"})
    if args.zenoh_connect:  # through a router: a client that listens nowhere
        return [], frozenset({"listen", "connect", "mode"})
    return [f"tcp/127.0.0.1:{cli.DEFAULT_ZENOH_PORT}"], frozenset()


def run(args, world: World, truth_link: MavUdpLink, listen: list[str], stop, record=None,
        explicit: frozenset = frozenset()) -> int:
    import zenoh

    truth = TruthStream(truth_link, args.truth_rate)
    vid = args.vehicle_id
    try:
        mode = "client" if args.zenoh_connect and not listen else "peer"  # client: via a router
        session = zenoh.open(link.session_config(listen=listen, connect=args.zenoh_connect, mode=mode,
                                                 base_file=args.zenoh_config, explicit=explicit))
    except zenoh.ZError as e:
        cli.fail("sil-sim", f"cannot open the Zenoh session on {listen or args.zenoh_connect}: {e}")
    with session:
        token = session.liveliness().declare_token(keys.alive(vid, keys.SIMULATOR))
        pub = link.lockstep_publisher(session, keys.state(vid))
        rx = link.LockstepReceiver(session, keys.actuators(vid), spin=args.spin_us * 1e-6)
        log.info("simulator up: airframe %s, world %s (seed %d), physics %g Hz, control %g Hz, "
                 "speed %s; zenoh %s; truth -> udp %s:%d", world.airframe.name, world.config.name,
                 args.seed, world.physics_rate,
                 world.control_rate, args.speed or "max", listen or args.zenoh_connect,
                 args.truth_host, args.truth_port)
        faults = session.declare_subscriber(keys.faults(vid), zenoh.handlers.FifoChannel(64))

        def poll_faults():
            s = faults.try_recv()
            return None if s is None else s.payload.to_bytes()
        observe = link.observer_publisher(session, keys.truth(vid)) if args.observe_rate > 0 else None
        clock = Lockstep(world, truth, pub, rx, vehicle_id=vid, speed=args.speed,
                         peer_timeout=args.peer_timeout, esc_timeout=args.esc_timeout,
                         keep_waits=bool(args.stats_file),
                         battery=Battery(args.battery_mah) if args.battery_mah > 0 else None,
                         record=record, faults=poll_faults, pace_quantum=args.pace_quantum * 1e-3,
                         observer=ZenohTruth(observe, args.observe_rate) if observe is not None else None,
                         gate=Gate(session, vid) if args.gated else None)
        alive = session.liveliness().declare_subscriber(keys.alive(vid, keys.AUTOPILOT), clock.on_liveliness)
        wall0 = time.monotonic()
        try:
            clock.run(stop, args.duration if args.duration > 0 else float("inf"))
        finally:
            alive.undeclare()
            if clock.gate is not None:
                clock.gate.close()
            faults.undeclare()
            if observe is not None:
                observe.undeclare()
            rx.close()
            pub.undeclare()
            token.undeclare()
        log.info("simulator stopping at sim t=%.3f s after %d samples", world.t, clock.seq)
        if args.stats_file:
            with open(args.stats_file, "w", encoding="utf-8") as f:
                json.dump(clock.stats(time.monotonic() - wall0), f, indent=1)
        return 0


if __name__ == "__main__":
    sys.exit(main())
