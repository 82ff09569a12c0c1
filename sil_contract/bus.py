"""The Zenoh bus contract between simulator and autopilot: keys, wire codecs, sessions.

Keys (``<id>`` is the vehicle id, 1-based, equal to its MAVLink sysid):

- ``sil/<id>/state``      simulator -> autopilot, one :class:`StateSample` per control period
- ``sil/<id>/actuators``  autopilot -> simulator, one :class:`ActuatorCommand` per sample
- ``sil/<id>/faults``     autopilot -> simulator, :class:`FaultCommand`: the plant and sensor
  faults injected (MAV_CMD_INJECT_FAILURE), as a whole table (state, not events), sent on
  every change and once a second, so a restarted simulator or a lost message converges
- ``sil/<id>/alive/simulator``, ``sil/<id>/alive/autopilot``  liveliness tokens

Observer keys (views, loggers; never on the lockstep path, published with congestion
control DROP and decimated at the source, so no observer can slow the lockstep):

- ``sil/<id>/truth``    simulator -> observers, a :class:`TruthSample` (the true state)
- ``sil/<id>/status``   autopilot -> observers, a :class:`PilotStatus` (what it flies)
- ``sil/<id>/mission``  autopilot -> observers, a :class:`MissionPath` (on change, and
  every few sim seconds for observers that join late)

Every message is a fixed little-endian ``struct`` layout that starts with a magic byte and a
format version, and carries the sequence number and sim time of the sample it belongs to
(ARCHITECTURE.md "Zenoh settings"). Decoders reject anything else with :class:`CodecError`.
"""

from __future__ import annotations

import json
import math
import os
import struct
import threading
import time
from dataclasses import dataclass
from typing import NamedTuple

from sil_contract.state import State

_new = tuple.__new__
_finite = math.isfinite

WIRE_VERSION = 2  # 2: battery fields appended to the state sample
_MAGIC_STATE = 0x53  # 'S'
_MAGIC_ACT = 0x41  # 'A'

# magic, version, flags, seq, t_sim, 12 state values, 4 rotor speeds,
# battery (voltage, current, consumed, remaining)
_STATE = struct.Struct("<BBHQd12d4d4d")
# magic, version, flags, seq, t_sim, 4 rotor speed commands
_ACT = struct.Struct("<BBHQd4d")

STATE_FLAG_LANDED = 0x0001  # the vehicle rests on the ground (ground contact active)
STATE_FLAG_POS_INVALID = 0x0002  # the horizontal position/velocity are not measured (GPS off):
#                                  the sample holds their last values (an injected fault)
STATE_FLAG_PACED = 0x0004  # the simulator paces to the wall clock (--speed > 0): do not spin
STATE_FLAG_GATED = 0x0008  # a client gates the sim clock (sil up --gated): the autopilot times
#                            what it would time on the wall clock on sim time instead
STATE_FLAG_HELD = 0x0010  # the clock is held at this sample's time: answer it (ACT_FLAG_HELD)
#                           once the previous step's work is done, step nothing
ACT_FLAG_ARMED = 0x0001  # the autopilot is armed (informational; speeds are authoritative)
ACT_FLAG_HELD = 0x0002  # the answer to a held sample: every earlier step's output is sent


NO_BATTERY = (math.nan,) * 4


class CodecError(ValueError):
    """A payload that is not a message of this contract (wrong size, magic or version)."""


