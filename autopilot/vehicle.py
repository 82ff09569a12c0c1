"""The MAVLink vehicle: what QGC, MAVSDK, MAVProxy and scripts talk to (MAVLINK.md).

Owns the vehicle's identity (sysid, compid 1, PX4 autopilot type), turns incoming messages
into :class:`~autopilot.commander.Commander` calls with an answer for every one
(COMMAND_ACK result, STATUSTEXT with the reason), and streams telemetry at rates counted in
sim time. All conversions to MAVLink frames and units go through :mod:`sil.frames`.

Single-threaded: the autopilot loop calls :meth:`Vehicle.poll` and :meth:`Vehicle.stream`
once per control step, so what the vehicle does is a function of sim time and of the order
in which messages arrived.
"""

from __future__ import annotations

import logging
import math
import time

from autopilot.commander import Commander, Guidance, Motors, Rejected
from autopilot.modes import Mode, from_custom_mode, from_main_sub
from sil import frames
from sil.mavudp import MavUdpLink, mavlink
from sil.schedule import Periodic

log = logging.getLogger("autopilot.vehicle")

COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1: only compid 1 creates a vehicle in QGC
FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force (kill / arm without checks)
PX4_VERSION = (1, 15, 0)  # advertised flight_sw_version; QGC warns below 1.4.1
DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home: Zurich, Irchel park

# message id -> default rate [Hz of sim time]
DEFAULT_RATES = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
}

# type_mask bits of SET_POSITION_TARGET_* (POSITION_TARGET_TYPEMASK)
_POS_IGNORE = 0x007
_VEL_IGNORE = 0x038
_ACC_IGNORE = 0x1C0
_FORCE = 0x200
_YAW_IGNORE = 0x400
_YAW_RATE_IGNORE = 0x800

# answered UNSUPPORTED at once (silence costs QGC ~9 s each): COMPONENT_INFORMATION (395),
# COMPONENT_METADATA (397), AVAILABLE_MODES (435; not in pymavlink's common dialect)
_UNSUPPORTED_REQUESTS = {395, 397, 435}


