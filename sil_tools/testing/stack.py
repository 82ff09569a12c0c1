"""The SIL stack for a test: simulator and autopilot processes on leased ports.

The children's command lines come from the launcher (``child_commands``, the one source
``sil up`` uses too), so a stack here is exactly what ``sil up`` with the same options starts.
Every option (the fields, ``up_args``, ``sim_args``, ``autopilot_args``) is checked against the
run configuration's declaration (:mod:`sil_contract.runconfig`) before anything starts. Ports
come from a :class:`~sil_tools.testing.ports.PortLease`, so parallel workers never collide.
Each child's output goes to ``<log_dir>/<name>.log``; each autopilot keeps its parameters,
mission and tlog in ``<log_dir>/vehicle-<sysid>``.

Children are stopped (SIGTERM, then SIGKILL) and reaped by :meth:`Stack.stop`; should the
test process die first, Linux's parent-death signal stops them too.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Optional, Union

import autopilot.__main__ as ap_main
import simulator.__main__ as sim_main
from sil_contract import airframe as airframe_mod
from sil_contract import runconfig
from sil_runtime import placement
from sil_tools import launcher, procs
from sil_tools.testing.clock import ClockError, ClockGate
from sil_tools.testing.ports import PortLease, PortsUnavailable, port_free
from sil_tools.testing.truth import TruthSeries
from sil_tools.testing.vehicle import M, FlightFailed, Vehicle
from sil_tools.testing.waits import SafetyNet, SilTimeout, Timing
from simulator import worldconfig

STOP_GRACE_S = 10.0  # a child's time to exit after SIGTERM before SIGKILL
START_WALL_S = 60.0  # wall seconds for processes to start and the vehicle to become ready
TAIL_LINES = 15  # lines of each process's output in a failure report
SIBLING_POLL_S = 0.01  # while one vehicle's client waits, the others are served this often
MAV_STATE_CRITICAL = M.MAV_STATE_CRITICAL  # the autopilot's state stream is not live (yet)

# Linux: the child gets SIGTERM when the process that started it dies (even by kill -9), so
# a test run that is killed leaves no simulator or autopilot behind. Then exec the real argv.
_EXEC_WITH_PARENT_DEATH_SIGNAL = (
    "import ctypes, os, signal, sys\n"
    "ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG\n"
    "if os.getppid() != int(sys.argv[1]): sys.exit(1)  # the parent is already gone\n"
    "os.execv(sys.argv[2], sys.argv[2:])\n")


def _every(period_s: float, task):
    """``task`` throttled to once per ``period_s`` wall seconds."""
    due = [0.0]

    def run() -> None:
        now = time.monotonic()
        if now >= due[0]:
            due[0] = now + period_s
            task()
    return run


# A loaded CI machine can stall a process for longer than the 0.5 s watchdogs the processes
# default to; the simulator would then let the world free-run (and the vehicle fall) in the
# middle of a test. A killed process is still seen at once (its Zenoh liveliness token goes);
# a test that wants the short watchdogs passes its own sim_args / autopilot_args.
TOLERANT_SIM = ("--peer-timeout", "3")
TOLERANT_AUTOPILOT = ("--state-timeout", "2")


def worker_index() -> int:
    """pytest-xdist worker k (``PYTEST_XDIST_WORKER=gwk``): k; 0 in a run without workers."""
    m = re.fullmatch(r"gw(\d+)", os.environ.get("PYTEST_XDIST_WORKER", ""))
    return int(m.group(1)) if m else 0


def shift_cpus(commands: dict[str, list[str]], shift: int, cpus: Optional[list[int]] = None) -> None:
    """Every ``--cpus`` of the children moved ``shift`` places along the allowed CPUs.

    Each ``sil up`` puts its pair i on allowed CPU i (``--pin same``), so the one-vehicle
    stacks of parallel pytest-xdist workers would all share the first CPU and leave the others
    idle; worker k's stacks start k CPUs further on instead (pair i on CPU k + i, round-robin),
    each pair still on one CPU of its own, as ``sil up`` places it."""
    cpus = cpus if cpus is not None else placement.allowed_cpus()
    if not shift or len(cpus) < 2:
        return
    at = {c: i for i, c in enumerate(cpus)}
    for cmd in commands.values():
        for i in range(len(cmd) - 1):
            if cmd[i] == "--cpus":
                moved = {cpus[(at[c] + shift) % len(cpus)] if c in at else c for c in placement.parse_cpus(cmd[i + 1])}
                cmd[i + 1] = placement.format_cpus(moved)


class SilUsageError(Exception):
    """Bad stack options (unknown name, bad value, port in use): one line for the user."""


@dataclass
class StackConfig:
    """The options of ``sil up`` a test may set (marker, factory keywords), plus preloads."""

    world: Optional[str] = None  # shipped name (calm, moderate) or a world TOML file
    seed: int = 0  # seed of the world's random sources (vehicle k gets seed + k - 1)
    airframe: Optional[str] = None  # airframe TOML (default: the shipped os4)
    controller: Optional[str] = None  # a registered controller (autopilot/control/registry.py); None: the default
    estimator: Optional[str] = "truth"  # what the controller flies on: "truth" (the plugin's default: armable
    #   at once, like its speed 0, for fast tests of missions and scripts) or "ekf" (sil up's default:
    #   the EKF on the simulated sensors, armable once converged, ~11 s of sim time); None: sil up's
    vehicles: int = 1
    speed: float = 0.0  # sim s per wall s; 0 = as fast as possible
    params: dict = field(default_factory=dict)  # preloaded over MAVLink before the test
    mission: Union[str, Path, list, None] = None  # a QGC .plan (or MissionItems), uploaded before the test
    sim_args: list = field(default_factory=list)  # extra sil-sim options, e.g. ["--wind", "3,0,0"]
    autopilot_args: list = field(default_factory=list)  # extra sil-autopilot options
    up_args: list = field(default_factory=list)  # other `sil up` options, e.g. ["--physics-rate", "500"]
    api_port: Optional[int] = None  # fixed ports instead of leased ones (must be free)
    truth_port: Optional[int] = None
    zenoh_port: Optional[int] = None
    gcs_port: Optional[int] = None  # e.g. 14550, so QGroundControl watches the test fly
    log_level: str = "INFO"
    # the gated clock (docs/testing.md "Determinism"): sim time advances only while the test
    # waits, in chunks, so the same seed flies the same trajectory. None: the plugin's
    # fixtures gate it unless MAVSDK drives the vehicle; False for a test whose vehicle an
    # outside client (a script, MAVProxy) flies on its own clock
    gated: Optional[bool] = None

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    @classmethod
    def from_options(cls, where: str = "stack options", **options) -> "StackConfig":
        unknown = sorted(set(options) - set(cls.names()))
        if unknown:
            raise SilUsageError(f"{where}: unknown argument{'s' if len(unknown) > 1 else ''} "
                                f"{', '.join(map(repr, unknown))} (known: {', '.join(cls.names())})")
        cfg = cls(**options)
        cfg.validate(where)
        return cfg

    def up_values(self, with_ports: bool = True) -> dict:
        """The ``sil up`` options this configuration sets, by dest (ports as set, if ``with_ports``)."""
        values = {"speed": self.speed, "seed": self.seed, "controller": self.controller, "estimator": self.estimator,
                  "vehicles": self.vehicles, "log_level": self.log_level, "world": self.world,
                  "airframe": self.airframe}
        if with_ports:
            values.update({name: getattr(self, name) for name in PORT_FIELDS})
        return values

    def up_argv(self, with_ports: bool = True) -> list[str]:
        """The ``sil up`` options for this configuration (ports as set, if ``with_ports``),
        written by the run configuration (sil_contract.runconfig)."""
        try:
            return runconfig.argv(runconfig.UP, self.up_values(with_ports)) + [str(a) for a in self.up_args]
        except runconfig.OptionError as e:
            raise SilUsageError(str(e)) from None

    def validate(self, where: str = "stack options") -> None:
        """Every option checked against the run configuration's declaration, before any process
        starts: a bad name or value is one SilUsageError naming it."""
        for name in ("sim_args", "autopilot_args", "up_args"):
            if not isinstance(getattr(self, name), (list, tuple)):
                raise SilUsageError(f"{where}: {name} must be a list of command-line words")
        if self.gated not in (None, True, False):
            raise SilUsageError(f"{where}: gated must be True, False or None")
        if not isinstance(self.params, dict):
            raise SilUsageError(f"{where}: params must be a dict NAME -> value")
        if self.world and os.path.exists(self.world):
            self.world = os.path.abspath(self.world)
        if self.airframe and os.path.exists(self.airframe):
            self.airframe = os.path.abspath(self.airframe)
        if isinstance(self.mission, (str, Path)):
            from mavclient import missions
            try:
                missions.load_plan(str(self.mission))
            except missions.PlanError as e:
                raise SilUsageError(f"{where}: mission: {e}") from None
        try:
            up = self.up_argv()
        except SilUsageError as e:
            raise SilUsageError(f"{where}: {e}") from None
        check_options(runconfig.UP, up, where)
        check_options(runconfig.SIM, self.sim_args, where)
        check_options(runconfig.AUTOPILOT, self.autopilot_args, where)
        try:
            airframe_mod.load(self.airframe)
            if self.world:
                worldconfig.load(self.world)
        except (airframe_mod.AirframeError, worldconfig.WorldError) as e:
            raise SilUsageError(f"{where}: {e}") from None


PORT_FIELDS = ("api_port", "truth_port", "zenoh_port", "gcs_port")  # leased unless set
# the choices each process declares itself (its controllers, its friction forms)
SUPPLIED = {runconfig.UP: launcher.SUPPLIED, runconfig.SIM: sim_main.SUPPLIED, runconfig.AUTOPILOT: ap_main.SUPPLIED}


def check_options(command: str, words, where: str):
    """``words`` parsed as ``command``'s options by the run configuration, without starting
    anything; a bad option or value is a SilUsageError."""
    try:
        return runconfig.parse(command, [str(w) for w in words], SUPPLIED[command])
    except runconfig.OptionError as e:
        raise SilUsageError(f"{where}: {e}") from None


class Stack:
    """Simulator + autopilot processes (``vehicles`` pairs), their logs, truth, ground stations."""

    def __init__(self, config: Optional[StackConfig] = None, *, log_dir: Union[str, Path, None] = None,
                 timing: Optional[Timing] = None, truth: bool = True, link: str = "api",
                 label: str = "stack", **options):
        self.config = config or StackConfig.from_options(**options)
        if config is not None and options:
            raise TypeError("give a StackConfig or options, not both")
        self.timing = timing or Timing(self.config.speed)
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix="sil-stack-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.label = label
        self.listen_truth = truth
        self.link_kind = link  # where ground stations listen: "api" (MAVSDK/scripts) or "gcs"
        self.lease: Optional[PortLease] = None
        self.ports: list[launcher.VehiclePorts] = []
        self.commands: dict[str, list[str]] = {}
        self.procs: dict[str, subprocess.Popen] = {}
        self.exit_codes: dict[str, int] = {}
        self.truths: dict[int, TruthSeries] = {}
        self.vehicles: dict[int, Vehicle] = {}
        self.killed: set[str] = set()  # processes the test killed on purpose (kill -9)
        self.stopped = False
        self.gated = bool(self.config.gated)
        self.clock: Optional[ClockGate] = None  # the gated clock's grants (opened by up())
        self._clock_started = False

    # ---- ports and command lines ---------------------------------------------------------

    def _plan(self) -> None:
        cfg, n = self.config, self.config.vehicles
        fixed = {k: getattr(cfg, k) for k in PORT_FIELDS if k != "gcs_port"}  # these count up per vehicle
        for name, base in fixed.items():
            if base is None:
                continue
            for p in range(base, base + n):
                if not port_free(p):
                    raise SilUsageError(f"{name.replace('_', ' ')} {p} is in use by another process "
                                        "(leave it out: the stack leases free ports)")
        need = [k for k, v in fixed.items() if v is None]
        auto = {}
        if need or cfg.gcs_port is None:
            try:
                self.lease = PortLease(len(need) * n + 1)
            except PortsUnavailable as e:
                raise SilUsageError(str(e)) from None
            it = iter(range(self.lease.base, self.lease.base + self.lease.count, n))
            auto = {k: next(it) for k in need}
            auto["gcs_port"] = self.lease.base + self.lease.count - 1
        ports = {name: getattr(cfg, name) if getattr(cfg, name) is not None else auto[name] for name in PORT_FIELDS}
        argv = cfg.up_argv(with_ports=False) + runconfig.argv(runconfig.UP, {
            **ports, "gcs_bind_port": 0, "api_bind_port": 0, "data_dir": str(self.log_dir)})
        args = check_options(runconfig.UP, argv, self.label)
        self.ports = launcher.vehicle_ports(args)
        self.commands = launcher.child_commands(args)
        shift_cpus(self.commands, worker_index())  # parallel workers' pairs on different CPUs
        self.args = args
        for name, cmd in self.commands.items():
            sim = name.startswith("simulator")
            cmd += list(TOLERANT_SIM if sim else TOLERANT_AUTOPILOT)  # before the test's own
            if sim and self.gated:
                cmd.append("--gated")
            cmd += [str(a) for a in (cfg.sim_args if sim else cfg.autopilot_args)]

    @property
    def api_port(self) -> int:
        return self.ports[0].api

    @property
    def truth_port(self) -> int:
        return self.ports[0].truth

    @property
    def gcs_port(self) -> int:
        return self.ports[0].gcs

    @property
    def zenoh_port(self) -> int:
        return self.ports[0].zenoh

    def vehicle_dir(self, sysid: int = 1) -> Path:
        return self.log_dir / f"vehicle-{sysid}"

    # ---- processes -----------------------------------------------------------------------

    def start(self, order: Optional[list[str]] = None) -> "Stack":
        """Lease ports, listen for truth, start every process (in ``order`` if given)."""
        if not self.commands:
            self._plan()
        if self.listen_truth:
            for v in self.ports:
                if v.sysid in self.truths:  # started in parts (``order``): read since the first
                    continue
                self.truths[v.sysid] = TruthSeries(v.truth, timing=self.timing, pump=self.pump,
                                                   label=self._vlabel(v.sysid))
        names = order or [n for n in self.commands if n.startswith("simulator")] + \
            [n for n in self.commands if n.startswith("autopilot")]
        for name in names:
            self._spawn(name)
        return self

    def _vlabel(self, sysid: int) -> str:
        return f"vehicle {sysid}"

    def _spawn(self, name: str, append: bool = False) -> None:
        out = open(self.log_dir / f"{name}.log", "ab" if append else "wb")
        argv = self.commands[name]
        if sys.platform.startswith("linux"):
            argv = [sys.executable, "-c", _EXEC_WITH_PARENT_DEATH_SIGNAL, str(os.getpid()), *argv]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        try:
            self.procs[name] = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env,
                                                stdin=subprocess.DEVNULL, process_group=0)
        finally:
            out.close()
        self.exit_codes.pop(name, None)

    def kill(self, name: str) -> None:
        """kill -9 one process (a crash, not a shutdown)."""
        self.killed.add(name)
        self.procs[name].kill()
        self.procs[name].wait(timeout=10)

    def restart(self, name: str) -> None:
        self.killed.discard(name)
        self._spawn(name, append=True)

    def dead(self) -> dict[str, int]:
        """Processes that have exited: name -> exit code."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self) -> dict[str, int]:
        """Close the ground stations, stop and reap every process; exit codes by name
        (0 = a clean SIGTERM shutdown). Safe to call twice."""
        for v in self.vehicles.values():
            v.link.use_gate(None)
            v.close()
        if self.clock is not None:
            self.clock.close()
            self.clock = None
        for t in self.truths.values():
            t.close()
        if not self.stopped:
            live = {n for n, p in self.procs.items() if p.poll() is None}
            procs.stop_processes(self.procs.values(), STOP_GRACE_S)
            self.exit_codes = {n: p.returncode for n, p in self.procs.items()}
            self.stopped_running = live
            self.stopped = True
        if self.lease is not None:
            self.lease.release()
        return dict(self.exit_codes)

    def log(self, name: str) -> str:
        path = self.log_dir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def tail(self, name: str, lines: int = TAIL_LINES) -> list[str]:
        return self.log(name).splitlines()[-lines:]

    def tlogs(self) -> list[Path]:
        return sorted(self.log_dir.glob("vehicle-*/logs/*.tlog"))

    # ---- ground side ---------------------------------------------------------------------

    def truth(self, sysid: int = 1) -> TruthSeries:
        """Vehicle ``sysid``'s ground truth since the start."""
        if sysid not in self.truths:
            raise KeyError(f"no truth series for vehicle {sysid} (stack of {self.config.vehicles}; truth=False?)")
        return self.truths[sysid]

    def vehicle(self, sysid: int = 1) -> Vehicle:
        """A ground station for vehicle ``sysid`` on its API link (or the GCS link)."""
        if sysid not in self.vehicles:
            v = self.ports[sysid - 1]
            port = v.api if self.link_kind == "api" else v.gcs
            new = Vehicle(f"udpin:127.0.0.1:{port}", sysid, timing=self.timing, label=self._vlabel(sysid))
            for other in self.vehicles.values():  # while one waits, the others keep streaming
                new.link.idle_tasks.append(_every(SIBLING_POLL_S, other.link.poll))
                other.link.idle_tasks.append(_every(SIBLING_POLL_S, new.link.poll))
            if self.gated:
                new.link.use_gate(lambda: self.advance(exclude=sysid))
            self.vehicles[sysid] = new
        return self.vehicles[sysid]

    def _open_clock(self) -> None:
        if self.clock is None:
            if self.args.zenoh_connect:  # through a router, as every process of the stack
                connect, mode = list(self.args.zenoh_connect), "client"
            else:
                connect, mode = [f"tcp/127.0.0.1:{v.zenoh}" for v in self.ports], "peer"
            self.clock = ClockGate([v.sysid for v in self.ports], connect, mode,
                                   wall_factor=self.timing.wall_factor, truth=self.truths.get)

    def advance(self, exclude: Optional[int] = None) -> None:
        """Gated clock: every vehicle one chunk further (the other ground stations read what
        their vehicles sent meanwhile: ``exclude`` is the one whose own pump asks)."""
        if not self.gated:
            raise RuntimeError(f"{self.label}: advance() needs a gated stack (gated=True)")
        self._open_clock()
        try:
            if not self._clock_started:
                self._check_alive("while starting")
                self.clock.start(START_WALL_S)  # (the gate scales it by the wall factor)
                self._clock_started = True
                for v in self.vehicles.values():  # from here on every message is on sim time
                    v.link.restart_clock()
            self.clock.advance()
        except ClockError as e:
            self._check_alive("while its clock was granted")
            raise FlightFailed(f"{self.label}: {e}\n" + self.describe()) from None
        for sysid, v in self.vehicles.items():
            if sysid != exclude:
                v.link.poll()

    def pump(self, wall_s: float = 0.01) -> None:
        """Serve every ground station's link (setpoint streams, heartbeats) for ~``wall_s``;
        gated: read what is pending, then advance the clock one chunk."""
        if self.gated:
            for v in self.vehicles.values():
                v.link.poll()
            self.advance()
            return
        if not self.vehicles:
            time.sleep(wall_s)
            return
        for v in list(self.vehicles.values()):
            v.pump(wall_s / len(self.vehicles))

    def wait_until(self, predicate, sim_timeout: float = 30.0, what: str = "condition"):
        """Serve every vehicle's link until ``predicate()`` is truthy; its value. Sim time is
        vehicle 1's truth (every vehicle's own clock when there is no truth)."""
        clock = self.truths.get(1)
        start = clock.t if clock else None
        net = SafetyNet(self.timing, f"{self.label}: {what}", sim_timeout, start)
        while True:
            value = predicate()
            if value:
                return value
            now = clock.t if clock else max((v.link.vehicle_s for v in self.vehicles.values()), default=None)
            if start is None:
                start = now
            if now is not None and now - start > sim_timeout:
                raise SilTimeout(f"{self.label}: {what}: not within {sim_timeout:g} s of sim time")
            net.check(now)
            self.pump(0.01)

    def up(self, wall_timeout: float = START_WALL_S) -> "Stack":
        """Start, wait until every vehicle is ready (healthy HEARTBEAT, state stream, truth),
        then preload parameters and the mission. A process that exits meanwhile fails it
        with its own last words."""
        if not self.procs:
            self.start()
        end = time.monotonic() + wall_timeout * self.timing.wall_factor
        for sysid in range(1, self.config.vehicles + 1):
            v = self.vehicle(sysid)
            while True:
                self._check_alive("while starting")
                try:
                    v.link.deadline = min(end, time.monotonic() + 0.5)
                    v.link.discover(0.5)
                    break
                except Exception:
                    if time.monotonic() > end:
                        raise FlightFailed(f"{self.label}: no HEARTBEAT from vehicle {sysid} within "
                                           f"{wall_timeout:g} s of wall time\n" + self.describe()) from None
                finally:
                    v.link.deadline = float("inf")
        for sysid, v in self.vehicles.items():
            truth = self.truths.get(sysid)
            while not (v.heartbeat is not None and v.heartbeat.system_status != MAV_STATE_CRITICAL
                       and v.position is not None and (truth is None or len(truth))):
                self._check_alive("while starting")
                if time.monotonic() > end:
                    raise FlightFailed(f"{self.label}: vehicle {sysid} not ready within {wall_timeout:g} s "
                                       f"of wall time ({v.status()})\n" + self.describe())
                self.pump(0.02)
        for v in self.vehicles.values():
            for name, value in self.config.params.items():
                v.set_param(name, value)
            if self.config.mission is not None:
                v.upload_mission(self.config.mission)
        return self

    def _check_alive(self, when: str) -> None:
        dead = self.dead()
        if dead:
            name, code = next(iter(dead.items()))
            last = next((ln for ln in reversed(self.tail(name, 40)) if "error" in ln.lower()),
                        (self.tail(name, 1) or ["(no output)"])[0])
            raise FlightFailed(f"{self.label}: {name} exited with code {code} {when}: {last.strip()}")

    # ---- reporting -----------------------------------------------------------------------

    def by_hand(self) -> str:
        """The ``sil up`` command that starts the same stack by hand (default ports)."""
        cfg = self.config
        words = ["sil", "up", *cfg.up_argv(with_ports=False)]
        out = shlex.join(words)
        if cfg.sim_args or cfg.autopilot_args:
            out += "  # plus sil-sim " + shlex.join(map(str, cfg.sim_args)) + \
                   " / sil-autopilot " + shlex.join(map(str, cfg.autopilot_args))
        return out

    def describe(self, tail: int = TAIL_LINES) -> str:
        """Seed, command lines, each process's state and last output lines, tlogs, truth."""
        cfg = self.config
        lines = [f"{self.label}: seed {cfg.seed}, world {cfg.world or 'calm'}, speed {cfg.speed:g}, "
                 f"{cfg.vehicles} vehicle(s), controller {cfg.controller or ap_main.SUPPLIED['controller'][1]}; logs in {self.log_dir}",
                 f"same stack by hand: {self.by_hand()}"]
        for name, cmd in self.commands.items():
            p = self.procs.get(name)
            state = "not started" if p is None else \
                "running" if p.poll() is None and not self.stopped else f"exit code {p.returncode}"
            lines.append(f"{name} ({state}): {shlex.join(cmd)}")
            for ln in self.tail(name, tail):
                lines.append(f"    {ln}")
        for path in self.tlogs():
            lines.append(f"tlog: {path}")
        for sysid, t in self.truths.items():
            lines.append(t.summary())
        for v in self.vehicles.values():
            lines.append(v.status())
        return "\n".join(lines)