def key_state(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/state"


def key_actuators(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/actuators"


def key_alive(vehicle_id: int, role: str) -> str:
    return f"sil/{vehicle_id}/alive/{role}"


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

    An immutable tuple (cheap to build and read on the lockstep path); compares by value.
    """

    __slots__ = ()

    def __new__(cls, seq: int, t: float, x, w, landed: bool = False, battery: tuple = NO_BATTERY,
                pos_valid: bool = True, paced: bool = False, gated: bool = False,
                held: bool = False) -> "StateSample":
        return _new(cls, (seq, t, x if type(x) is State else State.of(tuple(x)), tuple(w), landed,
                          tuple(battery), pos_valid, paced, gated, held))

    def encode(self) -> bytes:
        return encode_state(*self)

    @staticmethod
    def decode(data: bytes) -> "StateSample":
        if len(data) != _STATE.size:
            raise CodecError(f"state sample: {len(data)} bytes, expected {_STATE.size}")
        v = _STATE.unpack(data)
        if v[0] != _MAGIC_STATE or v[1] != WIRE_VERSION:
            _check_header(v, _MAGIC_STATE, "state sample")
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
    return _STATE.pack(_MAGIC_STATE, WIRE_VERSION, flags, seq, t, *x, *w, *battery)


class _ActFields(NamedTuple):
    seq: int
    t: float
    w: tuple
    armed: bool
    held: bool


class ActuatorCommand(_ActFields):
    """The autopilot's answer to one :class:`StateSample`: the same ``seq`` and ``t``, the
    commanded rotor speeds ``w`` [rad/s] held for one control period, and ``armed``
    (informational; the speeds are authoritative); ``held``: the acknowledgement of a held
    sample (no control step; ``w`` is the last command). An immutable tuple, like the sample."""

    __slots__ = ()

    def __new__(cls, seq: int, t: float, w, armed: bool = False, held: bool = False) -> "ActuatorCommand":
        return _new(cls, (seq, t, tuple(w), armed, held))

    def encode(self) -> bytes:
        seq, t, w, armed, held = self
        return _ACT.pack(_MAGIC_ACT, WIRE_VERSION, (ACT_FLAG_ARMED if armed else 0) | (ACT_FLAG_HELD if held else 0),
                         seq, t, *w)

    @staticmethod
    def decode(data: bytes) -> "ActuatorCommand":
        if len(data) != _ACT.size:
            raise CodecError(f"actuator command: {len(data)} bytes, expected {_ACT.size}")
        v = _ACT.unpack(data)
        if v[0] != _MAGIC_ACT or v[1] != WIRE_VERSION:
            _check_header(v, _MAGIC_ACT, "actuator command")
        w = v[5:9]
        w1, w2, w3, w4 = w
        if not (_finite(w1) and _finite(w2) and _finite(w3) and _finite(w4)):
            raise CodecError("actuator command: non-finite rotor speed")
        return _new(ActuatorCommand, (v[3], v[4], w, bool(v[2] & ACT_FLAG_ARMED), bool(v[2] & ACT_FLAG_HELD)))


def _check_header(v: tuple, magic: int, what: str, version: int = WIRE_VERSION) -> None:
    if v[0] != magic:
        raise CodecError(f"{what}: bad magic 0x{v[0]:02x}")
    if v[1] != version:
        raise CodecError(f"{what}: wire version {v[1]}, this build speaks {version}")


# ---- the gated clock (sil up --gated): a client advances the sim clock chunk by chunk -----
# grant: "run until sim time t" (client -> simulator); held: "held at t, every output of the
# steps before t sent" (simulator -> client), with the sim time of the last truth sample sent
# (so the client knows when its truth reader has everything). Same header as the lockstep.
_MAGIC_CLOCK = 0x43  # 'C'
_CLOCK = struct.Struct("<BBHQdd")  # magic, version, flags, seq, t, t_truth (held) / 0 (grant)


def key_clock_grant(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/clock/grant"


def key_clock_held(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/clock/held"


def encode_clock(seq: int, t: float, t_truth: float = 0.0) -> bytes:
    return _CLOCK.pack(_MAGIC_CLOCK, WIRE_VERSION, 0, seq, t, t_truth)


def decode_clock(data: bytes) -> tuple:
    """``(seq, t, t_truth)`` of a grant or held message."""
    if len(data) != _CLOCK.size:
        raise CodecError(f"clock message: {len(data)} bytes, expected {_CLOCK.size}")
    v = _CLOCK.unpack(data)
    _check_header(v, _MAGIC_CLOCK, "clock message")
    if not (_finite(v[4]) and _finite(v[5])):
        raise CodecError("clock message: non-finite time")
    return v[3], v[4], v[5]


def key_faults(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/faults"


FAULTS_VERSION = 1  # the fault table's own format version (1: motors, GPS, gyro, mag, baro, battery)
_MAGIC_FAULTS = 0x46  # 'F'
# magic, version, flags, seq; 4 x (motor mode, motor value); gps mode, gps value;
# gyro, mag, baro modes; garbage sigma scale; battery mode
_FAULTS = struct.Struct("<BBHQ" + "Bd" * 4 + "Bd" + "BBB" + "d" + "B")

# fault modes (MAVLink FAILURE_TYPE numbers where they exist)
FAULT_OK, FAULT_OFF, FAULT_STUCK, FAULT_GARBAGE, FAULT_WRONG = 0, 1, 2, 3, 4


@dataclass(frozen=True, slots=True)
class FaultCommand:
    """Every plant/sensor fault the autopilot has injected, as one table.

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

    def same_table(self, other: "FaultCommand") -> bool:
        """The same faults (whatever the seq)."""
        return (self.motors, self.gps, self.gyro, self.mag, self.baro, self.garbage, self.battery) == \
            (other.motors, other.gps, other.gyro, other.mag, other.baro, other.garbage, other.battery)

    @property
    def healthy(self) -> bool:
        return (all(m == FAULT_OK for m, _ in self.motors) and self.gps[0] == FAULT_OK
                and self.gyro == self.mag == self.baro == self.battery == FAULT_OK)

    def encode(self) -> bytes:
        flat = [v for m in self.motors for v in m]
        return _FAULTS.pack(_MAGIC_FAULTS, FAULTS_VERSION, 0, self.seq, *flat, *self.gps,
                            self.gyro, self.mag, self.baro, self.garbage, self.battery)

    @staticmethod
    def decode(data: bytes) -> "FaultCommand":
        if len(data) != _FAULTS.size:
            raise CodecError(f"fault command: {len(data)} bytes, expected {_FAULTS.size}")
        v = _FAULTS.unpack(data)
        _check_header(v, _MAGIC_FAULTS, "fault command", FAULTS_VERSION)
        motors = tuple((v[4 + 2 * i], v[5 + 2 * i]) for i in range(4))
        vals = [x for _, x in motors] + [v[13], v[17]]
        if not all(math.isfinite(x) for x in vals):
            raise CodecError("fault command: non-finite value")
        return FaultCommand(v[3], motors, (v[12], v[13]), v[14], v[15], v[16], v[17], v[18])


# --- sessions -----------------------------------------------------------------------------

def session_config(listen: list[str] | None = None, connect: list[str] | None = None,
                   lease_ms: int = 1000, mode: str = "peer", base_file: str | None = None,
                   explicit: frozenset[str] = frozenset({"listen", "connect", "mode"}),
                   lowlatency: bool = True):
    """A Zenoh config as ARCHITECTURE.md measured it: explicit endpoints, no multicast.

    ``listen`` / ``connect`` are Zenoh endpoints such as ``tcp/127.0.0.1:7447``. A session
    with no listen endpoint listens nowhere (Zenoh's default would be every interface).
    ``mode`` is "peer" for the default direct simulator <-> autopilot link, "client" for a
    process that reaches the other only through a router (a peer that listens nowhere gets
    no traffic routed to it by a Zenoh 1.10 router: measured), "router" for `sil router`.
    ``lease_ms`` bounds how long a frozen peer's liveliness token survives.

    ``lowlatency``: Zenoh's low-latency unicast transport (the caller's thread writes the
    message to the socket: no hand-over to a TX thread, no batching), which requires QoS
    off; measured it halves the lockstep round trip on one CPU (docs/performance.md).
    Both ends must have it, or the link silently falls back to the normal transport (the
    extension is negotiated per link, an AND of both sides); a router on the path needs it
    too (``sil router`` and docker/zenoh-router.json5 set it). A ``--zenoh-config`` file
    that sets either ``transport/unicast/lowlatency`` or ``transport/unicast/qos`` decides
    both itself.

    ``base_file`` is a Zenoh JSON5 config to start from (``--zenoh-config``): TLS
    certificates, user/password authentication and any other setting pass through.
    Precedence: a value given on the command line wins over the file, a value in the file
    wins over these defaults. ``explicit`` names which of ``listen``, ``connect`` and
    ``mode`` came from the command line; the others, and every other setting made here
    (scouting, connect retry and timeout, lease), are defaults a file may set otherwise.
    """
    import zenoh

    cfg = zenoh.Config.from_file(base_file) if base_file else zenoh.Config()
    in_file = config_file_keys(base_file) if base_file else set()

    def put(key: str, value: str, flag: str | None = None) -> None:
        given = any(k == key or k.startswith(key + "/") for k in in_file)  # the file sets it, or part of it
        if (flag is not None and flag in explicit) or not given:
            cfg.insert_json5(key, value)

    put("mode", json.dumps(mode), "mode")
    put("scouting/multicast/enabled", "false")
    put("listen/endpoints", json.dumps(list(listen or [])), "listen")
    put("connect/endpoints", json.dumps(list(connect or [])), "connect")
    # Start order must not matter: open() gives up waiting after 1 s (timeout_ms 0 would
    # mean "try once", measured) and Zenoh keeps retrying a connect endpoint that is not up
    # yet, every 250 ms at first and at least once a second, so a restarted peer is found.
    put("connect/timeout_ms", "1000")
    put("connect/exit_on_failure", "false")
    put("connect/retry", '{"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}')
    put("transport/link/tx/lease", str(int(lease_ms)))
    if lowlatency and not any(k.startswith(("transport/unicast/lowlatency", "transport/unicast/qos"))
                              for k in in_file):
        cfg.insert_json5("transport/unicast/lowlatency", "true")
        cfg.insert_json5("transport/unicast/qos/enabled", "false")
    return cfg


def config_file_keys(path: str) -> set[str]:
    """Every key path a Zenoh JSON5 config file sets ("listen/endpoints", "mode", ...)."""
    import json5

    with open(path, encoding="utf-8") as f:
        data = json5.load(f)
    out: set[str] = set()

    def walk(node, prefix: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                key = f"{prefix}/{k}" if prefix else str(k)
                out.add(key)
                walk(v, key)
    walk(data, "")
    return out


def lockstep_publisher(session, key: str):
    """Publisher settings measured to matter for lockstep latency (ARCHITECTURE.md)."""
    import zenoh

    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK,
        express=True,
        priority=zenoh.Priority.REAL_TIME,
    )


class LockstepReceiver:
    """FIFO subscriber with a wall-clock timeout and an optional spin phase.

    Zenoh's ``recv()`` has no timeout and a callback subscriber costs more per round trip
    (measured), so the loop's own thread blocks in ``recv()`` and a watchdog thread injects
    an empty session-local sample when a wait has lasted longer than its timeout;
    :meth:`recv` then returns ``None``. The watchdog sleeps until the current wait's
    deadline, or for the shortest timeout any wait has used while nothing waits (a wait
    armed meanwhile ends after that wake-up), so it costs a few wake-ups per second, not
    one per exchange, and fires on time.

    Waking a blocked Python thread costs ~40 us per hop on these machines, so for ``spin``
    seconds the receiver first polls ``try_recv()``, yielding the CPU between polls so that
    the peer (or Zenoh's own threads) can run. It spins only while waits are short: after a
    wait longer than the spin window it blocks at once, and the owner turns the spin off
    (:attr:`spin` = 0) where it cannot pay: a simulator that paces to the wall clock, and an
    autopilot whose simulator says it does (``StateSample.paced``).
    """

    def __init__(self, session, key: str, tick: float = 0.5, capacity: int = 256,
                 spin: float = 0.0):
        import zenoh

        self.spin = spin  # seconds to poll before blocking
        self._spin_ok = True  # the last wait was short enough to be worth spinning for

        self._sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))
        self._wake = session.declare_publisher(key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._deadline = math.inf  # wall-clock time.monotonic() after which to wake recv
        self._woken = False  # the watchdog fired for the current wait
        self._stale = 0  # watchdog samples still to come for waits that real data ended
        self._lock = threading.Lock()
        self._idle = tick  # the watchdog's sleep while nothing waits: min(tick, every timeout used)
        self._nudge = threading.Event()  # wakes the watchdog early: closing, or a shorter timeout
        self._closing = False
        self._thread = threading.Thread(target=self._watch, name=f"wake:{key}", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while True:
            with self._lock:
                now, deadline = time.monotonic(), self._deadline
                fire = now >= deadline and not self._woken
                self._woken = self._woken or fire
                waiting = deadline != math.inf and not self._woken
            if fire:
                self._wake.put(b"")
            wait = deadline - now if waiting else self._idle
            if self._nudge.wait(max(wait, 0.001)):
                if self._closing:
                    return
                self._nudge.clear()

    def recv(self, timeout: float) -> bytes | None:
        """Next payload, or ``None`` after ``timeout`` wall seconds without one (or wake())."""
        try_recv = self._sub.try_recv
        while True:
            sample = try_recv()
            if sample is None:
                t0 = time.perf_counter()
                if self.spin > 0.0 and self._spin_ok:
                    end = t0 + self.spin
                    yield_cpu = os.sched_yield
                    while sample is None and time.perf_counter() < end:
                        yield_cpu()
                        sample = try_recv()
                if sample is None:
                    if timeout < self._idle:  # once per new shortest timeout
                        self._idle = timeout
                        self._nudge.set()
                    with self._lock:
                        self._woken = False
                        self._deadline = time.monotonic() + timeout
                    sample = self._sub.recv()
                    data = sample.payload.to_bytes()
                    with self._lock:
                        self._deadline = math.inf
                        if self._woken and data:
                            self._stale += 1  # the watchdog fired too, its sample is on its way
                    self._spin_ok = time.perf_counter() - t0 <= self.spin
                    if data:
                        return data
                    if self._stale:
                        self._stale -= 1
                        continue
                    return None
                self._spin_ok = time.perf_counter() - t0 <= self.spin
            data = sample.payload.to_bytes()
            if data:
                return data
            if self._stale:  # a wake-up that lost the race against real data: not a timeout
                self._stale -= 1
                continue
            return None

    def poll(self) -> bytes | None:
        """A payload if one is waiting, else ``None`` at once (wake-ups are skipped)."""
        while True:
            sample = self._sub.try_recv()
            if sample is None:
                return None
            data = sample.payload.to_bytes()
            if data:
                return data

    def wake(self) -> None:
        """Make a blocked :meth:`recv` return ``None`` now (thread-safe)."""
        self._wake.put(b"")

    def close(self) -> None:
        self._closing = True
        self._nudge.set()
        self._thread.join(timeout=1.0)
        self._sub.undeclare()
        self._wake.undeclare()


def wait_matching(publisher, timeout: float) -> bool:
    """Wait (wall clock) until ``publisher`` has a matching subscriber; True if it has."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if publisher.matching_status.matching:
            return True
        time.sleep(0.005)
    return publisher.matching_status.matching


# --- observer messages ----------------------------------------------------------------------
# What views and loggers read (`sil view`). Each has its own magic byte, so a payload on the
# wrong key is refused, and its own format version, so the observer layouts can change
# without touching the lockstep's WIRE_VERSION. Paper frames like every bus message (NWU
# world, Euler ZYX); NaN = not available.

OBSERVER_VERSION = 1
_MAGIC_TRUTH = 0x54  # 'T'
_MAGIC_STATUS = 0x50  # 'P' (pilot)
_MAGIC_MISSION = 0x4D  # 'M'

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


def key_truth(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/truth"


def key_status(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/status"


def key_mission(vehicle_id: int) -> str:
    return f"sil/{vehicle_id}/mission"


def _check_observer(data: bytes, size: int, magic: int, what: str) -> None:
    if len(data) < 2 or (size and len(data) != size):
        raise CodecError(f"{what}: {len(data)} bytes, expected {size or 'more'}")
    if data[0] != magic:
        raise CodecError(f"{what}: bad magic 0x{data[0]:02x}")
    if data[1] != OBSERVER_VERSION:
        raise CodecError(f"{what}: observer version {data[1]}, this build speaks {OBSERVER_VERSION}")


@dataclass(frozen=True, slots=True)
class TruthSample:
    """The simulator's true state at one control period (not the measured, noisy one the
    autopilot gets): what really flew. Same fields as :class:`StateSample`."""

    seq: int  # the state sample's seq at this sim time
    t: float  # sim time [s]
    x: State  # the true state, paper eq. 15
    w: tuple  # rotor speeds acting w1..w4 [rad/s]
    landed: bool = False
    battery: tuple = NO_BATTERY  # (voltage [V], current [A], consumed [mAh], remaining [0..1])

    def __post_init__(self) -> None:
        if type(self.x) is not State:
            object.__setattr__(self, "x", State.of(tuple(self.x)))

    def encode(self) -> bytes:
        return _TRUTH.pack(_MAGIC_TRUTH, OBSERVER_VERSION, TRUTH_FLAG_LANDED if self.landed else 0,
                           self.seq, self.t, *self.x, *self.w, *self.battery)

    @staticmethod
    def decode(data: bytes) -> "TruthSample":
        _check_observer(data, _TRUTH.size, _MAGIC_TRUTH, "truth sample")
        v = _TRUTH.unpack(data)
        return TruthSample(seq=v[3], t=v[4], x=State.of(v[5:17]), w=v[17:21],
                           landed=bool(v[2] & TRUTH_FLAG_LANDED), battery=v[21:25])


@dataclass(frozen=True, slots=True)
class PilotStatus:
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

    def has(self, flag: int) -> bool:
        return bool(self.flags & flag)

    def encode(self) -> bytes:
        return _STATUS.pack(_MAGIC_STATUS, OBSERVER_VERSION, self.flags, self.seq, self.t,
                            self.custom_mode, self.mission_current, self.mission_count,
                            *self.target, *self.ref_pos, *self.ref_vel, *self.att_ref,
                            *self.estimate, *self.u, *self.w_cmd, *self.battery)

    @staticmethod
    def decode(data: bytes) -> "PilotStatus":
        _check_observer(data, _STATUS.size, _MAGIC_STATUS, "pilot status")
        v = _STATUS.unpack(data)
        return PilotStatus(seq=v[3], t=v[4], flags=v[2], custom_mode=v[5], mission_current=v[6],
                           mission_count=v[7], target=v[8:11], ref_pos=v[11:14], ref_vel=v[14:17],
                           att_ref=v[17:20], estimate=v[20:32], u=v[32:36], w_cmd=v[36:40],
                           battery=v[40:44])


@dataclass(frozen=True, slots=True)
class MissionPath:
    """The mission the autopilot holds, in the local frame: one (command, x, y, z) per item,
    NWU [m], z resolved against home; NaN where an item has no position (DO_* items, a
    takeoff at the current x/y)."""

    items: tuple = ()  # ((command, x, y, z), ...); the active item is in PilotStatus

    def encode(self) -> bytes:
        if len(self.items) > MISSION_MAX_ITEMS:
            raise CodecError(f"mission path: {len(self.items)} items, at most {MISSION_MAX_ITEMS}")
        head = _MISSION_HEAD.pack(_MAGIC_MISSION, OBSERVER_VERSION, 0, len(self.items))
        return head + b"".join(_MISSION_ITEM.pack(int(c), x, y, z) for c, x, y, z in self.items)

    @staticmethod
    def decode(data: bytes) -> "MissionPath":
        _check_observer(data, 0, _MAGIC_MISSION, "mission path")
        if len(data) < _MISSION_HEAD.size:
            raise CodecError(f"mission path: {len(data)} bytes, expected at least {_MISSION_HEAD.size}")
        n = _MISSION_HEAD.unpack_from(data)[3]
        size = _MISSION_HEAD.size + n * _MISSION_ITEM.size
        if n > MISSION_MAX_ITEMS or len(data) != size:
            raise CodecError(f"mission path: {len(data)} bytes for {n} items, expected {size}")
        items = tuple(_MISSION_ITEM.unpack_from(data, _MISSION_HEAD.size + k * _MISSION_ITEM.size)
                      for k in range(n))
        return MissionPath(items=items)


def observer_publisher(session, key: str):
    """A publisher for an observer key: congestion control DROP (a slow or frozen observer
    loses samples, the publisher never waits), not express (Zenoh may batch), ordinary
    DATA priority, below the lockstep's REAL_TIME."""
    import zenoh

    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.DROP,
        express=False,
        priority=zenoh.Priority.DATA,
    )
