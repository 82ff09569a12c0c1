"""The MAVLink vehicle: what QGC, MAVSDK, MAVProxy and scripts talk to (docs/mavlink.md).

Owns the vehicle's identity (sysid, compid 1, PX4 autopilot type) and routes every message
for it: commands to :mod:`autopilot.mavlink.commands` (each answered: COMMAND_ACK result,
STATUSTEXT with the reason of a refusal), mode requests and setpoints to the
:class:`~autopilot.guidance.commander.Commander` (setpoints parsed by
:mod:`autopilot.guidance.offboard`), parameters to :class:`~autopilot.mavlink.params.ParamService`,
missions to :class:`~autopilot.mavlink.mission.MissionService`; streams
:mod:`autopilot.mavlink.telemetry` at rates counted in sim time.

Single-threaded: the autopilot loop calls :meth:`Vehicle.poll` and :meth:`Vehicle.stream`
once per control step with the flight loop's :class:`~autopilot.mavlink.telemetry.FlightView`,
so what the vehicle does is a function of sim time and of the order in which messages arrived.
"""

from __future__ import annotations

import logging
import select
import time

from autopilot.guidance import offboard
from autopilot.guidance import estimator_checks, manual
from autopilot.guidance.commander import Commander
from autopilot.guidance.types import Critical, NotNow, Rejected, Unsupported
from autopilot.guidance.modes import from_custom_mode
from autopilot.mavlink import commands, telemetry
from autopilot.mavlink.ftp import FtpServer
from autopilot.mavlink.logs import FlightLog, LogService
from autopilot.mavlink.mission import MissionService
from autopilot.mavlink.params import ParamService
from autopilot.mavlink.statustext import StatusText
from autopilot.mavlink.telemetry import FlightView, Snapshot
from sil_contract import runconfig
from sil_contract.airframe import Airframe
from sil_contract.mavudp import MavUdpLink, mavlink

log = logging.getLogger("autopilot.vehicle")

COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1: only compid 1 creates a vehicle in QGC
DEFAULT_HOME = runconfig.DEFAULT_HOME  # PX4 SITL's default home (the --home option's default)
NO_VIEW = FlightView(0.0, False, None, None, None, None)  # before the flight loop's first step


