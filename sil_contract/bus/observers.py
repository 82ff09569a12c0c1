"""The observers' messages: what views and loggers read (``sil view``), never on the lockstep
path (published with congestion control DROP and decimated at the source, so no observer can
slow the lockstep; :func:`sil_contract.bus.link.observer_publisher`).

They follow the wire rule of :mod:`sil_contract.bus.wire` (own magic byte, own version).
Paper frames like every bus message (NWU world, Euler ZYX); NaN = not available.

- :class:`TruthSample` on ``sil/<id>/truth``: simulator -> observers, the true state
- :class:`PilotStatus` on ``sil/<id>/status``: autopilot -> observers, what it flies
- :class:`MissionPath` on ``sil/<id>/mission``: autopilot -> observers, on change and every
  few sim seconds for observers that join late
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from sil_contract.bus.wire import NO_BATTERY, CodecError, refuse
from sil_contract.state import State

_new = tuple.__new__

# magic, version, flags, seq, t_sim, 12 true state values, 4 rotor speeds, battery (4)
_TRUTH = struct.Struct("<BBHQd12d4d4d")
# magic, version, flags, seq, t_sim, custom_mode, mission_current, mission_count,
# target (3), ref_pos (3), ref_vel (3), att_ref (3), estimate (12), u (4), w_cmd (4), battery (4)
_STATUS = struct.Struct("<BBHQdIHH3d3d3d3d12d4d4d4d")
# magic, version, flags, item count; then per item: command, x, y, z
_MISSION_HEAD = struct.Struct("<BBHH")
_MISSION_ITEM = struct.Struct("<H3d")

TRUTH_FLAG_LANDED = 0x0001  # ground contact
STATUS_FLAG_ARMED = 0x0001
STATUS_FLAG_FLYING = 0x0002  # the controller is engaged (ref_*, att_ref and u are its output)
STATUS_FLAG_SATURATED = 0x0004  # the mixer reduced the demand this step
STATUS_FLAG_LANDED = 0x0008  # the commander believes the vehicle is on the ground
STATUS_FLAG_STATE_LIVE = 0x0010  # state samples arrive from the simulator

NAN3 = (math.nan,) * 3
NAN4 = (math.nan,) * 4
MISSION_MAX_ITEMS = 4096  # more than any mission this vehicle accepts; bounds a decode


class _TruthFields(NamedTuple):
    seq: int  # the state sample's seq at this sim time
    t: float  # sim time [s]
    x: State  # the true state, paper eq. 15
    w: tuple  # rotor speeds acting w1..w4 [rad/s]
    landed: bool
    battery: tuple  # (voltage [V], current [A], consumed [mAh], remaining [0..1])


class TruthSample(_TruthFields):
    """The simulator's true state at one control period (not the measured, noisy one the
    autopilot gets): what really flew. Same fields as the lockstep's ``StateSample``."""

    __slots__ = ()
    MAGIC = 0x54  # 'T'
    VERSION = 1

    def __new__(cls, seq: int, t: float, x, w, landed: bool = False,
                battery: tuple = NO_BATTERY) -> "TruthSample":
        return _new(cls, (seq, t, x if type(x) is State else State.of(tuple(x)), tuple(w), landed,
                          tuple(battery)))

    def encode(self) -> bytes:
        return _TRUTH.pack(TruthSample.MAGIC, TruthSample.VERSION, TRUTH_FLAG_LANDED if self.landed else 0,
                           self.seq, self.t, *self.x, *self.w, *self.battery)

    @staticmethod
    def decode(data: bytes) -> "TruthSample":
        refuse(data, _TRUTH.size, TruthSample.MAGIC, TruthSample.VERSION, "truth sample")
        v = _TRUTH.unpack(data)
        return TruthSample(seq=v[3], t=v[4], x=State.of(v[5:17]), w=v[17:21],
                           landed=bool(v[2] & TRUTH_FLAG_LANDED), battery=v[21:25])


