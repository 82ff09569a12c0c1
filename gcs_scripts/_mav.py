"""MAVLink ground-station plumbing shared by the gcs_scripts (pymavlink + stdlib only).

These scripts must fly PX4 SITL exactly as they fly this project's autopilot, so nothing
here imports `autopilot`, `simulator` or `sil`: the vehicle is whatever answers on the
MAVLink link, addressed the PX4 way (sysid N, compid 1, PX4 custom_mode encoding).

Every wait is bounded twice: by its own step limit and by the script's overall
`--timeout` deadline.  While waiting, `Vehicle.pump()` keeps the link alive the way QGC
and MAVSDK do: a GCS HEARTBEAT once per second and, in offboard flight, the position
setpoint stream (PX4 fails safe when it stops for COM_OF_LOSS_T, 1 s by default).
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import sys
import time
from dataclasses import dataclass
from typing import Callable, Optional

# MAVLink 2 must be chosen before pymavlink loads its dialect module.
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402  (import after the environment switch)

mavlink = mavutil.mavlink

VEHICLE_COMPID = 1  # PX4/ArduPilot autopilot component; only compid 1 is "the vehicle"
ACK_TIMEOUT_S = 0.5  # MAVSDK's COMMAND_ACK timeout
ACK_RETRIES = 3  # re-sends after the first attempt (MAVSDK retries 3x)
GCS_HEARTBEAT_PERIOD_S = 1.0  # QGC sends its heartbeat at 1 Hz
HEARTBEAT_LOSS_S = 5.0  # no vehicle heartbeat for this long = link lost (wall clock)
HOME_REQUEST_PERIOD_S = 2.0  # MAVSDK re-requests HOME_POSITION every 2 s
ALT_TOLERANCE_M = 0.15  # takeoff counts as done within this of the target altitude
DEFAULT_TAKEOFF_ALT_M = 2.5  # PX4 MIS_TAKEOFF_ALT default
SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
NAN = float("nan")

# type_mask bits: ignore velocity (3-5), acceleration (6-8) and yaw rate (11) ...
TYPE_MASK_POSITION_YAW = 0x9F8
# ... and also yaw (10): position only, the vehicle keeps its heading.
TYPE_MASK_POSITION = 0xDF8

# PX4 main modes (px4_custom_mode.h) and AUTO sub modes.
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO",
                  6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE", 9: "SIMPLE",
                  10: "TERMINATION"}
PX4_AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL",
                      6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}
PX4_MAIN_OFFBOARD = 6


class Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (no usage dump), exit code 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


class FlightError(Exception):
    """A flight step failed; the message is the one-line reason shown to the user."""


class StepTimeout(FlightError):
    """A bounded wait ran out (its own limit, not the overall --timeout)."""


def px4_mode(custom_mode: int) -> tuple[int, int]:
    """Split a PX4 custom_mode word into (main_mode, sub_mode)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str:
    """Human name of a PX4 custom_mode, e.g. 'AUTO.TAKEOFF', 'OFFBOARD', 'MODE(12/0)'."""
    main, sub = px4_mode(custom_mode)
    name = PX4_MAIN_MODES.get(main)
    if name is None:
        return f"MODE({main}/{sub})"
    if main == 4:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, str(sub))}"
    return name


def enum_name(enum: str, value: int) -> str:
    """Name of a MAVLink enum value ('MAV_RESULT', 4 -> 'FAILED'), or the number."""
    entry = mavlink.enums.get(enum, {}).get(value)
    if entry is None:
        return str(value)
    prefix = enum + "_"
    return entry.name[len(prefix):] if entry.name.startswith(prefix) else entry.name


class Progress:
    """Progress lines `[  3.2s] armed`, time since the script started (wall clock)."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def line(self, text: str, stream=None) -> None:
        print(f"[{self.elapsed():5.1f}s] {text}", file=stream or sys.stdout, flush=True)


@dataclass
class Setpoint:
    """Offboard position target in MAV_FRAME_LOCAL_NED: metres, yaw in rad (None = keep)."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: Optional[float] = None


