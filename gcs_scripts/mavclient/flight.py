"""Flight phases: wait until ready, arm, take off, modes, offboard legs, missions, land, RTL.

Each phase waits on the link clock (`Vehicle.clock`) and raises FlightError with a one-line
reason. `timeout=None` means "until the overall deadline" (the scripts' --timeout).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Optional

from .errors import FlightError, StepTimeout
from .link import Setpoint, Vehicle
from .params import read_float_param
from .px4 import PX4_MAIN_OFFBOARD, SAFETY_ARMED, VEHICLE_COMPID, mavlink, px4_mode, px4_mode_name

HOME_REQUEST_PERIOD_S = 2.0  # MAVSDK re-requests HOME_POSITION every 2 s
ALT_TOLERANCE_M = 0.15  # takeoff counts as done within this of the target altitude
DEFAULT_TAKEOFF_ALT_M = 2.5  # PX4 MIS_TAKEOFF_ALT default
NAN = float("nan")
OFFBOARD_WARMUP_S = 0.5  # PX4 refuses OFFBOARD unless setpoints are already streaming
OFFBOARD_CONFIRM_S = 3.0  # MAVSDK gives up when HEARTBEAT does not show OFFBOARD in 3 s
MISSION_STATE_COMPLETE = 5  # MISSION_CURRENT.mission_state
NAV_LAND, NAV_RTL = 21, 20  # missions that end on the ground
FORCE_DISARM = 21196  # COMPONENT_ARM_DISARM param2: disarm even in the air (PX4, ArduPilot)
ARMABLE_WAIT_S = 60.0  # an estimator converges within this (PX4's EKF2: ~10-20 s after GPS lock)


def set_mode(v: Vehicle, main: int, sub: int, what: str) -> None:
    """MAV_CMD_DO_SET_MODE (PX4 main/sub), confirmed by HEARTBEAT."""
    v.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                   [float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)], what)
    want = (main << 16) | (sub << 24)
    v.wait_for(f"mode {px4_mode_name(want)} in HEARTBEAT",
               lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == want, 3.0)


def wait_ready(v: Vehicle, need_home: bool, timeout: float = 10.0, armable: bool = True) -> None:
    """Wait for the pre-arm checks (``armable``, :func:`wait_armable`: an estimator converges
    first, and sets home then), LOCAL_POSITION_NED and HOME_POSITION (requested when not
    streaming).

    HOME_POSITION is mandatory only when an AMSL takeoff altitude must be computed;
    otherwise its local z is merely used as the altitude reference when it comes.
    """
    if armable:
        wait_armable(v)
    v.wait_for("LOCAL_POSITION_NED", lambda m: m.get_type() == "LOCAL_POSITION_NED", timeout)
    lp = v.lpos
    v.progress.line(f"local position N {lp.x:.2f} E {lp.y:.2f} D {lp.z:.2f} m")
    end = v.now() + timeout
    next_request = v.now() + 1.0  # give a streaming vehicle a second first
    while v.home is None and v.now() < end:
        if v.now() >= next_request:
            v.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION)
            next_request = v.now() + HOME_REQUEST_PERIOD_S
        v.pump(min(0.2, max(0.0, end - v.now())))
    if v.home is not None:
        h = v.home
        v.progress.line(f"home lat {h.latitude / 1e7:.7f} lon {h.longitude / 1e7:.7f} "
                        f"alt {h.altitude / 1000:.2f} m AMSL")
    elif need_home:
        raise FlightError(f"no HOME_POSITION within {timeout:.0f} s (needed for --alt)")
    else:
        v.progress.line("no HOME_POSITION; using local z = 0 as ground level")


def wait_armable(v: Vehicle, timeout: float = ARMABLE_WAIT_S) -> None:
    """Until SYS_STATUS says the pre-arm checks pass (PREARM_CHECK healthy), as QGC's "Ready
    To Fly" and MAVSDK's ``is_armable`` read it: PX4 and this vehicle refuse to arm while
    the estimator has not converged. A vehicle that does not report the bit is not waited for."""
    bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK

    def armable(m) -> bool:
        return not m.onboard_control_sensors_present & bit or bool(m.onboard_control_sensors_health & bit)

    last = v.last.get("SYS_STATUS")
    if last is not None and armable(last):
        return
    v.wait_for("the pre-arm checks to pass (SYS_STATUS PREARM_CHECK; last STATUSTEXT: "
               f"{v.last_statustext or 'none'})", lambda m: m.get_type() == "SYS_STATUS" and armable(m), timeout)
    v.progress.line("pre-arm checks pass")


def arm(v: Vehicle) -> None:
    """Wait until armable (:func:`wait_armable`), COMPONENT_ARM_DISARM p1=1, then wait for
    the armed bit in HEARTBEAT."""
    wait_armable(v)
    v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0, 0, 0, 0, 0, 0], "arming")
    v.wait_for("armed HEARTBEAT",
               lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & SAFETY_ARMED, 3.0)
    v.progress.line("armed")


def disarm(v: Vehicle, force: bool = False) -> None:
    """COMPONENT_ARM_DISARM p1=0 (p2=21196 with `force`: also in the air, the motors stop)."""
    v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                   [0.0, float(FORCE_DISARM) if force else 0.0, 0, 0, 0, 0, 0], "disarming")
    v.wait_for("disarmed HEARTBEAT",
               lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & SAFETY_ARMED, 3.0)
    v.progress.line("disarmed")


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
        alt = read_float_param(v, "MIS_TAKEOFF_ALT")
        if alt is None or alt <= 0:
            alt = DEFAULT_TAKEOFF_ALT_M
        params = [NAN] * 7
    else:
        alt = alt_m
        params = [NAN] * 6 + [v.home.altitude / 1000.0 + alt_m]
    ground_z = v.home.z if v.home is not None and math.isfinite(v.home.z) else 0.0
    return TakeoffPlan(alt, params, ground_z - alt)


def takeoff(v: Vehicle, plan: TakeoffPlan, timeout: Optional[float] = None) -> None:
    """NAV_TAKEOFF, then wait until LOCAL_POSITION_NED is within 0.15 m of the altitude."""
    v.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, plan.params, "takeoff")
    v.progress.line(f"taking off to {plan.alt_m:.2f} m")

    def climbed(m):
        if m.get_type() == "HEARTBEAT" and not m.base_mode & SAFETY_ARMED:
            raise FlightError(f"vehicle disarmed during takeoff (mode {v.mode_name})")
        return (m.get_type() == "LOCAL_POSITION_NED"
                and m.z <= plan.target_z + ALT_TOLERANCE_M)

    msg = v.wait_for(f"takeoff altitude {plan.alt_m:.2f} m", climbed,
                     v.time_left() if timeout is None else timeout)
    v.progress.line(f"takeoff altitude reached (D {msg.z:.2f} m)")


def land(v: Vehicle, timeout: Optional[float] = None) -> None:
    """NAV_LAND (all NaN: land here) and wait until HEARTBEAT shows disarmed."""
    v.command_long(mavlink.MAV_CMD_NAV_LAND, [NAN] * 7, "landing")
    v.stream_setpoint(None)
    v.progress.line("landing")
    _wait_disarmed(v, "disarm after landing", timeout)


def return_to_launch(v: Vehicle, timeout: Optional[float] = None) -> None:
    """NAV_RETURN_TO_LAUNCH: climb to the return altitude, fly home, land; wait for disarm."""
    v.command_long(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0] * 7, "return to launch")
    v.stream_setpoint(None)
    v.progress.line("returning to launch")
    _wait_disarmed(v, "disarm after the return to launch", timeout)


def _wait_disarmed(v: Vehicle, what: str, timeout: Optional[float]) -> None:
    v.wait_for(what, lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & SAFETY_ARMED,
               v.time_left() if timeout is None else timeout)
    d = f" (D {v.lpos.z:.2f} m)" if v.lpos is not None else ""
    v.progress.line(f"landed and disarmed{d}")


def hover(v: Vehicle, seconds: float, timeout: Optional[float] = None) -> None:
    """Stay for `seconds` of vehicle time, failing if the vehicle disarms meanwhile."""
    if seconds <= 0:
        return
    v.progress.line(f"hovering {seconds:g} s")
    start = v.vehicle_time_s()

    def hovered(m):
        if m.get_type() == "HEARTBEAT" and not m.base_mode & SAFETY_ARMED:
            raise FlightError(f"vehicle disarmed while hovering (mode {v.mode_name})")
        return v.vehicle_time_s() - start >= seconds

    v.wait_for(f"{seconds:g} s hover", hovered, v.time_left() if timeout is None else timeout)
    z = f" (D {v.lpos.z:.2f} m)" if v.lpos is not None else ""
    v.progress.line(f"hover done{z}")


def enter_offboard(v: Vehicle, hold_at: Setpoint) -> None:
    """Stream `hold_at`, then DO_SET_MODE OFFBOARD, confirmed by HEARTBEAT custom_mode."""
    v.stream_setpoint(hold_at)
    warm_end = v.now() + OFFBOARD_WARMUP_S
    while v.now() < warm_end:
        v.pump(warm_end - v.now() if v.clock == "wall" else 0.05)
    v.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                   [float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                    float(PX4_MAIN_OFFBOARD), 0.0], "switch to OFFBOARD")
    try:
        v.wait_for("HEARTBEAT in OFFBOARD",
                   lambda m: m.get_type() == "HEARTBEAT"
                   and px4_mode(m.custom_mode)[0] == PX4_MAIN_OFFBOARD,
                   OFFBOARD_CONFIRM_S)
    except StepTimeout:
        raise FlightError(f"OFFBOARD accepted but HEARTBEAT still shows {v.mode_name} "
                          f"after {OFFBOARD_CONFIRM_S:.0f} {v.clock_unit}") from None
    v.progress.line(f"offboard (streaming setpoints, {v.setpoints_sent} sent so far)")


def fly_to(v: Vehicle, target: Setpoint, label: str, acceptance: float, hold: float,
           timeout: float, shown: Optional[str] = None) -> float:
    """Stream `target` until the vehicle stays within `acceptance` m for `hold` s of
    vehicle time (LOCAL_POSITION_NED, the vehicle's own estimate); the last error [m]."""
    v.stream_setpoint(target)
    if shown is None:
        shown = f"N {target.north_m:g} E {target.east_m:g} D {target.down_m:g}"
    v.progress.line(f"{label}: flying to {shown}")
    inside_since: Optional[float] = None  # vehicle time the current stay began
    last_err = math.inf
    goal = (target.north_m, target.east_m, target.down_m)

    def reached(m) -> bool:
        nonlocal inside_since, last_err
        if m.get_type() == "HEARTBEAT":
            if not m.base_mode & SAFETY_ARMED:
                raise FlightError(f"vehicle disarmed on the way to {label}")
            if px4_mode(m.custom_mode)[0] != PX4_MAIN_OFFBOARD:
                raise FlightError(f"vehicle left OFFBOARD (now {v.mode_name}) "
                                  f"on the way to {label}")
            return False
        if m.get_type() != "LOCAL_POSITION_NED":
            return False
        last_err = math.dist((m.x, m.y, m.z), goal)
        now = v.vehicle_time_s(m)
        if last_err > acceptance:
            inside_since = None
            return False
        if inside_since is None:
            inside_since = now
        return now - inside_since >= hold

    try:
        v.wait_for(label, reached, timeout)
    except StepTimeout:
        raise FlightError(f"{label} not reached within {timeout:g} {v.clock_unit} "
                          f"(last error {last_err:.2f} m, acceptance {acceptance:g} m)"
                          ) from None
    v.progress.line(f"{label} reached (err {last_err:.2f} m)")
    return last_err


def fly_mission(v: Vehicle, items: list, timeout: Optional[float] = None) -> None:
    """AUTO.MISSION, arm (that starts it, as in QGC), report progress until it completes:
    mission_state COMPLETE, or disarmed when the last item lands (NAV_LAND, NAV_RTL)."""
    last = items[-1].command
    set_mode(v, 4, 4, "AUTO.MISSION")
    arm(v)
    v.progress.line("mission started")
    state = {"seq": -1}

    def done(m):
        kind = m.get_type()
        if kind == "MISSION_CURRENT":
            if m.seq != state["seq"]:
                state["seq"] = m.seq
                v.progress.line(f"current item {m.seq + 1}/{m.total}")
            if getattr(m, "mission_state", 0) == MISSION_STATE_COMPLETE and last not in (NAV_LAND, NAV_RTL):
                return True
        elif kind == "MISSION_ITEM_REACHED":
            v.progress.line(f"reached item {m.seq + 1}/{len(items)}")
        elif kind == "HEARTBEAT" and not m.base_mode & SAFETY_ARMED:
            if last in (NAV_LAND, NAV_RTL):
                return True
            raise FlightError(f"vehicle disarmed during the mission (mode {v.mode_name})")
        return False

    v.wait_for("mission completion", done, v.time_left() if timeout is None else timeout)
    v.progress.line("mission complete" + (", landed and disarmed" if not v.armed else ", holding"))


def land_best_effort(v: Vehicle) -> None:
    """After a failure in the air: send NAV_LAND once, do not wait (never raises)."""
    try:
        if v.sysid is not None and v.armed:
            v.conn.mav.command_long_send(v.sysid, VEHICLE_COMPID, mavlink.MAV_CMD_NAV_LAND,
                                         0, *([NAN] * 7))
            v.progress.line("sent NAV_LAND after the failure", stream=sys.stderr)
    except Exception:  # the link itself may be what failed
        pass
