"""``sil view --tlog FILE``: a telemetry log of this vehicle into the same views.

Reads a tlog written by the autopilot (``DATA_DIR/logs/*.tlog``) or by QGroundControl or
MAVProxy flying it: per packet an 8-byte timestamp (wall clock) and the raw MAVLink packet.
The time axis is the vehicle's ``time_boot_ms``, which is sim time (docs/mavlink.md), so a
replay lines up with a live view of the same flight. The autopilot's own tlog holds each
telemetry message once per link: a (type, time_boot_ms) already seen is skipped.

What a tlog has: the estimate (LOCAL_POSITION_NED + ATTITUDE), the commander's setpoint
(POSITION_TARGET_LOCAL_NED), mode and armed (HEARTBEAT), battery (SYS_STATUS,
BATTERY_STATUS), texts (STATUSTEXT) and the mission when it was uploaded or downloaded
(MISSION_COUNT / MISSION_ITEM_INT, placed with HOME_POSITION). What it has not: the true
state, the reference model's output and the rotor speeds, so the replay's errors are
against the setpoint and its rotor plot stays empty.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from autopilot.guidance.modes import from_custom_mode  # noqa: E402
from autopilot.mavlink.vehicle import COMPID, DEFAULT_HOME  # noqa: E402
from sil_contract import frames  # noqa: E402
from sil_contract.runconfig import CliError  # noqa: E402
from sil_tools.view import log  # noqa: E402

M = mavutil.mavlink
PROBE = 20000  # messages read to find the vehicle's HEARTBEAT
_POSITION_ITEMS = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND,
                   M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_UNLIM}
_RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_ABSOLUTE = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
_TELEMETRY = ["HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED",
              "SYS_STATUS", "BATTERY_STATUS", "STATUSTEXT", "HOME_POSITION", "MISSION_COUNT",
              "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_CURRENT"]


def _open(path: str):
    try:
        with open(path, "rb"):
            pass
    except OSError as e:
        raise CliError(f"cannot read {path}: {e.strerror or e}") from None
    if os.path.isdir(path):
        raise CliError(f"{path} is a directory, not a tlog")
    return mavutil.mavlogfile(path, robust_parsing=True)


def _name(enum: str, value: int, prefix: str) -> str:
    entry = M.enums.get(enum, {}).get(value)
    return entry.name.removeprefix(prefix) if entry is not None else str(value)


def vehicles_of(path: str) -> list[int]:
    """The sysids of the PX4 quadrotors in the tlog; raises CliError (one line) when it holds
    no vehicle, or only vehicles of another type."""
    m = _open(path)
    found, other = [], None
    try:
        for _ in range(PROBE):
            hb = m.recv_match(type="HEARTBEAT")
            if hb is None:
                break
            if hb.type == M.MAV_TYPE_GCS or hb.autopilot == M.MAV_AUTOPILOT_INVALID:
                continue  # a ground station, or the simulator's truth stream
            if hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4:
                if hb.get_srcSystem() not in found:
                    found.append(hb.get_srcSystem())
            elif other is None:
                other = (hb.type, hb.autopilot)
    finally:
        m.close()
    if found:
        return found
    if other is not None:
        raise CliError(f"{path} is a tlog of a {_name('MAV_TYPE', other[0], 'MAV_TYPE_')} "
                       f"({_name('MAV_AUTOPILOT', other[1], 'MAV_AUTOPILOT_')}) vehicle, not this "
                       "PX4-compatible quadrotor: nothing to show")
    raise CliError(f"{path}: no vehicle HEARTBEAT in it: not a tlog of a vehicle")


class _Replay:
    """One vehicle's replay state."""

    def __init__(self, rec, vid: int):
        self.log = log.FlightLog(rec, vid, error_of="setpoint")
        self.t = 0  # ns: the newest time_boot_ms seen (unstamped messages get it)
        self.seen: dict[str, int] = {}  # type -> last time_boot_ms logged
        self.att = None  # (roll, pitch, yaw), (p, q, r) of the last ATTITUDE
        self.pos = None  # the last position NED
        self.volts = math.nan
        self.remaining = math.nan
        self.home = None  # (lat, lon, alt AMSL)
        self.upload: list | None = None  # mission items being transferred
        self.mission: list = []  # the last complete mission (MISSION_ITEM_INT messages)
        self.current = 0
        self.poses = 0

    def draw_mission(self) -> None:
        home = self.home or DEFAULT_HOME
        wps, labels = [], []
        for it in self.mission:
            p = _item_ned(it, home)
            if p is not None:
                wps.append(p)
                labels.append(str(it.seq))
        self.log.mission(self.t, wps, labels)


