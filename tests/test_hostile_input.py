"""Hostile and malformed MAVLink input, fuzzed with hypothesis on a fixed, derandomized budget.

(a) the link's receive path (:meth:`sil_contract.mavudp.MavUdpLink.receive`, real UDP on loopback):
    random bytes, truncated frames, bad CRCs, wrong lengths, unknown ids, MAVLink 1 and 2
    mixed, several frames per datagram;
(b) every handler behind :meth:`autopilot.mavlink.vehicle.Vehicle.handle`: valid frames built from
    pymavlink's own message classes and field types, NaN/inf/huge/negative values in every
    field, targeted at us (sysid 1, compid 1 or 0) -- or at somebody else (never acted on).

Properties: no exception escapes, the commander stays consistent (mode a Mode, armed a bool,
setpoint and guidance finite or None), parameters and mission are all-or-nothing (what is
live is what is on disk and what the commander/controller fly).
"""

from __future__ import annotations

import math
import os
import socket
import struct
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from autopilot.mavlink import mission as mission_mod  # noqa: E402
from autopilot.control import registry  # noqa: E402
from autopilot.guidance.commander import Commander  # noqa: E402
from autopilot.mavlink.telemetry import FlightView  # noqa: E402
from autopilot.params import store as params_mod  # noqa: E402
from autopilot.params import table  # noqa: E402
from autopilot.guidance.modes import Mode  # noqa: E402
from autopilot.process import build_vehicle  # noqa: E402
from sil_contract import airframe as airframe_mod  # noqa: E402
from sil_contract.mavudp import MavUdpLink, mavlink  # noqa: E402
from sil_tools.procs import free_port  # noqa: E402
from sil_tools.testing import Gcs  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)
GROUND = (0.0,) * 12
HOVER = (0.0, 0.0, 0.0, 0.0, 2.5) + (0.0,) * 7  # x, vx, y, vy, z=2.5 m up, ... (NWU)
FUZZ = settings(max_examples=100, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# the ids the vehicle dispatches on (Vehicle.handle) plus a few it must ignore
HANDLED = sorted(mid for mid, cls in mavlink.mavlink_map.items()
                 if cls.msgname.startswith(("PARAM_", "MISSION_"))
                 or cls.msgname in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED",
                                    "SET_POSITION_TARGET_GLOBAL_INT", "FILE_TRANSFER_PROTOCOL"))
IGNORED = [mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
           mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL, mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
           mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, mavlink.MAVLINK_MSG_ID_STATUSTEXT]
# commands the vehicle implements (biased towards them) and neighbours
COMMANDS = [16, 20, 21, 22, 176, 178, 192, 300, 400, 410, 511, 512, 520, 0, 65535]
NASTY = [math.nan, math.inf, -math.inf, 1e38, -1e38, 3.4e38, -1.0, 0.0, 1.0, 2.0**31, 21196.0, 65535.0, 1e-45]
INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-2**15, 2**15 - 1),
              "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
              "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
PARAM_NAMES = [p.name.encode() for p in table.PARAMS] + [b"", b"\xff\xfe\x00", b"X" * 16, b"MIS_TAKEOFF_AL"]


def _number(ftype: str, name: str):
    if ftype in ("float", "double"):
        return st.one_of(st.sampled_from(NASTY), st.floats(width=32 if ftype == "float" else 64))
    lo, hi = INT_RANGES[ftype]
    edges = [v for v in (lo, hi, 0, 1, -1, 2**31 - 1, 21196) if lo <= v <= hi]
    if name == "command":
        return st.one_of(st.sampled_from(COMMANDS), st.integers(lo, hi))
    if name in ("type_mask", "base_mode", "custom_mode", "coordinate_frame", "frame", "seq", "count",
                "param_index", "mission_type", "param_type"):
        return st.one_of(st.sampled_from(edges), st.integers(lo, min(hi, 70000)), st.integers(lo, hi))
    return st.one_of(st.sampled_from(edges), st.integers(lo, hi))


