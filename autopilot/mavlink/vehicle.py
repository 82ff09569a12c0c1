"""The MAVLink vehicle: what QGC, MAVSDK, MAVProxy and scripts talk to (MAVLINK.md).

Owns the vehicle's identity (sysid, compid 1, PX4 autopilot type) and routes every message
for it: commands and mode requests to the :class:`~autopilot.guidance.commander.Commander` (each
answered: COMMAND_ACK result, STATUSTEXT with the reason of a refusal), setpoints through
:mod:`autopilot.guidance.offboard`, parameters to :class:`~autopilot.params.ParamService`, missions
to :class:`~autopilot.mavlink.mission.MissionService`; streams :mod:`autopilot.mavlink.telemetry` at rates
counted in sim time.

Single-threaded: the autopilot loop calls :meth:`Vehicle.poll` and :meth:`Vehicle.stream`
once per control step, so what the vehicle does is a function of sim time and of the order
in which messages arrived.
"""

from __future__ import annotations

import logging
import math
import time

from autopilot.guidance import offboard
from autopilot.mavlink import telemetry
from autopilot.guidance.commander import Commander, Guidance, Rejected
from autopilot.mavlink.mission import MissionService
from autopilot.guidance.modes import Mode, from_custom_mode, from_main_sub
from autopilot.params import ParamService, ParamStore, build
from sil_contract import frames
from sil_contract.mavudp import MavUdpLink, mavlink
from sil_contract.schedule import Periodic

log = logging.getLogger("autopilot.mavlink.vehicle")

COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1: only compid 1 creates a vehicle in QGC
FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force (kill / arm without checks)
PX4_VERSION = (1, 15, 0)  # advertised flight_sw_version; QGC warns below 1.4.1
DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home: Zurich, Irchel park
DEFAULT_RATES = telemetry.DEFAULT_RATES
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # MAVSDK refuses missions without
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)

# answered UNSUPPORTED at once (silence costs QGC ~9 s each): COMPONENT_INFORMATION (395),
# COMPONENT_METADATA (397), AVAILABLE_MODES (435; not in pymavlink's common dialect)
_UNSUPPORTED_REQUESTS = {395, 397, 435}
# the same accepted command again within this many seconds (sim or wall: clients retry on
# the wall clock) is a retransmission (MAVSDK: 3 retries 0.5 s apart): re-acked, not re-run
_DUPLICATE_WINDOW = 1.0
_INT32_MAX = 2**31 - 1
_FTP_NAK, _FTP_OPEN_RO = 129, 4
_FTP_ERR_UNKNOWN_COMMAND, _FTP_ERR_FILE_NOT_FOUND = 7, 10
_BATTERY_WORDS = ("", "Low battery", "Critical battery", "Emergency battery")