class Vehicle:
    """One vehicle seen over one pymavlink connection, with the GCS duties QGC performs.

    State is updated only from messages of (sysid, compid 1): the simulator's truth
    stream and other components sharing the sysid are ignored.
    """

    def __init__(self, conn, progress: Progress, deadline: float, sysid: Optional[int]):
        self.conn = conn  # pymavlink mavfile
        self.progress = progress
        self.deadline = deadline  # time.monotonic() when the overall --timeout expires
        self.sysid = sysid  # target system; None until discovered
        self.heartbeat = None  # last HEARTBEAT from the vehicle
        self.heartbeat_wall = 0.0  # time.monotonic() of that heartbeat
        self.lpos = None  # last LOCAL_POSITION_NED
        self.home = None  # last HOME_POSITION
        self.last_statustext = ""  # most recent vehicle STATUSTEXT, for error messages
        self._text_chunks: dict = {}  # STATUSTEXT id -> chunks received so far
        self.setpoint: Optional[Setpoint] = None  # streamed while not None
        self.setpoint_period_s = 0.05  # 20 Hz, MAVSDK's offboard rate
        self.setpoints_sent = 0  # count since streaming started
        self._next_setpoint = 0.0  # monotonic time of the next setpoint
        self._next_gcs_heartbeat = 0.0  # monotonic time of the next GCS heartbeat
        self._boot = time.monotonic()  # our time_boot_ms origin

    # ---- link service --------------------------------------------------------------

    def _service(self) -> float:
        """Send what is due (GCS heartbeat, setpoint); return seconds until the next duty."""
        now = time.monotonic()
        if now >= self._next_gcs_heartbeat:
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                         0, 0, mavlink.MAV_STATE_ACTIVE)
            self._next_gcs_heartbeat = now + GCS_HEARTBEAT_PERIOD_S
        next_due = self._next_gcs_heartbeat
        if self.setpoint is not None and self.sysid is not None:
            if now >= self._next_setpoint:
                self._send_setpoint(self.setpoint)
                # Keep the cadence without bursts after a slow iteration.
                self._next_setpoint = max(self._next_setpoint + self.setpoint_period_s, now)
            next_due = min(next_due, self._next_setpoint)
        return max(0.0, next_due - now)

    def _send_setpoint(self, sp: Setpoint) -> None:
        mask = TYPE_MASK_POSITION if sp.yaw_rad is None else TYPE_MASK_POSITION_YAW
        time_boot_ms = int((time.monotonic() - self._boot) * 1000) & 0xFFFFFFFF
        self.conn.mav.set_position_target_local_ned_send(
            time_boot_ms, self.sysid, VEHICLE_COMPID, mavlink.MAV_FRAME_LOCAL_NED, mask,
            sp.north_m, sp.east_m, sp.down_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0 if sp.yaw_rad is None else sp.yaw_rad, 0.0)
        self.setpoints_sent += 1

    def stream_setpoint(self, sp: Optional[Setpoint]) -> None:
        """Start (or retarget) the setpoint stream; None stops it."""
        if sp is not None and self.setpoint is None:
            self.setpoints_sent = 0
            self._next_setpoint = time.monotonic()
        self.setpoint = sp

    def _from_vehicle(self, msg) -> bool:
        return msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == VEHICLE_COMPID

    def _absorb(self, msg) -> None:
        """Update vehicle state from one of its messages, printing what a pilot would see."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            old = self.heartbeat
            self.heartbeat, self.heartbeat_wall = msg, time.monotonic()
            if old is None or old.custom_mode != msg.custom_mode:
                self.progress.line(f"mode {px4_mode_name(msg.custom_mode)}")
        elif kind == "LOCAL_POSITION_NED":
            self.lpos = msg
        elif kind == "HOME_POSITION":
            self.home = msg
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            text = text.rstrip("\x00")
            text_id = getattr(msg, "id", 0)
            if text_id:  # MAVLink 2 chunks: 50 characters each, a shorter one ends the text
                parts = self._text_chunks.setdefault(text_id, [])
                parts.append(text)
                if len(text) == 50:
                    return
                text = "".join(self._text_chunks.pop(text_id))
            text = text.strip()
            self.last_statustext = text
            self.progress.line(f"vehicle {enum_name('MAV_SEVERITY', msg.severity)}: {text}")

    def pump(self, timeout: float):
        """Receive one vehicle message within `timeout` s, serving the link meanwhile.

        Returns the message or None.  Raises FlightError when the overall deadline has
        passed or the vehicle's heartbeat has been missing for HEARTBEAT_LOSS_S.
        """
        end = time.monotonic() + max(0.0, timeout)
        while True:
            now = time.monotonic()
            if now >= self.deadline:
                raise FlightError("overall --timeout exceeded")
            if self.heartbeat is not None and now - self.heartbeat_wall > HEARTBEAT_LOSS_S:
                raise FlightError(f"no HEARTBEAT from vehicle {self.sysid} for "
                                  f"{HEARTBEAT_LOSS_S:.0f} s (link lost)")
            if now >= end:
                return None
            slice_s = min(self._service(), end - now, self.deadline - now, 0.1)
            msg = self.conn.recv_match(blocking=True, timeout=max(slice_s, 0.001))
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if self.sysid is None or not self._from_vehicle(msg):
                continue
            self._absorb(msg)
            return msg

    def wait_for(self, what: str, predicate: Callable, timeout: float):
        """Pump until a vehicle message satisfies `predicate(msg)`; return it.

        `what` names the awaited condition in the error raised after `timeout` s.
        """
        end = time.monotonic() + timeout
        while True:
            remaining = end - time.monotonic()
            if remaining <= 0:
                raise StepTimeout(f"timed out after {timeout:.1f} s waiting for {what}")
            try:
                msg = self.pump(remaining)
            except FlightError as exc:
                raise FlightError(f"{exc} while waiting for {what}") from None
            if msg is not None and predicate(msg):
                return msg

    # ---- discovery -----------------------------------------------------------------

    def discover(self, timeout: float) -> None:
        """Wait for the vehicle heartbeat: `sysid` if given, else the first autopilot.

        An autopilot is a HEARTBEAT from compid 1 whose autopilot field is not
        MAV_AUTOPILOT_INVALID (GCSs, cameras and the simulator's truth stream are).
        """
        end = min(time.monotonic() + timeout, self.deadline)
        wanted = self.sysid
        while time.monotonic() < end:
            self._service()
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True,
                                       timeout=min(0.1, max(0.001, end - time.monotonic())))
            if msg is None or msg.get_srcComponent() != VEHICLE_COMPID:
                continue
            if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                continue
            if wanted is not None and msg.get_srcSystem() != wanted:
                continue
            self.sysid = msg.get_srcSystem()
            self.progress.line(
                f"heartbeat from sysid {self.sysid} "
                f"({enum_name('MAV_AUTOPILOT', msg.autopilot)} "
                f"{enum_name('MAV_TYPE', msg.type)}, "
                f"{'armed' if msg.base_mode & SAFETY_ARMED else 'disarmed'})")
            self._absorb(msg)
            return
        who = f"sysid {wanted}" if wanted is not None else "an autopilot (compid 1)"
        raise FlightError(f"no HEARTBEAT from {who} within {timeout:.0f} s "
                          f"(is the vehicle sending to this --connect address?)")

    # ---- state helpers -------------------------------------------------------------

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat and self.heartbeat.base_mode & SAFETY_ARMED)

    @property
    def mode_name(self) -> str:
        return px4_mode_name(self.heartbeat.custom_mode) if self.heartbeat else "?"

    def vehicle_time_s(self, msg=None) -> float:
        """Vehicle clock (LOCAL_POSITION_NED time_boot_ms) in s; wall clock if it is 0.

        Hold and hover times use it so they stay correct when the simulation runs
        faster or slower than real time.
        """
        msg = msg if msg is not None else self.lpos
        if msg is not None and getattr(msg, "time_boot_ms", 0):
            return msg.time_boot_ms / 1000.0
        return time.monotonic()

    # ---- commands ------------------------------------------------------------------

    def command_long(self, command: int, params, what: str, timeout_s: float = ACK_TIMEOUT_S,
                     retries: int = ACK_RETRIES):
        """Send COMMAND_LONG and wait for COMMAND_ACK ACCEPTED; return the ack.

        Retransmits the same command with `confirmation` incremented when no ack arrives
        within `timeout_s` (MAVSDK's scheme); IN_PROGRESS extends the wait.  Any other
        result raises FlightError naming it and the vehicle's last STATUSTEXT.
        """
        p = list(params) + [0.0] * (7 - len(params))
        name = enum_name("MAV_CMD", command)
        own = self.conn.mav.srcSystem

        def is_ack(m):
            return (m.get_type() == "COMMAND_ACK" and m.command == command
                    and getattr(m, "target_system", 0) in (0, own))

        for confirmation in range(retries + 1):
            self.conn.mav.command_long_send(self.sysid, VEHICLE_COMPID, command,
                                            confirmation, *p)
            end = time.monotonic() + timeout_s
            while True:
                try:
                    ack = self.wait_for(f"COMMAND_ACK for {name}", is_ack,
                                        max(0.0, end - time.monotonic()))
                except StepTimeout:
                    break  # no answer: retransmit
                if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                    return ack
                if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                    end = time.monotonic() + 3 * timeout_s
                    continue
                reason = f" ({self.last_statustext})" if self.last_statustext else ""
                raise FlightError(f"{what}: {name} {enum_name('MAV_RESULT', ack.result)}"
                                  f"{reason}")
        raise FlightError(f"{what}: no COMMAND_ACK for {name} after {retries + 1} attempts "
                          f"of {timeout_s:.1f} s")

    def request_message(self, message_id: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE without waiting for the ack (the message is the answer)."""
        self.conn.mav.command_long_send(self.sysid, VEHICLE_COMPID,
                                        mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                        float(message_id), 0, 0, 0, 0, 0, 0)

    def read_float_param(self, name: str, timeout: float = 1.0) -> Optional[float]:
        """PARAM_REQUEST_READ a REAL32 parameter; None if it does not come in time."""
        self.conn.mav.param_request_read_send(self.sysid, VEHICLE_COMPID,
                                              name.encode(), -1)

        def is_param(m):
            if m.get_type() != "PARAM_VALUE":
                return False
            pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            return pid.rstrip("\x00") == name

        try:
            msg = self.wait_for(f"parameter {name}", is_param, timeout)
        except StepTimeout:
            return None
        if msg.param_type != mavlink.MAV_PARAM_TYPE_REAL32 or not math.isfinite(msg.param_value):
            return None
        return float(msg.param_value)


# ---- parameters (PX4: INT32 values travel bytewise in the float) --------------------

PARAM_INT32 = mavlink.MAV_PARAM_TYPE_INT32
PARAM_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def param_name(msg) -> str:
    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
    return pid.split("\x00", 1)[0]


def param_decode(msg):
    """The value of a PARAM_VALUE: int for INT32 (bytewise), float otherwise."""
    if msg.param_type == PARAM_INT32:
        return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
    return float(msg.param_value)


def param_encode(value, param_type: int) -> float:
    if param_type == PARAM_INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def fetch_all_params(v: Vehicle, timeout: float = 10.0) -> dict:
    """PARAM_REQUEST_LIST; gaps re-requested by index (QGC's way). name -> PARAM_VALUE."""
    v.conn.mav.param_request_list_send(v.sysid, VEHICLE_COMPID)
    by_index, count = {}, None
    end = time.monotonic() + timeout
    quiet_until = time.monotonic() + 1.0
    while time.monotonic() < end:
        m = v.pump(0.1)
        if m is not None and m.get_type() == "PARAM_VALUE":
            count = m.param_count
            by_index[m.param_index] = m
            quiet_until = time.monotonic() + 1.0
        if count is not None and len(by_index) >= count:
            return {param_name(m): m for m in by_index.values()}
        if time.monotonic() > quiet_until:  # stalled: ask for what is missing
            for i in range(count or 0):
                if i not in by_index:
                    v.conn.mav.param_request_read_send(v.sysid, VEHICLE_COMPID, b"", i)
            if count is None:
                v.conn.mav.param_request_list_send(v.sysid, VEHICLE_COMPID)
            quiet_until = time.monotonic() + 1.0
    raise FlightError(f"parameter list incomplete: {len(by_index)} of {count} after {timeout:.0f} s")


def read_param(v: Vehicle, name: str, timeout: float = 1.0, retries: int = 3):
    for _ in range(retries):
        v.conn.mav.param_request_read_send(v.sysid, VEHICLE_COMPID, name.encode(), -1)
        try:
            return v.wait_for(f"parameter {name}", lambda m: m.get_type() == "PARAM_VALUE"
                              and param_name(m) == name, timeout)
        except StepTimeout:
            continue
    raise FlightError(f"parameter {name}: no answer (unknown to the vehicle?)")


def set_param(v: Vehicle, name: str, value, timeout: float = 1.0, retries: int = 3):
    """PARAM_SET with the vehicle's own type; the echo must carry the new value."""
    current = read_param(v, name)
    ptype = current.param_type
    if ptype == PARAM_INT32 and float(value) != int(float(value)):
        raise FlightError(f"parameter {name} is an integer, {value!r} is not")
    want = int(float(value)) if ptype == PARAM_INT32 else float(value)
    echo = None
    for _ in range(retries):
        v.conn.mav.param_set_send(v.sysid, VEHICLE_COMPID, name.encode(),
                                  param_encode(want, ptype), ptype)
        try:
            echo = v.wait_for(f"PARAM_VALUE echo of {name}", lambda m: m.get_type() == "PARAM_VALUE"
                              and param_name(m) == name, timeout)
        except StepTimeout:
            continue
        break
    if echo is None:
        raise FlightError(f"parameter {name}: no echo after {retries} PARAM_SETs")
    got = param_decode(echo)
    if (got != want) if ptype == PARAM_INT32 else abs(got - want) > 1e-6 * max(1.0, abs(want)):
        reason = f" ({v.last_statustext})" if v.last_statustext else ""
        raise FlightError(f"parameter {name}: refused, still {got}{reason}")
    return got


# ---- missions (MAVLink mission protocol, INT variant) --------------------------------

@dataclass
class MissionItem:
    """One MISSION_ITEM_INT: x/y are lat/lon degrees in global frames (scaled on send)."""

    command: int
    frame: int
    params: list  # param1..4
    x: float
    y: float
    z: float
    autocontinue: int = 1


def upload_mission(v: Vehicle, items: list, timeout: float = 1.5, retries: int = 5) -> None:
    """MISSION_COUNT, serve MISSION_REQUEST(_INT), wait for MISSION_ACK; resend on silence."""
    def count():
        v.conn.mav.mission_count_send(v.sysid, VEHICLE_COMPID, len(items), 0)
    count()
    silent = 0
    while True:
        try:
            m = v.wait_for("mission request or ack", lambda m: m.get_type() in (
                "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), timeout)
        except StepTimeout:
            silent += 1
            if silent > retries:
                raise FlightError("mission upload: vehicle stopped answering") from None
            count()  # the vehicle restarts the transfer on a new count
            continue
        silent = 0
        if m.get_type() == "MISSION_ACK":
            if m.type != mavlink.MAV_MISSION_ACCEPTED:
                reason = f" ({v.last_statustext})" if v.last_statustext else ""
                raise FlightError(f"mission upload refused: "
                                  f"{enum_name('MAV_MISSION_RESULT', m.type)}{reason}")
            return
        if not 0 <= m.seq < len(items):
            continue
        it = items[m.seq]
        glob = it.frame in (0, 3, 5, 6, 10, 11)
        x = int(round(it.x * 1e7)) if glob else int(round(it.x * 1e4))
        y = int(round(it.y * 1e7)) if glob else int(round(it.y * 1e4))
        v.conn.mav.mission_item_int_send(v.sysid, VEHICLE_COMPID, m.seq, it.frame, it.command,
                                         1 if m.seq == 0 else 0, it.autocontinue, *it.params,
                                         x, y, it.z, 0)


def set_mode(v: Vehicle, main: int, sub: int, what: str) -> None:
    """MAV_CMD_DO_SET_MODE (PX4 main/sub), confirmed by HEARTBEAT."""
    v.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                   [float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)], what)
    want = (main << 16) | (sub << 24)
    v.wait_for(f"mode {px4_mode_name(want)} in HEARTBEAT",
               lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == want, 3.0)


# ---- flight phases shared by the scripts -------------------------------------------

def wait_ready(v: Vehicle, need_home: bool, timeout: float = 10.0) -> None:
    """Wait for LOCAL_POSITION_NED and HOME_POSITION (requested when not streaming).

    HOME_POSITION is mandatory only when an AMSL takeoff altitude must be computed;
    otherwise its local z is merely used as the altitude reference when it comes.
    """
    v.wait_for("LOCAL_POSITION_NED", lambda m: m.get_type() == "LOCAL_POSITION_NED", timeout)
    lp = v.lpos
    v.progress.line(f"local position N {lp.x:.2f} E {lp.y:.2f} D {lp.z:.2f} m")
    end = time.monotonic() + timeout
    next_request = time.monotonic() + 1.0  # give a streaming vehicle a second first
    while v.home is None and time.monotonic() < end:
        if time.monotonic() >= next_request:
            v.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
            next_request = time.monotonic() + HOME_REQUEST_PERIOD_S
        v.pump(min(0.2, max(0.0, end - time.monotonic())))
    if v.home is not None:
        h = v.home
        v.progress.line(f"home lat {h.latitude / 1e7:.7f} lon {h.longitude / 1e7:.7f} "
                        f"alt {h.altitude / 1000:.2f} m AMSL")
    elif need_home:
        raise FlightError(f"no HOME_POSITION within {timeout:.0f} s (needed for --alt)")
    else:
        v.progress.line("no HOME_POSITION; using local z = 0 as ground level")


def arm(v: Vehicle) -> None:
    """COMPONENT_ARM_DISARM p1=1, then wait for the armed bit in HEARTBEAT."""
    v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0, 0, 0, 0, 0, 0], "arming")
    v.wait_for("armed HEARTBEAT",
               lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & SAFETY_ARMED, 3.0)
    v.progress.line("armed")


