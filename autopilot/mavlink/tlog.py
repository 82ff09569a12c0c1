"""Telemetry log (.tlog): every MAVLink packet the vehicle sends and receives.

The format MAVProxy and QGroundControl write, which pymavlink's ``mavlogdump.py`` reads: per
packet an 8-byte big-endian timestamp (microseconds since the Unix epoch, wall clock: a log
is matched against the real world) followed by the raw packet bytes. Buffered, flushed at
least once a second of wall time (and on close), so a crash loses at most a second: the
vehicle sends a HEARTBEAT every second even while the simulator is stalled, and every write
checks the flush deadline.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path

from autopilot.mavlink.logfile import LogFile

_STAMP = struct.Struct(">Q")


class Tlog:
    def __init__(self, path: str | Path, flush_period: float = 1.0):
        self._file = LogFile(path, "ab", "tlog", flush_period)
        self.path = self._file.path
        self.packets = 0

    @property
    def failed(self) -> bool:
        """A write failed (disk full): logging stopped, flying goes on."""
        return self._file.failed

    def write(self, packet: bytes) -> None:
        if self._file.write(_STAMP.pack(int(time.time() * 1e6)) + packet):
            self.packets += 1

    def close(self) -> None:
        self._file.close()


def default_name(vehicle_id: int) -> str:
    return time.strftime(f"vehicle{vehicle_id}-%Y%m%d-%H%M%S.tlog")