class Vehicle:
    """MAVLink face of one autopilot."""

    def __init__(self, sysid: int, links: list[MavUdpLink], commander: Commander,
                 home: tuple = DEFAULT_HOME, params: ParamService | None = None,
                 missions: MissionService | None = None, airframe=None):
        self.sysid = sysid
        self.links = links
        self.cmd = commander
        self.home_geo = home  # (lat deg, lon deg, alt m AMSL) of the local origin
        self.airframe = airframe  # the controller's nominal model (VFR_HUD throttle)
        self.schedules = {mid: Periodic.from_rate(r) for mid, r in DEFAULT_RATES.items()}
        self.state_live = False  # state samples arriving (set by the loop)
        self.X: tuple | None = None  # latest paper state
        self.w: tuple | None = None  # latest rotor speeds [rad/s]
        self.battery: tuple | None = None  # (V, A, mAh consumed, remaining 0..1) or None
        self.battery_level = 0  # 0 ok, 1 low, 2 critical, 3 emergency (BAT_*_THR)
        self.guidance: Guidance | None = None
        self._status_last: dict[str, float] = {}  # STATUSTEXT text -> wall time last sent
        self._text_id = 0  # id of the last chunked STATUSTEXT
        # sender -> (command key, result, sim t, wall) of its last accepted command: only an
        # immediate repeat of it is a retransmission (ARM, DISARM, ARM is three commands)
        self._recent: dict[tuple, tuple] = {}
        if params is None:
            params = ParamService(ParamStore(defaults={"MAV_SYS_ID": sysid}),
                                  apply=self._apply_settings_only)
        params.statustext = self._say
        self.params = params
        if missions is None:
            missions = MissionService(commander, home, None, sysid)
        missions.statustext = self._say
        self.missions = missions

    def _apply_settings_only(self, values: dict) -> None:
        """Without a controller (unit tests): validate everything, apply the commander's part."""
        from autopilot.control.backstepping import Gains
        from autopilot.control.cascade import Limits
        from sil_contract import airframe as airframe_mod

        _, _, _, settings = build(values, self.airframe or airframe_mod.load(None), Gains(),
                                  Limits(), self.cmd.settings)
        self.cmd.settings = settings

    def _say(self, link, text: str, severity: int) -> None:
        self.statustext(link, text, severity)

    # --- input --------------------------------------------------------------------------

    def poll(self, wall: float | None = None) -> None:
        """Handle every message waiting on every link."""
        wall = time.monotonic() if wall is None else wall
        for link in self.links:
            for msg, addr in link.receive():
                try:
                    self.handle(msg, link, addr, wall)
                except Exception:  # a bug must not take the vehicle down: log it, go on
                    log.exception("error handling %s from %s", msg.get_type(), addr)

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, COMPID)

    def handle(self, msg, link: MavUdpLink, addr, wall: float) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":  # a ground station's proof of life (data link loss failsafe)
            if msg.type == mavlink.MAV_TYPE_GCS:
                self.cmd.gcs_heartbeat(wall)
            return
        if kind == "SET_MODE":  # has no target_component
            if msg.target_system == self.sysid:
                self._set_mode_msg(msg, link, wall)
            return
        if not self._for_us(msg):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, link, addr, wall)
        elif kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            self._setpoint(msg, link, wall)
        elif kind.startswith("PARAM_"):
            self.params.handle(msg, link, addr)
        elif kind.startswith("MISSION_"):
            self.missions.handle(msg, link, addr, self.cmd.t, wall)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._ftp_nak(msg, link, addr)

    def _ftp_nak(self, msg, link, addr) -> None:
        """No MAVLink FTP here: NAK every request, so MAVProxy falls back to PARAM_* at once."""
        req = bytes(msg.payload)
        opcode = req[3] if len(req) > 3 else 0
        err = _FTP_ERR_FILE_NOT_FOUND if opcode == _FTP_OPEN_RO else _FTP_ERR_UNKNOWN_COMMAND
        seq = (int.from_bytes(req[0:2], "little") + 1) & 0xFFFF if len(req) >= 2 else 0
        session = req[2] if len(req) > 2 else 0
        payload = bytearray(251)
        payload[0:2] = seq.to_bytes(2, "little")
        payload[2], payload[3], payload[4], payload[5] = session, _FTP_NAK, 1, opcode
        payload[12] = err
        link.send(link.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(),
                                                         msg.get_srcComponent(), list(payload)),
                  to=addr)

    # --- commands -----------------------------------------------------------------------

    def _command(self, msg, link: MavUdpLink, addr, wall: float) -> None:
        c = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        is_int = msg.get_type() == "COMMAND_INT"
        if is_int:
            p += [float(msg.x), float(msg.y), msg.z]  # raw: lat/lon * 1e7 in global frames
        else:
            p += [msg.param5, msg.param6, msg.param7]
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        key = (c, is_int, getattr(msg, "frame", -1), tuple(x if math.isfinite(x) else "nan" for x in p))
        prev = self._recent.get(src)  # the last command from this sender, if it was accepted
        if prev is not None and prev[0] == key and (0.0 <= self.cmd.t - prev[2] < _DUPLICATE_WINDOW
                                                    or wall - prev[3] < _DUPLICATE_WINDOW):
            result = prev[1]  # a retransmission: same answer, nothing done twice
            if c == mavlink.MAV_CMD_REQUEST_MESSAGE and result == mavlink.MAV_RESULT_ACCEPTED:
                result = self._run_command(c, p, link, addr, msg, wall)  # resend the message
        else:
            try:
                result = self._run_command(c, p, link, addr, msg, wall)
            except Rejected as e:
                self.statustext(link, str(e), mavlink.MAV_SEVERITY_CRITICAL, wall)
                result = mavlink.MAV_RESULT_DENIED
            if result == mavlink.MAV_RESULT_ACCEPTED:  # a refusal changed nothing: just rerun it
                if len(self._recent) > 64:
                    self._recent.clear()
                self._recent[src] = (key, result, self.cmd.t, wall)
            else:
                self._recent.pop(src, None)
        link.send(link.mav.command_ack_encode(c, result, 0, 0, src[0], src[1]), to=addr)

    def _run_command(self, c: int, p: list, link, addr, msg, wall: float) -> int:
        A = mavlink.MAV_RESULT_ACCEPTED
        cmd = self.cmd
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _finite(p[1]) and int(p[1]) == FORCE_MAGIC
            if _finite(p[0]) and p[0] >= 0.5:
                self._check_can_arm(force)
                cmd.arm()
            else:
                cmd.disarm(force=force)
            return A
        if c == mavlink.MAV_CMD_NAV_TAKEOFF:
            cmd.takeoff(self._takeoff_altitude(p))
            return A
        if c == mavlink.MAV_CMD_NAV_LAND:
            if not cmd.armed:
                raise Rejected("Land denied: not armed")
            cmd.land()
            return A
        if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if not cmd.armed or cmd.landed:
                raise Rejected("RTL denied: not flying")
            cmd.set_mode(Mode.RTL, wall)
            return A
        if c == mavlink.MAV_CMD_DO_SET_MODE:
            if not (_finite(p[0]) and int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                raise Rejected("Mode change denied: only PX4 custom modes are supported")
            main = int(p[1]) if _finite(p[1]) else -1
            sub = int(p[2]) if _finite(p[2]) else 0
            mode = from_main_sub(main, sub)
            if mode is None:
                raise Rejected(f"Mode change denied: unknown mode main={main} sub={sub}")
            cmd.set_mode(mode, wall)
            return A
        if c == mavlink.MAV_CMD_DO_REPOSITION:
            self._reposition(p, msg)
            return A
        if c == mavlink.MAV_CMD_MISSION_START:
            if not cmd.nav.items:
                raise Rejected("Mission start denied: no mission")
            first = int(p[0]) if _finite(p[0]) and p[0] >= 0 else None
            if first is not None and first >= len(cmd.nav.items):
                raise Rejected(f"Mission start denied: no item {first}")
            if cmd.mode is Mode.MISSION and cmd.armed and first in (None, cmd.nav.current):
                return A
            self._check_can_arm(False)
            if first is not None:
                cmd.nav.set_current(first)
            cmd.set_mode(Mode.MISSION, wall)
            cmd.arm()  # arms like PX4: MISSION_START = AUTO.MISSION + arm
            return A
        if c == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = int(p[0]) if _finite(p[0]) else -1
            if not self.missions.set_current(seq, link):
                return mavlink.MAV_RESULT_DENIED
            return A
        if c == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            if not (_finite(p[1]) and (p[1] > 0 or p[1] == -1)):
                raise Rejected("Change speed denied: speed must be > 0 or -1")
            cmd.change_speed(p[1] if p[1] > 0 else None)
            return A
        if c == mavlink.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(int(p[0]) if _finite(p[0]) else -1, link, addr)
        if c == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send_autopilot_version(link, addr)
            return A
        if c == mavlink.MAV_CMD_GET_HOME_POSITION:
            return self._request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION, link, addr)
        if c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(p[0], p[1])
        return mavlink.MAV_RESULT_UNSUPPORTED

    def _check_can_arm(self, force: bool) -> None:
        if not self.state_live and not force:
            raise Rejected("Arming denied: no state from the simulator")

    def _reposition(self, p: list, msg) -> None:
        """DO_REPOSITION: p1 speed, p4 yaw [deg], lat/lon/alt (NaN or INT32_MAX: keep)."""
        is_int = msg.get_type() == "COMMAND_INT"
        frame = msg.frame if is_int else mavlink.MAV_FRAME_GLOBAL
        if frame not in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT,
                         mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            raise Rejected(f"Reposition denied: frame {frame} unsupported")
        lat, lon, alt = p[4], p[5], p[6]
        if is_int:
            keep = (lat == 0 and lon == 0) or _INT32_MAX in (int(lat), int(lon))
            lat, lon = (math.nan, math.nan) if keep else (lat * 1e-7, lon * 1e-7)
        x = y = z = None
        if _finite(lat) and _finite(lon):
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                raise Rejected("Reposition denied: latitude/longitude out of range")
            n, e, _ = frames.geodetic_to_ned(self.home_geo, lat, lon, self.home_geo[2])
            x, y, _ = frames.ned_to_nwu((n, e, 0.0))
        if _finite(alt):
            relative = frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
            home_z = self.cmd.home[2] if self.cmd.home else 0.0
            z = home_z + alt if relative else alt - self.home_geo[2]
            if z < (self.cmd.home[2] if self.cmd.home else 0.0):
                raise Rejected("Reposition denied: altitude below home")
        yaw = frames.yaw_ned_to_paper(math.radians(p[3])) if _finite(p[3]) else None
        speed = p[0] if _finite(p[0]) and p[0] > 0 else None
        self.cmd.reposition((x, y, z), yaw, speed)

    def _takeoff_altitude(self, p: list) -> float | None:
        """Altitude above home for NAV_TAKEOFF (MAVLINK.md "NAV_TAKEOFF").

        - param7 NaN: MIS_TAKEOFF_ALT (MAVSDK sends all-NaN) -> ``None``.
        - param7 finite: an AMSL altitude, as PX4 and QGC read it, against home's altitude.
        - MAVProxy's ``takeoff N`` sends p5 = p6 = 0 and p7 = N meaning *relative* metres
          (ArduPilot's convention); a finite p7 at or below home's AMSL altitude with
          p5 = p6 = 0 is read that way, since no takeoff goes below its home.
        """
        alt = p[6]
        if not _finite(alt):
            return None
        rel = alt - self.home_geo[2]
        if rel <= 0.0 and alt > 0.0 and p[4] == 0 and p[5] == 0:
            return alt
        if rel <= 0.0:
            raise Rejected(f"Takeoff denied: altitude {alt:.1f} m AMSL is below home "
                           f"({self.home_geo[2]:.1f} m AMSL)")
        return rel

    def _set_interval(self, msg_id: float, interval_us: float) -> int:
        if not (_finite(msg_id) and _finite(interval_us)):
            return mavlink.MAV_RESULT_DENIED
        mid = int(msg_id)
        if mid not in DEFAULT_RATES:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.schedules[mid] = Periodic(math.inf)
        elif interval_us == 0:
            self.schedules[mid] = Periodic.from_rate(DEFAULT_RATES[mid])
        else:
            self.schedules[mid] = Periodic(interval_us * 1e-6)
        return mavlink.MAV_RESULT_ACCEPTED

    def _request_message(self, mid: int, link, addr) -> int:
        if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.send_autopilot_version(link, addr)
            return mavlink.MAV_RESULT_ACCEPTED
        if mid in _UNSUPPORTED_REQUESTS:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if mid in DEFAULT_RATES:
            m = telemetry.encode(self, mid, link.mav, self.cmd.t)
            if m is None:
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
            link.send(m, to=addr)
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED

    def _set_mode_msg(self, msg, link, wall: float) -> None:
        """SET_MODE (id 11, QGC): no ACK exists; the next HEARTBEAT confirms, STATUSTEXT refuses.

        Only the custom mode word counts: never arm or disarm because of a mode request.
        """
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.statustext(link, "Mode change denied: only PX4 custom modes are supported",
                            mavlink.MAV_SEVERITY_WARNING, wall)
            return
        mode = from_custom_mode(msg.custom_mode)
        if mode is None:
            self.statustext(link, f"Mode change denied: unknown custom mode {msg.custom_mode}",
                            mavlink.MAV_SEVERITY_WARNING, wall)
            return
        try:
            self.cmd.set_mode(mode, wall)
        except Rejected as e:
            self.statustext(link, str(e), mavlink.MAV_SEVERITY_CRITICAL, wall)

    # --- setpoints ----------------------------------------------------------------------

    def _setpoint(self, msg, link, wall: float) -> None:
        """Offboard setpoints (:mod:`autopilot.guidance.offboard`); a refused one leaves the target alone."""
        cmd = self.cmd
        try:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                tgt = offboard.parse_local(msg, cmd.pos, cmd.psi)
            else:
                tgt = offboard.parse_global(msg, self.home_geo, cmd.home[2] if cmd.home else 0.0)
        except offboard.SetpointError as e:
            self.statustext(link, str(e), mavlink.MAV_SEVERITY_WARNING, wall)
            return
        try:
            stamp = msg.time_boot_ms / 1000.0 if msg.time_boot_ms else None  # 0 = not stamped
            cmd.offboard_setpoint(tgt.pos, tgt.yaw, wall, tgt.vel, tgt.acc, tgt.yaw_rate, stamp)
        except Rejected as e:  # outside the geofence: the active target stays
            self.statustext(link, str(e), mavlink.MAV_SEVERITY_WARNING, wall)

    # --- output -------------------------------------------------------------------------

    def statustext(self, link: MavUdpLink | None, text: str, severity: int,
                   wall: float | None = None, min_interval: float = 1.0) -> None:
        """Send STATUSTEXT (on one link, or all); the same text at most once per interval."""
        wall = time.monotonic() if wall is None else wall
        if wall - self._status_last.get(text, -math.inf) < min_interval:
            return
        self._status_last[text] = wall
        log.info("STATUSTEXT: %s", text)
        data = text.encode("utf-8")
        if len(data) <= 50:
            chunks, text_id = [data], 0
        else:  # MAVLink 2: chunks of 50 bytes sharing an id; a short (or empty) last one ends it
            chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
            if len(chunks[-1]) == 50:
                chunks.append(b"")
            self._text_id = self._text_id % 0xFFFF + 1
            text_id = self._text_id
        for lk in ([link] if link else self.links):
            for seq, chunk in enumerate(chunks):
                lk.send(lk.mav.statustext_encode(severity, chunk, text_id, seq))

    def send_autopilot_version(self, link: MavUdpLink, addr) -> None:
        major, minor, patch = PX4_VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
        uid2 = bytes(18)
        link.send(link.mav.autopilot_version_encode(
            CAPABILITIES, sw, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0, self.sysid, uid2), to=addr)

    def on_battery(self, battery: tuple) -> None:
        """A battery sample from the simulator: charge level from BAT_*_THR, warnings once."""
        self.battery = battery
        if not math.isfinite(battery[3]):
            return
        v = self.params.store.values
        rem = battery[3]
        level = (3 if rem <= v["BAT_EMERGEN_THR"] else 2 if rem <= v["BAT_CRIT_THR"]
                 else 1 if rem <= v["BAT_LOW_THR"] else 0)
        if level > self.battery_level:
            self.cmd.events.append(f"{_BATTERY_WORDS[level]}: {rem * 100:.0f}% remaining")
        self.battery_level = level

    def stream(self, t: float, wall: float | None = None) -> None:
        """Send what is due at sim time ``t`` on every link; drain commander events."""
        cmd = self.cmd
        for text in cmd.events + cmd.nav.events:
            self.statustext(None, text, mavlink.MAV_SEVERITY_INFO, wall, min_interval=0.0)
        cmd.events.clear()
        cmd.nav.events.clear()
        for seq in cmd.nav.reached:
            for link in self.links:
                link.send(link.mav.mission_item_reached_encode(seq))
        cmd.nav.reached.clear()
        if cmd.nav.changed:  # MISSION_CURRENT on change, besides its 1 Hz
            cmd.nav.changed = False
            self._send_all(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, t)
        self.missions.tick(t, time.monotonic() if wall is None else wall)
        for mid, sched in self.schedules.items():
            if sched.due(t):
                self._send_all(mid, t)

    def _send_all(self, mid: int, t: float) -> None:
        for link in self.links:
            m = telemetry.encode(self, mid, link.mav, t)
            if m is not None:
                link.send(m)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)
