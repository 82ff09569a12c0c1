"""An append-only flight log file, the part the tlog and the ULog writer share: buffered,
flushed at least once every ``flush_period`` s of wall time (every write checks the
deadline; and on close), so a crash loses at most that much; a failed write (disk full)
stops this log, never the flight."""

from __future__ import annotations

import logging
import time
from pathlib import Path

log = logging.getLogger("autopilot.mavlink.logfile")


class LogFile:
    def __init__(self, path: str | Path, mode: str, what: str, flush_period: float = 1.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, mode, buffering=64 * 1024)
        self._what = what  # "tlog", "ulog": how the error names it
        self._period = flush_period
        self._next_flush = time.monotonic() + flush_period
        self.failed = False  # a write failed: logging stopped, flying goes on

    def write(self, data: bytes) -> bool:
        """Append ``data``; whether it was taken (False once logging has stopped)."""
        if self.failed:
            return False
        taken = False
        try:
            self._f.write(data)
            taken = True
            now = time.monotonic()
            if now >= self._next_flush:
                self._f.flush()
                self._next_flush = now + self._period
        except (OSError, ValueError) as e:
            self.failed = True
            log.error("%s %s: write failed, logging stopped: %s", self._what, self.path, e)
        return taken

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        try:
            self._f.close()
        except OSError:
            pass
