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

from sil_contract.sensing import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame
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
# battery (voltage, current, consumed, remaining); then, with STATE_FLAG_SENSORS, the sensor
# block: the IMU part, then the baro, mag and GPS parts whose flags are set (in that order)
_STATE = struct.Struct("<BBHQd12d4d4d")
_IMU = struct.Struct("<d3d3d3d3dd3H")  # dt, dang, dvel, gyro, accel, temperature, clipping
_BARO = struct.Struct("<3d")  # pressure, temperature, alt
_MAG = struct.Struct("<3d")  # field FRD [gauss]
_GPS = struct.Struct("<BB3d3d3d")  # fix, satellites, lat, lon, alt, vel NED, eph, epv, sacc

STATE_FLAG_LANDED = 0x0001  # the vehicle rests on the ground (ground contact active)
STATE_FLAG_POS_INVALID = 0x0002  # the horizontal position/velocity are not measured (GPS off):
#                                  the sample holds their last values (an injected fault)
STATE_FLAG_PACED = 0x0004  # the simulator paces to the wall clock (--speed > 0): do not spin
STATE_FLAG_GATED = 0x0008  # a client gates the sim clock (sil up --gated): the autopilot times
#                            what it would time on the wall clock on sim time instead
STATE_FLAG_HELD = 0x0010  # the clock is held at this sample's time: answer it (ACT_FLAG_HELD)
#                           once the previous step's work is done, step nothing
STATE_FLAG_SENSORS = 0x0020  # a sensor block follows (its IMU part always)
STATE_FLAG_BARO = 0x0040  # ... with a new barometer reading
STATE_FLAG_MAG = 0x0080  # ... with a new magnetometer reading
STATE_FLAG_GPS = 0x0100  # ... with a new GPS reading
STATE_FLAG_NO_STATE = 0x0200  # the sample carries no state (all NaN: --estimator ekf, the
#                               autopilot estimates it from the sensors; truth stays on the observer keys)
_PARTS = STATE_FLAG_BARO | STATE_FLAG_MAG | STATE_FLAG_GPS
_NAN12 = (math.nan,) * 12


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
    sensors: SensorFrame | None
    has_state: bool


class StateSample(_StateFields):
    """One simulator sample, in the paper's frames (NWU world, Euler ZYX, SI units).

    Fields: ``seq`` (sample number, 0 at simulator start, +1 per control period), ``t`` (its
    sim time [s]), ``x`` (the state, paper eq. 15: any 12 floats in its order become a
    :class:`State`), ``w`` (rotor speeds w1..w4 [rad/s] acting during the last period),
    ``landed`` (ground contact), ``battery`` ((voltage [V], current [A], consumed [mAh],
    remaining [0..1]); NaN = no battery model), ``pos_valid`` (False: the horizontal position
    and velocity are not measured, STATE_FLAG_POS_INVALID), ``paced`` (the simulator paces to
    the wall clock, so the next sample is not imminent: the autopilot does not spin for it),
    ``gated`` (a client gates the sim clock: sim time stands in for the wall clock),
    ``held`` (the clock is held here: acknowledge, step nothing; docs/testing.md "Determinism"),
    ``sensors`` (a :class:`~sil_contract.sensing.SensorFrame`: what the sensors measured during
    the period, ``--estimator ekf``; None with ``--estimator truth``) and ``has_state``
    (False: ``x`` is all NaN, the autopilot flies on its estimate of the sensors; docs/sensors.md).
    """

    __slots__ = ()
    MAGIC = 0x53  # 'S'
    VERSION = 3  # 2: battery fields appended; 3: the sensor block and STATE_FLAG_NO_STATE

    def __new__(cls, seq: int, t: float, x, w, landed: bool = False, battery: tuple = NO_BATTERY,
                pos_valid: bool = True, paced: bool = False, gated: bool = False,
                held: bool = False, sensors: SensorFrame | None = None,
                has_state: bool = True) -> "StateSample":
        return _new(cls, (seq, t, x if type(x) is State else State.of(tuple(x)), tuple(w), landed,
                          tuple(battery), pos_valid, paced, gated, held, sensors, has_state))

    def encode(self) -> bytes:
        return encode_state(*self)

    @staticmethod
    def decode(data: bytes) -> "StateSample":
        n = len(data)
        if n < _STATE.size or data[0] != _S_MAGIC or data[1] != _S_VERSION:
            refuse(data, 0, _S_MAGIC, _S_VERSION, "state sample")  # magic, then version,
            raise CodecError(f"state sample: {n} bytes, expected {_STATE.size} or more")  # then size
        v = _STATE.unpack_from(data)
        flags = v[2]
        sensors = None
        if flags & STATE_FLAG_SENSORS:
            sensors = _decode_sensors(data, flags)
        elif n != _STATE.size or flags & _PARTS:
            raise CodecError(f"state sample: {n} bytes, expected {_STATE.size}")
        return _new(StateSample, (v[3], v[4], _new(State, v[5:17]), v[17:21], bool(flags & STATE_FLAG_LANDED),
                                  v[21:25], not flags & STATE_FLAG_POS_INVALID, bool(flags & STATE_FLAG_PACED),
                                  bool(flags & STATE_FLAG_GATED), bool(flags & STATE_FLAG_HELD), sensors,
                                  not flags & STATE_FLAG_NO_STATE))


