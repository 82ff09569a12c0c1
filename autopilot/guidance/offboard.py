"""OFFBOARD, wholly: parsing the setpoints, the stream's liveness, and what each step flies.

SET_ATTITUDE_TARGET (MAVSDK ``set_attitude`` / ``set_attitude_rate``) is parsed into an
:class:`AttitudeTarget` (:func:`parse_attitude`): quaternion and/or body rates with a
collective thrust, flown by the controller's inner loop (its attitude entry).

SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT are parsed into a :class:`Target` (PX4
semantics, docs/mavlink.md "Offboard"): every ``type_mask`` combination of position, velocity,
acceleration (per axis), yaw and yaw rate; a field the mask uses must be finite. Refused, with the reason: everything ignored, force (bit 9) or PX4's takeoff/land/
loiter/idle setpoint types (bits 12-15), unsupported frames.

Frames:
- MAV_FRAME_LOCAL_NED: as given.
- MAV_FRAME_BODY_NED: velocity and acceleration are rotated by the vehicle's heading;
  a position is an offset from where the vehicle is, rotated the same way; yaw stays
  absolute (PX4).
- MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_OFFSET_NED: refused, as PX4 refuses them.
- GLOBAL_INT frames: MAV_FRAME_GLOBAL(_INT) (altitude AMSL) and
  MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) (altitude above home); velocity/acceleration NED.
All conversions go through :mod:`sil_contract.frames`.

:class:`Offboard` keeps the latest :class:`Setpoint`, says whether the stream is alive
(``COM_OF_LOSS_T``; what its loss triggers is :mod:`autopilot.guidance.failsafe`) and turns it
into the target of each control step. Pure, on sim time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sil_contract import frames

POS_X, POS_Y, POS_Z = 0x001, 0x002, 0x004
VEL_X, VEL_Y, VEL_Z = 0x008, 0x010, 0x020
ACC_X, ACC_Y, ACC_Z = 0x040, 0x080, 0x100
FORCE, YAW, YAW_RATE = 0x200, 0x400, 0x800
SPECIAL = 0xF000  # PX4 takeoff / land / loiter / idle setpoint types
IGNORE_ALL = 0x0DFF  # pos, vel, acc, yaw, yaw rate all ignored (0xDFF without force)

F_GLOBAL, F_LOCAL_NED, F_GLOBAL_REL, F_GLOBAL_INT, F_GLOBAL_REL_INT = 0, 1, 3, 5, 6
F_LOCAL_OFFSET_NED, F_BODY_NED, F_BODY_OFFSET_NED = 7, 8, 9


class SetpointError(ValueError):
    """A setpoint refused; the message is the STATUSTEXT."""


@dataclass(frozen=True)
class Target:
    pos: tuple  # NWU [m], None per ignored axis
    vel: tuple  # NWU [m/s], None per ignored axis
    acc: tuple  # NWU [m/s^2], None per ignored axis
    yaw: float | None  # paper psi [rad]
    yaw_rate: float | None  # paper psi rate [rad/s]


def _used(mask: int, bits: tuple, values: tuple) -> tuple:
    out = tuple(None if mask & b else v for b, v in zip(bits, values))
    for v in out:
        if v is not None and not (math.isfinite(v) and abs(v) < 1e7):
            raise SetpointError("Setpoint refused: non-finite or huge value")
    return out


def _common(mask: int, frame_ok: bool, frame: int):
    if not frame_ok:
        raise SetpointError(f"Setpoint refused: frame {frame} not supported")
    if mask & SPECIAL:
        raise SetpointError(f"Setpoint refused: type_mask 0x{mask:04X} special types unsupported")
    if mask & FORCE:
        raise SetpointError("Setpoint refused: force setpoints unsupported")
    if (mask & IGNORE_ALL) == IGNORE_ALL:
        raise SetpointError("Setpoint refused: every field ignored")


def _vectors(mask: int, msg, pos_ned: tuple):
    pos = _used(mask, (POS_X, POS_Y, POS_Z), pos_ned)
    vel = _used(mask, (VEL_X, VEL_Y, VEL_Z), (msg.vx, msg.vy, msg.vz))
    acc = _used(mask, (ACC_X, ACC_Y, ACC_Z), (msg.afx, msg.afy, msg.afz))
    yaw, rate = _used(mask, (YAW, YAW_RATE), (msg.yaw, msg.yaw_rate))
    return pos, vel, acc, yaw, rate


def _rotate(v: tuple, convert) -> tuple:
    """Convert a vector whose items may be None (None items count as 0, stay None)."""
    if all(x is None for x in v):
        return v
    w = convert(tuple(0.0 if x is None else x for x in v))
    return tuple(None if x is None else y for x, y in zip(v, w))


def _yaws(yaw, rate):
    return (None if yaw is None else frames.yaw_ned_to_paper(yaw),
            None if rate is None else frames.yaw_rate_ned_to_paper(rate))


def parse_local(msg, vehicle_pos: tuple, psi: float) -> Target:
    """SET_POSITION_TARGET_LOCAL_NED for a vehicle at ``vehicle_pos`` (NWU) heading ``psi``."""
    mask, frame = msg.type_mask, msg.coordinate_frame
    _common(mask, frame in (F_LOCAL_NED, F_BODY_NED), frame)
    pos, vel, acc, yaw, rate = _vectors(mask, msg, (msg.x, msg.y, msg.z))
    if frame == F_BODY_NED:
        rot = lambda v: frames.body_ned_to_nwu(v, psi)  # noqa: E731
        off = _rotate(pos, rot)
        pos = tuple(None if o is None else vehicle_pos[i] + o for i, o in enumerate(off))
        vel, acc = _rotate(vel, rot), _rotate(acc, rot)
    else:
        pos, vel, acc = (_rotate(v, frames.ned_to_nwu) for v in (pos, vel, acc))
    return Target(pos, vel, acc, *_yaws(yaw, rate))


def parse_global(msg, home_geo: tuple, home_z: float) -> Target:
    """SET_POSITION_TARGET_GLOBAL_INT; ``home_z``: NWU altitude of home (relative frames)."""
    mask, frame = msg.type_mask, msg.coordinate_frame
    _common(mask, frame in (F_GLOBAL, F_GLOBAL_INT, F_GLOBAL_REL, F_GLOBAL_REL_INT), frame)
    lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
    if not mask & (POS_X | POS_Y) and not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise SetpointError("Setpoint refused: latitude/longitude out of range")
    n, e, _ = frames.geodetic_to_ned(home_geo, lat, lon, home_geo[2])
    pos, vel, acc, yaw, rate = _vectors(mask, msg, (n, e, msg.alt))
    x, y, alt = pos
    if alt is not None:
        alt = home_z + alt if frame in (F_GLOBAL_REL, F_GLOBAL_REL_INT) else alt - home_geo[2]
    x, y, _ = _rotate((x, y, None), frames.ned_to_nwu)
    vel, acc = _rotate(vel, frames.ned_to_nwu), _rotate(acc, frames.ned_to_nwu)
    return Target((x, y, alt), vel, acc, *_yaws(yaw, rate))


# --- SET_ATTITUDE_TARGET -----------------------------------------------------------------

ATT_ROLL_RATE, ATT_PITCH_RATE, ATT_YAW_RATE = 0x01, 0x02, 0x04
ATT_THRUST_BODY, ATT_THROTTLE_IGNORE, ATT_ATTITUDE_IGNORE = 0x20, 0x40, 0x80


@dataclass(frozen=True)
class AttitudeTarget:
    """An attitude setpoint in the paper's frames."""

    att: tuple | None  # (phi, theta, psi) [rad], None: rates only
    rates: tuple  # body rates (p, q, r) FLU [rad/s], None per ignored axis
    thrust: float | None  # collective thrust, fraction of full thrust (0..1); None: keep the last


