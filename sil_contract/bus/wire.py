"""The wire codecs of the lockstep path, and the one rule every bus message follows.

The rule (docs/zenoh.md "Wire format"): a message is an immutable tuple class with
``encode() -> bytes`` and a static ``decode(bytes)`` that returns it or raises
:class:`CodecError`. Its payload is a fixed little-endian ``struct`` layout that starts with
the message's ``MAGIC`` byte (which message it is: a payload on the wrong key is refused) and
its ``VERSION`` byte (which layout of that message). Each message has its own version: a
change to a message's layout or meaning bumps that message's ``VERSION``, and no other's;
a decoder accepts its own version only. Every message on the lockstep path carries the
sequence number and sim time of the sample it belongs to.

Messages here: :class:`StateSample` (``sil/<id>/state``), :class:`ActuatorCommand`
(``sil/<id>/actuators``), :class:`ClockMessage` (``sil/<id>/clock/grant`` and ``/held``),
:class:`FaultCommand` (``sil/<id>/faults``). The observers' messages follow the same rule
(:mod:`sil_contract.bus.observers`).
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from sil_contract.state import State

_new = tuple.__new__
_finite = math.isfinite


class CodecError(ValueError):
    """A payload that is not a message of this contract (wrong size, magic or version)."""


def refuse(data: bytes, size: int, magic: int, version: int, what: str) -> None:
    """Raise the :class:`CodecError` that says why ``data`` is not the message ``what`` of
    ``size`` bytes (0: at least 2), ``magic`` and ``version``; return if it is one."""
    if len(data) < 2 or (size and len(data) != size):
        raise CodecError(f"{what}: {len(data)} bytes, expected {size or 'more'}")
    if data[0] != magic:
        raise CodecError(f"{what}: bad magic 0x{data[0]:02x}")
    if data[1] != version:
        raise CodecError(f"{what}: version {data[1]}, this build speaks {version}")


NO_BATTERY = (math.nan,) * 4

# ---- sil/<id>/state ------------------------------------------------------------------------
# magic, version, flags, seq, t_sim, 12 state values, 4 rotor speeds,
# battery (voltage, current, consumed, remaining)
_STATE = struct.Struct("<BBHQd12d4d4d")

STATE_FLAG_LANDED = 0x0001  # the vehicle rests on the ground (ground contact active)
STATE_FLAG_POS_INVALID = 0x0002  # the horizontal position/velocity are not measured (GPS off):
#                                  the sample holds their last values (an injected fault)
STATE_FLAG_PACED = 0x0004  # the simulator paces to the wall clock (--speed > 0): do not spin
STATE_FLAG_GATED = 0x0008  # a client gates the sim clock (sil up --gated): the autopilot times
#                            what it would time on the wall clock on sim time instead
STATE_FLAG_HELD = 0x0010  # the clock is held at this sample's time: answer it (ACT_FLAG_HELD)
#                           once the previous step's work is done, step nothing


class _StateFields(NamedTuple):
    seq: int
    t: float
    x: State
    w: tuple
    landed: bool
    battery: tuple
    pos_valid: bool
    paced: bool
    gated: bool
    held: bool


class StateSample(_StateFields):
    """One simulator sample, in the paper's frames (NWU world, Euler ZYX, SI units).

    Fields: ``seq`` (sample number, 0 at simulator start, +1 per control period), ``t`` (its
    sim time [s]), ``x`` (the state, paper eq. 15: any 12 floats in its order become a
    :class:`State`), ``w`` (rotor speeds w1..w4 [rad/s] acting during the last period),
    ``landed`` (ground contact), ``battery`` ((voltage [V], current [A], consumed [mAh],
    remaining [0..1]); NaN = no battery model), ``pos_valid`` (False: the horizontal position
    and velocity are not measured, STATE_FLAG_POS_INVALID), ``paced`` (the simulator paces to
    the wall clock, so the next sample is not imminent: the autopilot does not spin for it),
    ``gated`` (a client gates the sim clock: sim time stands in for the wall clock) and
    ``held`` (the clock is held here: acknowledge, step nothing; docs/testing.md "Determinism").
    """

    __slots__ = ()
    MAGIC = 0x53  # 'S'
    VERSION = 2  # 2: battery fields appended

    def __new__(cls, seq: int, t: float, x, w, landed: bool = False, battery: tuple = NO_BATTERY,
                pos_valid: bool = True, paced: bool = False, gated: bool = False,
                held: bool = False) -> "StateSample":
        return _new(cls, (seq, t, x if type(x) is State else State.of(tuple(x)), tuple(w), landed,
                          tuple(battery), pos_valid, paced, gated, held))

    def encode(self) -> bytes:
        return encode_state(*self)

    @staticmethod
    def decode(data: bytes) -> "StateSample":
        if len(data) != _STATE.size or data[0] != _S_MAGIC or data[1] != _S_VERSION:
            refuse(data, _STATE.size, _S_MAGIC, _S_VERSION, "state sample")
        v = _STATE.unpack(data)
        flags = v[2]
        return _new(StateSample, (v[3], v[4], _new(State, v[5:17]), v[17:21], bool(flags & STATE_FLAG_LANDED),
                                  v[21:25], not flags & STATE_FLAG_POS_INVALID, bool(flags & STATE_FLAG_PACED),
                                  bool(flags & STATE_FLAG_GATED), bool(flags & STATE_FLAG_HELD)))


def encode_state(seq: int, t: float, x, w, landed: bool = False, battery: tuple = NO_BATTERY,
                 pos_valid: bool = True, paced: bool = False, gated: bool = False,
                 held: bool = False) -> bytes:
    """``StateSample(...).encode()`` without building the sample (the simulator's hot path)."""
    flags = ((STATE_FLAG_LANDED if landed else 0) | (0 if pos_valid else STATE_FLAG_POS_INVALID)
             | (STATE_FLAG_PACED if paced else 0) | (STATE_FLAG_GATED if gated else 0)
             | (STATE_FLAG_HELD if held else 0))
    return _STATE.pack(_S_MAGIC, _S_VERSION, flags, seq, t, *x, *w, *battery)


_S_MAGIC, _S_VERSION = StateSample.MAGIC, StateSample.VERSION  # as globals: the hot path reads them


# ---- sil/<id>/actuators --------------------------------------------------------------------
# magic, version, flags, seq, t_sim, 4 rotor speed commands, quiet_until
_ACT = struct.Struct("<BBHQd4dd")

ACT_FLAG_ARMED = 0x0001  # the autopilot is armed (informational; speeds are authoritative)
ACT_FLAG_HELD = 0x0002  # the answer to a held sample: every earlier step's output is sent
ACT_FLAG_WAKE = 0x0004  # no answer: end the quiescent lockstep now (docs/lockstep.md "Quiescence")


class _ActFields(NamedTuple):
    seq: int
    t: float
    w: tuple
    armed: bool
    held: bool
    quiet_until: float
    wake: bool


class ActuatorCommand(_ActFields):
    """The autopilot's answer to one :class:`StateSample`: the same ``seq`` and ``t``, the
    commanded rotor speeds ``w`` [rad/s] held for one control period, and ``armed``
    (informational; the speeds are authoritative); ``held``: the acknowledgement of a held
    sample (no control step; ``w`` is the last command).

    ``quiet_until`` > 0 is a quiescence offer (docs/lockstep.md "Quiescence"): the vehicle
    is at rest, and the autopilot's answer to every later sample whose sim time is below
    ``quiet_until`` would be these same stopped rotors without a step that matters, so the
    simulator may integrate those periods without sending them; 0 = no offer. ``wake``: not
    an answer but the end of such an offer, now (something reached the autopilot)."""

    __slots__ = ()
    MAGIC = 0x41  # 'A'
    VERSION = 3  # 3: quiet_until appended, ACT_FLAG_WAKE (the quiescent lockstep)

    def __new__(cls, seq: int, t: float, w, armed: bool = False, held: bool = False,
                quiet_until: float = 0.0, wake: bool = False) -> "ActuatorCommand":
        return _new(cls, (seq, t, tuple(w), armed, held, quiet_until, wake))

    def encode(self) -> bytes:
        seq, t, w, armed, held, quiet_until, wake = self
        return _ACT.pack(_A_MAGIC, _A_VERSION, (ACT_FLAG_ARMED if armed else 0) | (ACT_FLAG_HELD if held else 0)
                         | (ACT_FLAG_WAKE if wake else 0), seq, t, *w, quiet_until)

    @staticmethod
    def decode(data: bytes) -> "ActuatorCommand":
        if len(data) != _ACT.size or data[0] != _A_MAGIC or data[1] != _A_VERSION:
            refuse(data, _ACT.size, _A_MAGIC, _A_VERSION, "actuator command")
        v = _ACT.unpack(data)
        w = v[5:9]
        w1, w2, w3, w4 = w
        if not (_finite(w1) and _finite(w2) and _finite(w3) and _finite(w4)):
            raise CodecError("actuator command: non-finite rotor speed")
        quiet = v[9]
        if not (_finite(quiet) and quiet >= 0.0):
            raise CodecError("actuator command: quiet_until not a finite sim time >= 0")
        flags = v[2]
        return _new(ActuatorCommand, (v[3], v[4], w, bool(flags & ACT_FLAG_ARMED), bool(flags & ACT_FLAG_HELD),
                                      quiet, bool(flags & ACT_FLAG_WAKE)))


_A_MAGIC, _A_VERSION = ActuatorCommand.MAGIC, ActuatorCommand.VERSION


# ---- sil/<id>/clock/grant and /held: the gated clock (sil up --gated) ------------------------
# magic, version, flags, seq, t, t_truth (held) / 0 (grant)
_CLOCK = struct.Struct("<BBHQdd")


class ClockMessage(NamedTuple):
    """The gated clock: a client advances the sim clock chunk by chunk. A grant (client ->
    simulator) says "run until sim time ``t``" (``seq``: the grant's number, ``t_truth`` 0);
    a held message (simulator -> client) says "held at ``t``, every output of the steps
    before it sent" (``seq``: the sample held before), with ``t_truth`` the sim time of the
    last truth sample sent, so the client knows when its truth reader has everything."""

    seq: int
    t: float
    t_truth: float = 0.0

    MAGIC = 0x43  # 'C'
    VERSION = 2  # born with the lockstep's version 2

    def encode(self) -> bytes:
        return _CLOCK.pack(ClockMessage.MAGIC, ClockMessage.VERSION, 0, self.seq, self.t, self.t_truth)

    @staticmethod
    def decode(data: bytes) -> "ClockMessage":
        refuse(data, _CLOCK.size, ClockMessage.MAGIC, ClockMessage.VERSION, "clock message")
        v = _CLOCK.unpack(data)
        if not (_finite(v[4]) and _finite(v[5])):
            raise CodecError("clock message: non-finite time")
        return ClockMessage(v[3], v[4], v[5])


# ---- sil/<id>/faults: the injected faults, as a whole table ----------------------------------
# magic, version, flags, seq; 4 x (motor mode, motor value); gps mode, gps value;
# gyro, mag, baro modes; garbage sigma scale; battery mode
_FAULTS = struct.Struct("<BBHQ" + "Bd" * 4 + "Bd" + "BBB" + "d" + "B")

# fault modes (MAVLink FAILURE_TYPE numbers where they exist)
FAULT_OK, FAULT_OFF, FAULT_STUCK, FAULT_GARBAGE, FAULT_WRONG = 0, 1, 2, 3, 4


class FaultCommand(NamedTuple):
    """Every plant/sensor fault the autopilot has injected (MAV_CMD_INJECT_FAILURE), as one
    table: state, not events, sent on every change and once a second, so a restarted
    simulator or a lost message converges.

    - ``motors``: per rotor (paper numbering 1..4) ``(mode, value)``: OK; OFF (no thrust);
      STUCK (the rotor keeps its speed); WRONG (thrust and torque times ``value``, 0..1).
    - ``gps``: ``(mode, value)``: OFF (horizontal position/velocity not measured: held, flagged
      STATE_FLAG_POS_INVALID), STUCK (held, not flagged), WRONG (``value`` m north offset).
    - ``gyro``, ``mag``, ``baro``: modes for the Euler rates, the heading, the altitude of the
      sample: STUCK (held) or GARBAGE (noise), OFF = STUCK.
    - ``battery``: OFF = empty (remaining 0).
    """

    seq: int  # +1 per change; the simulator applies the newest
    motors: tuple = ((FAULT_OK, 1.0),) * 4
    gps: tuple = (FAULT_OK, 0.0)
    gyro: int = FAULT_OK
    mag: int = FAULT_OK
    baro: int = FAULT_OK
    garbage: float = 1.0  # scale of GARBAGE noise (rad/s, rad, m per unit)
    battery: int = FAULT_OK

    MAGIC = 0x46  # 'F'
    VERSION = 1  # 1: motors, GPS, gyro, mag, baro, battery

    def same_table(self, other: "FaultCommand") -> bool:
        """The same faults (whatever the seq)."""
        return self[1:] == other[1:]

    @property
    def healthy(self) -> bool:
        return (all(m == FAULT_OK for m, _ in self.motors) and self.gps[0] == FAULT_OK
                and self.gyro == self.mag == self.baro == self.battery == FAULT_OK)

    def encode(self) -> bytes:
        flat = [v for m in self.motors for v in m]
        return _FAULTS.pack(FaultCommand.MAGIC, FaultCommand.VERSION, 0, self.seq, *flat, *self.gps,
                            self.gyro, self.mag, self.baro, self.garbage, self.battery)

    @staticmethod
    def decode(data: bytes) -> "FaultCommand":
        refuse(data, _FAULTS.size, FaultCommand.MAGIC, FaultCommand.VERSION, "fault command")
        v = _FAULTS.unpack(data)
        motors = tuple((v[4 + 2 * i], v[5 + 2 * i]) for i in range(4))
        vals = [x for _, x in motors] + [v[13], v[17]]
        if not all(math.isfinite(x) for x in vals):
            raise CodecError("fault command: non-finite value")
        return FaultCommand(v[3], motors, (v[12], v[13]), v[14], v[15], v[16], v[17], v[18])