def _sensor_size(flags: int) -> int:
    return (_STATE.size + _IMU.size + (_BARO.size if flags & STATE_FLAG_BARO else 0)
            + (_MAG.size if flags & STATE_FLAG_MAG else 0) + (_GPS.size if flags & STATE_FLAG_GPS else 0))


def _decode_sensors(data: bytes, flags: int) -> SensorFrame:
    size = _sensor_size(flags)
    if len(data) != size:
        raise CodecError(f"state sample: {len(data)} bytes, expected {size} for its sensor flags")
    off = _STATE.size
    i = _IMU.unpack_from(data, off)
    off += _IMU.size
    imu = _new(ImuSample, (i[0], i[1:4], i[4:7], i[7:10], i[10:13], i[13], i[14:17]))
    baro = mag = gps = None
    if flags & STATE_FLAG_BARO:
        baro = _new(BaroSample, _BARO.unpack_from(data, off))
        off += _BARO.size
    if flags & STATE_FLAG_MAG:
        mag = _new(MagSample, (_MAG.unpack_from(data, off),))
        off += _MAG.size
    if flags & STATE_FLAG_GPS:
        g = _GPS.unpack_from(data, off)
        gps = _new(GpsSample, (g[0], g[1], g[2], g[3], g[4], g[5:8], g[8], g[9], g[10]))
    return _new(SensorFrame, (imu, baro, mag, gps))


def encode_state(seq: int, t: float, x, w, landed: bool = False, battery: tuple = NO_BATTERY,
                 pos_valid: bool = True, paced: bool = False, gated: bool = False,
                 held: bool = False, sensors: SensorFrame | None = None, has_state: bool = True) -> bytes:
    """``StateSample(...).encode()`` without building the sample (the simulator's hot path).
    Without a state (``has_state`` False) ``x`` is ignored and sent as NaN."""
    flags = ((STATE_FLAG_LANDED if landed else 0) | (0 if pos_valid else STATE_FLAG_POS_INVALID)
             | (STATE_FLAG_PACED if paced else 0) | (STATE_FLAG_GATED if gated else 0)
             | (STATE_FLAG_HELD if held else 0) | (0 if has_state else STATE_FLAG_NO_STATE))
    if not has_state:
        x = _NAN12
    if sensors is None:
        return _STATE.pack(_S_MAGIC, _S_VERSION, flags, seq, t, *x, *w, *battery)
    imu, baro, mag, gps = sensors
    flags |= (STATE_FLAG_SENSORS | (STATE_FLAG_BARO if baro is not None else 0)
              | (STATE_FLAG_MAG if mag is not None else 0) | (STATE_FLAG_GPS if gps is not None else 0))
    parts = [_STATE.pack(_S_MAGIC, _S_VERSION, flags, seq, t, *x, *w, *battery),
             _IMU.pack(imu[0], *imu[1], *imu[2], *imu[3], *imu[4], imu[5], *imu[6])]
    if baro is not None:
        parts.append(_BARO.pack(*baro))
    if mag is not None:
        parts.append(_MAG.pack(*mag[0]))
    if gps is not None:
        parts.append(_GPS.pack(gps[0], gps[1], gps[2], gps[3], gps[4], *gps[5], gps[6], gps[7], gps[8]))
    return b"".join(parts)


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
# magic, version, flags, seq; 4 x (motor mode, motor value); (mode, value) for gps, gyro, mag,
# baro; garbage sigma scale; battery mode; (mode, value) for accel
_FAULTS = struct.Struct("<BBHQ" + "Bd" * 4 + "Bd" * 4 + "d" + "B" + "Bd")

