"""Test helpers: the plugin's stack as the older tests start it, and a raw-link ground station.

New end-to-end tests use the pytest plugin's fixtures (sil_stack, sil_vehicle, sil_truth:
docs/testing.md); ``Gcs`` stays for the protocol-level tests that need the raw link."""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from sil_tools import testing  # noqa: E402
from sil_tools.procs import free_port  # noqa: E402,F401  (tests import free_port from here)

ROOT = Path(__file__).resolve().parent.parent
WALL_CAP = 120.0  # hang guard for any single wait [wall s]; budgets themselves are sim time


class Stack(testing.Stack):
    """The plugin's stack (sil_tools.testing.Stack) as the older tests build it: started
    without waiting, without truth readers or ground stations (the test brings its own)."""

    def __init__(self, speed: float = 0.0, extra_sim=(), extra_ap=(), log_dir: Path | None = None):
        super().__init__(testing.StackConfig(speed=speed, sim_args=list(extra_sim), autopilot_args=list(extra_ap),
                                             log_level="INFO"),
                         log_dir=log_dir, truth=False)
        self._plan()
        # parameters, mission and tlog of this stack only (a test may point two stacks at one)
        self.data_dir = Path(tempfile.mkdtemp(prefix="sil-ap-", dir=self.log_dir))

    def start(self, order=("simulator", "autopilot")) -> "Stack":
        self.commands["autopilot"] += ["--data-dir", str(self.data_dir)]  # the last one counts
        return super().start(list(order))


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


class Truth(testing.TruthSeries):
    """The simulator's truth stream read on a thread (the plugin's series), for tests whose
    client blocks (MAVSDK, MAVProxy): ``pos``, ``ms`` and ``wait(pred(pos), ...)``."""

    def __init__(self, port: int):
        super().__init__(port, timing=testing.Timing(0.0))

    @property
    def pos(self):
        s = self.latest
        return s.pos if s else None

    @property
    def ms(self) -> int:
        s = self.latest
        return int(round(s.t * 1000)) if s else 0

    @property
    def att(self):
        """(roll, pitch, yaw, rollspeed, pitchspeed, yawspeed) of the latest sample [rad, rad/s]."""
        s = self.latest
        return (s.roll, s.pitch, s.yaw, s.rollspeed, s.pitchspeed, s.yawspeed) if s else None

    def since(self, ms: int, attitude: bool = False) -> list:
        """The (time_boot_ms, position or attitude) samples from sim time ``ms`` on."""
        out = []
        for s in self.between(ms / 1000.0 - 1e-9):
            value = (s.roll, s.pitch, s.yaw, s.rollspeed, s.pitchspeed, s.yawspeed) if attitude else s.pos
            out.append((int(round(s.t * 1000)), value))
        return out

    def wait(self, pred, sim_budget: float, what: str):
        """Until a truth sample from now on satisfies ``pred(pos)``; its position."""
        return self.wait_until(lambda s: pred(s.pos), sim_budget, what).pos
