"""Test helpers: start the real processes on free ports and talk to them like a GCS."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from sil_tools.procs import free_port, stop_processes  # noqa: E402,F401  (tests import free_port from here)

ROOT = Path(__file__).resolve().parent.parent
WALL_CAP = 120.0  # hang guard for any single wait [wall s]; budgets themselves are sim time


@dataclass
class Stack:
    """A simulator and an autopilot process on free ports."""

    speed: float = 0.0
    extra_sim: list = field(default_factory=list)
    extra_ap: list = field(default_factory=list)
    log_dir: Path | None = None

    def __post_init__(self) -> None:
        self.api_port = free_port()
        self.gcs_port = free_port()
        self.truth_port = free_port()
        self.zenoh_port = free_port(socket.SOCK_STREAM)
        self.procs: dict[str, subprocess.Popen] = {}
        # parameters, mission and tlog of this stack only (never the user's ~/.local/state)
        self.data_dir = Path(tempfile.mkdtemp(prefix="sil-ap-", dir=self.log_dir))

    def sim_cmd(self) -> list[str]:
        return [sys.executable, "-m", "simulator", "--speed", str(self.speed),
                "--truth-port", str(self.truth_port), "--zenoh-port", str(self.zenoh_port),
                *self.extra_sim]

    def ap_cmd(self) -> list[str]:
        return [sys.executable, "-m", "autopilot", "--api-port", str(self.api_port),
                "--gcs-port", str(self.gcs_port), "--gcs-bind-port", "0", "--api-bind-port", "0",
                "--zenoh-port", str(self.zenoh_port), "--data-dir", str(self.data_dir),
                *self.extra_ap]

    def _spawn(self, name: str, argv: list[str], append: bool = False) -> None:
        out = open(self.log_dir / f"{name}.log", "ab" if append else "wb") if self.log_dir else subprocess.DEVNULL
        self.procs[name] = subprocess.Popen(argv, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)

    def start(self, order=("simulator", "autopilot")) -> "Stack":
        for name in order:
            self._spawn(name, self.sim_cmd() if name == "simulator" else self.ap_cmd())
        return self

    def kill(self, name: str) -> None:
        """kill -9 one process (a crash, not a shutdown)."""
        self.procs[name].kill()
        self.procs[name].wait(timeout=10)

    def restart(self, name: str) -> None:
        self._spawn(name, self.sim_cmd() if name == "simulator" else self.ap_cmd(), append=True)

    def stop(self) -> dict[str, int]:
        """Stop every process; their exit codes by name (0 = clean SIGTERM shutdown)."""
        stop_processes(self.procs.values())
        return {name: p.returncode for name, p in self.procs.items()}

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace") if self.log_dir else ""


class Gcs:
    """A ground station on the API link plus an observer of the simulator's truth stream."""

    def __init__(self, stack: Stack | None = None, api_port: int | None = None,
                 truth_port: int | None = None, sysid: int = 1):
        api_port = api_port or stack.api_port
        truth_port = truth_port or stack.truth_port
        self.sysid = sysid  # the vehicle this ground station commands
        self.link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api_port}",
                                               source_system=255, source_component=190)
        self.truth = mavutil.mavlink_connection(f"udpin:127.0.0.1:{truth_port}",
                                                source_system=254, source_component=190)
        self.hb = None  # last autopilot HEARTBEAT
        self.pos = None  # last truth LOCAL_POSITION_NED
        self.truth_ms = 0  # sim time of the last truth sample [ms]
        self.acks: list = []
        self.texts: list[str] = []
        self.msgs: dict[str, object] = {}  # last message of each type on the API link
        self.setpoint = None  # (n, e, d, yaw) streamed by pump()
        self._sp_wall = 0.0

    def close(self) -> None:
        self.link.close()
        self.truth.close()

    def pump(self, wait: float = 0.01) -> None:
        """Read everything pending on both links; stream the setpoint at 20 Hz (wall)."""
        got = False
        for conn, is_truth in ((self.link, False), (self.truth, True)):
            while True:
                m = conn.recv_match(blocking=False)
                if m is None:
                    break
                got = True
                t = m.get_type()
                if is_truth:
                    if t == "LOCAL_POSITION_NED":
                        self.pos, self.truth_ms = m, m.time_boot_ms
                    continue
                self.msgs[t] = m
                if t == "HEARTBEAT" and m.get_srcComponent() == 1 and m.get_srcSystem() == self.sysid:
                    self.hb = m
                elif t == "COMMAND_ACK":
                    self.acks.append(m)
                elif t == "STATUSTEXT":
                    self.texts.append(m.text)
        now = time.monotonic()
        if self.setpoint is not None and now - self._sp_wall >= 0.05:
            self._sp_wall = now
            n, e, d, yaw = self.setpoint
            mask = 0x9F8 if yaw is not None else 0xDF8
            self.link.mav.set_position_target_local_ned_send(
                0, self.sysid, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                0, 0, 0, 0, 0, 0, yaw or 0.0, 0)
        if not got:
            time.sleep(wait)

    def wait(self, pred, sim_budget: float | None = None, what: str = "condition"):
        """Pump until ``pred()`` is truthy; fail after ``sim_budget`` sim seconds."""
        start_ms = self.truth_ms
        wall_end = time.monotonic() + WALL_CAP
        while time.monotonic() < wall_end:
            self.pump()
            v = pred()
            if v:
                return v
            if sim_budget is not None and self.truth_ms - start_ms > sim_budget * 1000:
                raise AssertionError(f"{what}: not within {sim_budget} s of sim time "
                                     f"(texts: {self.texts[-5:]})")
        raise AssertionError(f"{what}: not within {WALL_CAP} s of wall time (hang guard)")

    def wait_heartbeat(self):
        return self.wait(lambda: self.hb, what="autopilot heartbeat")

    def command(self, cmd: int, *params: float, budget_wall: float = 6.0, target: int | None = None):
        """COMMAND_LONG to the autopilot; returns its COMMAND_ACK (retries like MAVSDK)."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(3):
            self.acks.clear()
            self.link.mav.command_long_send(target or self.sysid, 1, cmd, attempt, *p)
            end = time.monotonic() + budget_wall / 3
            while time.monotonic() < end:
                self.pump()
                for a in self.acks:
                    if a.command == cmd:
                        return a
        raise AssertionError(f"no COMMAND_ACK for command {cmd}")

    @property
    def armed(self) -> bool:
        return bool(self.hb and self.hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def truth_ned(self) -> tuple[float, float, float] | None:
        return (self.pos.x, self.pos.y, self.pos.z) if self.pos else None

    def truth_error(self, target) -> float:
        p = self.truth_ned()
        return math.dist(p, target) if p else math.inf


class Truth:
    """The simulator's truth stream read on a thread, for tests whose client blocks (MAVSDK, MAVProxy)."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
        self.pos = None
        self.ms = 0
        self.history: list = []  # every (time_boot_ms, pos) received, in order
        self.att = None  # last (roll, pitch, yaw, rollspeed, pitchspeed, yawspeed) FRD/NED [rad, rad/s]
        self.att_history: list = []  # every (time_boot_ms, att) received, in order
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        while not self._stop.is_set():
            m = self.conn.recv_match(type=["LOCAL_POSITION_NED", "ATTITUDE"], blocking=True, timeout=0.2)
            if m is None:
                continue
            if m.get_type() == "ATTITUDE":
                self.att = (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
                self.att_history.append((m.time_boot_ms, self.att))
            else:
                self.pos, self.ms = (m.x, m.y, m.z), m.time_boot_ms
                self.history.append((m.time_boot_ms, self.pos))

    def wait(self, pred, sim_budget: float, what: str):
        """Until a truth sample received from now on satisfies ``pred`` (every sample is
        checked, not only the newest: a fast sim passes a waypoint between two polls)."""
        start, seen = self.ms, len(self.history)
        end = time.monotonic() + WALL_CAP
        while time.monotonic() < end:
            new = self.history[seen:]
            seen += len(new)
            for ms, pos in new:
                if pred(pos):
                    return pos
                if ms - start > sim_budget * 1000:
                    raise AssertionError(f"{what}: not within {sim_budget} s of sim time (at {pos})")
            time.sleep(0.01)
        raise AssertionError(f"{what}: hang guard")

    def since(self, ms: int, attitude: bool = False) -> list:
        """The (time_boot_ms, value) samples from sim time ``ms`` on."""
        return [h for h in (self.att_history if attitude else self.history) if h[0] >= ms]

    def sleep(self, sim_s: float) -> None:
        """Wait ``sim_s`` seconds of sim time (truth clock)."""
        end_ms, wall_end = self.ms + sim_s * 1000, time.monotonic() + WALL_CAP
        while self.ms < end_ms:
            if time.monotonic() > wall_end:
                raise AssertionError("truth clock stalled (hang guard)")
            time.sleep(0.01)

    def close(self):
        self._stop.set()
        self._t.join(1.0)
        self.conn.close()
