"""``sil-autopilot`` / ``python -m autopilot``: the autopilot process.

Per state sample from the simulator (Zenoh ``sil/<id>/state``): run one control step, publish
the rotor speeds (``sil/<id>/actuators``) at once, then, while the simulator integrates,
handle MAVLink input and send the telemetry due (and, for observers such as ``sil view``, its
status on ``sil/<id>/status``: :mod:`autopilot.observe`). Everything runs on sim time; the only wall
clock is the state-stream watchdog: without a sample for ``--state-timeout`` seconds the
vehicle reports the stream lost (HEARTBEAT CRITICAL, STATUSTEXT), keeps its MAVLink links
alive on the wall clock, refuses to arm, and recovers when samples return.

State kept across restarts lives in ``--data-dir``: ``params.json`` (parameters that differ
from their defaults), ``mission.json`` (the last mission uploaded) and ``logs/*.tlog`` (every
MAVLink packet sent and received).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

from autopilot.control import registry
from autopilot.flight import FlightStack
from autopilot.guidance.commander import Commander
from autopilot.guidance.scripted import pilot
from autopilot.guidance.trajectories import scenario
from autopilot.mavlink.ftp import FtpServer
from autopilot.mavlink.logs import FlightLog, LogService, LogSettings, rotate
from autopilot.mavlink.mission import MissionService
from autopilot.mavlink.params import ParamService
from autopilot.mavlink.statustext import StatusText
from autopilot.mavlink.tlog import Tlog, default_name
from autopilot.mavlink.vehicle import COMPID, DEFAULT_HOME, Vehicle
from autopilot.observe import Observers
from autopilot.params import table
from autopilot.params.spec import values_to
from autopilot.params.store import ParamStore
from sil_contract import airframe as airframe_mod
from sil_contract import cli, signing
from sil_contract.bus import keys, link, wire
from sil_contract.mavudp import MavUdpLink

log = logging.getLogger("autopilot")


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT (degrees, degrees, m AMSL), got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 10000):
        raise argparse.ArgumentTypeError(f"home out of range: {text!r}")
    return lat, lon, alt


def build_parser() -> argparse.ArgumentParser:
    p = cli.Parser(
        prog="sil-autopilot",
        description="Backstepping autopilot (the paper's cascade) as a PX4-compatible MAVLink "
                    "vehicle; flies the simulator over Zenoh in lockstep.")
    p.add_argument("--vehicle-id", type=cli.vehicle_id, default=1,
                   help="vehicle id = MAVLink sysid; Zenoh keys sil/<id>/... (default: 1)")
    p.add_argument("--mavlink-host", default="127.0.0.1",
                   help="host the GCS and API links send to (default: 127.0.0.1)")
    p.add_argument("--gcs-port", type=cli.port, default=cli.DEFAULT_GCS_PORT,
                   help="UDP port the GCS link sends to; QGroundControl listens on 14550 "
                        "(default: %(default)s)")
    p.add_argument("--api-port", type=cli.port, default=cli.DEFAULT_API_PORT,
                   help="UDP port the API link sends to; MAVSDK/scripts listen with "
                        "udpin:0.0.0.0:PORT (default: %(default)s)")
    p.add_argument("--gcs-bind-port", type=cli.port, default=cli.DEFAULT_GCS_BIND_PORT,
                   help="local UDP port of the GCS link (default: %(default)s; 0 = any free)")
    p.add_argument("--api-bind-port", type=cli.port, default=cli.DEFAULT_API_BIND_PORT,
                   help="local UDP port of the API link (default: %(default)s; 0 = any free)")
    p.add_argument("--zenoh-port", type=cli.port, default=None,
                   help=f"TCP port of the simulator's Zenoh peer at 127.0.0.1 (default: {cli.DEFAULT_ZENOH_PORT}, "
                        "or the --zenoh-config file's connect endpoints)")
    p.add_argument("--zenoh-connect", action="append", metavar="ENDPOINT",
                   help="Zenoh router endpoint to connect to instead, e.g. tcp/zenoh:7447 "
                        "(repeatable); the autopilot is then a Zenoh client of that router")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh JSON5 config to start from, e.g. TLS certificates or user/password "
                        "authentication for deployments across hosts (docs/zenoh.md)")
    p.add_argument("--airframe", default=None, metavar="FILE",
                   help="airframe TOML the controller's nominal model uses (default: os4)")
    p.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT",
                   help="geodetic position of the local origin (default: %s,%s,%s, PX4 SITL's "
                        "home in Zurich)" % DEFAULT_HOME)
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key file (32 raw bytes or 64 hex digits; `sil keygen FILE` "
                        "makes one); enables signing on both links")
    p.add_argument("--signing-policy", choices=list(signing.POLICIES), default="nonlocal",
                   help="with a key: optional = accept unsigned too; nonlocal = unsigned only from "
                        "loopback (PX4's USB exception); required = signed only (RADIO_STATUS "
                        "excepted) (default: %(default)s)")
    cli.add_spin(p)
    cli.add_observe_rate(p, "status samples (sil/<id>/status; the mission on sil/<id>/mission)")
    cli.add_cpus(p)
    p.add_argument("--data-dir", default=None, metavar="DIR",
                   help="where parameters, the mission and flight logs persist (default: "
                        "$XDG_STATE_HOME/sil-quad/vehicle-<id>, i.e. ~/.local/state/...)")
    p.add_argument("--param-file", default=None, metavar="FILE",
                   help="parameter file loaded at start, saved atomically on every accepted "
                        "PARAM_SET (default: DATA_DIR/params.json)")
    p.add_argument("--mission-file", default=None, metavar="FILE",
                   help="mission file loaded at start, saved on every upload/clear "
                        "(default: DATA_DIR/mission.json)")
    p.add_argument("--tlog", default=None, metavar="FILE",
                   help="telemetry log of every MAVLink packet sent and received "
                        "(default: DATA_DIR/logs/vehicle<id>-<date>-<time>-<pid>.tlog)")
    p.add_argument("--no-tlog", action="store_true", help="do not write a telemetry log")
    p.add_argument("--state-timeout", type=cli.positive_float, default=0.5,
                   help="wall seconds without a state sample before the stream is declared "
                        "lost (default: 0.5)")
    p.add_argument("--controller", choices=registry.NAMES, default=registry.DEFAULT,
                   help="flight controller: backstepping (the paper's cascade) or pid (a "
                        "PX4-style cascaded PID baseline, autopilot/control/pid.py) (default: %(default)s)")
    p.add_argument("--lab-scenario", default=None, metavar="NAME",
                   help="fly a lab scenario on sim time without a ground station (arm at t=0, "
                        "OFFBOARD; square: AUTO.MISSION): step-x, step-y, step-z, helix, line, "
                        "hover-hold, square; for reproducible runs")
    p.add_argument("--lab-t0", type=cli.positive_float, default=None, metavar="S",
                   help="sim time the lab scenario proper starts (default: 8, after the takeoff; "
                        "shorter for a world that starts the vehicle in the air)")
    cli.add_logging(p)
    return p


def build_vehicle(sysid: int, links: list, commander: Commander, af=None, store: ParamStore | None = None,
                  *, controller=None, home: tuple = DEFAULT_HOME, mission_file=None, ftp_root=None,
                  log_dir=None, keep_open: tuple = ()) -> Vehicle:
    """The MAVLink vehicle and its collaborators, built and wired to each other here only:
    one STATUSTEXT sender (into the flight log) for the vehicle and every service, the
    flight log configured by the parameters. Nothing is put into effect: the caller
    configures ``vehicle.params`` (``controller`` None: only the commander's part applies).
    ``af`` None: the default airframe; ``store`` None: its default values, kept nowhere."""
    af = airframe_mod.load() if af is None else af
    store = ParamStore(defaults=table.defaults(af, sysid)) if store is None else store
    flightlog = FlightLog(log_dir, sysid, store, values_to(LogSettings(), store.values), keep_open)
    say = StatusText(links, flightlog, lambda: commander.t)
    params = ParamService(store, af, commander, controller, say, links,
                          listeners=(lambda tuning: flightlog.configure(tuning.logs),),
                          on_change=lambda name, value, integer: flightlog.param_changed(
                              name, value, integer, commander.t))
    return Vehicle(sysid, links, commander, statustext=say, params=params,
                   missions=MissionService(commander, home, mission_file, sysid, say),
                   flightlog=flightlog, logs=LogService(flightlog, say), ftp=FtpServer(ftp_root),
                   airframe=af, home=home)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cli.apply_cpus("sil-autopilot", args.cpus)  # first: every thread started from here inherits it
    cli.setup_logging(args.log_level, f"autopilot[{args.vehicle_id}]")
    try:
        af = airframe_mod.load(args.airframe)
    except airframe_mod.AirframeError as e:
        cli.fail("sil-autopilot", str(e))
    try:
        key = signing.load_key(args.signing_key) if args.signing_key else None
        shared_key = signing.SigningKey(key, args.signing_policy,
                                        Path(args.signing_key) if args.signing_key else None)
    except signing.KeyError_ as e:
        cli.fail("sil-autopilot", str(e))
    if key:
        log.info("MAVLink signing on (%s, key %s)", args.signing_policy, signing.fingerprint(key))
    host = args.mavlink_host
    bind_host = "127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0"
    links = []
    try:
        for name, port, bind_port in (("gcs", args.gcs_port, args.gcs_bind_port),
                                      ("api", args.api_port, args.api_bind_port)):
            links.append(MavUdpLink(name, (host, port), (bind_host, bind_port), args.vehicle_id, COMPID,
                                    signing=shared_key, link_id=len(links)))
    except OSError as e:
        for lk in links:
            lk.close()
        cli.fail("sil-autopilot", f"cannot open MAVLink link: {e}")
    data_dir = Path(args.data_dir) if args.data_dir else default_data_dir(args.vehicle_id)
    cli.check_zenoh_config("sil-autopilot", args.zenoh_config)
    for what, path in (("parameter file", args.param_file or data_dir / "params.json"),
                       ("mission file", args.mission_file or data_dir / "mission.json"),
                       ("telemetry log", args.tlog)):
        cli.check_file_arg("sil-autopilot", path, what)
    commander, controller = Commander(), registry.make(args.controller, af)
    store = ParamStore(args.param_file or data_dir / "params.json", table.defaults(af, args.vehicle_id))
    for warning in store.load_warnings:
        log.warning("%s", warning)
    tlog_path = None if args.no_tlog else Path(args.tlog) if args.tlog else \
        data_dir / "logs" / default_name(args.vehicle_id).replace(".tlog", f"-{os.getpid()}.tlog")
    vehicle = build_vehicle(args.vehicle_id, links, commander, af, store, controller=controller,
                            home=args.home, mission_file=args.mission_file or data_dir / "mission.json",
                            ftp_root=data_dir, log_dir=data_dir / "logs",
                            keep_open=(tlog_path,) if tlog_path else ())
    missions = vehicle.missions
    try:
        vehicle.params.configure(store.values)
    except table.ParamError as e:  # a saved set that no longer fits this airframe
        log.warning("saved parameters refused (%s): defaults used", e)
        store.values = dict(store.defaults)
        vehicle.params.configure(store.values)
    try:
        data_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        cli.fail("sil-autopilot", f"cannot create the data directory {data_dir}: {e.strerror}")
    rotate(data_dir / "logs", vehicle.flightlog.settings)  # before this run's logs exist
    tlog = None
    if tlog_path is not None:
        try:
            tlog = Tlog(tlog_path)
        except OSError as e:
            cli.fail("sil-autopilot", f"cannot open the telemetry log {tlog_path}: {e}")
        for lk in links:
            lk.tlog = tlog
        log.info("telemetry log: %s", tlog_path)
    log.info("%d parameters (%s), %d mission items (%s)", len(store), store.path,
             len(missions.items), missions.path)
    script = None
    if args.lab_scenario:
        try:
            script = pilot(scenario(args.lab_scenario, args.lab_t0))
        except ValueError as e:
            for lk in links:
                lk.close()
            cli.fail("sil-autopilot", str(e))
    stop = cli.StopFlag()
    try:
        return run(args, FlightStack(commander, controller, vehicle, args.state_timeout, script), stop)
    finally:
        vehicle.flightlog.stop()
        for lk in links:
            lk.close()
        if tlog:
            tlog.close()


def default_data_dir(vehicle_id: int) -> Path:
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "sil-quad" / f"vehicle-{vehicle_id}"


def run(args, stack: FlightStack, stop) -> int:
    import zenoh

    vid = args.vehicle_id
    # flags win over a --zenoh-config file, the file wins over the defaults
    given = bool(args.zenoh_connect) or args.zenoh_port is not None
    explicit = frozenset({"listen", "connect", "mode"}) if given else frozenset()
    port = cli.DEFAULT_ZENOH_PORT if args.zenoh_port is None else args.zenoh_port
    connect = args.zenoh_connect or [f"tcp/127.0.0.1:{port}"]
    try:
        mode = "client" if args.zenoh_connect else "peer"  # client of a router, or the sim's peer
        session = zenoh.open(link.session_config(listen=[], connect=connect, mode=mode,
                                                 base_file=args.zenoh_config, explicit=explicit))
    except zenoh.ZError as e:
        cli.fail("sil-autopilot", f"cannot open the Zenoh session to {connect}: {e}")
    with session:
        token = session.liveliness().declare_token(keys.alive(vid, keys.AUTOPILOT))
        pub = link.lockstep_publisher(session, keys.actuators(vid))
        faults = session.declare_publisher(keys.faults(vid))
        rx = link.LockstepReceiver(session, keys.state(vid), spin=args.spin_us * 1e-6)
        observers = Observers(session, vid, args.observe_rate) if args.observe_rate > 0 else None
        gcs, api = stack.vehicle.links
        log.info("autopilot up: sysid %d; GCS link %s:%d -> %s:%d, API link %s:%d -> %s:%d; zenoh %s",
                 vid, *gcs.local_address, *gcs.target, *api.local_address, *api.target, connect)
        try:
            _loop(stack, pub, rx, stop, faults, observers)
        finally:
            if observers is not None:
                observers.close()
            rx.close()
            pub.undeclare()
            faults.undeclare()
            token.undeclare()
    return 0


def _loop(stack: FlightStack, pub, rx, stop, faults=None, observers: Observers | None = None) -> None:
    injection = stack.commander.injection
    spin = rx.spin
    while not stop:
        payload = rx.recv(0.05)
        wall = time.monotonic()
        sample = None
        if payload is not None:
            try:
                sample = wire.StateSample.decode(payload)
            except wire.CodecError as e:
                log.warning("ignoring bad state payload: %s", e)
        if sample is None:
            stack.idle(wall)
            continue
        if sample.held:  # a gated clock holds: everything of the earlier steps is out, say so
            pub.put(stack.hold(sample, wall).encode())
            continue
        # a gated clock (sil up --gated): sim time stands in for the wall clock everywhere,
        # so what the autopilot does depends on the sim step alone
        now = sample.t if sample.gated else wall
        table = injection.outgoing(now) if faults is not None else None
        if table is not None:  # injected faults: the whole table, on change and once a second
            faults.put(table)
        rx.spin = 0.0 if sample.paced else spin  # a paced simulator: the next sample is not imminent
        answer = stack.control(sample, now, watch=wall)
        pub.put(answer.encode())  # answer first: the simulator waits
        if observers is not None:  # sil view: decimated, dropped under load, never waits
            observers.update(stack, answer)
        stack.service(now)  # MAVLink while the simulator integrates


if __name__ == "__main__":
    sys.exit(main())
