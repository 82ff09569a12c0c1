"""The simulator process, built and run: ``sil-sim``'s parsed arguments (see
:mod:`simulator.__main__`, and its docstring for the lockstep) -> the world, the truth link,
the Zenoh session and the lockstep clock.
"""

from __future__ import annotations

import json
import logging
import time

from sil_contract import airframe as airframe_mod
from sil_contract import runconfig
from sil_contract.bus import keys, link
from sil_contract.mavudp import MavUdpLink
from simulator import worldconfig
from simulator.battery import Battery
from simulator.lockstep import Gate, Lockstep
from simulator.friction import Friction
from simulator.truth import TRUTH_COMPID, TruthStream, ZenohTruth
from simulator.world import World

log = logging.getLogger("simulator")


def world_config(args) -> "worldconfig.WorldConfig":
    """The world TOML with the flags applied; raises WorldError on bad input."""
    cfg = worldconfig.load(args.world)
    turb = None if args.turbulence is None else worldconfig.turbulence_w20(args.turbulence)
    noise = None if args.noise is None else args.noise == "on"
    return cfg.with_overrides(noise=noise, wind_ned=args.wind, turbulence=turb, tau_m=args.tau_m)


def start(args) -> int:
    """Build the world from ``sil-sim``'s parsed arguments and run the lockstep until stopped
    (a bad world, airframe, file or link: one line, exit 2)."""
    runconfig.check_zenoh_config("sil-sim", args.zenoh_config)
    runconfig.check_file_arg("sil-sim", args.stats_file, "stats file")
    runconfig.check_file_arg("sil-sim", args.record, "record file")
    try:
        af = airframe_mod.load(args.airframe)
        world = World(af, physics_rate=args.physics_rate, control_rate=args.control_rate,
                      friction=Friction(args.friction), config=world_config(args), seed=args.seed,
                      estimator=args.estimator, home=tuple(args.home))
    except (airframe_mod.AirframeError, ValueError) as e:
        runconfig.fail("sil-sim", str(e))
    listen, explicit = zenoh_endpoints(args)
    try:
        truth_link = MavUdpLink("truth", (args.truth_host, args.truth_port),
                                ("0.0.0.0" if args.truth_host not in ("127.0.0.1", "localhost")
                                 else "127.0.0.1", args.truth_bind_port),
                                sysid=args.vehicle_id, compid=TRUTH_COMPID)
    except OSError as e:
        runconfig.fail("sil-sim", f"cannot open the truth link: {e}")
    stop = runconfig.StopFlag()
    try:
        record = open(args.record, "w", encoding="utf-8") if args.record else None
    except OSError as e:
        truth_link.close()
        runconfig.fail("sil-sim", f"cannot write {args.record!r}: {e.strerror}")
    try:
        return run(args, world, truth_link, listen, stop, record, explicit)
    finally:
        truth_link.close()
        if record is not None:
            record.close()
        stop.stopping()


def zenoh_endpoints(args) -> tuple[list[str], frozenset]:
    """Where the simulator listens, and which Zenoh settings the flags gave (they win over a
    --zenoh-config file; the file wins over the defaults)."""
    if args.zenoh_listen is not None:
        return args.zenoh_listen, frozenset({"listen", "connect", "mode"})
    if args.zenoh_port is not None:
        return [f"tcp/127.0.0.1:{args.zenoh_port}"], frozenset({"listen", "connect", "mode"})
    if args.zenoh_connect:  # through a router: a client that listens nowhere
        return [], frozenset({"listen", "connect", "mode"})
    return [f"tcp/127.0.0.1:{runconfig.DEFAULT_ZENOH_PORT}"], frozenset()


def run(args, world: World, truth_link: MavUdpLink, listen: list[str], stop, record=None,
        explicit: frozenset = frozenset()) -> int:
    import zenoh

    truth = TruthStream(truth_link, args.truth_rate)
    vid = args.vehicle_id
    mode = "client" if args.zenoh_connect and not listen else "peer"  # client: via a router
    session = runconfig.open_zenoh("sil-sim", f"cannot open the Zenoh session on {listen or args.zenoh_connect}",
                                   listen=listen, connect=args.zenoh_connect, mode=mode,
                                   base_file=args.zenoh_config, explicit=explicit)
    with session:
        token = session.liveliness().declare_token(keys.alive(vid, keys.SIMULATOR))
        pub = link.lockstep_publisher(session, keys.state(vid))
        rx = link.LockstepReceiver(session, keys.actuators(vid), spin=args.spin_us * 1e-6)
        log.info("simulator up: airframe %s, world %s (seed %d), estimator %s, physics %g Hz, control %g Hz, "
                 "speed %s; zenoh %s; truth -> udp %s:%d", world.airframe.name, world.config.name,
                 args.seed, world.estimator, world.physics_rate,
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
                         gate=Gate(session, vid) if args.gated else None,
                         quiescence=args.quiescence == "on")
        alive = session.liveliness().declare_subscriber(keys.alive(vid, keys.AUTOPILOT), clock.on_liveliness)
        runconfig.settle()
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
