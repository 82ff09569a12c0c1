"""A raw-link ground station for protocol-level tests: pymavlink on a stack's API link, plus an
observer of the simulator's truth stream, pumped by the test itself (docs/testing.md, "A raw
MAVLink link").

Where :class:`~sil_tools.testing.vehicle.Vehicle` speaks for a ground station (PX4 phases,
retries, waits on the vehicle's clock), ``Gcs`` hands the test the bare links: it sends what
the test asks, records every HEARTBEAT, COMMAND_ACK and STATUSTEXT, streams a position
setpoint at 20 Hz if one is set, and waits in sim time read from the truth stream. Use it on
a stack started with ``sil_stack_factory(link=None)``: ungated, no plugin ground station on
the API link and no truth reader on the truth port (the two ports this class binds).
"""

from __future__ import annotations

import math
import os
import time
from typing import Optional

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink loads (the stacks speak MAVLink 2)
from pymavlink import mavutil  # noqa: E402

WALL_CAP = 120.0  # hang guard for any single wait [wall s]; budgets themselves are sim time
SETPOINT_PERIOD_S = 0.05  # the setpoint stream's period [wall s] (20 Hz, as a ground station)


class Gcs:
    """A ground station on the API link plus an observer of the simulator's truth stream."""

    def __init__(self, stack=None, api_port: Optional[int] = None, truth_port: Optional[int] = None,
                 sysid: int = 1):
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
        if self.setpoint is not None and now - self._sp_wall >= SETPOINT_PERIOD_S:
            self._sp_wall = now
            n, e, d, yaw = self.setpoint
            mask = 0x9F8 if yaw is not None else 0xDF8
            self.link.mav.set_position_target_local_ned_send(
                0, self.sysid, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask, n, e, d,
                0, 0, 0, 0, 0, 0, yaw or 0.0, 0)
        if not got:
            time.sleep(wait)

    def wait(self, pred, sim_budget: Optional[float] = None, what: str = "condition"):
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

    def command(self, cmd: int, *params: float, budget_wall: float = 6.0, target: Optional[int] = None):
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

    def truth_ned(self) -> Optional[tuple[float, float, float]]:
        return (self.pos.x, self.pos.y, self.pos.z) if self.pos else None

    def truth_error(self, target) -> float:
        p = self.truth_ned()
        return math.dist(p, target) if p else math.inf
