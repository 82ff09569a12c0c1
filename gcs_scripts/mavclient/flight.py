"""Flight phases the scripts share: wait until ready, arm, take off, land, switch modes."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Optional

from .errors import FlightError
from .link import Vehicle
from .params import read_float_param
from .px4 import SAFETY_ARMED, VEHICLE_COMPID, mavlink, px4_mode_name

HOME_REQUEST_PERIOD_S = 2.0  # MAVSDK re-requests HOME_POSITION every 2 s
ALT_TOLERANCE_M = 0.15  # takeoff counts as done within this of the target altitude
DEFAULT_TAKEOFF_ALT_M = 2.5  # PX4 MIS_TAKEOFF_ALT default
NAN = float("nan")


def set_mode(v: Vehicle, main: int, sub: int, what: str) -> None:
    """MAV_CMD_DO_SET_MODE (PX4 main/sub), confirmed by HEARTBEAT."""
    v.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                   [float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)], what)
    want = (main << 16) | (sub << 24)
    v.wait_for(f"mode {px4_mode_name(want)} in HEARTBEAT",
               lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == want, 3.0)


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
        alt = read_float_param(v, "MIS_TAKEOFF_ALT")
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
