"""MAVLink commands (COMMAND_LONG / COMMAND_INT): one handler per MAV_CMD, each a MAV_RESULT.

Pure (no sockets): :func:`execute` runs one :class:`Command` against a :class:`Context` (the
commander, home, the streams) and returns an :class:`Outcome`: the result for the
COMMAND_ACK and the messages the requester gets (REQUEST_MESSAGE). A refusal raises
:class:`~autopilot.guidance.types.Rejected` (or its :class:`~autopilot.guidance.types.NotNow`,
:class:`~autopilot.guidance.types.Unsupported`), whose text the vehicle sends as STATUSTEXT
with ``MAV_RESULT_DENIED`` (``TEMPORARILY_REJECTED``, ``UNSUPPORTED``); an unknown command is
``MAV_RESULT_UNSUPPORTED``. A handler only decodes parameters and frames: whether the
request can be flown now is the commander's and its tasks' to say
(:mod:`autopilot.guidance.tasks`).
:class:`Retransmissions` recognises a client's retry of the command it just sent (MAVSDK
retries 3 times, 0.5 s apart): it is acked again, never run twice.

Adding a command: write ``def _my_command(c: Command, ctx: Context) -> Outcome | int`` and
add it to :data:`HANDLERS`. Parameter rules (docs/mavlink.md): NaN means "not given"
(check :func:`finite` before ``int()``), COMMAND_INT's x/y are raw integers (1e7 degrees
in global frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from autopilot.guidance.commander import Commander
from autopilot.guidance.modes import from_main_sub
from autopilot.guidance.types import Rejected
from autopilot.guidance.navigator import ROI_NEXT_WAYPOINT
from autopilot.mavlink import telemetry
from sil_contract import frames
from sil_contract.mavudp import mavlink as M

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2: force (kill / arm without checks)
ACCEPTED = M.MAV_RESULT_ACCEPTED
_INT32_MAX = 2**31 - 1
# answered UNSUPPORTED at once (silence costs QGC ~9 s each): COMPONENT_INFORMATION (395),
# COMPONENT_METADATA (397), AVAILABLE_MODES (435; not in pymavlink's common dialect)
_UNSUPPORTED_REQUESTS = {395, 397, 435}
# the same accepted command again within this many seconds (sim or wall: clients retry on
# the wall clock) is a retransmission: re-acked, not re-run
DUPLICATE_WINDOW = 1.0


def finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


@dataclass(frozen=True)
class Command:
    """One COMMAND_LONG or COMMAND_INT, its parameters as numbers."""

    id: int  # MAV_CMD
    params: tuple  # param1..param7; COMMAND_INT: param5/6 are the raw x/y integers
    is_int: bool  # came as COMMAND_INT
    frame: int  # COMMAND_INT's frame; COMMAND_LONG: MAV_FRAME_GLOBAL (its convention)
    source: tuple  # (sysid, compid) of the sender

    @staticmethod
    def from_msg(msg) -> "Command":
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            return Command(msg.command, p + (float(msg.x), float(msg.y), msg.z), True, msg.frame,
                           (msg.get_srcSystem(), msg.get_srcComponent()))
        return Command(msg.command, p + (msg.param5, msg.param6, msg.param7), False, M.MAV_FRAME_GLOBAL,
                       (msg.get_srcSystem(), msg.get_srcComponent()))

    @property
    def key(self) -> tuple:
        """What makes two commands the same one (NaN compares equal to NaN here)."""
        return (self.id, self.is_int, self.frame, tuple(x if math.isfinite(x) else "nan" for x in self.params))


@dataclass
class Context:
    """What a command may read or change."""

    commander: Commander
    home_geo: tuple  # (lat deg, lon deg, alt m AMSL) of the local origin
    state_live: bool  # state samples arrive (arming needs them)
    wall: float  # wall-clock time [s] (the offboard stream's liveness counts it)
    streams: telemetry.Streams
    snapshot: telemetry.Snapshot  # what REQUEST_MESSAGE can answer now


@dataclass(frozen=True)
class Outcome:
    result: int  # MAV_RESULT
    replies: tuple = ()  # message ids to send to the requester, after the ack


Handler = Callable[[Command, Context], "Outcome | int"]


def execute(c: Command, ctx: Context) -> Outcome:
    """Run ``c``; raises :class:`Rejected` for a refusal (the caller answers DENIED)."""
    handler = HANDLERS.get(c.id)
    if handler is None:
        return Outcome(M.MAV_RESULT_UNSUPPORTED)
    out = handler(c, ctx)
    return out if isinstance(out, Outcome) else Outcome(out)


class Retransmissions:
    """The last accepted command of each sender: an immediate repeat of it is a retry (ARM,
    DISARM, ARM is three commands; the same ARM twice within the window is one)."""

    def __init__(self) -> None:
        self._last: dict[tuple, tuple] = {}  # sender -> (key, outcome, sim t, wall)

    def repeat_of(self, c: Command, t: float, wall: float) -> Outcome | None:
        prev = self._last.get(c.source)
        if prev is None or prev[0] != c.key:
            return None
        if 0.0 <= t - prev[2] < DUPLICATE_WINDOW or wall - prev[3] < DUPLICATE_WINDOW:
            return prev[1]
        return None

    def record(self, c: Command, out: Outcome, t: float, wall: float) -> None:
        if out.result != ACCEPTED:  # a refusal changed nothing: a repeat just runs again
            self._last.pop(c.source, None)
            return
        if len(self._last) > 64:
            self._last.clear()
        self._last[c.source] = (c.key, out, t, wall)


# --- handlers ---------------------------------------------------------------------------

def _arm_disarm(c: Command, ctx: Context) -> int:
    p = c.params
    force = finite(p[1]) and int(p[1]) == FORCE_MAGIC
    if finite(p[0]) and p[0] >= 0.5:
        ctx.commander.arm(force=force, state_live=ctx.state_live)
    else:
        ctx.commander.disarm(force=force)
    return ACCEPTED


def takeoff_altitude(p: tuple, home_geo: tuple) -> float | None:
    """Altitude above home for NAV_TAKEOFF (docs/mavlink.md "NAV_TAKEOFF").

    - param7 NaN: MIS_TAKEOFF_ALT (MAVSDK sends all-NaN) -> ``None``.
    - param7 finite: an AMSL altitude, as PX4 and QGC read it, against home's altitude.
    - MAVProxy's ``takeoff N`` sends p5 = p6 = 0 and p7 = N meaning *relative* metres
      (ArduPilot's convention); a finite p7 at or below home's AMSL altitude with
      p5 = p6 = 0 is read that way, since no takeoff goes below its home.
    """
    alt = p[6]
    if not finite(alt):
        return None
    rel = alt - home_geo[2]
    if rel <= 0.0 and alt > 0.0 and p[4] == 0 and p[5] == 0:
        return alt
    if rel <= 0.0:
        raise Rejected(f"Takeoff denied: altitude {alt:.1f} m AMSL is below home "
                       f"({home_geo[2]:.1f} m AMSL)")
    return rel


def _takeoff(c: Command, ctx: Context) -> int:
    ctx.commander.takeoff(takeoff_altitude(c.params, ctx.home_geo))
    return ACCEPTED


def _land(c: Command, ctx: Context) -> int:
    ctx.commander.land()
    return ACCEPTED


def _rtl(c: Command, ctx: Context) -> int:
    ctx.commander.return_to_launch(ctx.wall)
    return ACCEPTED


def _set_mode(c: Command, ctx: Context) -> int:
    p = c.params
    if not (finite(p[0]) and int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
        raise Rejected("Mode change denied: only PX4 custom modes are supported")
    main = int(p[1]) if finite(p[1]) else -1
    sub = int(p[2]) if finite(p[2]) else 0
    mode = from_main_sub(main, sub)
    if mode is None:
        raise Rejected(f"Mode change denied: unknown mode main={main} sub={sub}")
    ctx.commander.set_mode(mode, ctx.wall)
    return ACCEPTED


_GLOBAL = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_RELATIVE = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


def _xy(c: Command, ctx: Context, what: str) -> tuple:
    """(x, y) NWU of the command's latitude/longitude (params 5, 6), or (None, None) when not
    given (NaN; COMMAND_INT: 0/0 or INT32_MAX)."""
    if c.frame not in _GLOBAL:
        raise Rejected(f"{what} denied: frame {c.frame} unsupported")
    lat, lon = c.params[4], c.params[5]
    if c.is_int:
        keep = (lat == 0 and lon == 0) or _INT32_MAX in (int(lat), int(lon))
        lat, lon = (math.nan, math.nan) if keep else (lat * 1e-7, lon * 1e-7)
    if not (finite(lat) and finite(lon)):
        return None, None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise Rejected(f"{what} denied: latitude/longitude out of range")
    n, e, _ = frames.geodetic_to_ned(ctx.home_geo, lat, lon, ctx.home_geo[2])
    x, y, _ = frames.ned_to_nwu((n, e, 0.0))
    return x, y


def _z(alt: float, frame: int, ctx: Context) -> float | None:
    """NWU altitude of an AMSL (or, in the relative frames, above-home) altitude; None = NaN."""
    if not finite(alt):
        return None
    home = ctx.commander.home
    home_z = home[2] if home else 0.0
    return home_z + alt if frame in _RELATIVE else alt - ctx.home_geo[2]


def _reposition(c: Command, ctx: Context) -> int:
    """DO_REPOSITION: p1 speed, p4 yaw [rad] (PX4, MAVSDK, QGC and the spec: radians), lat/lon/alt
    (NaN or INT32_MAX: keep)."""
    p = c.params
    x, y = _xy(c, ctx, "Reposition")
    z = _z(p[6], c.frame, ctx)
    yaw = frames.yaw_ned_to_paper(p[3]) if finite(p[3]) else None
    speed = p[0] if finite(p[0]) and p[0] > 0 else None
    ctx.commander.reposition((x, y, z), yaw, speed)
    return ACCEPTED


def _change_altitude(c: Command, ctx: Context) -> int:
    """DO_CHANGE_ALTITUDE: p1 altitude (AMSL as PX4 reads it; above home if p2 is a relative
    frame); holds at the new altitude (AUTO.LOITER), x/y kept."""
    frame = int(c.params[1]) if finite(c.params[1]) else M.MAV_FRAME_GLOBAL
    z = _z(c.params[0], frame, ctx)
    if z is None:
        raise Rejected("Change altitude denied: altitude missing or below home")
    ctx.commander.change_altitude(z)
    return ACCEPTED


def _orbit(c: Command, ctx: Context) -> int:
    """DO_ORBIT: p1 radius [m] (> 0 clockwise, NaN keep), p2 velocity [m/s] (NaN keep),
    p3 ORBIT_YAW_BEHAVIOUR (NaN or 5: keep / MC_ORBIT_YAW_MOD), p4 orbits (ignored, as PX4),
    lat/lon the centre (NaN: keep / here), p7 altitude (NaN keep) **AMSL whatever the frame**,
    as PX4 reads it (MAVSDK 4.1 sends GLOBAL_RELATIVE_ALT with an AMSL altitude). The orbit
    task refuses a radius outside 1..MC_ORBIT_RAD_MAX (PX4 acks it and then fails in the air)."""
    p = c.params
    radius = p[0] if finite(p[0]) else None
    speed = p[1] if finite(p[1]) else None
    yaw = int(p[2]) if finite(p[2]) and p[2] == int(p[2]) else None
    if finite(p[2]) and yaw is None:
        raise Rejected(f"Orbit denied: yaw behaviour {p[2]} unknown")
    x, y = _xy(c, ctx, "Orbit")
    z = _z(p[6], M.MAV_FRAME_GLOBAL, ctx)
    ctx.commander.orbit(None if x is None else (x, y), z, radius, speed, yaw)
    return ACCEPTED


def _roi_location(c: Command, ctx: Context) -> int:
    """DO_SET_ROI_LOCATION: face lat/lon (missions and hold) until DO_SET_ROI_NONE."""
    x, y = _xy(c, ctx, "ROI")
    if x is None:
        raise Rejected("ROI denied: no location")
    ctx.commander.set_roi((x, y, _z(c.params[6], c.frame, ctx) or 0.0))
    return ACCEPTED


def _roi_none(c: Command, ctx: Context) -> int:
    ctx.commander.set_roi(None)
    return ACCEPTED


def _roi_wpnext(c: Command, ctx: Context) -> int:
    """DO_SET_ROI_WPNEXT_OFFSET: face the waypoint flown to, p7 yaw offset [deg]."""
    off = c.params[6] if finite(c.params[6]) else 0.0
    ctx.commander.set_roi((ROI_NEXT_WAYPOINT, -math.radians(off)))
    return ACCEPTED


def _roi_legacy(c: Command, ctx: Context) -> int:
    """DO_SET_ROI (deprecated): p1 MAV_ROI 0 none, 1 next waypoint, 3 location (p5-p7)."""
    mode = int(c.params[0]) if finite(c.params[0]) else -1
    if mode == M.MAV_ROI_NONE:
        return _roi_none(c, ctx)
    if mode == M.MAV_ROI_WPNEXT:
        return _roi_wpnext(c, ctx)
    if mode == M.MAV_ROI_LOCATION:
        return _roi_location(c, ctx)
    return M.MAV_RESULT_UNSUPPORTED  # MAV_ROI_WPINDEX, MAV_ROI_TARGET


def _pause_continue(c: Command, ctx: Context) -> int:
    """DO_PAUSE_CONTINUE (PX4 answers UNSUPPORTED; served here): p1 0 holds here, 1 resumes
    the mode that was paused."""
    p1 = c.params[0]
    if not finite(p1) or p1 not in (0, 1):
        raise Rejected("Pause/continue denied: param1 must be 0 (pause) or 1 (continue)")
    if p1 == 0:
        ctx.commander.pause()
    else:
        ctx.commander.resume()
    return ACCEPTED


def _inject_failure(c: Command, ctx: Context) -> int:
    """INJECT_FAILURE: p1 FAILURE_UNIT, p2 FAILURE_TYPE, p3 instance (0 = all). DENIED while
    SYS_FAILURE_EN is 0 (as PX4), UNSUPPORTED for a unit or type not served (PX4 stays silent),
    TEMPORARILY_REJECTED for a plant fault without the simulator."""
    p = c.params
    if not all(finite(p[i]) and p[i] == int(p[i]) for i in range(3)):
        raise Rejected("Failure injection denied: unit, type, instance must be integers")
    ctx.commander.inject_failure(int(p[0]), int(p[1]), int(p[2]), ctx.state_live)
    return ACCEPTED


def _flight_termination(c: Command, ctx: Context) -> int:
    """DO_FLIGHTTERMINATION: p1 > 0.5 terminates now (motors off), as PX4."""
    if not (finite(c.params[0]) and c.params[0] > 0.5):
        return ACCEPTED
    ctx.commander.terminate("Flight termination commanded")
    return ACCEPTED


def _mission_start(c: Command, ctx: Context) -> int:
    """MISSION_START from item param1 (none: the current one) = AUTO.MISSION + arm, as PX4."""
    p = c.params
    first = int(p[0]) if finite(p[0]) and p[0] >= 0 else None
    ctx.commander.start_mission(first, ctx.wall, ctx.state_live)
    return ACCEPTED


def _set_mission_current(c: Command, ctx: Context) -> int:
    seq = int(c.params[0]) if finite(c.params[0]) else -1
    if not ctx.commander.set_mission_current(seq):
        raise Rejected(f"Mission set current {seq} refused: {len(ctx.commander.nav.items)} items")
    return ACCEPTED


def _change_speed(c: Command, ctx: Context) -> int:
    speed = c.params[1]
    if not (finite(speed) and (speed > 0 or speed == -1)):
        raise Rejected("Change speed denied: speed must be > 0 or -1")
    ctx.commander.change_speed(speed if speed > 0 else None)
    return ACCEPTED


def request_message(mid: int, ctx: Context) -> Outcome:
    if mid in _UNSUPPORTED_REQUESTS:
        return Outcome(M.MAV_RESULT_UNSUPPORTED)
    if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION or mid in telemetry.DEFAULT_RATES:
        if not telemetry.available(ctx.snapshot, mid):
            return Outcome(M.MAV_RESULT_TEMPORARILY_REJECTED)
        return Outcome(ACCEPTED, (mid,))
    return Outcome(M.MAV_RESULT_UNSUPPORTED)


def _request_message(c: Command, ctx: Context) -> Outcome:
    return request_message(int(c.params[0]) if finite(c.params[0]) else -1, ctx)


def _capabilities(c: Command, ctx: Context) -> Outcome:
    return Outcome(ACCEPTED, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))


def _home_position(c: Command, ctx: Context) -> Outcome:
    return request_message(M.MAVLINK_MSG_ID_HOME_POSITION, ctx)


def _set_message_interval(c: Command, ctx: Context) -> int:
    return ctx.streams.set_interval(c.params[0], c.params[1])


HANDLERS: dict[int, Handler] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_DO_CHANGE_ALTITUDE: _change_altitude,
    M.MAV_CMD_DO_ORBIT: _orbit,
    M.MAV_CMD_DO_SET_ROI_LOCATION: _roi_location,
    M.MAV_CMD_DO_SET_ROI_NONE: _roi_none,
    M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET: _roi_wpnext,
    M.MAV_CMD_DO_SET_ROI: _roi_legacy,
    M.MAV_CMD_DO_PAUSE_CONTINUE: _pause_continue,
    M.MAV_CMD_INJECT_FAILURE: _inject_failure,
    M.MAV_CMD_DO_FLIGHTTERMINATION: _flight_termination,
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _capabilities,
    M.MAV_CMD_GET_HOME_POSITION: _home_position,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
}