def _item_ned(it, home) -> tuple | None:
    if it.command not in _POSITION_ITEMS or (it.x == 0 and it.y == 0):
        return None  # no position, or "here" (takeoff / land where the vehicle is)
    if it.frame in _RELATIVE or it.frame in _ABSOLUTE:
        alt = it.z + (home[2] if it.frame in _RELATIVE else 0.0)
        return frames.geodetic_to_ned(home, it.x / 1e7, it.y / 1e7, alt)
    if it.frame == M.MAV_FRAME_LOCAL_NED:
        return (it.x / 1e4, it.y / 1e4, it.z)
    return None


def replay(path: str, rec, vehicle_ids: list[int]) -> dict[int, _Replay]:
    """Log the tlog's flights of ``vehicle_ids`` into ``rec``; returns the replays by sysid."""
    reps = {vid: _Replay(rec, vid) for vid in vehicle_ids}
    m = _open(path)
    n = 0
    try:
        while True:
            msg = m.recv_match(type=_TELEMETRY)
            if msg is None:
                break
            ty = msg.get_type()
            src, comp = msg.get_srcSystem(), msg.get_srcComponent()
            if ty.startswith("MISSION_") and ty != "MISSION_CURRENT":
                vid = src if src in reps else getattr(msg, "target_system", None)
                if vid in reps and getattr(msg, "mission_type", 0) == 0:
                    _mission_message(reps[vid], ty, msg)
                continue
            if src not in reps or comp != COMPID:
                continue  # a ground station, the truth stream, another vehicle
            r = reps[src]
            tb = getattr(msg, "time_boot_ms", None)
            if tb is not None:
                if r.seen.get(ty) == tb:
                    continue  # the same message on the other link
                r.seen[ty] = tb
                r.t = tb * 1_000_000
            _telemetry(r, ty, msg)
            n += 1
            if n % 2000 == 0:
                for rr_ in reps.values():
                    rr_.log.flush()
    finally:
        m.close()
    for r in reps.values():
        r.log.flush()
    return reps


def _telemetry(r: _Replay, ty: str, msg) -> None:
    lg, t = r.log, r.t
    if ty == "ATTITUDE":
        r.att = ((msg.roll, msg.pitch, msg.yaw), (msg.rollspeed, msg.pitchspeed, msg.yawspeed))
    elif ty == "LOCAL_POSITION_NED":
        if r.att is not None:
            r.pos = (msg.x, msg.y, msg.z)
            lg.pose(t, r.pos, r.att[0], r.att[1], None, r.volts)
            r.poses += 1
    elif ty == "POSITION_TARGET_LOCAL_NED":
        sp = (msg.x, msg.y, msg.z)
        lg.target(t, sp)
        lg.reference(t, sp, tuple(a - b for a, b in zip(r.pos, sp)) if r.pos else None)
    elif ty == "HEARTBEAT":
        mode = from_custom_mode(msg.custom_mode)
        armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        lg.state(t, mode.px4_name if mode else f"custom_mode {msg.custom_mode:#x}", armed, r.volts,
                 r.remaining, (r.current, len(r.mission)))
    elif ty == "SYS_STATUS":
        if msg.voltage_battery != 65535:
            r.volts = msg.voltage_battery / 1000.0
        if msg.battery_remaining >= 0:
            r.remaining = msg.battery_remaining / 100.0
    elif ty == "BATTERY_STATUS":
        if msg.voltages[0] != 65535:
            r.volts = msg.voltages[0] / 1000.0
    elif ty == "STATUSTEXT":
        lg.text(t, msg.text)
    elif ty == "HOME_POSITION":
        home = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        if home != r.home:
            r.home = home
            r.draw_mission()
    elif ty == "MISSION_CURRENT":
        r.current = msg.seq


def _mission_message(r: _Replay, ty: str, msg) -> None:
    if ty == "MISSION_COUNT":
        r.upload = [None] * msg.count
        if msg.count == 0:
            r.mission, r.upload = [], None
            r.draw_mission()
    elif ty == "MISSION_CLEAR_ALL":
        r.mission, r.upload = [], None
        r.draw_mission()
    elif ty == "MISSION_ITEM_INT" and r.upload is not None and 0 <= msg.seq < len(r.upload):
        r.upload[msg.seq] = msg
        if all(it is not None for it in r.upload):
            r.mission, r.upload = r.upload, None
            r.draw_mission()
