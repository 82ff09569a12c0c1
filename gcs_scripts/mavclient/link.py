"""One vehicle over one pymavlink connection, with the GCS duties QGC performs.

Every wait is bounded twice: by its own step limit and by the overall deadline (a script's
`--timeout`, wall clock).  Step limits are measured on the link's clock: the wall clock
(the scripts, like QGC and MAVSDK), or the vehicle's own clock (`clock="vehicle"`: the
`time_boot_ms` of its messages, i.e. sim time on a simulated vehicle), so that a bound
means the same at any simulation speed.  While waiting, `Vehicle.pump()` keeps the link
alive the way QGC and MAVSDK do, on the wall clock: a GCS HEARTBEAT once per second and, in
offboard flight, the position setpoint stream (PX4 fails safe when it stops for
COM_OF_LOSS_T, 1 s by default).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Callable, Optional

from .errors import FlightError, StepTimeout
from .px4 import SAFETY_ARMED, VEHICLE_COMPID, enum_name, mavlink, px4_mode_name

ACK_TIMEOUT_S = 0.5  # MAVSDK's COMMAND_ACK timeout
ACK_RETRIES = 3  # re-sends after the first attempt (MAVSDK retries 3x)
GCS_HEARTBEAT_PERIOD_S = 1.0  # QGC sends its heartbeat at 1 Hz
HEARTBEAT_LOSS_S = 5.0  # no vehicle heartbeat for this long = link lost (link clock)
VEHICLE_CLOCK_SLICE_S = 0.05  # wall seconds between checks of a vehicle-clock bound
REBOOT_BACKSTEP_MS = 5000  # time_boot_ms this far back: the vehicle restarted (a new world)
CLOCKS = ("wall", "vehicle")

# type_mask bits: ignore velocity (3-5), acceleration (6-8) and yaw rate (11) ...
TYPE_MASK_POSITION_YAW = 0x9F8
# ... and also yaw (10): position only, the vehicle keeps its heading.
TYPE_MASK_POSITION = 0xDF8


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

    def __init__(self, conn, progress: Progress, deadline: float, sysid: Optional[int],
                 clock: str = "wall"):
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, not {clock!r}")
        self.conn = conn  # pymavlink mavfile
        self.progress = progress
        self.deadline = deadline  # time.monotonic() when the overall --timeout expires
        self.deadline_reason = "overall --timeout exceeded"  # the error when it does
        self.clock = clock  # what step limits are measured on: "wall" or "vehicle"
        self.clock_unit = "s" if clock == "wall" else "s of vehicle time"
        self.sysid = sysid  # target system; None until discovered
        self.heartbeat = None  # last HEARTBEAT from the vehicle
        self.heartbeat_wall = 0.0  # time.monotonic() of that heartbeat
        self.heartbeat_at = 0.0  # self.now() of that heartbeat
        self.vehicle_s = 0.0  # vehicle clock: time_boot_ms seconds since first heard, monotonic
        self._last_boot_ms: Optional[int] = None
        self.last: dict = {}  # message type -> the vehicle's last message of that type
        self.listeners: list = []  # callables given every message of the vehicle
        self.idle_tasks: list = []  # callables run on every turn of pump() (serve other links)
        self.lpos = None  # last LOCAL_POSITION_NED
        self.home = None  # last HOME_POSITION
        self.last_statustext = ""  # most recent vehicle STATUSTEXT, for error messages
        self._text_chunks: dict = {}  # STATUSTEXT id -> chunks received so far
        self.setpoint: Optional[Setpoint] = None  # streamed while not None
        self.gcs_heartbeat_period_s: Optional[float] = GCS_HEARTBEAT_PERIOD_S  # None: send none
        self.setpoint_period_s = 0.05  # 20 Hz, MAVSDK's offboard rate
        self.setpoints_sent = 0  # count since streaming started
        self._next_setpoint = 0.0  # monotonic time of the next setpoint
        self._next_gcs_heartbeat = 0.0  # monotonic time of the next GCS heartbeat
        self._boot = time.monotonic()  # our time_boot_ms origin
        # a gated SIL stack (the pytest plugin): a callable that advances the vehicle's clock
        # one chunk and returns once everything it sent meanwhile is in our socket. Then
        # pump() never blocks on the socket, and heartbeats and setpoints are due on the
        # vehicle's clock: what this client sends lands at sim steps its reads decide
        self.gate: Optional[Callable[[], None]] = None

    # ---- link service --------------------------------------------------------------

    def use_gate(self, gate: Optional[Callable[[], None]]) -> None:
        """Serve a gated stack (see ``gate``), or stop (None); duties restart on the new clock."""
        self.gate = gate
        self._next_gcs_heartbeat = self._next_setpoint = self._duty_now()

    def restart_clock(self) -> None:
        """Drop what is pending and count the vehicle's clock from its next message (a gated
        stack starting its clock: what came before was timed on the wall clock)."""
        while self.conn.recv_match(blocking=False) is not None:
            pass
        self._last_boot_ms = None
        self.vehicle_s = self.heartbeat_at = 0.0
        self.heartbeat, self.lpos, self.home = None, None, None  # as if nothing came yet
        self.last = {}
        self._next_gcs_heartbeat = self._next_setpoint = self._duty_now()

    def _duty_now(self) -> float:
        return time.monotonic() if self.gate is None else self.vehicle_s

    def _service(self) -> float:
        """Send what is due (GCS heartbeat, setpoint); return seconds until the next duty."""
        now = self._duty_now()
        if self.gcs_heartbeat_period_s is None:
            self._next_gcs_heartbeat = now + 1.0  # silent (a data-link loss, a passive monitor)
        elif now >= self._next_gcs_heartbeat:
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                         0, 0, mavlink.MAV_STATE_ACTIVE)
            self._next_gcs_heartbeat = now + self.gcs_heartbeat_period_s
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
        since = self.vehicle_s if self.gate is not None else time.monotonic() - self._boot
        time_boot_ms = int(since * 1000) & 0xFFFFFFFF
        self.conn.mav.set_position_target_local_ned_send(
            time_boot_ms, self.sysid, VEHICLE_COMPID, mavlink.MAV_FRAME_LOCAL_NED, mask,
            sp.north_m, sp.east_m, sp.down_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0 if sp.yaw_rad is None else sp.yaw_rad, 0.0)
        self.setpoints_sent += 1

    def stream_setpoint(self, sp: Optional[Setpoint]) -> None:
        """Start (or retarget) the setpoint stream; None stops it."""
        if sp is not None and self.setpoint is None:
            self.setpoints_sent = 0
            self._next_setpoint = self._duty_now()
        self.setpoint = sp

    def _from_vehicle(self, msg) -> bool:
        return msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == VEHICLE_COMPID

    def now(self) -> float:
        """The link clock in seconds: wall (monotonic) or the vehicle's (0 until it speaks)."""
        return time.monotonic() if self.clock == "wall" else self.vehicle_s

    def _tick(self, msg) -> None:
        """Advance the vehicle clock from a message's time_boot_ms (never backwards: across
        a vehicle restart it keeps counting from where it was)."""
        ms = getattr(msg, "time_boot_ms", None)
        if ms is None:
            return
        last = self._last_boot_ms
        if last is not None and ms <= last and last - ms < REBOOT_BACKSTEP_MS:
            return  # reordered: an older message
        if last is not None and ms > last:
            self.vehicle_s += (ms - last) / 1000.0
        self._last_boot_ms = ms

    def _absorb(self, msg) -> None:
        """Update vehicle state from one of its messages, printing what a pilot would see."""
        kind = msg.get_type()
        self._tick(msg)
        self.last[kind] = msg
        for listener in self.listeners:
            listener(msg)
        if kind == "HEARTBEAT":
            old = self.heartbeat
            self.heartbeat, self.heartbeat_wall, self.heartbeat_at = msg, time.monotonic(), self.now()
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
                raise FlightError(self.deadline_reason)
            if self.heartbeat is not None and self.now() - self.heartbeat_at > HEARTBEAT_LOSS_S:
                raise FlightError(f"no HEARTBEAT from vehicle {self.sysid} for "
                                  f"{HEARTBEAT_LOSS_S:.0f} {self.clock_unit} (link lost)")
            if now >= end:
                return None
            for task in self.idle_tasks:
                task()
            slice_s = min(self._service(), end - now, self.deadline - now, 0.1)
            msg = self._receive(max(slice_s, 0.001))
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if self.sysid is None or not self._from_vehicle(msg):
                continue
            self._absorb(msg)
            return msg

    def _receive(self, timeout: float, kind: Optional[str] = None):
        """One message (of ``kind``) within ``timeout`` s, or None. A gated stack speaks
        only while its clock advances: take what is there, else advance it one chunk."""
        if self.gate is None:
            return self.conn.recv_match(type=kind, blocking=True, timeout=timeout)
        msg = self.conn.recv_match(type=kind, blocking=False)
        if msg is None:
            self.gate()
        return msg

    def poll(self, limit: int = 2000) -> int:
        """Serve the link and take the vehicle messages already received, without blocking
        (at most `limit`); how many were taken."""
        self._service()
        taken = 0
        while taken < limit:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA" or self.sysid is None or not self._from_vehicle(msg):
                continue
            self._absorb(msg)
            taken += 1
        return taken

    def wait_for(self, what: str, predicate: Callable, timeout: float):
        """Pump until a vehicle message satisfies `predicate(msg)`; return it.

        `what` names the awaited condition in the error raised after `timeout` s of the
        link clock (math.inf: only the overall deadline bounds it).
        """
        end = self.now() + timeout
        while True:
            remaining = end - self.now()
            if remaining <= 0:
                raise StepTimeout(f"timed out after {timeout:.1f} {self.clock_unit} waiting for {what}")
            try:
                msg = self.pump(remaining if self.clock == "wall" else VEHICLE_CLOCK_SLICE_S)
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
            msg = self._receive(min(0.1, max(0.001, end - time.monotonic())), "HEARTBEAT")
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

    def time_left(self) -> float:
        """A step limit meaning "until the overall deadline", on the link clock."""
        return self.deadline - time.monotonic() if self.clock == "wall" else math.inf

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
            end = self.now() + timeout_s
            while True:
                try:
                    ack = self.wait_for(f"COMMAND_ACK for {name}", is_ack,
                                        max(0.0, end - self.now()))
                except StepTimeout:
                    break  # no answer: retransmit
                if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                    return ack
                if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
                    end = self.now() + 3 * timeout_s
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