class PilotStatus(NamedTuple):
    """What the autopilot did with one state sample: mode, targets, the controller's
    references and output, the estimate it used. Tracking errors are ``estimate - ref_pos``
    and ``estimate attitude - att_ref``."""

    seq: int  # seq of the state sample this answers (joins with truth by seq)
    t: float  # its sim time [s]
    flags: int = 0  # STATUS_FLAG_*
    custom_mode: int = 0  # PX4 custom_mode (main << 16 | sub << 24) of the active mode
    mission_current: int = 0  # active mission item
    mission_count: int = 0  # mission items
    target: tuple = NAN3  # the commander's target position NWU [m]
    ref_pos: tuple = NAN3  # the reference model's position NWU [m] (flying only)
    ref_vel: tuple = NAN3  # its velocity [m/s]
    att_ref: tuple = NAN3  # (phi*, theta*, psi*) the attitude loops track [rad]
    estimate: tuple = (math.nan,) * 12  # the state the controller used, eq. 15 order
    u: tuple = NAN4  # (u1 thrust [N], u2..u4 torques [N m]) before saturation
    w_cmd: tuple = NAN4  # commanded rotor speeds [rad/s] (the answer sent)
    battery: tuple = NO_BATTERY  # as the autopilot sees it

    MAGIC = 0x50  # 'P' (pilot)
    VERSION = 1

    def has(self, flag: int) -> bool:
        return bool(self.flags & flag)

    def encode(self) -> bytes:
        return _STATUS.pack(PilotStatus.MAGIC, PilotStatus.VERSION, self.flags, self.seq, self.t,
                            self.custom_mode, self.mission_current, self.mission_count,
                            *self.target, *self.ref_pos, *self.ref_vel, *self.att_ref,
                            *self.estimate, *self.u, *self.w_cmd, *self.battery)

    @staticmethod
    def decode(data: bytes) -> "PilotStatus":
        refuse(data, _STATUS.size, PilotStatus.MAGIC, PilotStatus.VERSION, "pilot status")
        v = _STATUS.unpack(data)
        return PilotStatus(seq=v[3], t=v[4], flags=v[2], custom_mode=v[5], mission_current=v[6],
                           mission_count=v[7], target=v[8:11], ref_pos=v[11:14], ref_vel=v[14:17],
                           att_ref=v[17:20], estimate=v[20:32], u=v[32:36], w_cmd=v[36:40],
                           battery=v[40:44])


class MissionPath(NamedTuple):
    """The mission the autopilot holds, in the local frame: one (command, x, y, z) per item,
    NWU [m], z resolved against home; NaN where an item has no position (DO_* items, a
    takeoff at the current x/y). Its layout is a header and a variable count of items."""

    items: tuple = ()  # ((command, x, y, z), ...); the active item is in PilotStatus

    MAGIC = 0x4D  # 'M'
    VERSION = 1

    def encode(self) -> bytes:
        if len(self.items) > MISSION_MAX_ITEMS:
            raise CodecError(f"mission path: {len(self.items)} items, at most {MISSION_MAX_ITEMS}")
        head = _MISSION_HEAD.pack(MissionPath.MAGIC, MissionPath.VERSION, 0, len(self.items))
        return head + b"".join(_MISSION_ITEM.pack(int(c), x, y, z) for c, x, y, z in self.items)

    @staticmethod
    def decode(data: bytes) -> "MissionPath":
        refuse(data, 0, MissionPath.MAGIC, MissionPath.VERSION, "mission path")
        if len(data) < _MISSION_HEAD.size:
            raise CodecError(f"mission path: {len(data)} bytes, expected at least {_MISSION_HEAD.size}")
        n = _MISSION_HEAD.unpack_from(data)[3]
        size = _MISSION_HEAD.size + n * _MISSION_ITEM.size
        if n > MISSION_MAX_ITEMS or len(data) != size:
            raise CodecError(f"mission path: {len(data)} bytes for {n} items, expected {size}")
        items = tuple(_MISSION_ITEM.unpack_from(data, _MISSION_HEAD.size + k * _MISSION_ITEM.size)
                      for k in range(n))
        return MissionPath(items=items)