def parse_attitude(msg) -> AttitudeTarget:
    """SET_ATTITUDE_TARGET as PX4 reads it (``handle_message_set_attitude_target``):
    attitude unless ATTITUDE_IGNORE (128); body rates only with roll and pitch rates both given
    (yaw rate alone is a yaw feedforward of an attitude); thrust = ``thrust`` (0..1) unless
    THROTTLE_IGNORE (64), ``-thrust_body[2]`` with THRUST_BODY_SET (32). Refused
    (:class:`SetpointError`): nothing used, a quaternion that is not of unit length (all zero,
    NaN), a NaN/inf rate, a thrust outside 0..1."""
    mask = msg.type_mask
    use_att = not mask & ATT_ATTITUDE_IGNORE
    use_rates = not mask & ATT_ROLL_RATE and not mask & ATT_PITCH_RATE
    if not use_att and not use_rates:
        raise SetpointError(f"Attitude setpoint refused: mask 0x{mask:02X} uses nothing")
    att = None
    if use_att:
        q = tuple(float(v) for v in msg.q)
        n = math.sqrt(sum(v * v for v in q)) if all(math.isfinite(v) for v in q) else math.nan
        if not (abs(n - 1.0) < 1e-2):
            raise SetpointError("Attitude setpoint refused: q not unit length")
        roll, pitch, yaw = frames.quat_to_euler_ned(tuple(v / n for v in q))
        att = frames.euler_ned_to_paper(roll, pitch, yaw)
    frd = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
    ignored = (mask & ATT_ROLL_RATE, mask & ATT_PITCH_RATE, mask & ATT_YAW_RATE)
    rates = tuple(None if ign or (use_att and i < 2) else v for i, (ign, v) in enumerate(zip(ignored, frd)))
    for v in rates:
        if v is not None and not (math.isfinite(v) and abs(v) < 100.0):
            raise SetpointError("Attitude setpoint refused: bad body rate")
    flu = frames.body_rates_flu_to_frd(*(0.0 if v is None else v for v in rates))
    rates = tuple(None if r is None else f for r, f in zip(rates, flu))
    thrust = None
    if not mask & ATT_THROTTLE_IGNORE:
        body = getattr(msg, "thrust_body", None)  # an extension pymavlink 2.4.50 does not parse
        if mask & ATT_THRUST_BODY and body is None:
            raise SetpointError("Attitude setpoint refused: no thrust_body field")
        thrust = -body[2] if mask & ATT_THRUST_BODY else msg.thrust
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            raise SetpointError(f"Attitude setpoint refused: thrust {thrust:.3g} not 0..1")
    return AttitudeTarget(att, rates, thrust)


