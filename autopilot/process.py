"""The autopilot process, built and run: ``sil-autopilot``'s parsed arguments (see
:mod:`autopilot.__main__`, and its docstring for what the process does per state sample) ->
the MAVLink links, the vehicle and its services (:func:`build_vehicle`, the only place they are
wired to each other), the flight stack, and the lockstep loop over Zenoh.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

from autopilot.control import registry
from autopilot.flight import FlightStack
from autopilot.guidance.commander import Commander
from autopilot.guidance.rotor_failure import RotorFailure
from autopilot.guidance.scripted import pilot
from autopilot.guidance.trajectories import scenario
from autopilot.mavlink.ftp import FtpServer
from autopilot.mavlink.logs import FlightLog, LogService, LogSettings, rotate
from autopilot.mavlink.mission import MissionService
from autopilot.mavlink.params import ParamService
from autopilot.mavlink.statustext import StatusText
from autopilot.mavlink.tlog import Tlog, default_name
from autopilot.mavlink.vehicle import COMPID, Vehicle
from autopilot.navigation import Navigation
from autopilot.observe import Observers
from autopilot.quiet import InputWatch
from autopilot.params import table
from autopilot.params.spec import values_to
from autopilot.params.store import ParamStore
from sil_contract import airframe as airframe_mod
from sil_contract import runconfig, signing
from sil_contract.bus import keys, link, wire
from sil_contract.mavudp import MavUdpLink

log = logging.getLogger("autopilot")
QUIET_WAIT_S = 0.25  # a wait under a quiescence offer: the simulator sends a sample every <= 0.2 s


def build_vehicle(sysid: int, links: list, commander: Commander, af=None, store: ParamStore | None = None,
                  *, controller=None, home: tuple = runconfig.DEFAULT_HOME, mission_file=None, ftp_root=None,
                  log_dir=None, keep_open: tuple = (), listeners: tuple = (),
                  estimator: str = "truth") -> Vehicle:
    """The MAVLink vehicle and its collaborators, built and wired to each other here only:
    one STATUSTEXT sender (into the flight log) for the vehicle and every service, the
    flight log configured by the parameters. Nothing is put into effect: the caller
    configures ``vehicle.params`` (``controller`` None: only the commander's part applies).
    ``af`` None: the default airframe; ``store`` None: its default values, kept nowhere;
    ``listeners``: more parts configured by each Tuning (the flight stack's rotor-loss failsafe,
    its estimator chain); ``estimator``: what the controller flies on (what telemetry reports)."""
    af = airframe_mod.load() if af is None else af
    store = ParamStore(defaults=table.defaults(af, sysid)) if store is None else store
    flightlog = FlightLog(log_dir, sysid, store, values_to(LogSettings(), store.values), keep_open)
    say = StatusText(links, flightlog, lambda: commander.t)
    params = ParamService(store, af, commander, controller, say, links,
                          listeners=(lambda tuning: flightlog.configure(tuning.logs), *listeners),
                          on_change=lambda name, value, integer: flightlog.param_changed(
                              name, value, integer, commander.t))
    return Vehicle(sysid, links, commander, statustext=say, params=params,
                   missions=MissionService(commander, home, mission_file, sysid, say),
                   flightlog=flightlog, logs=LogService(flightlog, say), ftp=FtpServer(ftp_root),
                   airframe=af, home=home, estimator=estimator)


def start(args) -> int:
    """Build the vehicle from ``sil-autopilot``'s parsed arguments and fly it until stopped
    (a bad file or link: one line, exit 2)."""
    try:
        af = airframe_mod.load(args.airframe)
    except airframe_mod.AirframeError as e:
        runconfig.fail("sil-autopilot", str(e))
    try:
        key = signing.load_key(args.signing_key) if args.signing_key else None
        shared_key = signing.SigningKey(key, args.signing_policy,
                                        Path(args.signing_key) if args.signing_key else None)
    except signing.KeyError_ as e:
        runconfig.fail("sil-autopilot", str(e))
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
        runconfig.fail("sil-autopilot", f"cannot open MAVLink link: {e}")
    data_dir = Path(args.data_dir) if args.data_dir else default_data_dir(args.vehicle_id)
    runconfig.check_zenoh_config("sil-autopilot", args.zenoh_config)
    for what, path in (("parameter file", args.param_file or data_dir / "params.json"),
                       ("mission file", args.mission_file or data_dir / "mission.json"),
                       ("telemetry log", args.tlog)):
        runconfig.check_file_arg("sil-autopilot", path, what)
    commander, controller = Commander(), registry.make(args.controller, af)
    rotor_failure = RotorFailure(controller.airframe)
    navigation = Navigation(controller.airframe, args.estimator, args.home)  # --estimator ekf: the EKF
    store = ParamStore(args.param_file or data_dir / "params.json", table.defaults(af, args.vehicle_id))
    for warning in store.load_warnings:
        log.warning("%s", warning)
    tlog_path = None if args.no_tlog else Path(args.tlog) if args.tlog else \
        data_dir / "logs" / default_name(args.vehicle_id).replace(".tlog", f"-{os.getpid()}.tlog")
    vehicle = build_vehicle(args.vehicle_id, links, commander, af, store, controller=controller,
                            home=args.home, mission_file=args.mission_file or data_dir / "mission.json",
                            ftp_root=data_dir, log_dir=data_dir / "logs",
                            keep_open=(tlog_path,) if tlog_path else (),
                            listeners=(rotor_failure.tuned, navigation.tuned), estimator=args.estimator)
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
        runconfig.fail("sil-autopilot", f"cannot create the data directory {data_dir}: {e.strerror}")
    rotate(data_dir / "logs", vehicle.flightlog.settings)  # before this run's logs exist
    tlog = None
    if tlog_path is not None:
        try:
            tlog = Tlog(tlog_path)
        except OSError as e:
            runconfig.fail("sil-autopilot", f"cannot open the telemetry log {tlog_path}: {e}")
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
            runconfig.fail("sil-autopilot", str(e))
    stop = runconfig.StopFlag()
    try:
        return run(args, FlightStack(commander, controller, vehicle, args.state_timeout, script,
                                     rotor_failure, navigation, quiescence=args.quiescence == "on"), stop)
    finally:
        vehicle.flightlog.stop()
        for lk in links:
            lk.close()
        if tlog:
            tlog.close()
        stop.stopping()


def default_data_dir(vehicle_id: int) -> Path:
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "sil-quad" / f"vehicle-{vehicle_id}"


def run(args, stack: FlightStack, stop) -> int:
    vid = args.vehicle_id
    # flags win over a --zenoh-config file, the file wins over the defaults
    given = bool(args.zenoh_connect) or args.zenoh_port is not None
    explicit = frozenset({"listen", "connect", "mode"}) if given else frozenset()
    port = runconfig.DEFAULT_ZENOH_PORT if args.zenoh_port is None else args.zenoh_port
    connect = args.zenoh_connect or [f"tcp/127.0.0.1:{port}"]
    mode = "client" if args.zenoh_connect else "peer"  # client of a router, or the sim's peer
    session = runconfig.open_zenoh("sil-autopilot", f"cannot open the Zenoh session to {connect}",
                                   listen=[], connect=connect, mode=mode, base_file=args.zenoh_config,
                                   explicit=explicit)
    with session:
        token = session.liveliness().declare_token(keys.alive(vid, keys.AUTOPILOT))
        pub = link.lockstep_publisher(session, keys.actuators(vid))
        faults = session.declare_publisher(keys.faults(vid))
        rx = link.LockstepReceiver(session, keys.state(vid), spin=args.spin_us * 1e-6)
        observers = Observers(session, vid, args.observe_rate) if args.observe_rate > 0 else None
        gcs, api = stack.vehicle.links
        log.info("autopilot up: sysid %d; GCS link %s:%d -> %s:%d, API link %s:%d -> %s:%d; zenoh %s; "
                 "estimator %s", vid, *gcs.local_address, *gcs.target, *api.local_address, *api.target,
                 connect, args.estimator)
        runconfig.settle()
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
    # quiescent (autopilot/quiet.py): the main thread waits for samples; this sees the sockets
    watch = InputWatch([lk.sock for lk in stack.vehicle.links], rx.wake) if stack.quiescence else None
    try:
        _steps(stack, pub, rx, stop, faults, observers, injection, spin, watch)
    finally:
        if watch is not None:
            watch.close()


def _steps(stack, pub, rx, stop, faults, observers, injection, spin, watch) -> None:
    while not stop:
        quiet = stack.offered and not stack.wake_pending
        if watch is not None and quiet:
            watch.arm()
        elif watch is not None:
            watch.disarm()
        payload = rx.recv(QUIET_WAIT_S if quiet else 0.05)  # quiescent: samples come anyway
        wall = time.monotonic()
        if payload is None and quiet and watch.fired:  # input: end the offer, the next step reads it
            pub.put(stack.wake().encode())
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
        if stack.must_wake:  # input under a standing quiescence offer
            pub.put(stack.wake().encode())
