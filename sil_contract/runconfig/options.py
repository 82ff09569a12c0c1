"""Every option of ``sil up``, ``sil-sim`` and ``sil-autopilot``, each declared once.

An :class:`Option` says its name, value type, default, help, choices and which commands take
it (``SIM``, ``AUTOPILOT``, ``UP``). ``forward`` marks a ``sil up`` option that the launcher
hands unchanged to the children that take it; the others ``sil up`` has turn into
per-vehicle values (ports count up, seeds count up, ``--pin`` becomes ``--cpus``).
:mod:`sil_contract.runconfig.generate` builds the parsers and command lines from this table.

The rates of the lockstep exchange are declared here too: every other place that needs the
control period reads :data:`CONTROL_RATE_HZ` / :data:`CONTROL_PERIOD_S`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Union

from sil_contract import signing
from sil_contract.runconfig import values as v

SIM, AUTOPILOT, UP = "simulator", "autopilot", "up"
COMMANDS = (SIM, AUTOPILOT, UP)
PROGS = {SIM: "sil-sim", AUTOPILOT: "sil-autopilot", UP: "sil up"}  # as installed (pyproject.toml)
MODULES = {SIM: "simulator", AUTOPILOT: "autopilot"}  # python -m <module>
BOTH, ALL = frozenset({SIM, AUTOPILOT}), frozenset(COMMANDS)

PHYSICS_RATE_HZ = 1000.0  # RK4 steps per sim second
CONTROL_RATE_HZ = 250.0  # lockstep exchanges (state sample, actuator answer) per sim second
CONTROL_PERIOD_S = 1.0 / CONTROL_RATE_HZ  # 0.004 s exactly as a float
PACE_QUANTUM_MS = 20.0
DEFAULT_SPIN_US = 300.0  # lockstep receive: poll this long before blocking (docs/performance.md)
DEFAULT_GCS_PORT = 14550  # QGroundControl listens here (PX4 SITL convention)
DEFAULT_API_PORT = 14540  # MAVSDK / scripts listen here
DEFAULT_TRUTH_PORT = 14560  # simulator ground truth
DEFAULT_ZENOH_PORT = 7447  # simulator's Zenoh peer listens here (tcp)
DEFAULT_GCS_BIND_PORT = 18570  # PX4 SITL's local port of the GCS link
DEFAULT_API_BIND_PORT = 14580  # PX4 SITL's local port of the API (offboard) link
DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home: Zurich, Irchel park
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")

Help = Union[str, dict]


@dataclass(frozen=True)
class Option:
    name: str  # the long option without "--"
    value: v.Value
    default: Any
    help: Help  # one text, or {command: text} where the commands read it differently
    takes: frozenset
    choices: Optional[tuple] = None  # () = supplied by the process that owns them (supplied=)
    metavar: Optional[str] = None
    repeat: bool = False  # may be given several times: a list
    flag: bool = False  # a switch without a value: True when given
    forward: bool = False  # sil up passes its value to the children that take it, unchanged
    defaults: dict = field(default_factory=dict)  # {command: default} where one differs

    @property
    def dest(self) -> str:
        return self.name.replace("-", "_")

    def default_for(self, command: str) -> Any:
        return self.defaults.get(command, self.default)

    def help_for(self, command: str) -> str:
        if isinstance(self.help, str):
            return self.help
        return self.help.get(command) or next(iter(self.help.values()))


def _o(name, value, default, help, takes, **kw) -> Option:
    return Option(name, value, default, help, frozenset(takes), **kw)


_GATED = ("sil/<id>/clock/grant (what the pytest plugin's stacks do, for runs that depend on the "
          "test's decisions alone; docs/testing.md \"Determinism\")")

OPTIONS: tuple[Option, ...] = (
    _o("vehicle-id", v.VEHICLE_ID, 1, "vehicle id = MAVLink sysid; Zenoh keys sil/<id>/... (default: 1)", BOTH),
    _o("vehicles", v.whole(1, 254, "vehicles"), 1,
       "number of simulator/autopilot pairs, sysid 1..N; API and truth ports and Zenoh ports count up "
       "from their bases (default: 1)", {UP}),
    _o("speed", v.FLOAT, 1.0, {
        SIM: "sim seconds per wall second; 0 = as fast as possible (default: 1)",
        UP: "sim seconds per wall second: 1 = real time (QGC), 0 = as fast as possible (default: 1)"},
       {SIM, UP}, forward=True),
    _o("physics-rate", v.POSITIVE, PHYSICS_RATE_HZ, "RK4 steps per sim second [Hz] (default: %(default)g)",
       {SIM, UP}, forward=True),
    _o("control-rate", v.POSITIVE, CONTROL_RATE_HZ,
       "lockstep exchanges (control steps) per sim second [Hz]; must divide the physics rate "
       "(default: %(default)g)", {SIM, UP}, forward=True),
    _o("mavlink-host", v.TEXT, "127.0.0.1", "host the GCS and API links send to (default: %(default)s)",
       {AUTOPILOT}),
    _o("gcs-port", v.PORT, DEFAULT_GCS_PORT,
       "UDP port the GCS link sends to, where QGroundControl listens (default: %(default)s)",
       {AUTOPILOT, UP}),
    _o("api-port", v.PORT, DEFAULT_API_PORT, {
        AUTOPILOT: "UDP port the API link sends to; MAVSDK/scripts listen with udpin:0.0.0.0:PORT "
                   "(default: %(default)s)",
        UP: "UDP port the API link of vehicle 1 sends to, where MAVSDK/scripts listen; vehicle i "
            "gets PORT + i - 1 (default: %(default)s)"}, {AUTOPILOT, UP}),
    _o("gcs-bind-port", v.PORT, DEFAULT_GCS_BIND_PORT,
       "local UDP port of the GCS link (default: %(default)s; 0 = any free)", {AUTOPILOT, UP}),
    _o("api-bind-port", v.PORT, DEFAULT_API_BIND_PORT,
       "local UDP port of the API link (default: %(default)s; 0 = any free)", {AUTOPILOT, UP}),
    _o("truth-host", v.TEXT, "127.0.0.1", "host the truth stream is sent to (default: %(default)s)", {SIM}),
    _o("truth-port", v.PORT, DEFAULT_TRUTH_PORT,
       "UDP port the simulator's ground-truth stream is sent to, e.g. an observer's "
       "udpin:127.0.0.1:PORT (default: %(default)s)", {SIM, UP}),
    _o("truth-bind-port", v.PORT, 0, "local UDP port of the truth link (default: 0 = any free port)", {SIM}),
    _o("truth-rate", v.FLOAT, 50.0,
       "ATTITUDE + LOCAL_POSITION_NED rate in sim time [Hz]; 0 = off (default: 50)", {SIM}),
    _o("observe-rate", v.FLOAT, 50.0, {
        SIM: "true-state samples (sil/<id>/truth) for observers such as `sil view` on Zenoh, per sim "
             "second (off the lockstep path, dropped under load); 0 = off (default: 50)",
        AUTOPILOT: "status samples (sil/<id>/status; the mission on sil/<id>/mission) for observers "
                   "such as `sil view` on Zenoh, per sim second (off the lockstep path, dropped under "
                   "load); 0 = off (default: 50)"}, BOTH, metavar="HZ"),
    _o("zenoh-port", v.PORT, None, {
        SIM: f"TCP port the Zenoh peer listens on at 127.0.0.1 (default: {DEFAULT_ZENOH_PORT}, "
             "or the --zenoh-config file's listen endpoints)",
        AUTOPILOT: f"TCP port of the simulator's Zenoh peer at 127.0.0.1 (default: {DEFAULT_ZENOH_PORT}, "
                   "or the --zenoh-config file's connect endpoints)",
        UP: "TCP port the simulator's Zenoh peer listens on, 127.0.0.1; vehicle i's simulator "
            "gets PORT + i - 1 (default: %(default)s)"}, ALL, defaults={UP: DEFAULT_ZENOH_PORT}),
    _o("zenoh-listen", v.TEXT, None,
       "Zenoh endpoint to listen on instead, e.g. tcp/0.0.0.0:7447 (repeatable; default: "
       "tcp/127.0.0.1:<zenoh-port>, none with --zenoh-connect)", {SIM}, metavar="ENDPOINT", repeat=True),
    _o("zenoh-connect", v.TEXT, None, {
        SIM: "Zenoh router endpoint to connect to, e.g. tcp/zenoh:7447 (repeatable); without "
             "--zenoh-listen the simulator is then a Zenoh client of that router",
        AUTOPILOT: "Zenoh router endpoint to connect to instead, e.g. tcp/zenoh:7447 (repeatable); "
                   "the autopilot is then a Zenoh client of that router",
        UP: "connect every process to this Zenoh router (e.g. tcp/host:7447, see `sil router`) "
            "instead of peer to peer (repeatable)"}, ALL, metavar="ENDPOINT", repeat=True),
    _o("zenoh-config", v.TEXT, None,
       "Zenoh JSON5 config to start from, e.g. TLS certificates or user/password authentication "
       "for deployments across hosts (docs/zenoh.md)", BOTH, metavar="FILE"),
    _o("airframe", v.TEXT, None, {
        SIM: "airframe TOML file or shipped name (default: os4)",
        AUTOPILOT: "airframe TOML the controller's nominal model uses (default: os4)",
        UP: "airframe TOML for plant and controller (default: shipped os4)"}, ALL, metavar="FILE",
       forward=True),
    _o("friction", v.TEXT, None,
       "aerodynamic friction torque: quadratic = -Ca w|w| (default), paper = -Ca w^2 as printed in "
       "eq. 11", {SIM}, choices=()),
    _o("seed", v.INT, 0, {
        SIM: "seed of the world's random sources (sensor noise, turbulence); the same seed gives "
             "the same run (default: 0)",
        UP: "seed of the world's random sources; vehicle i gets SEED + i - 1 (default: 0)"}, {SIM, UP}),
    _o("world", v.TEXT, None,
       "world TOML file or shipped name: calm (the paper's: no disturbances) or moderate (noise + "
       "5 m/s wind + light turbulence) (default: calm)", {SIM, UP}, metavar="FILE", forward=True),
    _o("noise", v.TEXT, None,
       "sensor noise on the autopilot's state sample (on = the world's sigmas, or moderate's); "
       "the truth stream stays exact (default: the world's)", {SIM}, choices=("on", "off")),
    _o("wind", v.WIND, None, "mean air velocity in NED [m/s] (default: the world's)", {SIM}, metavar="N,E,D"),
    _o("turbulence", v.TEXT, None,
       "Dryden turbulence (MIL-F-8785C): none, light, moderate, severe or a W20 in m/s (default: "
       "the world's)", {SIM}, metavar="LEVEL"),
    _o("tau-m", v.FLOAT, None, "motor time constant [s]; 0 = instantaneous motors (default: the world's)",
       {SIM}, metavar="S"),
    _o("record", v.TEXT, None,
       "write the true state every control period to FILE (CSV: t, the 12 paper states, 4 rotor "
       "speeds; floats exact) for the lab and its tests", {SIM}, metavar="FILE"),
    _o("peer-timeout", v.POSITIVE, 0.5,
       "wall seconds without an actuator answer before the autopilot is reported missing and the "
       "sample re-sent (default: 0.5)", {SIM}),
    _o("gated", v.TEXT, False, {
        SIM: "advance the sim clock only as far as a client grants on sil/<id>/clock/grant, "
             "acknowledging each hold on sil/<id>/clock/held once the autopilot has sent everything "
             "before it: runs that depend on the client's decisions alone, not on scheduling (the "
             "pytest plugin's stacks; docs/testing.md \"Determinism\")",
        UP: "each simulator's clock advances only as far as a client grants on " + _GATED +
            "; without a client granting, sim time stays at 0"}, {SIM, UP}, flag=True, forward=True),
    _o("spin-us", v.FLOAT, DEFAULT_SPIN_US,
       "poll this many microseconds for the lockstep peer's message before blocking; saves ~40 us "
       "per exchange at the cost of CPU (default: %(default)s; 0 = always block)", ALL, forward=True),
    _o("pace-quantum", v.FLOAT, PACE_QUANTUM_MS,
       "with --speed > 0: let the sim clock run up to this many wall milliseconds ahead, then sleep "
       "until on time (a few periods per wake-up: less idle CPU); 0 = sleep every period "
       "(default: %(default)g)", {SIM, UP}, metavar="MS", forward=True),
    _o("quiescence", v.TEXT, "on",
       "quiescent lockstep: while the vehicle is disarmed on the ground with its motors stopped, the "
       "simulator integrates without sending each period, the autopilot streams its telemetry from the "
       "samples it still gets (a few per second), and anything that can change the vehicle wakes the "
       "pair at once; the truth is the same bit for bit either way (docs/lockstep.md \"Quiescence\"); "
       "off = exchange every period (A/B, comparisons) (default: %(default)s)",
       {SIM, AUTOPILOT, UP}, choices=("on", "off"), forward=True),
    _o("cpus", v.CPUS, None,
       "run this process, Zenoh's threads included, on these CPUs only (a Linux CPU list: 0, 0-3, "
       "0,2); `sil up --pin` sets it (default: wherever the kernel schedules it)", BOTH, metavar="LIST"),
    _o("pin", v.TEXT, "same",
       "CPU placement of each simulator/autopilot pair, Zenoh threads included: same (both on one "
       "CPU, pairs round-robin over the CPUs this process may use: lockstep is serial, and a wake-up "
       "across CPUs costs ~50 us), split (one CPU each), none (the kernel decides); see "
       "docs/performance.md (default: same)", {UP}, choices=("same", "split", "none")),
    _o("stats-file", v.TEXT, None, {
        SIM: "write lockstep statistics (exchange wait median/p99, real-time factor) as JSON to FILE "
             "at exit (used by `sil bench`)",
        UP: "vehicle 1's simulator writes its lockstep statistics (exchange wait median and p99, "
            "real-time factor) as JSON to FILE at exit (used by `sil bench`)"}, {SIM, UP}, metavar="FILE"),
    _o("esc-timeout", v.FLOAT, 0.25,
       "after the autopilot is lost, sim seconds its last command is held before the rotors stop "
       "(default: 0.25)", {SIM}),
    _o("battery-mah", v.FLOAT, 2200.0,
       "battery capacity (3S LiPo, sags under load, sent to the autopilot) [mAh]; 0 = no battery "
       "model (default: 2200)", {SIM}),
    _o("duration", v.FLOAT, 0.0, "stop after this many sim seconds; 0 = run until stopped (default: 0)", {SIM}),
    _o("home", v.HOME, DEFAULT_HOME,
       "geodetic position of the local origin (default: %s,%s,%s, PX4 SITL's home in Zurich)"
       % DEFAULT_HOME, {SIM, AUTOPILOT, UP}, metavar="LAT,LON,ALT", forward=True),
    _o("estimator", v.TEXT, "ekf",
       "what the controller flies on: ekf = the autopilot's error-state EKF fusing the simulated "
       "IMU, barometer, magnetometer and GPS; truth = the simulator's state "
       "plus the world's noise, the path of the paper's reproduction tables, the lab's and the pytest "
       "plugin's default (default: %(default)s)",
       {SIM, AUTOPILOT, UP}, choices=("ekf", "truth"), forward=True),
    _o("signing-key", v.TEXT, None,
       "MAVLink 2 signing key file (32 raw bytes or 64 hex digits; `sil keygen FILE` makes one); "
       "enables signing on both links", {AUTOPILOT}, metavar="FILE"),
    _o("signing-policy", v.TEXT, "nonlocal",
       "with a key: optional = accept unsigned too; nonlocal = unsigned only from loopback (PX4's "
       "USB exception); required = signed only (RADIO_STATUS excepted) (default: %(default)s)",
       {AUTOPILOT}, choices=tuple(signing.POLICIES)),
    _o("data-dir", v.TEXT, None, {
        AUTOPILOT: "where parameters, the mission and flight logs persist (default: "
                   "$XDG_STATE_HOME/sil-quad/vehicle-<id>, i.e. ~/.local/state/...)",
        UP: "keep each autopilot's parameters, mission and flight logs in DIR/vehicle-<sysid> "
            "(default: each autopilot's own default, $XDG_STATE_HOME/sil-quad/vehicle-<sysid>)"},
       {AUTOPILOT, UP}, metavar="DIR"),
    _o("param-file", v.TEXT, None,
       "parameter file loaded at start, saved atomically on every accepted PARAM_SET (default: "
       "DATA_DIR/params.json)", {AUTOPILOT}, metavar="FILE"),
    _o("mission-file", v.TEXT, None,
       "mission file loaded at start, saved on every upload/clear (default: DATA_DIR/mission.json)",
       {AUTOPILOT}, metavar="FILE"),
    _o("tlog", v.TEXT, None,
       "telemetry log of every MAVLink packet sent and received (default: "
       "DATA_DIR/logs/vehicle<id>-<date>-<time>-<pid>.tlog)", {AUTOPILOT}, metavar="FILE"),
    _o("no-tlog", v.TEXT, False, "do not write a telemetry log", {AUTOPILOT}, flag=True),
    _o("state-timeout", v.POSITIVE, 0.5,
       "wall seconds without a state sample before the stream is declared lost (default: 0.5)", {AUTOPILOT}),
    _o("controller", v.TEXT, None,
       "flight controller, one of the registered ones (autopilot/control/registry.py; what each "
       "is: docs/controllers.md) (default: %(default)s, the paper's laws with the robust inner "
       "loop)", {AUTOPILOT, UP}, choices=(),
       forward=True),
    _o("lab-scenario", v.TEXT, None,
       "fly a lab scenario on sim time without a ground station (arm at t=0, OFFBOARD; square: "
       "AUTO.MISSION): step-x, step-y, step-z, helix, line, hover-hold, square; for reproducible runs",
       {AUTOPILOT}, metavar="NAME"),
    _o("lab-t0", v.POSITIVE, None,
       "sim time the lab scenario proper starts (default: 8, after the takeoff; shorter for a world "
       "that starts the vehicle in the air)", {AUTOPILOT}, metavar="S"),
    _o("log-level", v.TEXT, "INFO", "logging threshold (default: %(default)s)", ALL, choices=LOG_LEVELS,
       forward=True),
    _o("view", v.TEXT, False,
       "also start `sil view` (a live 3D view in Rerun's web viewer on 127.0.0.1, the [view] extra): "
       "it prints the URL to open; its exit does not stop the stack", {UP}, flag=True),
    _o("view-port", v.PORT, 9090,
       "with --view: HTTP port of the web viewer; 0 = any free port (default: %(default)s)", {UP}),
)

BY_NAME: dict[str, Option] = {o.name: o for o in OPTIONS}
BY_DEST: dict[str, Option] = {o.dest: o for o in OPTIONS}
assert len(BY_NAME) == len(OPTIONS), "an option declared twice"


def taken_by(command: str) -> tuple[Option, ...]:
    """The options ``command`` takes, in declaration order."""
    return tuple(o for o in OPTIONS if command in o.takes)