def _field(cls, i: int, targets):
    name, ftype = cls.fieldnames[i], cls.fieldtypes[i]
    n = cls.array_lengths[cls.orders[i]]
    if name == "target_system":
        return targets[0]
    if name == "target_component":
        return targets[1]
    if ftype == "char":
        if name == "param_id":
            return st.one_of(st.sampled_from(PARAM_NAMES), st.binary(max_size=n))
        return st.binary(max_size=n)
    if n:
        return st.lists(_number(ftype, name), min_size=n, max_size=n)
    return _number(ftype, name)


def message(ids, targets):
    """A message of one of ``ids`` with every field drawn from its wire type."""
    return st.sampled_from(ids).flatmap(
        lambda mid: st.tuples(*[_field(mavlink.mavlink_map[mid], i, targets)
                                for i in range(len(mavlink.mavlink_map[mid].fieldnames))]).map(
            lambda vals, mid=mid: mavlink.mavlink_map[mid](*vals)))


OURS = (st.sampled_from([1, 1, 1, 0]), st.sampled_from([1, 1, 0]))
ANY = (st.sampled_from([0, 1, 2, 255]) | st.integers(0, 255), st.sampled_from([0, 1, 2, 255]) | st.integers(0, 255))
TARGETED = [mid for mid in HANDLED if "target_system" in mavlink.mavlink_map[mid].fieldnames]


def _not_for_us(m) -> bool:
    if m.get_type() == "SET_MODE":
        return m.target_system != 1
    return m.target_system not in (0, 1) or m.target_component not in (0, 1)


def _wire(msg, tx) -> object | None:
    """Pack then parse ``msg``: exactly what the vehicle sees from the wire (float32, str)."""
    try:
        data = msg.pack(tx)
    except (struct.error, TypeError, ValueError, OverflowError):
        return None  # not representable on the wire: nobody can send it
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    got = rx.parse_buffer(data) or []
    assert len(got) == 1 and got[0].get_type() == msg.get_type(), got
    return got[0]


class Rig:
    """A vehicle with a real controller, real parameter and mission files, one real UDP link."""

    def __init__(self, d: Path, flying: bool):
        self.dir = d
        self.link = MavUdpLink("api", ("127.0.0.1", PORT), ("127.0.0.1", 0), sysid=1, compid=1)
        self.sent = 0
        send = self.link.send

        def counting_send(msg, to=None):
            self.sent += 1
            send(msg, to)
        self.link.send = counting_send
        af = airframe_mod.load(None)
        self.cmd = Commander()
        self.ctl = registry.make("backstepping", af)
        store = params_mod.ParamStore(d / "params.json", table.defaults(af, 1))
        self.v = build_vehicle(1, [self.link], self.cmd, af, store, controller=self.ctl, home=HOME,
                               mission_file=d / "mission.json")
        self.missions = self.v.missions
        self.t = 0.0
        self.cmd.on_state(0.0, GROUND, True)
        self.X = GROUND
        if flying:  # a vehicle hovering at 2.5 m in LOITER
            self.cmd.arm()
            self.cmd.takeoff(2.5)
            self.step(HOVER, landed=False)
            self.cmd.set_mode(Mode.LOITER)

    def view(self) -> FlightView:
        return FlightView(self.t, True, self.cmd.state, None, None, None)

    def handle(self, msg, addr) -> None:
        self.v.handle(msg, self.link, addr, time.monotonic(), self.view())

    def step(self, X=None, landed=None):
        self.t += 0.004
        self.X = X = X or self.X
        self.cmd.on_state(self.t, X, self.cmd.landed if landed is None else landed)
        g = self.cmd.update(0.004, wall=time.monotonic())
        self.v.stream(self.view())
        return g

    def close(self):
        self.link.close()


PORT = free_port()  # where the rig's link sends (nobody listens: UDP does not mind)