# --- the stream and what it flies ------------------------------------------------------

NONE3 = (None, None, None)


@dataclass(frozen=True)
class Setpoint:
    """The latest offboard target; per axis, None = that field is ignored (type_mask)."""

    pos: tuple  # (x, y, z) NWU [m], items may be None
    yaw: float | None  # psi [rad] or None
    t: float  # sim time it arrived [s]
    wall: float  # wall-clock time it arrived [s] (stream liveness, see Offboard.alive)
    vel: tuple = NONE3  # NWU [m/s], items may be None
    acc: tuple = NONE3  # NWU [m/s^2], items may be None
    yaw_rate: float | None = None  # psi rate [rad/s] or None
    stamp: float | None = None  # sim time the setpoint is valid at (its time_boot_ms), if given

    @property
    def position_only(self) -> bool:
        return all(v is None for v in self.vel + self.acc) and self.yaw_rate is None


@dataclass(frozen=True)
class AttitudeSetpoint:
    """The latest attitude setpoint of the stream (its liveness is the setpoint's)."""

    target: AttitudeTarget
    t: float  # sim time it arrived [s]
    wall: float  # wall-clock time it arrived [s]


class Offboard:
    """OFFBOARD flight: the setpoint stream, its liveness, and the target each step flies.

    Per axis the target is the setpoint's position, else its velocity integrated, else its
    acceleration integrated twice; an ignored axis holds. A position-only setpoint is a step
    target (it goes through the controller's reference model); a trajectory setpoint
    (position with feedforward) is advanced along its own velocity and acceleration until the
    next one arrives, from the client's stamp when it gave one, so a 20-50 Hz streamer and
    the transport delay add no lag (v / rate) to the position reference.
    """

    def __init__(self) -> None:
        self.setpoint: Setpoint | AttitudeSetpoint | None = None
        self._att = [0.0, 0.0, 0.0]  # attitude reference (phi, theta, psi) of a rate setpoint [rad]
        self._thrust: float | None = None  # the last thrust given (THROTTLE_IGNORE keeps it)
        self._pos = [0.0, 0.0, 0.0]  # integrated position target NWU [m]
        self._vel = [0.0, 0.0, 0.0]  # integrated velocity target NWU [m/s]
        self._yaw = 0.0  # integrated / held heading [rad]

    def accept(self, pos: tuple, yaw: float | None, t: float, wall: float, vel: tuple | None = None,
               acc: tuple | None = None, yaw_rate: float | None = None,
               stamp: float | None = None) -> None:
        """A new setpoint at sim time ``t``. ``stamp``: the sim time it was computed for, when
        the client stamped it with the vehicle's clock (time_boot_ms); used only if plausible
        (not in the future, at most 0.5 s old), else the arrival time counts."""
        vel = NONE3 if vel is None else tuple(vel)  # None: the whole vector is not given
        acc = NONE3 if acc is None else tuple(acc)
        if stamp is not None and not (0.0 <= t - stamp <= 0.5):
            stamp = None
        self.setpoint = Setpoint(tuple(pos), yaw, t, wall, vel, acc, yaw_rate, stamp)

    def accept_attitude(self, target: AttitudeTarget, t: float, wall: float) -> None:
        """A new SET_ATTITUDE_TARGET at sim time ``t`` (keeps the stream alive like any)."""
        if target.thrust is not None:
            self._thrust = target.thrust
        self.setpoint = AttitudeSetpoint(target, t, wall)

    @property
    def attitude_mode(self) -> bool:
        """The stream carries attitude setpoints (the controller's inner loop flies them)."""
        return isinstance(self.setpoint, AttitudeSetpoint)

    def fly_attitude(self, dt: float, hover: float):
        """(att, euler_rates_ff, thrust) to fly now. A rate setpoint integrates the attitude
        reference from the body rates (through the ZYX kinematics) and feeds the Euler rates
        forward; an attitude setpoint is flown as given (its yaw rate fed forward). Thrust:
        the last one given, ``hover`` before any."""
        tgt = self.setpoint.target
        if tgt.att is not None:
            self._att = list(tgt.att)
        p, q, r = (0.0 if v is None else v for v in tgt.rates)
        phi, theta = self._att[0], self._att[1]
        euler = frames.body_rates_to_euler_rates(phi, theta, p, q, r)
        if tgt.att is None:
            for i in range(3):
                if tgt.rates[i] is not None or i == 2 and any(v is not None for v in tgt.rates):
                    self._att[i] += euler[i] * dt
            self._att[2] = math.remainder(self._att[2], 2 * math.pi)
            ff = euler
        else:
            ff = (0.0, 0.0, euler[2] if tgt.rates[2] is not None else 0.0)
        thrust = self._thrust if self._thrust is not None else hover
        return tuple(self._att), ff, thrust

    def alive(self, t: float, wall: float | None, timeout: float) -> bool:
        """Setpoints arrive: one within ``timeout`` (COM_OF_LOSS_T) of sim time, or of wall time.

        Wall time counts too because a client streams at a wall-clock rate: at --speed 0
        the sim may run 20x faster, and 20 Hz in wall time is 1 Hz in sim time.
        """
        sp = self.setpoint
        if sp is None:
            return False
        if t - sp.t <= timeout:
            return True
        return wall is not None and wall - sp.wall <= timeout

    def enter(self, pos: tuple, vel: tuple, psi: float, att: tuple | None = None) -> None:
        """Entering OFFBOARD: integration starts where the vehicle is (and as it is tilted)."""
        self._pos, self._vel, self._yaw = list(pos), list(vel), psi
        self._att = list(att) if att is not None else [0.0, 0.0, psi]

    def clear(self) -> None:
        self.setpoint = None

    def fly(self, t: float, dt: float, xy_speed: float, z_speed: float):
        """(pos, yaw, vel, acc) to fly now; vel and acc are None for a step target.

        ``xy_speed`` / ``z_speed`` [m/s] bound how fast a position axis that comes among
        feedforward axes is approached.
        """
        sp = self.setpoint
        if isinstance(sp, AttitudeSetpoint):  # switched from attitude to position: hold here
            return tuple(self._pos), self._yaw, None, None
        if sp.position_only and None not in sp.pos:
            self._pos, self._vel = list(sp.pos), [0.0, 0.0, 0.0]
            if sp.yaw is not None:
                self._yaw = sp.yaw
            return sp.pos, sp.yaw, None, None
        pos, vel, acc = self._pos, self._vel, [0.0, 0.0, 0.0]
        tau = min(max(t - (sp.t if sp.stamp is None else sp.stamp), 0.0), 0.5)
        for i in range(3):
            if sp.pos[i] is not None:
                if sp.vel[i] is not None or sp.acc[i] is not None:
                    v0, a0 = sp.vel[i] or 0.0, sp.acc[i] or 0.0
                    pos[i] = sp.pos[i] + v0 * tau + 0.5 * a0 * tau * tau
                    vel[i] = v0 + a0 * tau
                else:  # a position axis among feedforward axes: approach at a bounded speed
                    vmax = xy_speed if i < 2 else z_speed
                    step = max(-vmax * dt, min(vmax * dt, sp.pos[i] - pos[i]))
                    pos[i], vel[i] = pos[i] + step, step / dt if dt > 0 else 0.0
                acc[i] = sp.acc[i] or 0.0
            elif sp.vel[i] is not None:
                vel[i] = sp.vel[i]
                acc[i] = sp.acc[i] or 0.0
                pos[i] += vel[i] * dt
            elif sp.acc[i] is not None:
                acc[i] = sp.acc[i]
                vel[i] += acc[i] * dt
                pos[i] += vel[i] * dt
            else:  # ignored axis: hold it
                vel[i] = 0.0
        if sp.yaw is not None:
            self._yaw = sp.yaw
        elif sp.yaw_rate is not None:
            self._yaw = math.remainder(self._yaw + sp.yaw_rate * dt, 2 * math.pi)
        return tuple(pos), self._yaw, tuple(vel), tuple(acc)
