"""``sil bench``'s external view: a ground station in its own process, as a user runs one.

    python -m sil_tools.bench_gcs --api PORT --gcs PORT --truth PORT [--windows 5] [--seconds 8]

It listens where the autopilot's GCS and API links and the simulator's truth stream send
(udpin, as QGroundControl, MAVSDK and an observer do), reads and parses every message that
arrives on the three, sends a GCS heartbeat every second, arms and takes off (unless
``--no-takeoff``), waits ``--climb`` sim seconds, and then measures the real-time factor in
``--windows`` consecutive windows of ``--seconds`` wall seconds: the slope of the truth
stream's sim time against the wall time its samples arrived. With ``--hold`` it instead
keeps reading for that many wall seconds (the idle-CPU measurement). Prints a JSON line when
it starts measuring (or holding), and one with the results.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink


class Ground:
    def __init__(self, api: int, gcs: int, truth: int, sysid: int):
        self.sysid = sysid
        self.api = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api}", source_system=255, source_component=190)
        self.gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs}", source_system=255, source_component=191)
        self.truth = mavutil.mavlink_connection(f"udpin:127.0.0.1:{truth}", source_system=254, source_component=190)
        self.links = (self.api, self.gcs, self.truth)
        self.socks = {c.port.fileno(): c for c in self.links}
        self.messages = 0
        self.last_truth: tuple[float, int] | None = None  # (wall arrival, time_boot_ms)
        self.first_truth: tuple[float, int] | None = None
        self.acks: list = []
        self.heartbeat_seen = False
        self._next_hb = 0.0

    def pump(self, timeout: float = 0.005) -> None:
        """Read and parse everything waiting on the three links (one select)."""
        now = time.monotonic()
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            for c in (self.gcs, self.api):  # (udpin: sent once the vehicle has talked to us)
                c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
        ready, _, _ = select.select(list(self.socks), [], [], timeout)
        for fd in ready:
            c = self.socks[fd]
            for m in iter(lambda: c.recv_msg(), None):
                self.messages += 1
                kind = m.get_type()
                if c is self.truth:
                    if kind == "LOCAL_POSITION_NED":
                        s = (time.monotonic(), m.time_boot_ms)
                        self.first_truth = self.first_truth or s
                        self.last_truth = s
                elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                    self.heartbeat_seen = True
                elif kind == "COMMAND_ACK":
                    self.acks.append(m)

    def wait(self, cond, wall: float, what: str) -> None:
        end = time.monotonic() + wall
        while not cond():
            if time.monotonic() > end:
                raise SystemExit(f"bench gcs: {what}")
            self.pump()

    def arm_and_take_off(self) -> None:
        self.wait(lambda: self.heartbeat_seen, 60.0, "no heartbeat from the autopilot")
        end = time.monotonic() + 30.0
        while True:
            self.acks.clear()
            self.api.mav.command_long_send(self.sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            t = time.monotonic() + 0.5
            while time.monotonic() < t and not any(a.command == 400 for a in self.acks):
                self.pump()
            if any(a.command == 400 and a.result == 0 for a in self.acks):
                break
            if time.monotonic() > end:
                raise SystemExit("bench gcs: could not arm")
        nan = math.nan
        self.api.mav.command_long_send(self.sysid, 1, M.MAV_CMD_NAV_TAKEOFF, 0, nan, nan, nan, nan, nan, nan, nan)

    def sim_ms(self) -> int:
        self.wait(lambda: self.last_truth is not None, 30.0, "no truth stream")
        return self.last_truth[1]

    def window(self, seconds: float) -> float:
        self.first_truth = None
        self.pump(0.0)
        self.first_truth = None
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.pump()
        if self.first_truth is None or self.last_truth is self.first_truth:
            raise SystemExit("bench gcs: the truth stream stopped")
        (w0, ms0), (w1, ms1) = self.first_truth, self.last_truth
        return (ms1 - ms0) / 1000.0 / (w1 - w0)


def arm_and_take_off(link, sysid: int) -> None:
    """Arm vehicle ``sysid`` over a pymavlink connection (retrying until the vehicle's state
    stream is live), then take off to MIS_TAKEOFF_ALT."""
    end = time.monotonic() + 60
    while time.monotonic() < end:
        link.mav.command_long_send(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if ack and ack.command == M.MAV_CMD_COMPONENT_ARM_DISARM and ack.result == 0:
            break
    else:
        raise RuntimeError(f"could not arm vehicle {sysid}")
    nan = math.nan
    link.mav.command_long_send(sysid, 1, M.MAV_CMD_NAV_TAKEOFF, 0, nan, nan, nan, nan, nan, nan, nan)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sil_tools.bench_gcs")
    p.add_argument("--api", type=int, required=True)
    p.add_argument("--gcs", type=int, required=True)
    p.add_argument("--truth", type=int, required=True)
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument("--no-takeoff", action="store_true")
    p.add_argument("--climb", type=float, default=4.0, help="sim seconds after take-off before measuring")
    p.add_argument("--windows", type=int, default=1)
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--hold", type=float, default=None, help="just read for this many wall seconds")
    a = p.parse_args(argv)
    g = Ground(a.api, a.gcs, a.truth, a.sysid)
    t_start = time.monotonic()
    if not a.no_takeoff:
        g.arm_and_take_off()
    else:
        g.wait(lambda: g.heartbeat_seen, 60.0, "no heartbeat from the autopilot")
    start = g.sim_ms()
    while g.sim_ms() - start < a.climb * 1000.0:
        g.pump()
    out: dict = {"ready_after_s": time.monotonic() - t_start}
    m0, t0 = g.messages, time.monotonic()
    if a.hold is not None:
        print(json.dumps({**out, "ready": True}), flush=True)  # the bench starts its CPU clock now
        end = time.monotonic() + a.hold
        while time.monotonic() < end:
            g.pump(0.05)
    else:
        print(json.dumps({**out, "measuring": True}), flush=True)  # the bench starts its CPU clocks now
        first = g.last_truth
        out["windows"] = [g.window(a.seconds) for _ in range(a.windows)]
        (w0, ms0), (w1, ms1) = first, g.last_truth
        out["rtf_all_windows"] = (ms1 - ms0) / 1000.0 / (w1 - w0)
    out["messages_per_s"] = (g.messages - m0) / (time.monotonic() - t0)
    print(json.dumps(out), flush=True)
    for c in g.links:
        c.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
