"""Flight logs: a ULog per flight, served over the MAVLink log protocol, rotated.

**What is written** (:class:`FlightLog`): one ULog (:mod:`autopilot.mavlink.ulog`) per flight
in ``DATA_DIR/logs`` (``SDLOG_MODE`` 0: from arming to disarming, PX4's default; 1: from boot
to the first disarm, then per flight; 2: from boot to shutdown), with PX4's topic and field
names so PX4's tools plot them: ``vehicle_local_position``, ``vehicle_attitude``,
``vehicle_angular_velocity`` (50 Hz of sim time), ``vehicle_global_position``,
``trajectory_setpoint``, ``vehicle_attitude_setpoint``, ``actuator_motors``,
``battery_status``, ``vehicle_status`` (10 Hz), every STATUSTEXT as a logged string, every
parameter at the start and each change in flight. The tlog of every MAVLink packet
(:mod:`autopilot.mavlink.tlog`) sits beside it (MAVLink FTP serves both).

**Served** (:class:`LogService`, as PX4 1.15's ``mavlink_log_handler``): LOG_REQUEST_LIST ->
LOG_ENTRY per ULog (ids 0-based, oldest first; the one being written too, with its size at
list time; no logs: one entry with ``num_logs`` 0); LOG_REQUEST_DATA -> LOG_DATA of up to 90
bytes each, paced across control steps (:data:`PACKETS_PER_TICK`); LOG_ERASE deletes every
closed log; LOG_REQUEST_END stops a transfer. A log id or offset out of range is answered by a
LOG_DATA with ``count`` 0 and a STATUSTEXT (PX4 is silent).

**Rotation** (:func:`rotate`, at start and before every new log): keep the ``SDLOG_DIRS_MAX``
newest ULogs and tlogs each (PX4 counts date directories; here flights, documented), delete
the oldest while the logs exceed ``SIL_LOG_MAX_MB`` or the disk has less than 300 MiB free
(PX4's rule); never the files being written.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from autopilot.guidance.modes import Mode
from autopilot.mavlink.ulog import Topic, ULogWriter
from autopilot.params.spec import INT32, param
from sil_contract import frames
from sil_contract.schedule import Periodic

log = logging.getLogger("autopilot.mavlink.logs")

PACKETS_PER_TICK = 32
PACKETS_PER_SECOND = 2000.0  # wall-clock pace (a client's socket buffer at --speed 0)
LOG_DATA_MAX = 90
FREE_SPACE_MIN = 300 * 1024 * 1024  # PX4 logger: delete old logs below this much free space


@dataclass(frozen=True)
class LogSettings:
    mode: int = param("SDLOG_MODE", 0, 0, 2, "", "ULog from: 0 arming to disarming, 1 boot to "
                      "disarming, 2 boot to shutdown", integer=True)
    keep: int = param("SDLOG_DIRS_MAX", 20, 0, 1000, "", "flights (ULogs, and tlogs) kept in "
                      "DATA_DIR/logs; 0 = all (PX4 counts date directories)", integer=True)
    max_mb: int = param("SIL_LOG_MAX_MB", 500, 0, 1000000, "MiB", "logs kept at most (oldest "
                        "deleted first); 0 = no limit", integer=True)


# PX4 vehicle_status.nav_state numbers
_NAV_STATE = {Mode.POSCTL: 2, Mode.ALTCTL: 1, Mode.STABILIZED: 15, Mode.ORBIT: 21, Mode.MISSION: 3,
              Mode.LOITER: 4, Mode.RTL: 5, Mode.TERMINATION: 13, Mode.OFFBOARD: 14,
              Mode.TAKEOFF: 17, Mode.LAND: 18}

TOPICS = [
    Topic("vehicle_local_position", [("uint64_t", "timestamp"), ("float", "x"), ("float", "y"),
                                     ("float", "z"), ("float", "vx"), ("float", "vy"), ("float", "vz"),
                                     ("float", "heading")], 0),
    Topic("vehicle_attitude", [("uint64_t", "timestamp"), ("float[4]", "q")], 1),
    Topic("vehicle_angular_velocity", [("uint64_t", "timestamp"), ("float[3]", "xyz")], 2),
    Topic("vehicle_global_position", [("uint64_t", "timestamp"), ("double", "lat"), ("double", "lon"),
                                      ("float", "alt")], 3),
    Topic("trajectory_setpoint", [("uint64_t", "timestamp"), ("float[3]", "position"),
                                  ("float[3]", "velocity"), ("float", "yaw")], 4),
    Topic("vehicle_attitude_setpoint", [("uint64_t", "timestamp"), ("float[4]", "q_d"),
                                        ("float[3]", "thrust_body")], 5),
    Topic("actuator_motors", [("uint64_t", "timestamp"), ("float[4]", "control")], 6),
    Topic("battery_status", [("uint64_t", "timestamp"), ("float", "voltage_v"), ("float", "current_a"),
                             ("float", "remaining"), ("uint8_t", "warning")], 7),
    Topic("vehicle_status", [("uint64_t", "timestamp"), ("uint8_t", "nav_state"),
                             ("uint8_t", "arming_state"), ("uint8_t", "failsafe")], 8),
]


def rotate(directory: Path, settings: LogSettings, keep_open: tuple = ()) -> list[Path]:
    """Delete old logs as the module doc says; returns what was deleted."""
    if not directory.is_dir():
        return []
    busy = {Path(p).resolve() for p in keep_open}
    gone: list[Path] = []

    def files(pattern: str) -> list[Path]:
        out = [p for p in directory.glob(pattern) if p.resolve() not in busy]
        return sorted(out, key=lambda p: p.stat().st_mtime)

    def delete(p: Path) -> None:
        try:
            p.unlink()
            gone.append(p)
        except OSError as e:
            log.warning("cannot delete old log %s: %s", p, e)

    if settings.keep > 0:
        for pattern in ("*.ulg", "*.tlog"):
            old = files(pattern)
            # the file being written counts as one of the kept
            for p in old[:max(0, len(old) - (settings.keep - 1 if busy else settings.keep))]:
                delete(p)
    every = sorted(files("*.ulg") + files("*.tlog"), key=lambda p: p.stat().st_mtime)

    def too_much() -> bool:
        total = sum(p.stat().st_size for p in every) + sum(p.stat().st_size for p in busy if p.exists())
        try:
            low = shutil.disk_usage(directory).free < FREE_SPACE_MIN
        except OSError:
            low = False
        return low or (settings.max_mb > 0 and total > settings.max_mb * 1024 * 1024)
    while every and too_much():
        delete(every.pop(0))
    if gone:
        log.info("log rotation deleted %d old log(s)", len(gone))
    return gone


class FlightLog:
    """Writes the ULog of each flight from the vehicle's telemetry snapshots."""

    def __init__(self, directory: Path | None, sysid: int = 1, store=None,
                 settings: LogSettings = LogSettings(), keep_open: tuple = ()):
        self.dir = Path(directory) if directory else None
        self.sysid = sysid
        self.store = store  # ParamStore: the values logged at the start
        self.settings = settings
        self.keep_open = tuple(keep_open)  # files other writers hold (the tlog)
        self.writer: ULogWriter | None = None
        self._armed = False
        self._booted = False
        self._fast = Periodic.from_rate(50.0)
        self._slow = Periodic.from_rate(10.0)
        self._count = 0
        self.last_snapshot_t = 0.0

    def configure(self, settings: LogSettings) -> None:
        self.settings = settings

    @property
    def open_path(self) -> Path | None:
        return self.writer.path if self.writer else None

    def _param_list(self) -> list:
        store = self.store
        if store is None:
            return []
        return [(p.name, store.get(p.name), p.type == INT32) for p in store.defs]

    def _start(self, t: float) -> None:
        if self.dir is None:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        rotate(self.dir, self.settings, self.keep_open)
        self._count += 1
        name = time.strftime(f"vehicle{self.sysid}-%Y%m%d-%H%M%S") + f"-{os.getpid()}-{self._count}.ulg"
        try:
            self.writer = ULogWriter(self.dir / name, int(t * 1e6), TOPICS, {
                "sys_name": "sil-quad", "ver_hw": "SITL", "ver_sw": "sil-quad backstepping",
                "ver_sw_release": 0x010F00FF, "sys_uuid": f"sil-quad-{self.sysid}"},
                self._param_list())
        except OSError as e:
            log.error("cannot start the flight log in %s: %s", self.dir, e)
            self.writer = None

    def stop(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def text(self, t: float, severity: int, message: str) -> None:
        if self.writer is not None:
            self.writer.text(int(t * 1e6), severity, message)

    def param_changed(self, name: str, value, integer: bool, t: float) -> None:
        if self.writer is not None:
            self.writer.param_changed(name, value, integer)

    def step(self, s) -> None:
        """One telemetry snapshot (every control step): start/stop, then the samples due."""
        if self.dir is None:
            return
        mode = self.settings.mode
        if not self._booted:
            self._booted = True
            if mode in (1, 2):
                self._start(s.t)
        if s.armed and not self._armed and self.writer is None:
            self._start(s.t)
        if not s.armed and self._armed and mode != 2:
            self.stop()
        self._armed = s.armed
        w = self.writer
        if w is None or s.state is None:
            return
        us = int(s.t * 1e6)
        fast, slow = self._fast.due(s.t), self._slow.due(s.t)
        if not (fast or slow):
            return
        pos, vel, att, rates = frames.state_to_mavlink(s.state)
        if fast:
            w.data("vehicle_local_position", us, *pos, *vel, att[2])
            w.data("vehicle_attitude", us, *frames.euler_ned_to_quat(*att))
            w.data("vehicle_angular_velocity", us, *rates)
        if not slow:
            return
        lat, lon, alt = frames.ned_to_geodetic(s.home_geo, pos)
        w.data("vehicle_global_position", us, lat, lon, alt)
        g = s.target
        if g is not None:
            tp = frames.nwu_to_ned(g.pos)
            tv = frames.nwu_to_ned(g.vel) if g.vel is not None else (math.nan,) * 3
            yaw = frames.yaw_paper_to_ned(g.yaw) if g.yaw is not None else math.nan
            w.data("trajectory_setpoint", us, *tp, *tv, yaw)
            if g.att is not None:
                q = frames.euler_ned_to_quat(*frames.euler_paper_to_ned(*g.att))
                thrust = g.thrust if g.thrust is not None else math.nan
                w.data("vehicle_attitude_setpoint", us, *q, 0.0, 0.0, -thrust)
        if s.rotors is not None:
            w.data("actuator_motors", us, *(r / s.w_max for r in s.rotors))
        if s.battery_ok:
            v, a, _, rem = s.battery
            w.data("battery_status", us, v, a, rem, s.battery_level)
        w.data("vehicle_status", us, _NAV_STATE.get(s.mode, 4), 2 if s.armed else 1,
               1 if s.failsafe else 0)


@dataclass
class _Transfer:
    link: object
    addr: tuple
    target: tuple
    log_id: int
    path: Path
    offset: int
    end: int


class LogService:
    """The MAVLink log protocol (LOG_*) over the ULogs in one directory."""

    def __init__(self, flightlog: FlightLog, statustext=None):
        self.flightlog = flightlog
        self.statustext = statustext or (lambda link, text, sev: None)
        self.listed: list[tuple[Path, int, int]] = []  # (path, size, time_utc) by id
        self.transfer: _Transfer | None = None
        self._tokens, self._wall = float(PACKETS_PER_TICK), None

    def logs(self) -> list[tuple[Path, int, int]]:
        d = self.flightlog.dir
        if d is None or not d.is_dir():
            return []
        w = self.flightlog.writer
        if w is not None:
            w.flush()  # the open log's size is what is on disk now
        out = []
        for p in sorted(d.glob("*.ulg"), key=lambda p: (p.stat().st_mtime, p.name)):
            st = p.stat()
            out.append((p, st.st_size, int(st.st_mtime)))
        return out

    def handle(self, msg, link, addr) -> None:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "LOG_REQUEST_LIST":
            self._list(msg, link, addr, src)
        elif kind == "LOG_REQUEST_DATA":
            self._data(msg, link, addr, src)
        elif kind == "LOG_ERASE":
            self.transfer = None
            busy = self.flightlog.open_path
            for p, _, _ in self.logs():
                if busy is None or p.resolve() != busy.resolve():
                    try:
                        p.unlink()
                    except OSError as e:
                        log.warning("LOG_ERASE: cannot delete %s: %s", p, e)
            self.listed = []
            self.statustext(link, "Logs erased", 6)
        elif kind == "LOG_REQUEST_END":
            self.transfer = None

    def _list(self, msg, link, addr, src) -> None:
        self.listed = self.logs()
        n = len(self.listed)
        if n == 0:  # the spec: one entry with id 0 and num_logs 0
            link.send(link.mav.log_entry_encode(0, 0, 0, 0, 0), to=addr)
            return
        start = min(msg.start, n - 1)
        end = n - 1 if msg.end == 0xFFFF else min(msg.end, n - 1)
        for i in range(start, end + 1):
            _, size, utc = self.listed[i]
            link.send(link.mav.log_entry_encode(i, n, n - 1, utc, size), to=addr)

    def _data(self, msg, link, addr, src) -> None:
        self.transfer = None
        if not self.listed:
            self.listed = self.logs()
        i, ofs = msg.id, msg.ofs
        if not 0 <= i < len(self.listed) or ofs >= self.listed[i][1]:
            why = (f"Log {i} unknown ({len(self.listed)} logs)" if not 0 <= i < len(self.listed)
                   else f"Log {i}: offset {ofs} past its end")
            self.statustext(link, why, 4)
            link.send(link.mav.log_data_encode(i & 0xFFFF, ofs, 0, bytes(LOG_DATA_MAX)), to=addr)
            return
        path, size, _ = self.listed[i]
        end = min(size, ofs + msg.count) if msg.count != 0xFFFFFFFF else size
        self.transfer = _Transfer(link, addr, src, i, path, ofs, end)

    def tick(self, wall: float | None = None) -> None:
        """Send the next LOG_DATA packets of the transfer under way: at most
        :data:`PACKETS_PER_TICK` per call and :data:`PACKETS_PER_SECOND` of wall time."""
        tr = self.transfer
        wall = time.monotonic() if wall is None else wall
        if self._wall is not None:
            self._tokens = min(float(PACKETS_PER_TICK),
                               self._tokens + (wall - self._wall) * PACKETS_PER_SECOND)
        self._wall = wall
        n = int(self._tokens)
        if tr is None or n <= 0:
            return
        self._tokens -= n
        try:
            with open(tr.path, "rb") as f:
                f.seek(tr.offset)
                chunk = f.read(min(n * LOG_DATA_MAX, tr.end - tr.offset))
        except OSError as e:
            self.statustext(tr.link, f"Log {tr.log_id}: read failed ({e.strerror})", 3)
            self.transfer = None
            return
        for k in range(0, len(chunk), LOG_DATA_MAX):
            part = chunk[k:k + LOG_DATA_MAX]
            tr.link.send(tr.link.mav.log_data_encode(tr.log_id, tr.offset + k, len(part),
                                                     part.ljust(LOG_DATA_MAX, b"\0")), to=tr.addr)
        tr.offset += len(chunk)
        if tr.offset >= tr.end or not chunk:
            self.transfer = None