class Vehicle:
    """MAVLink face of one autopilot."""

    def __init__(self, sysid: int, links: list[MavUdpLink], commander: Commander, *,
                 statustext: StatusText, params: ParamService, missions: MissionService,
                 flightlog: FlightLog, logs: LogService, ftp: FtpServer, airframe: Airframe,
                 home: tuple = DEFAULT_HOME, estimator: str = "truth"):
        """Every collaborator comes built and wired (``autopilot.process.build_vehicle``):
        the services speak through the same ``statustext``, which writes to ``flightlog``."""
        self.sysid = sysid
        self.links = links
        self._socks = [lk.sock for lk in links]
        self.cmd = commander
        self.home_geo = home  # (lat deg, lon deg, alt m AMSL) of the local origin
        self.airframe = airframe  # the nominal model (VFR_HUD throttle)
        self.estimator = estimator  # what the controller flies on (--estimator): what telemetry reports
        self.streams = telemetry.Streams()
        self.retransmissions = commands.Retransmissions()
        self.statustext = statustext
        self.params = params
        self.missions = missions
        self.ftp = ftp  # MAVLink FTP, read-only inside the data directory
        self.flightlog = flightlog  # the ULog of each flight
        self.logs = logs  # LOG_* (QGC's Log Download, MAVSDK)

    def snapshot(self, view: FlightView) -> Snapshot:
        """What telemetry reports now, from the flight loop's view and the commander's state."""
        c, nav = self.cmd, self.cmd.nav
        return Snapshot(
            t=view.t, sysid=self.sysid, armed=c.armed, mode=c.mode, landed=c.landed, landing=c.landing,
            state_live=view.state_live, state=view.state, rotors=view.rotors, w_max=self.airframe.w_max,
            battery=view.battery, battery_level=c.failsafes.battery_level, home=c.home,
            home_geo=self.home_geo, target=view.guidance, mission_current=nav.current,
            mission_total=len(nav.items), mission_state=nav.state,
            rx_drops=sum(lk.rx_bad for lk in self.links), orbit=c.orbit_state,
            manual_seen=c.failsafes.manual_seen is not None,
            manual_ok=c.failsafes.manual_seen is not None and not c.failsafes.manual_lost,
            failsafe=c.failsafe_active, terminated=c.terminated, pos_valid=c.pos_valid,
            estimator=self.estimator, est=view.est, sensors=view.sensors,
            arm_refusal=estimator_checks.arming_refusal(c))

    # --- input --------------------------------------------------------------------------

    def poll(self, view: FlightView = NO_VIEW, wall: float | None = None) -> None:
        """Handle every message waiting on every link (one ``select`` finds them)."""
        try:
            ready, _, _ = select.select(self._socks, (), (), 0.0)
        except (OSError, ValueError):  # a closed socket: let receive() report it
            ready = self._socks
        if not ready:
            return
        wall = time.monotonic() if wall is None else wall
        for link in self.links:
            for msg, addr in link.receive():
                try:
                    self.handle(msg, link, addr, wall, view)
                except Exception:  # a bug must not take the vehicle down: log it, go on
                    log.exception("error handling %s from %s", msg.get_type(), addr)

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, COMPID)

    def handle(self, msg, link: MavUdpLink, addr, wall: float, view: FlightView = NO_VIEW) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":  # a ground station's proof of life (data link loss failsafe)
            if msg.type == mavlink.MAV_TYPE_GCS and not self.cmd.injection.mavlink_off:
                self.cmd.gcs_heartbeat(wall)
            return
        if kind == "SET_MODE":  # has no target_component
            if msg.target_system == self.sysid:
                self._set_mode_msg(msg, link, wall)
            return
        if not self._for_us(msg):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg, link, addr, wall, view)
        elif kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            self._setpoint(msg, link, wall)
        elif kind == "MANUAL_CONTROL":
            self._manual_control(msg, link, wall)
        elif kind == "SET_ATTITUDE_TARGET":
            try:
                self.cmd.offboard_attitude(offboard.parse_attitude(msg), wall)
            except offboard.SetpointError as e:  # the active target stays
                self.statustext(link, str(e), mavlink.MAV_SEVERITY_WARNING, wall)
        elif kind.startswith("PARAM_"):
            self.params.handle(msg, link, addr)
        elif kind.startswith("MISSION_"):
            self.missions.handle(msg, link, addr, self.cmd.t, wall)
        elif kind.startswith("LOG_"):
            self.logs.handle(msg, link, addr)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self.ftp.handle(msg, link, addr, wall)

    def _manual_control(self, msg, link, wall: float) -> None:
        """MANUAL_CONTROL (QGC's joystick, MAVSDK manual_control): no reply exists; an axis out
        of range is centred and named in a STATUSTEXT (at most once a second)."""
        if msg.target not in (0, self.sysid) or self.cmd.injection.rc_off:
            return
        sticks, bad = manual.decode(msg.x, msg.y, msg.z, msg.r, msg.buttons)
        if bad:
            self.statustext(link, bad, mavlink.MAV_SEVERITY_WARNING, wall)
        self.cmd.manual_input(sticks, wall)

    def _command(self, msg, link: MavUdpLink, addr, wall: float, view: FlightView) -> None:
        c = commands.Command.from_msg(msg)
        snap = self.snapshot(view)
        ctx = commands.Context(self.cmd, self.home_geo, view.state_live, wall, self.streams, snap)
        out = self.retransmissions.repeat_of(c, self.cmd.t, wall)
        if out is not None and c.id == mavlink.MAV_CMD_REQUEST_MESSAGE:
            out = commands.execute(c, ctx)  # a retried request: send the message again
        elif out is None:
            try:
                out = commands.execute(c, ctx)
            except Rejected as e:
                self.statustext(link, str(e), mavlink.MAV_SEVERITY_CRITICAL, wall)
                out = commands.Outcome(mavlink.MAV_RESULT_TEMPORARILY_REJECTED if isinstance(e, NotNow)
                                       else mavlink.MAV_RESULT_UNSUPPORTED if isinstance(e, Unsupported)
                                       else mavlink.MAV_RESULT_DENIED)
            self.retransmissions.record(c, out, self.cmd.t, wall)
        for mid in out.replies:  # REQUEST_MESSAGE answers the message, then the ack (PX4)
            m = telemetry.encode(snap, mid, link.mav)
            if m is not None:
                link.send(m, to=addr)
        link.send(link.mav.command_ack_encode(c.id, out.result, 0, 0, c.source[0], c.source[1]), to=addr)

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

    def _setpoint(self, msg, link, wall: float) -> None:
        """Offboard setpoints (:mod:`autopilot.guidance.offboard`); a refused one leaves the
        target alone."""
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

    def stream(self, view: FlightView, wall: float | None = None, flush: bool = True) -> None:
        """Send what is due at the view's sim time on every link, and the commander's events;
        ``flush`` False leaves the telemetry queued (periods sent at once: the quiescent
        lockstep's catch-up, autopilot/quiet.py)."""
        t = view.t
        snap = self.snapshot(view)
        self.flightlog.step(snap)  # first: a log that starts now gets the events
        if self.cmd.has_events():
            events = self.cmd.drain()
            for text in events.texts:
                severity = mavlink.MAV_SEVERITY_CRITICAL if isinstance(text, Critical) else \
                    mavlink.MAV_SEVERITY_INFO
                self.statustext(None, text, severity, wall, min_interval=0.0)
            for seq in events.reached:
                for link in self.links:
                    link.send(link.mav.mission_item_reached_encode(seq))
            if events.mission_changed:  # MISSION_CURRENT on change, besides its 1 Hz
                self._send_all(snap, mavlink.MAVLINK_MSG_ID_MISSION_CURRENT)
        wall_now = time.monotonic() if wall is None else wall
        if self.missions.upload is not None:
            self.missions.tick(t, wall_now)
        self.ftp.tick(wall_now)
        self.logs.tick(wall_now)
        due = self.streams.due(t)
        if due and self.links:
            links = self.links
            for mid in due:
                m = telemetry.encode(snap, mid, links[0].mav)  # the same fields for every link
                if m is not None:
                    for link in links:
                        link.queue(m)  # packed per link (its own sequence and signing)
            if flush:
                for link in links:
                    link.flush()

    def _send_all(self, snap: Snapshot, mid: int) -> None:
        for link in self.links:
            m = telemetry.encode(snap, mid, link.mav)
            if m is not None:
                link.send(m)