class Vehicle:
    """MAVLink face of one autopilot."""

    def __init__(self, sysid: int, links: list[MavUdpLink], commander: Commander,
                 home: tuple = DEFAULT_HOME):
        self.sysid = sysid
        self.links = links
        self.cmd = commander
        self.home_geo = home  # (lat deg, lon deg, alt m AMSL) of the local origin
        self.schedules = {mid: Periodic.from_rate(r) for mid, r in DEFAULT_RATES.items()}
        self.state_live = False  # state samples arriving (set by the loop)
        self.X: tuple | None = None  # latest paper state
        self.guidance: Guidance | None = None
        self._status_last: dict[str, float] = {}  # STATUSTEXT text -> wall time last sent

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

    def _for_us(self, msg, field_sys: str = "target_system", field_comp: str = "target_component") -> bool:
        ts = getattr(msg, field_sys, 0)
        tc = getattr(msg, field_comp, 0)
        return ts in (0, self.sysid) and tc in (0, COMPID)

    def handle(self, msg, link: MavUdpLink, addr, wall: float) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG" or kind == "COMMAND_INT":
            if self._for_us(msg):
                self._command(msg, link, addr, wall)
        elif kind == "SET_MODE":
            if msg.target_system == self.sysid:
                self._set_mode_msg(msg, link, wall)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if self._for_us(msg):
                self._setpoint_local(msg, link, wall)
        elif kind == "MISSION_REQUEST_LIST":
            if self._for_us(msg):
                link.send(link.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                        getattr(msg, "mission_type", 0)), to=addr)
        elif kind == "MISSION_COUNT":
            if self._for_us(msg):
                link.send(link.mav.mission_ack_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_UNSUPPORTED,
                    getattr(msg, "mission_type", 0)), to=addr)
                self.statustext(link, "Mission upload not supported in this version",
                                mavlink.MAV_SEVERITY_WARNING)

    # --- commands -----------------------------------------------------------------------

    def _command(self, msg, link: MavUdpLink, addr, wall: float) -> None:
        c = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            p += [float(msg.x), float(msg.y), msg.z]  # raw: lat/lon * 1e7 in global frames
        else:
            p += [msg.param5, msg.param6, msg.param7]
        try:
            result = self._run_command(c, p, link, addr, msg, wall)
        except Rejected as e:
            self.statustext(link, str(e), mavlink.MAV_SEVERITY_CRITICAL, wall)
            result = mavlink.MAV_RESULT_DENIED
        link.send(link.mav.command_ack_encode(c, result, 0, 0, msg.get_srcSystem(),
                                              msg.get_srcComponent()), to=addr)

    def _run_command(self, c: int, p: list, link, addr, msg, wall: float) -> int:
        A = mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _finite(p[1]) and int(p[1]) == FORCE_MAGIC
            if _finite(p[0]) and p[0] >= 0.5:
                if not self.state_live and not force:
                    raise Rejected("Arming denied: no state from the simulator")
                self.cmd.arm()
            else:
                self.cmd.disarm(force=force)
            return A
        if c == mavlink.MAV_CMD_NAV_TAKEOFF:
            self.cmd.takeoff(self._takeoff_altitude(p))
            return A
        if c == mavlink.MAV_CMD_NAV_LAND:
            if not self.cmd.armed:
                raise Rejected("Land denied: not armed")
            self.cmd.land()
            return A
        if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if not self.cmd.armed or self.cmd.landed:
                raise Rejected("RTL denied: not flying")
            self.cmd.set_mode(Mode.RTL, wall)
            return A
        if c == mavlink.MAV_CMD_DO_SET_MODE:
            if not (_finite(p[0]) and int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                raise Rejected("Mode change denied: only PX4 custom modes are supported")
            main = int(p[1]) if _finite(p[1]) else -1
            sub = int(p[2]) if _finite(p[2]) else 0
            mode = from_main_sub(main, sub)
            if mode is None:
                raise Rejected(f"Mode change denied: unknown mode main={main} sub={sub}")
            self.cmd.set_mode(mode, wall)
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
        if c == mavlink.MAV_CMD_MISSION_START:
            raise Rejected("Mission start denied: no mission support in this version")
        return mavlink.MAV_RESULT_UNSUPPORTED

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
            m = self._telemetry_message(mid, link, self.cmd.t)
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

    def _setpoint_local(self, msg, link, wall: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: position (+ yaw) targets in MAV_FRAME_LOCAL_NED.

        Refused without touching the active target (STATUSTEXT, rate-limited): another
        frame, a mask that does not use the position or uses yaw rate or force, velocity or
        acceleration only partly (all three components or none), a NaN or infinite field that
        the mask uses. Velocity and acceleration, when used, are the controller's
        feedforward (a trajectory streamer's masks: 0x800 with yaw, 0xC00 without).
        """
        mask = msg.type_mask
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            self.statustext(link, f"Setpoint refused: frame {msg.coordinate_frame} not supported "
                                  "(use MAV_FRAME_LOCAL_NED)", mavlink.MAV_SEVERITY_WARNING, wall)
            return
        use_vel = not mask & _VEL_IGNORE
        use_acc = not mask & _ACC_IGNORE
        if mask & _POS_IGNORE or mask & _FORCE or not mask & _YAW_RATE_IGNORE \
                or (mask & _VEL_IGNORE) not in (0, _VEL_IGNORE) \
                or (mask & _ACC_IGNORE) not in (0, _ACC_IGNORE):
            self.statustext(link, f"Setpoint refused: type_mask 0x{mask:03X} not supported "
                                  "(position with optional velocity, acceleration, yaw)",
                            mavlink.MAV_SEVERITY_WARNING, wall)
            return
        values = ((msg.x, msg.y, msg.z) + (() if mask & _YAW_IGNORE else (msg.yaw,))
                  + ((msg.vx, msg.vy, msg.vz) if use_vel else ())
                  + ((msg.afx, msg.afy, msg.afz) if use_acc else ()))
        if not all(_finite(v) and abs(v) < 1e6 for v in values):
            self.statustext(link, "Setpoint refused: non-finite or huge value",
                            mavlink.MAV_SEVERITY_WARNING, wall)
            return
        pos = frames.ned_to_nwu((msg.x, msg.y, msg.z))
        yaw = None if mask & _YAW_IGNORE else frames.yaw_ned_to_paper(msg.yaw)
        vel = frames.ned_to_nwu((msg.vx, msg.vy, msg.vz)) if use_vel else None
        acc = frames.ned_to_nwu((msg.afx, msg.afy, msg.afz)) if use_acc else None
        self.cmd.offboard_setpoint(pos, yaw, wall, vel, acc)

    # --- output -------------------------------------------------------------------------

    def statustext(self, link: MavUdpLink | None, text: str, severity: int,
                   wall: float | None = None, min_interval: float = 1.0) -> None:
        """Send STATUSTEXT (on one link, or all); the same text at most once per interval."""
        wall = time.monotonic() if wall is None else wall
        if wall - self._status_last.get(text, -math.inf) < min_interval:
            return
        self._status_last[text] = wall
        log.info("STATUSTEXT: %s", text)
        data = text.encode("utf-8")[:50]
        for lk in ([link] if link else self.links):
            lk.send(lk.mav.statustext_encode(severity, data))

    def send_autopilot_version(self, link: MavUdpLink, addr) -> None:
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        major, minor, patch = PX4_VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
        uid2 = bytes(18)
        link.send(link.mav.autopilot_version_encode(
            caps, sw, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0, self.sysid, uid2), to=addr)

    def stream(self, t: float, wall: float | None = None) -> None:
        """Send what is due at sim time ``t`` on every link; drain commander events."""
        for text in self.cmd.events:
            self.statustext(None, text, mavlink.MAV_SEVERITY_INFO, wall, min_interval=0.0)
        self.cmd.events.clear()
        for mid, sched in self.schedules.items():
            if not sched.due(t):
                continue
            for link in self.links:
                m = self._telemetry_message(mid, link, t)
                if m is not None:
                    link.send(m)

    def _telemetry_message(self, mid: int, link: MavUdpLink, t: float):
        mav, cmd = link.mav, self.cmd
        ms = int(round(t * 1000.0)) & 0xFFFFFFFF
        if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                        self._base_mode(), cmd.mode.custom_mode, self._system_status())
        if mid == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            return self._sys_status(mav)
        if mid == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, self._landed_state())
        if mid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            if cmd.home is None:
                return None
            h = frames.nwu_to_ned(cmd.home)
            lat, lon, alt = frames.ned_to_geodetic(self.home_geo, h)
            return mav.home_position_encode(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                            h[0], h[1], h[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                            time_usec=int(t * 1e6))
        X = self.X
        if X is None:
            return None
        pos, vel, att, rates = frames.state_to_mavlink(X)
        if mid == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return mav.attitude_encode(ms, att[0], att[1], att[2], rates[0], rates[1], rates[2])
        if mid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mav.local_position_ned_encode(ms, *pos, *vel)
        if mid == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = frames.ned_to_geodetic(self.home_geo, pos)
            home_d = frames.nwu_to_ned(cmd.home)[2] if cmd.home else 0.0
            hdg = int(round(math.degrees(att[2]) * 100)) % 36000
            return mav.global_position_int_encode(
                ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int((home_d - pos[2]) * 1000),
                _cms(vel[0]), _cms(vel[1]), _cms(vel[2]), hdg)
        if mid == mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            g = self.guidance
            if g is None or g.motors is not Motors.FLY:
                return None
            tgt = frames.nwu_to_ned(g.pos)
            mask = _VEL_IGNORE | _ACC_IGNORE | _YAW_RATE_IGNORE | (_YAW_IGNORE if g.yaw is None else 0)
            yaw = frames.yaw_paper_to_ned(g.yaw) if g.yaw is not None else 0.0
            return mav.position_target_local_ned_encode(ms, mavlink.MAV_FRAME_LOCAL_NED, mask,
                                                        *tgt, 0, 0, 0, 0, 0, 0, yaw, 0)
        return None

    def _base_mode(self) -> int:
        bm = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.cmd.armed:
            bm |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.cmd.mode.is_auto:
            bm |= (mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
                   | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED)
        else:
            bm |= (mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
                   | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED)
        return bm

    def _system_status(self) -> int:
        if not self.state_live:
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.cmd.armed else mavlink.MAV_STATE_STANDBY

    def _landed_state(self) -> int:
        cmd = self.cmd
        if cmd.landed or not cmd.armed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if cmd.mode is Mode.TAKEOFF:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if cmd.mode is Mode.LAND:
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def _sys_status(self, mav):
        S = mavlink
        sensors = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_AHRS
                   | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | S.MAV_SYS_STATUS_PREARM_CHECK)
        health = sensors if self.state_live else sensors & ~(
            S.MAV_SYS_STATUS_PREARM_CHECK | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_AHRS)
        drops = sum(lk.rx_bad for lk in self.links)
        # load 0, battery unknown (voltage UINT16_MAX, current and remaining -1), comm errors
        return mav.sys_status_encode(sensors, sensors, health, 0, 0xFFFF, -1, -1,
                                     0, min(drops, 0xFFFF), 0, 0, 0, 0)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _cms(v: float) -> int:
    """m/s -> cm/s clamped to int16 (GLOBAL_POSITION_INT velocity fields)."""
    return max(-32768, min(32767, int(round(v * 100.0))))