def _finite_or_none(v) -> bool:
    if v is None:
        return True
    if isinstance(v, tuple):
        return all(_finite_or_none(x) for x in v)
    return isinstance(v, (int, float)) and math.isfinite(v)


def check_consistent(r: Rig, g) -> None:
    cmd = r.cmd
    assert isinstance(cmd.mode, Mode) and type(cmd.armed) is bool and type(cmd.landed) is bool
    sp = cmd.setpoint
    if sp is not None:
        assert all(_finite_or_none(x) for x in (sp.pos, sp.yaw, sp.vel, sp.acc, sp.yaw_rate, sp.t)), sp
    assert _finite_or_none(tuple(g.pos)) and None not in g.pos, g
    assert all(_finite_or_none(x) for x in (g.yaw, g.vel, g.acc, g.speed)), g
    # parameters: every live value valid, the file holds exactly the live set, the commander
    # and the controller fly exactly it (all or nothing)
    store = r.v.params.store
    for p in store.defs:
        val = store.values[p.name]
        assert math.isfinite(val) and (p.readonly or p.lo <= val <= p.hi), (p.name, val)
    assert params_mod.ParamStore(store.path, store.defaults).values == store.values
    tuning = table.build(store.values, r.ctl.airframe)
    assert tuning.commander == cmd.settings and tuning.failsafe == cmd.failsafes.settings
    assert (tuning.gains, tuning.limits, tuning.model) == (r.ctl.gains, r.ctl.limits, r.ctl.airframe)
    # mission: the live one is the saved one, and the one the navigator flies
    saved, warning = mission_mod.load(r.missions.path)
    assert warning is None and saved == r.missions.items
    assert len(cmd.nav.items) == len(r.missions.items)


def _snapshot(r: Rig):
    c = r.cmd
    return (c.mode, c.armed, c.setpoint, c.hold_position, c.tasks[Mode.TAKEOFF].target, c.settings, c.failsafes.settings,
            dict(r.v.params.store.values),
            list(r.missions.items), r.missions.upload, c.nav.current,
            {k: s.period for k, s in r.v.streams.schedules.items()})


@FUZZ
@given(flying=st.booleans(), msgs=st.lists(message(HANDLED + IGNORED, OURS), min_size=1, max_size=12))
def test_every_handler_survives_hostile_values_and_stays_consistent(flying, msgs):
    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    with tempfile.TemporaryDirectory() as d:
        r = Rig(Path(d), flying)
        try:
            for msg in msgs:
                m = _wire(msg, tx)
                if m is None:
                    continue
                r.handle(m, ("127.0.0.1", PORT))  # raises = test fails
                check_consistent(r, r.step())
        finally:
            r.close()


@FUZZ
@given(flying=st.booleans(), msgs=st.lists(message(TARGETED, ANY).filter(_not_for_us), min_size=1, max_size=8))
def test_messages_for_another_system_or_component_are_never_acted_on(flying, msgs):
    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    with tempfile.TemporaryDirectory() as d:
        r = Rig(Path(d), flying)
        try:
            before, sent = _snapshot(r), r.sent
            for msg in msgs:
                m = _wire(msg, tx)
                if m is not None:
                    r.handle(m, ("127.0.0.1", PORT))
            assert _snapshot(r) == before
            assert r.sent == sent  # not even answered
        finally:
            r.close()


# --- (a) the receive path -----------------------------------------------------------------

VALID_IDS = HANDLED + IGNORED


def _frame(draw, v1: bool) -> bytes:
    msg = draw(message(VALID_IDS, OURS))
    tx = mavlink.MAVLink(None, srcSystem=draw(st.integers(0, 255)), srcComponent=draw(st.integers(0, 255)))
    try:
        return msg.pack(tx, force_mavlink1=v1)
    except (struct.error, TypeError, ValueError, OverflowError):
        return b"\xfd\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"