@dataclass
class TakeoffPlan:
    """What NAV_TAKEOFF sends and when the climb counts as done."""

    alt_m: float  # climb height above home, m
    params: list  # NAV_TAKEOFF param1..7
    target_z: float  # LOCAL_POSITION_NED z to reach (NED, m; negative is up)


def plan_takeoff(v: Vehicle, alt_m: Optional[float]) -> TakeoffPlan:
    """Decide the NAV_TAKEOFF parameters (before arming: PX4 disarms idle vehicles).

    Without `alt_m` all parameters are NaN (MAVSDK style): the vehicle climbs to its
    MIS_TAKEOFF_ALT, read back when available (2.5 m otherwise).  With `alt_m`, param7 is
    the AMSL altitude home + alt_m (QGC style).
    """
    if alt_m is None:
        alt = v.read_float_param("MIS_TAKEOFF_ALT")
        if alt is None or alt <= 0:
            alt = DEFAULT_TAKEOFF_ALT_M
        params = [NAN] * 7
    else:
        alt = alt_m
        params = [NAN] * 6 + [v.home.altitude / 1000.0 + alt_m]
    ground_z = v.home.z if v.home is not None and math.isfinite(v.home.z) else 0.0
    return TakeoffPlan(alt, params, ground_z - alt)