class AttachedStack:
    """``--sil-connect URL``: an external MAVLink vehicle instead of processes (no truth)."""

    def __init__(self, url: str, timing: Timing, config: Optional[StackConfig] = None, label: str = "attached",
                 passive: bool = False):
        self.url, self.timing, self.label = url, timing, label
        self.passive = passive  # another client (MAVSDK) owns the one link: open nothing
        self.config = config or StackConfig()
        self.vehicles: dict[int, Vehicle] = {}
        self.truths: dict[int, TruthSeries] = {}
        self.commands: dict = {}
        self.procs: dict = {}

    def vehicle(self, sysid: int = 1) -> Vehicle:
        if not self.vehicles:
            try:
                v = Vehicle(self.url, None, timing=self.timing, label="vehicle")
            except OSError as e:  # a port in use, no such host or serial device
                raise SilUsageError(f"--sil-connect {self.url}: cannot open it: {e}") from None
            self.vehicles[1] = v
            estimate = TruthSeries(None, timing=self.timing, pump=self.pump, label=f"{self.url}",
                                   ground_truth=False)
            v._extra_listeners.append(estimate.feed)
            self.truths[1] = estimate
        if sysid != 1:
            raise KeyError("--sil-connect attaches to one vehicle")
        return self.vehicles[1]

    def truth(self, sysid: int = 1) -> TruthSeries:
        self.vehicle(sysid)
        return self.truths[1]

    def pump(self, wall_s: float = 0.01) -> None:
        for v in self.vehicles.values():
            v.pump(wall_s)

    def wait_until(self, predicate, sim_timeout: float = 30.0, what: str = "condition"):
        return self.vehicle(1).wait_until(predicate, sim_timeout, what)

    def up(self, wall_timeout: float = START_WALL_S) -> "AttachedStack":
        if self.passive:
            if self.config.params or self.config.mission is not None:
                raise SilUsageError(f"--sil-connect {self.url}: MAVSDK owns the one link, so params and "
                                    "mission cannot be preloaded; set them with MAVSDK in the test")
            return self
        v = self.vehicle(1)
        v.connect(wall_timeout)
        v.wait_ready()
        for name, value in self.config.params.items():
            v.set_param(name, value)
        if self.config.mission is not None:
            v.upload_mission(self.config.mission)
        return self

    def stop(self) -> dict:
        for v in self.vehicles.values():
            v.close()
        return {}

    def describe(self, tail: int = TAIL_LINES) -> str:
        lines = [f"attached to {self.url} (--sil-connect): no processes, no ground truth"]
        for v in self.vehicles.values():
            lines.append(v.status())
        for t in self.truths.values():
            lines.append(t.summary())
        return "\n".join(lines)