@st.composite
def datagram(draw) -> bytes:
    kind = draw(st.sampled_from(["random", "v1", "v2", "truncated", "bad_crc", "bad_len", "unknown_id",
                                 "concat", "magic_only"]))
    if kind == "random":
        return draw(st.binary(min_size=1, max_size=300))
    if kind == "magic_only":
        return draw(st.sampled_from([b"\xfd", b"\xfe", b"\xfd\xff", b"\xfe\xff\x00", b"\xfd\xff\x01\x00"]))
    if kind == "concat":
        return b"".join(_frame(draw, draw(st.booleans())) for _ in range(draw(st.integers(2, 5))))
    f = bytearray(_frame(draw, kind == "v1" or draw(st.booleans())))
    if kind == "truncated":
        return bytes(f[:draw(st.integers(1, max(1, len(f) - 1)))])
    if kind == "bad_crc":
        i = draw(st.integers(1, len(f) - 1))
        f[i] ^= draw(st.integers(1, 255))
    elif kind == "bad_len":
        f[1] = draw(st.integers(0, 255))
    elif kind == "unknown_id":
        if f[0] == 0xFD:
            f[7:10] = draw(st.integers(0, 2**24 - 1)).to_bytes(3, "little")
        else:
            f[5] = draw(st.integers(0, 255))
    return bytes(f)


def _heartbeat(tx) -> bytes:
    return mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(tx)