def takeoff(v: Vehicle, plan: TakeoffPlan) -> None:
    """NAV_TAKEOFF, then wait until LOCAL_POSITION_NED is within 0.15 m of the altitude."""
    v.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, plan.params, "takeoff")
    v.progress.line(f"taking off to {plan.alt_m:.2f} m")

    def climbed(m):
        if m.get_type() == "HEARTBEAT" and not m.base_mode & SAFETY_ARMED:
            raise FlightError(f"vehicle disarmed during takeoff (mode {v.mode_name})")
        return (m.get_type() == "LOCAL_POSITION_NED"
                and m.z <= plan.target_z + ALT_TOLERANCE_M)

    remaining = v.deadline - time.monotonic()
    msg = v.wait_for(f"takeoff altitude {plan.alt_m:.2f} m", climbed, remaining)
    v.progress.line(f"takeoff altitude reached (D {msg.z:.2f} m)")


def land(v: Vehicle) -> None:
    """NAV_LAND (all NaN: land here) and wait until HEARTBEAT shows disarmed."""
    v.command_long(mavlink.MAV_CMD_NAV_LAND, [NAN] * 7, "landing")
    v.stream_setpoint(None)
    v.progress.line("landing")
    remaining = v.deadline - time.monotonic()
    v.wait_for("disarm after landing",
               lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & SAFETY_ARMED,
               remaining)
    d = f" (D {v.lpos.z:.2f} m)" if v.lpos is not None else ""
    v.progress.line(f"landed and disarmed{d}")


