"""MAVLink commands (COMMAND_LONG / COMMAND_INT): one handler per MAV_CMD, each a MAV_RESULT.

Pure (no sockets): :func:`execute` runs one :class:`Command` against a :class:`Context` (the
commander, home, the streams) and returns an :class:`Outcome`: the result for the
COMMAND_ACK and the messages the requester gets (REQUEST_MESSAGE). A refusal raises
:class:`~autopilot.guidance.commander.Rejected`, whose text the vehicle sends as STATUSTEXT
with ``MAV_RESULT_DENIED``; an unknown command is ``MAV_RESULT_UNSUPPORTED``.
:class:`Retransmissions` recognises a client's retry of the command it just sent (MAVSDK
retries 3 times, 0.5 s apart): it is acked again, never run twice.

Adding a command: write ``def _my_command(c: Command, ctx: Context) -> Outcome | int`` and
add it to :data:`HANDLERS`. Parameter rules follow MAVLINK.md: NaN means "not given"
(check :func:`finite` before ``int()``), COMMAND_INT's x/y are raw integers (1e7 degrees
in global frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from autopilot.guidance.commander import Commander, Rejected
from autopilot.guidance.modes import Mode, from_main_sub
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

def _check_can_arm(ctx: Context, force: bool) -> None:
    if not ctx.state_live and not force:
        raise Rejected("Arming denied: no state from the simulator")


def _arm_disarm(c: Command, ctx: Context) -> int:
    p = c.params
    force = finite(p[1]) and int(p[1]) == FORCE_MAGIC
    if finite(p[0]) and p[0] >= 0.5:
        _check_can_arm(ctx, force)
        ctx.commander.arm(force=force)
    else:
        ctx.commander.disarm(force=force)
    return ACCEPTED


def takeoff_altitude(p: tuple, home_geo: tuple) -> float | None:
    """Altitude above home for NAV_TAKEOFF (MAVLINK.md "NAV_TAKEOFF").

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
    if not ctx.commander.armed:
        raise Rejected("Land denied: not armed")
    ctx.commander.land()
    return ACCEPTED


def _rtl(c: Command, ctx: Context) -> int:
    cmd = ctx.commander
    if not cmd.armed or cmd.landed:
        raise Rejected("RTL denied: not flying")
    cmd.set_mode(Mode.RTL, ctx.wall)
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


def _reposition(c: Command, ctx: Context) -> int:
    """DO_REPOSITION: p1 speed, p4 yaw [rad] (PX4, MAVSDK, QGC and the spec: radians), lat/lon/alt
    (NaN or INT32_MAX: keep)."""
    frame, p = c.frame, c.params
    if frame not in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT,
                     M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        raise Rejected(f"Reposition denied: frame {frame} unsupported")
    lat, lon, alt = p[4], p[5], p[6]
    if c.is_int:
        keep = (lat == 0 and lon == 0) or _INT32_MAX in (int(lat), int(lon))
        lat, lon = (math.nan, math.nan) if keep else (lat * 1e-7, lon * 1e-7)
    x = y = z = None
    home_geo, home = ctx.home_geo, ctx.commander.home
    if finite(lat) and finite(lon):
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise Rejected("Reposition denied: latitude/longitude out of range")
        n, e, _ = frames.geodetic_to_ned(home_geo, lat, lon, home_geo[2])
        x, y, _ = frames.ned_to_nwu((n, e, 0.0))
    if finite(alt):
        relative = frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        home_z = home[2] if home else 0.0
        z = home_z + alt if relative else alt - home_geo[2]
        if z < home_z:
            raise Rejected("Reposition denied: altitude below home")
    yaw = frames.yaw_ned_to_paper(p[3]) if finite(p[3]) else None
    speed = p[0] if finite(p[0]) and p[0] > 0 else None
    ctx.commander.reposition((x, y, z), yaw, speed)
    return ACCEPTED


def _mission_start(c: Command, ctx: Context) -> int:
    """MISSION_START from item param1 (none: the current one) = AUTO.MISSION + arm, as PX4."""
    cmd, p = ctx.commander, c.params
    n = len(cmd.nav.items)
    if not n:
        raise Rejected("Mission start denied: no mission")
    first = int(p[0]) if finite(p[0]) and p[0] >= 0 else None
    if first is not None and first >= n:
        raise Rejected(f"Mission start denied: no item {first}")
    if cmd.mode is Mode.MISSION and cmd.armed and first in (None, cmd.nav.current):
        return ACCEPTED
    _check_can_arm(ctx, False)
    if first is not None:
        cmd.set_mission_current(first)
    cmd.set_mode(Mode.MISSION, ctx.wall)
    cmd.arm()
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
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _capabilities,
    M.MAV_CMD_GET_HOME_POSITION: _home_position,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
}
