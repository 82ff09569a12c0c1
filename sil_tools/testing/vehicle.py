"""A ground station for one vehicle in a test: the gcs_scripts' own client (mavclient) on the
vehicle's clock, every wait in sim time with a wall-clock safety net.

Everything here is plain MAVLink, so the same calls fly this project's stack and any
PX4-compatible vehicle (``--sil-connect``). Failures raise AssertionError subclasses with a
one-line reason (:class:`FlightFailed`, :class:`SilTimeout`, :class:`SilHang`).
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Optional, Sequence, Union

from mavclient import errors, flight, link, missions, params, px4
from pymavlink import mavutil

from sil_tools.testing.waits import FlightFailed, SafetyNet, SilTimeout, Timing

M = px4.mavlink
TAKEOFF_TOLERANCE_M = 0.15  # mavclient's: takeoff done within this of the altitude


class _Progress(link.Progress):
    """mavclient's progress lines, stamped with the vehicle's clock; captured by pytest."""

    def __init__(self, label: str):
        super().__init__()
        self.label = label
        self.vehicle: Optional[link.Vehicle] = None

    def line(self, text: str, stream=None) -> None:
        t = self.vehicle._last_boot_ms if self.vehicle is not None else None
        stamp = f"t={t / 1000:7.2f}s" if t is not None else "t=  start"
        print(f"[{self.label} {stamp}] {text}", flush=True)


class Vehicle:
    """One vehicle over MAVLink: commands, flight phases, parameters, missions, telemetry.

    ``url`` is a pymavlink connection string (``udpin:127.0.0.1:14540``). Budgets are sim
    seconds on the vehicle's clock (the ``time_boot_ms`` of its telemetry).
    """

    def __init__(self, url: str, sysid: Optional[int] = None, *, timing: Timing = Timing(),
                 label: Optional[str] = None):
        self.url = url
        self.timing = timing
        self.label = label or (f"vehicle {sysid}" if sysid else "vehicle")
        self.texts: list[str] = []  # every STATUSTEXT, in order
        self.acks: list = []  # every COMMAND_ACK addressed to us
        self._progress = _Progress(self.label)
        conn = mavutil.mavlink_connection(url, source_system=255,
                                          source_component=M.MAV_COMP_ID_MISSIONPLANNER)
        self.link = link.Vehicle(conn, self._progress, math.inf, sysid, clock="vehicle")
        self._progress.vehicle = self.link
        self.link.listeners.append(self._listen)
        self._extra_listeners: list[Callable] = []

    def _listen(self, msg) -> None:
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            self.texts.append(text.rstrip("\x00"))
        elif kind == "COMMAND_ACK":
            self.acks.append(msg)
        for f in self._extra_listeners:
            f(msg)

    def close(self) -> None:
        try:
            self.link.conn.close()
        except OSError:
            pass

    # ---- the clock and the safety net ---------------------------------------------------

    @property
    def sim_time(self) -> Optional[float]:
        """The vehicle's clock [s]: time_boot_ms of its latest timed message (sim time)."""
        ms = self.link._last_boot_ms
        return None if ms is None else ms / 1000.0

    @contextmanager
    def _guarded(self, what: str, sim_timeout: float):
        """Run a mavclient phase under the wall-clock net; its FlightError -> FlightFailed."""
        while self.link.poll():  # catch up first: a backlog would run the vehicle clock ahead
            pass
        net = SafetyNet(self.timing, f"{self.label}: {what}", sim_timeout, self.link.vehicle_s)

        def progress(_msg) -> None:
            net.note(self.link.vehicle_s)
            self.link.deadline = net.deadline()

        self.link.listeners.append(progress)
        self.link.deadline, self.link.deadline_reason = net.deadline(), net
        try:
            yield net
        except errors.FlightError as e:
            raise FlightFailed(f"{self.label}: {e}") from None
        finally:
            self.link.listeners.remove(progress)
            self.link.deadline = math.inf

    def pump(self, wall_s: float = 0.01) -> None:
        """Serve the link (GCS heartbeat, setpoint stream) and take what arrived, for about
        ``wall_s`` wall seconds."""
        if self.link.gate is not None:  # a gated stack: what is pending, then one chunk
            try:
                self.link.poll()
                self.link.gate()
                self.link.poll()
            except errors.FlightError as e:
                raise FlightFailed(f"{self.label}: {e}") from None
            return
        end = time.monotonic() + wall_s
        taken = 0
        try:
            while True:  # at least what is pending, at most ~wall_s (or 1000 messages) more
                got = self.link.pump(max(0.0005, end - time.monotonic())) is not None
                taken += got
                if time.monotonic() >= end and (not got or taken > 1000):
                    break
        except errors.FlightError as e:
            raise FlightFailed(f"{self.label}: {e}") from None

    def wait_until(self, predicate: Callable[[], object], sim_timeout: float = 30.0,
                   what: str = "condition"):
        """Pump until ``predicate()`` is truthy (checked after every message); its value.
        Fails after ``sim_timeout`` s of the vehicle's clock, or by the wall-clock net."""
        with self._guarded(what, sim_timeout) as net:
            value = predicate()
            if value:
                return value
            start = self.link.vehicle_s
            while True:
                self.link.pump(0.02)
                value = predicate()
                if value:
                    return value
                if self.link.vehicle_s - start > sim_timeout:
                    raise SilTimeout(f"{self.label}: {what}: not within {sim_timeout:g} s of sim time "
                                     f"(mode {self.mode}, {'armed' if self.armed else 'disarmed'}; "
                                     f"last texts {self.texts[-3:]})")
                net.check(self.link.vehicle_s)

    # ---- telemetry ---------------------------------------------------------------------

    def message(self, kind: str):
        """The vehicle's last message of this type (e.g. 'BATTERY_STATUS'), or None."""
        return self.link.last.get(kind)

    @property
    def heartbeat(self):
        return self.link.heartbeat

    @property
    def sysid(self) -> Optional[int]:
        return self.link.sysid

    @property
    def armed(self) -> bool:
        return self.link.armed

    @property
    def mode(self) -> str:
        """PX4 mode name from the HEARTBEAT, e.g. 'AUTO.LOITER', 'OFFBOARD'."""
        return self.link.mode_name

    @property
    def position(self) -> Optional[tuple[float, float, float]]:
        """The vehicle's own NED position estimate (LOCAL_POSITION_NED) [m]."""
        lp = self.link.lpos
        return (lp.x, lp.y, lp.z) if lp is not None else None

    @property
    def velocity(self) -> Optional[tuple[float, float, float]]:
        lp = self.link.lpos
        return (lp.vx, lp.vy, lp.vz) if lp is not None else None

    @property
    def attitude(self) -> Optional[tuple[float, float, float]]:
        """Roll, pitch, yaw [rad] (ATTITUDE)."""
        a = self.message("ATTITUDE")
        return (a.roll, a.pitch, a.yaw) if a is not None else None

    def status(self) -> str:
        """One line: mode, armed, where the vehicle thinks it is, its last STATUSTEXT."""
        p = self.position
        where = f"N {p[0]:.2f} E {p[1]:.2f} D {p[2]:.2f} m (its estimate)" if p else "position unknown"
        last = f"; last STATUSTEXT {self.texts[-1]!r}" if self.texts else ""
        return f"{self.label}: {self.mode}, {'armed' if self.armed else 'disarmed'}, {where}{last}"

    # ---- connection and readiness ----------------------------------------------------------

    def connect(self, wall_timeout: float = 60.0) -> "Vehicle":
        """Wait for the vehicle's HEARTBEAT (this sysid, or the first autopilot)."""
        self.link.deadline = time.monotonic() + wall_timeout * self.timing.wall_factor
        try:
            self.link.discover(wall_timeout * self.timing.wall_factor)
        except errors.FlightError as e:
            raise FlightFailed(f"{self.label} on {self.url}: {e}") from None
        finally:
            self.link.deadline = math.inf
        if self.label == "vehicle":
            self.label = self._progress.label = f"vehicle {self.link.sysid}"
        return self

    def wait_ready(self, sim_timeout: float = 30.0) -> None:
        """Until the vehicle streams its position and is healthy (HEARTBEAT not CRITICAL)."""
        self.wait_until(lambda: self.link.lpos is not None and self.heartbeat is not None
                        and self.heartbeat.system_status != M.MAV_STATE_CRITICAL,
                        sim_timeout, "position stream and a healthy HEARTBEAT")

    # ---- commands ------------------------------------------------------------------------

    def command(self, command: int, *params_: float, sim_timeout: float = 3.0):
        """COMMAND_LONG (retransmitted until answered); the COMMAND_ACK, whatever its result."""
        p = list(params_) + [0.0] * (7 - len(params_))
        for confirmation in range(4):
            n = len(self.acks)
            self.link.conn.mav.command_long_send(self.link.sysid, px4.VEHICLE_COMPID, command,
                                                 confirmation, *p)
            try:
                return self.wait_until(lambda: next((a for a in self.acks[n:] if a.command == command
                                                     and a.result != M.MAV_RESULT_IN_PROGRESS), None),
                                       sim_timeout / 4, f"COMMAND_ACK for {px4.enum_name('MAV_CMD', command)}")
            except SilTimeout:
                continue
        raise FlightFailed(f"{self.label}: no COMMAND_ACK for {px4.enum_name('MAV_CMD', command)}")

    def arm(self) -> None:
        with self._guarded("arm", 3.0):
            flight.arm(self.link)

    def disarm(self, force: bool = False) -> None:
        with self._guarded("disarm", 3.0):
            flight.disarm(self.link, force)

    def set_mode(self, name: str) -> None:
        """Switch to a PX4 mode by name: 'AUTO.LOITER' (or 'HOLD'), 'AUTO.MISSION', 'AUTO.RTL',
        'AUTO.LAND', 'POSCTL', 'OFFBOARD' (use :meth:`start_offboard`: it streams first)."""
        numbers = px4.px4_mode_numbers(name)  # PX4's numbers, declared once on the ground side
        if numbers is None:
            raise ValueError(f"unknown mode {name!r}; known: {', '.join(px4.px4_mode_names())}")
        main, sub = numbers
        if main == px4.PX4_MAIN_OFFBOARD:
            return self.start_offboard()
        with self._guarded(f"switch to {name}", 3.0):
            flight.set_mode(self.link, main, sub, f"switch to {name}")

    def takeoff(self, alt: Optional[float] = None, sim_timeout: float = 30.0) -> None:
        """Arm if needed, NAV_TAKEOFF (all NaN = MIS_TAKEOFF_ALT, or ``alt`` m above home as
        QGC sends it), wait until the vehicle reports the altitude (within 0.15 m)."""
        with self._guarded("takeoff", sim_timeout):
            if alt is not None and self.link.home is None:
                flight.wait_ready(self.link, need_home=True)
            plan = flight.plan_takeoff(self.link, alt)
            if not self.armed:
                flight.arm(self.link)
            flight.takeoff(self.link, plan, timeout=sim_timeout)

    def start_offboard(self, hold_at: Optional[Sequence[float]] = None, yaw_deg: Optional[float] = None) -> None:
        """Stream a setpoint (``hold_at`` N,E,D, default: where the vehicle is), then OFFBOARD."""
        n, e, d = hold_at if hold_at is not None else self.position
        with self._guarded("enter OFFBOARD", 5.0):
            flight.enter_offboard(self.link, _setpoint(n, e, d, yaw_deg))

    def setpoint(self, n: float, e: float, d: float, yaw_deg: Optional[float] = None) -> None:
        """Stream this NED position target (20 Hz, as MAVSDK) from now on; does not wait."""
        self.link.stream_setpoint(_setpoint(n, e, d, yaw_deg))

    def stop_setpoints(self) -> None:
        self.link.stream_setpoint(None)

    def goto(self, n: float, e: float, d: float, yaw_deg: Optional[float] = None, tolerance: float = 0.15,
             hold: float = 0.5, sim_timeout: float = 30.0) -> float:
        """Offboard to N,E,D (entering OFFBOARD first if needed): until the vehicle's own
        estimate stays within ``tolerance`` m for ``hold`` s; its last error [m]. Judge the
        flight from truth (``sil_truth``), not from this."""
        if px4.px4_mode(self.heartbeat.custom_mode)[0] != px4.PX4_MAIN_OFFBOARD:
            self.start_offboard()
        with self._guarded(f"goto {n:g},{e:g},{d:g}", sim_timeout):
            return flight.fly_to(self.link, _setpoint(n, e, d, yaw_deg), f"goto ({n:g}, {e:g}, {d:g})",
                                 tolerance, hold, sim_timeout)

    def hover(self, seconds: float) -> None:
        """Stay ``seconds`` of sim time (fails if the vehicle disarms meanwhile)."""
        with self._guarded(f"hover {seconds:g} s", seconds + 5.0):
            flight.hover(self.link, seconds, timeout=seconds + 5.0)

    def land(self, sim_timeout: float = 60.0) -> None:
        """NAV_LAND here; until the vehicle disarms on the ground."""
        with self._guarded("land", sim_timeout):
            flight.land(self.link, timeout=sim_timeout)

    def rtl(self, sim_timeout: float = 120.0) -> None:
        """NAV_RETURN_TO_LAUNCH; until the vehicle disarms at home."""
        with self._guarded("return to launch", sim_timeout):
            flight.return_to_launch(self.link, timeout=sim_timeout)

    # ---- parameters ------------------------------------------------------------------------

    def param(self, name: str) -> Union[int, float]:
        """A parameter's value (int for INT32, float for REAL32)."""
        with self._guarded(f"read parameter {name}", 5.0):
            return params.param_decode(params.read_param(self.link, name))

    def set_param(self, name: str, value: Union[int, float]) -> Union[int, float]:
        """PARAM_SET with the vehicle's own type; fails unless the echo carries the value."""
        with self._guarded(f"set parameter {name}", 10.0):
            return params.set_param(self.link, name, value)

    def params(self) -> dict:
        """Every parameter: name -> value."""
        with self._guarded("fetch all parameters", 20.0):
            return {k: params.param_decode(m) for k, m in params.fetch_all_params(self.link, 20.0).items()}

    # ---- missions --------------------------------------------------------------------------

    def upload_mission(self, mission: Union[str, Path, list]) -> list:
        """Upload a QGC ``.plan`` file or a list of ``mavclient.missions.MissionItem``."""
        items = missions.load_plan(str(mission)) if isinstance(mission, (str, Path)) else list(mission)
        with self._guarded("mission upload", 15.0):
            missions.upload_mission(self.link, items)
        self._progress.line(f"uploaded {len(items)} mission items")
        self._mission = items
        return items

    def fly_mission(self, mission: Union[str, Path, list, None] = None, sim_timeout: float = 180.0) -> None:
        """Upload ``mission`` (if given), AUTO.MISSION + arm, until it completes (landed and
        disarmed when it ends with LAND/RTL)."""
        items = self.upload_mission(mission) if mission is not None else getattr(self, "_mission", None)
        if not items:
            raise ValueError("no mission: pass one or upload_mission() first")
        with self._guarded("mission", sim_timeout):
            flight.fly_mission(self.link, items, timeout=sim_timeout)


def _setpoint(n, e, d, yaw_deg) -> link.Setpoint:
    return link.Setpoint(float(n), float(e), float(d), None if yaw_deg is None else math.radians(yaw_deg))