def land_best_effort(v: Vehicle) -> None:
    """After a failure in the air: send NAV_LAND once, do not wait (never raises)."""
    try:
        if v.sysid is not None and v.armed:
            v.conn.mav.command_long_send(v.sysid, VEHICLE_COMPID, mavlink.MAV_CMD_NAV_LAND,
                                         0, *([NAN] * 7))
            v.progress.line("sent NAV_LAND after the failure", stream=sys.stderr)
    except Exception:  # the link itself may be what failed
        pass


# ---- command line ------------------------------------------------------------------

def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0: {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0: {text!r}")
    return value


def sysid_type(text: str) -> int:
    """argparse type: a MAVLink system id 1..255."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"must be 1..255: {text!r}")
    return value


COMMON_EPILOG = """\
exit status: 0 success, 1 flight failed (timeout, command denied, link lost, ...),
2 bad command-line input.  After a failure in the air the script sends NAV_LAND once.
Works with any PX4-compatible vehicle (PX4 SITL, this project's autopilot); needs only
pymavlink."""


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """Options every script shares: where the vehicle is, which one, who we are."""
    parser.add_argument("--connect", default="udpin:0.0.0.0:14540", metavar="URL",
                        help="pymavlink connection string (default: %(default)s, the PX4 "
                             "SITL API/offboard port; e.g. udpout:127.0.0.1:14580)")
    parser.add_argument("--sysid", type=sysid_type, default=None,
                        help="target system id (default: the first autopilot heartbeat "
                             "seen, i.e. compid 1 with autopilot != MAV_AUTOPILOT_INVALID)")
    parser.add_argument("--source-system", type=sysid_type, default=255, metavar="ID",
                        help="our own MAVLink system id (default: %(default)s, as QGC)")


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """Options the flight scripts share: connection, target, limits, takeoff altitude."""
    add_link_arguments(parser)
    parser.add_argument("--timeout", type=positive_float, default=300.0, metavar="S",
                        help="overall wall-clock limit for the whole flight in seconds "
                             "(default: %(default)s)")
    parser.add_argument("--alt", type=positive_float, default=None, metavar="M",
                        help="takeoff altitude above home in metres; sent as AMSL "
                             "param7 = HOME_POSITION altitude + M (QGC style).  Default: "
                             "all-NaN NAV_TAKEOFF, the vehicle climbs to MIS_TAKEOFF_ALT "
                             "(read back, 2.5 m if unreadable)")


def run(parser: argparse.ArgumentParser, flight: Callable, argv=None,
        land_on_failure: bool = True) -> int:
    """Parse arguments, open the link, run `flight(vehicle, args)`; return the exit code.

    `land_on_failure`: after a failure, send NAV_LAND once if the vehicle is armed (flight
    scripts); tools that do not fly (parameters, monitor) leave the vehicle alone.

    `parser` may carry a `preprocess(argv) -> (argv, extra)` attribute; `extra` is then
    stored as `args.preprocessed`.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = None
    if hasattr(parser, "preprocess"):
        argv, extra = parser.preprocess(argv)
    args = parser.parse_args(argv)  # exits 2 on bad input
    args.preprocessed = extra
    if hasattr(parser, "validate"):
        parser.validate(args)  # may call parser.error() -> exit 2

    progress = Progress()
    try:
        conn = mavutil.mavlink_connection(args.connect, source_system=args.source_system,
                                          source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    except Exception as exc:  # bad URL, port in use, unknown serial device ...
        print(f"{parser.prog}: error: cannot open --connect {args.connect!r}: {exc}",
              file=sys.stderr, flush=True)
        return 2
    vehicle = Vehicle(conn, progress, progress.t0 + args.timeout, args.sysid)
    progress.line(f"listening on {args.connect}")
    try:
        flight(vehicle, args)
        progress.line("success")
        return 0
    except FlightError as exc:
        progress.line(f"FAILED: {exc}", stream=sys.stderr)
        if land_on_failure:
            land_best_effort(vehicle)
        return 1
    except KeyboardInterrupt:
        progress.line("interrupted", stream=sys.stderr)
        if land_on_failure:
            land_best_effort(vehicle)
        return 130
    finally:
        try:
            conn.close()
        except Exception:
            pass
