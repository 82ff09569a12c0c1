"""Telemetry log (.tlog): every MAVLink packet the vehicle sends and receives.

The format MAVProxy and QGroundControl write, which pymavlink's ``mavlogdump.py`` reads: per
packet an 8-byte big-endian timestamp (microseconds since the Unix epoch, wall clock: a log
is matched against the real world) followed by the raw packet bytes. Buffered, flushed at
least once a second of wall time (and on close), so a crash loses at most a second: the
vehicle sends a HEARTBEAT every second even while the simulator is stalled, and every write
checks the flush deadline.
"""

from __future__ import annotations

import logging
import struct
import time
from pathlib import Path

log = logging.getLogger("autopilot.mavlink.tlog")

_STAMP = struct.Struct(">Q")


class Tlog:
    def __init__(self, path: str | Path, flush_period: float = 1.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "ab", buffering=64 * 1024)
        self._period = flush_period
        self._next_flush = time.monotonic() + flush_period
        self.packets = 0
        self.failed = False  # a write failed (disk full): logging stopped, flying goes on

    def write(self, packet: bytes) -> None:
        if self.failed:
            return
        try:
            self._f.write(_STAMP.pack(int(time.time() * 1e6)) + packet)
            self.packets += 1
            now = time.monotonic()
            if now >= self._next_flush:
                self._f.flush()
                self._next_flush = now + self._period
        except (OSError, ValueError) as e:
            self.failed = True
            log.error("tlog %s: write failed, logging stopped: %s", self.path, e)

    def close(self) -> None:
        try:
            self._f.close()
        except OSError:
            pass


def default_name(vehicle_id: int) -> str:
    return time.strftime(f"vehicle{vehicle_id}-%Y%m%d-%H%M%S.tlog")