@settings(max_examples=120, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(junk=st.lists(datagram(), min_size=1, max_size=10))
def test_receive_path_survives_any_datagram_and_a_valid_one_after_it_gets_through(junk):
    """Whatever a datagram holds, the next one with a valid frame is still received: UDP
    carries whole frames, so a truncated header must not swallow the datagrams after it."""
    link = MavUdpLink("api", ("127.0.0.1", PORT), ("127.0.0.1", 0), sysid=1, compid=1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    try:
        for data in junk:
            s.sendto(data, link.local_address)
            s.sendto(_heartbeat(tx), link.local_address)
        got, end = [], time.monotonic() + 5.0
        while link.rx_count < 2 * len(junk) and time.monotonic() < end:
            got += link.receive()  # raises = test fails
            time.sleep(0.0005)
        got += link.receive()
        assert link.rx_count == 2 * len(junk)
        beats = [m for m, _ in got if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 255]
        assert len(beats) >= len(junk), (len(beats), len(junk), [d[:12] for d in junk])
        assert all(m.get_type() != "BAD_DATA" for m, _ in got)
    finally:
        s.close()
        link.close()


# --- flood, end to end ------------------------------------------------------------------------

FLOOD_SECONDS = 3.0  # wall
FLOOD_RATE = 10000.0  # datagrams per wall second, over the API, GCS and truth ports
HOLD_TOLERANCE = 0.2  # m, every truth sample
OFFBOARD = 6 << 16


class RecordingGcs(Gcs):
    """A Gcs that keeps every truth sample (time_boot_ms, n, e, d), not only the last."""

    def __init__(self, stack):
        super().__init__(stack)
        self.samples: list[tuple] = []

    def pump(self, wait: float = 0.01) -> None:
        while True:
            m = self.truth.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() == "LOCAL_POSITION_NED":
                self.pos, self.truth_ms = m, m.time_boot_ms
                self.samples.append((m.time_boot_ms, m.x, m.y, m.z, time.monotonic()))
        super().pump(wait)


def _gcs_link_address(stack) -> tuple:
    """The autopilot's GCS link: listen where it sends, read its source address."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(("127.0.0.1", stack.gcs_port))
    s.settimeout(5.0)
    try:
        _, addr = s.recvfrom(65535)
    finally:
        s.close()
    return addr


def test_flood_of_garbage_and_hostile_frames_while_hovering_in_offboard(sil_stack_factory):
    import subprocess
    import sys

    from tests import ROOT

    M = mavlink
    stack = sil_stack_factory(link=None, truth=False, speed=float(os.environ.get("SIL_FLOOD_SPEED", "0")),
                              sim_args=["--truth-rate", "250"])
    gcs = RecordingGcs(stack)
    flood = None
    try:
        gcs.wait(lambda: gcs.hb is not None and gcs.pos is not None and gcs.hb.system_status != M.MAV_STATE_CRITICAL,
                 what="stack up")
        gcs_addr = _gcs_link_address(stack)
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: abs(gcs.pos.z + 2.5) < 0.05 and abs(gcs.pos.vz) < 0.05, sim_budget=15.0,
                 what="takeoff, LOITER at 2.5 m (truth)")
        hold = (gcs.pos.x, gcs.pos.y, -2.5)
        gcs.setpoint = (*hold, None)  # the legit client's stream, 20 Hz wall, all along
        t0 = gcs.truth_ms
        gcs.wait(lambda: gcs.truth_ms - t0 > 500, what="setpoints streaming")
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: gcs.hb.custom_mode == OFFBOARD, what="OFFBOARD")
        t0 = gcs.truth_ms
        gcs.wait(lambda: gcs.truth_ms - t0 > 1000, what="settle in OFFBOARD")
        # before: sim seconds per wall second without a flood
        n0, w0, ms0 = len(gcs.samples), time.monotonic(), gcs.truth_ms
        gcs.wait(lambda: time.monotonic() - w0 > 1.0, what="calm second")
        calm_rate = (gcs.truth_ms - ms0) / 1000 / (time.monotonic() - w0)
        start = len(gcs.samples)
        api_addr = next(iter(gcs.link.clients))  # udpin: the sources it heard from
        sim_addr = next(iter(gcs.truth.clients))
        flood = subprocess.Popen(
            [sys.executable, "-m", "tests.flooder", "--seconds", str(FLOOD_SECONDS), "--rate", str(FLOOD_RATE),
             "--seed", "5", *[f"{h}:{p}" for h, p in (api_addr, gcs_addr, sim_addr)]],
            cwd=ROOT, stdout=subprocess.PIPE, text=True)
        end = time.monotonic() + FLOOD_SECONDS + 60.0  # hang guard only
        while flood.poll() is None and time.monotonic() < end:
            gcs.pump(0.002)
        out = flood.communicate(timeout=10)[0]
        during = gcs.samples[start:]
        assert during, "no truth during the flood"
        wall = during[-1][4] - during[0][4]
        sim = (during[-1][0] - during[0][0]) / 1000
        gaps = [b[0] - a[0] for a, b in zip(during, during[1:])]
        worst = max(math.dist(s[1:4], hold) for s in during)
        sent = int(out.split("sent=")[1].split()[0])
        secs = float(out.split("seconds=")[1].split()[0])
        print(f"\nflood: {sent} datagrams in {secs:.2f} s wall = {sent / secs:.0f}/s; truth samples {len(during)}"
              f" over {sim:.2f} s sim ({wall:.2f} s wall): sim/wall {sim / wall:.2f} (calm {calm_rate:.2f});"
              f" truth spacing {min(gaps)}..{max(gaps)} ms sim; worst hold error {worst:.3f} m")
        assert sent >= FLOOD_SECONDS * FLOOD_RATE * 0.5, out  # the flood really happened
        assert worst < HOLD_TOLERANCE, worst
        assert all(p.poll() is None for p in stack.procs.values()), "a process died"
        assert gcs.hb.custom_mode == OFFBOARD and gcs.armed
        # afterwards the vehicle still answers, and obeys the legit client
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_DENIED  # in the air
        assert gcs.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: gcs.pos.z > -0.05 and not gcs.armed, sim_budget=15.0, what="landed and disarmed")
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
        del n0
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
        gcs.close()
        codes = stack.stop()
    assert "Traceback" not in stack.log("autopilot") + stack.log("simulator")
    assert codes == {"simulator": 0, "autopilot": 0}, codes