# fault modes: the MAVLink FAILURE_TYPE numbers
FAULT_OK, FAULT_OFF, FAULT_STUCK, FAULT_GARBAGE, FAULT_WRONG = 0, 1, 2, 3, 4
FAULT_SLOW, FAULT_DELAYED, FAULT_INTERMITTENT = 5, 6, 7
SENSOR_FAULT_MODES = (FAULT_OK, FAULT_OFF, FAULT_STUCK, FAULT_GARBAGE, FAULT_WRONG, FAULT_SLOW,
                      FAULT_DELAYED, FAULT_INTERMITTENT)
_HEALTHY = (FAULT_OK, 0.0)


class FaultCommand(NamedTuple):
    """Every plant/sensor fault the autopilot has injected (MAV_CMD_INJECT_FAILURE), as one
    table: state, not events, sent on every change and once a second, so a restarted
    simulator or a lost message converges.

    - ``motors``: per rotor (paper numbering 1..4) ``(mode, value)``: OK; OFF (no thrust);
      STUCK (the rotor keeps its speed); WRONG (thrust and torque times ``value``, 0..1).
    - ``gps``, ``gyro``, ``mag``, ``baro``, ``accel``: per sensor ``(mode, value)``, any
      FAILURE_TYPE: OFF (no samples; the GPS reports no fix), STUCK (frozen), GARBAGE (noise
      of ``value`` sigma, the sensor's unit), WRONG (an offset of ``value``: m north for the
      GPS, rad/s, m/s^2, gauss per axis, m of altitude), SLOW (rate divided by ``value``),
      DELAYED (``value`` s more latency), INTERMITTENT (each sample dropped with probability
      ``value``); what each does to each sensor: docs/sensors.md "Failure injection".
      With ``--estimator truth`` the GPS, gyro, mag and baro modes act on the state sample
      instead (:class:`simulator.faults.SensorFaults`).
    - ``battery``: OFF = empty (remaining 0).
    """

    seq: int  # +1 per change; the simulator applies the newest
    motors: tuple = ((FAULT_OK, 1.0),) * 4
    gps: tuple = _HEALTHY
    gyro: tuple = _HEALTHY
    mag: tuple = _HEALTHY
    baro: tuple = _HEALTHY
    garbage: float = 1.0  # scale of the truth path's GARBAGE noise (rad/s, rad, m per unit)
    battery: int = FAULT_OK
    accel: tuple = _HEALTHY

    MAGIC = 0x46  # 'F'
    VERSION = 2  # 1: motors, GPS, gyro, mag, baro, battery; 2: (mode, value) per sensor, accel

    def same_table(self, other: "FaultCommand") -> bool:
        """The same faults (whatever the seq)."""
        return self[1:] == other[1:]

    @property
    def healthy(self) -> bool:
        return (all(m == FAULT_OK for m, _ in self.motors) and self.battery == FAULT_OK
                and all(s[0] == FAULT_OK for s in (self.gps, self.gyro, self.mag, self.baro, self.accel)))

    def encode(self) -> bytes:
        flat = [v for m in self.motors for v in m]
        return _FAULTS.pack(FaultCommand.MAGIC, FaultCommand.VERSION, 0, self.seq, *flat, *self.gps,
                            *self.gyro, *self.mag, *self.baro, self.garbage, self.battery, *self.accel)

    @staticmethod
    def decode(data: bytes) -> "FaultCommand":
        refuse(data, _FAULTS.size, FaultCommand.MAGIC, FaultCommand.VERSION, "fault command")
        v = _FAULTS.unpack(data)
        motors = tuple((v[4 + 2 * i], v[5 + 2 * i]) for i in range(4))
        gps, gyro, mag, baro = ((v[12 + 2 * i], v[13 + 2 * i]) for i in range(4))
        accel = (v[22], v[23])
        vals = [x for _, x in motors] + [gps[1], gyro[1], mag[1], baro[1], accel[1], v[20]]
        if not all(math.isfinite(x) for x in vals):
            raise CodecError("fault command: non-finite value")
        if any(m not in SENSOR_FAULT_MODES for m, _ in (gps, gyro, mag, baro, accel)):
            raise CodecError("fault command: unknown sensor failure type")
        return FaultCommand(v[3], motors, gps, gyro, mag, baro, v[20], v[21], accel)
