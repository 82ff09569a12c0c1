"""The quiescent lockstep (docs/lockstep.md "Quiescence"): a vehicle at rest costs no
exchanges, and nothing it skips changes what happens.

Each end-to-end test flies the same script twice on a gated clock, with quiescence on (at
the test's speed) and off (the plain lockstep at --speed 0, the reference), and compares the
simulator's record (the true state and rotor speeds of every control period, floats exact)
for equality: the vehicle reacts to each wake-up cause in the same sim-time step either way,
paced or not. The quiescent run's statistics prove the periods it skipped.
"""

from __future__ import annotations

import json
import math
import threading

import pytest
from pymavlink import mavutil

from autopilot.quiet import QUIET_SPAN_S
from sil_contract.airframe import load
from sil_contract.bus import wire
from tests.test_gated_clock import _Stop, _Truth

M = mavutil.mavlink
STOPPED = (0.0,) * 4


# --- the simulator's side, with a stand-in autopilot ---------------------------------------------

class _Autopilot:
    """Answers every sample at once with stopped rotors; offers quiescence for ``span`` s
    of sim time when ``span`` > 0; sends a wake-up when the simulator's clock reaches
    ``wake_at`` (it is told through ``pending``, as the autopilot's input watch does)."""

    spin = 0.0

    def __init__(self, span: float = 0.0, wake_at: float | None = None):
        self.span, self.wake_at = span, wake_at
        self.pending = []
        self.sent = []  # decoded samples, in order

    def put(self, data):  # the simulator's state publisher
        s = wire.StateSample.decode(data)
        self.sent.append(s)
        quiet = s.t + self.span if self.span > 0 and not s.held else 0.0
        self.pending.append(wire.ActuatorCommand(s.seq, s.t, STOPPED, held=s.held, quiet_until=quiet).encode())
        if self.wake_at is not None and not s.held and abs(s.t - self.wake_at) < 1e-9:
            self.pending.append(wire.ActuatorCommand(s.seq, s.t, STOPPED, wake=True).encode())

    def recv(self, timeout):
        return self.pending.pop(0) if self.pending else None

    def poll(self):
        return self.recv(0.0)


class _Gate:
    """Grants ``chunk`` s more at each hold, ``n`` times, then stops the simulator."""

    def __init__(self, stop, n: int, chunk: float = 0.05, on_hold=None):
        self.stop, self.n, self.chunk, self.on_hold = stop, n, chunk, on_hold
        self.until = 0.0
        self.granted = threading.Event()
        self.holds = []

    def held(self, seq, t, t_truth):
        self.holds.append(round(t, 6))
        if self.on_hold is not None:
            self.on_hold(len(self.holds), t)
        if len(self.holds) <= self.n:
            self.until = round(len(self.holds) * self.chunk, 6)
            self.granted.set()
        else:
            self.stop.event.set()


class _Record(list):
    def write(self, line):
        self.append(line)


def _run(ap, world="moderate", n=40, faults=None, on_hold=None, quiescence=True):
    """A gated simulator (quiescent if offered) for ``n`` grants of 50 ms; its record."""
    from simulator import worldconfig
    from simulator.lockstep import Lockstep
    from simulator.world import World

    stop, record = _Stop(20.0), _Record()
    gate = _Gate(stop, n, on_hold=on_hold)
    w = World(load(), config=worldconfig.load(world) if isinstance(world, str) else world, seed=3)
    clock = Lockstep(w, _Truth(), ap, ap, vehicle_id=1, speed=0.0, peer_timeout=0.5, gate=gate, record=record,
                     faults=faults, quiescence=quiescence)
    clock.run(stop)
    return clock, record


def test_offered_periods_are_integrated_unsent_and_the_world_is_the_same():
    """Noise, wind and turbulence (the moderate world): skipping the exchange of offered
    periods leaves every period of the world exactly as an exchange each period does."""
    every, plain = _run(_Autopilot())
    quiet, record = _run(_Autopilot(span=0.1))
    assert record == plain and len(record) == 40 * 12.5  # 2 s of periods, every one recorded
    assert every.quiet_periods == 0 and quiet.quiet_periods > 0.7 * len(record)
    exchanged = [s for s in quiet.pub.sent if not s.held]
    assert len(exchanged) + quiet.quiet_periods == len(record)
    # the first sample after each grant is exchanged (the autopilot reads what came in the hold)
    firsts = {round(h, 6) for h in quiet.gate.holds[:-1]}
    assert firsts <= {round(s.t, 6) for s in exchanged}


def test_the_switch_and_an_unpaced_ungated_clock_never_skip():
    _, plain = _run(_Autopilot())
    off, record = _run(_Autopilot(span=0.1), quiescence=False)
    assert off.quiet_periods == 0 and record == plain

    from simulator.lockstep import Lockstep
    from simulator.world import World
    ap = _Autopilot(span=0.1)
    clock = Lockstep(World(load()), _Truth(), ap, ap, vehicle_id=1, speed=0.0, peer_timeout=0.5)
    clock.run(_Stop(20.0), end_t=0.4)
    assert not clock.quiescence and clock.quiet_periods == 0  # --speed 0 without a gate: lockstep


def test_a_wake_up_ends_the_offer_at_the_next_period():
    """A 10 s offer: only the first periods after each grant are exchanged; the wake-up that
    follows the answer at 0.5 s gets 0.504 exchanged, whose answer offers again."""
    quiet = lambda ap: [round(s.t, 6) for s in ap.sent if not s.held]  # noqa: E731
    ap, woken = _Autopilot(span=10.0), _Autopilot(span=10.0, wake_at=0.5)
    _run(ap, n=14)
    clock, _ = _run(woken, n=14)
    assert 0.5 in quiet(ap) and 0.504 not in quiet(ap)
    assert 0.504 in quiet(woken) and 0.508 not in quiet(woken) and clock.quiet_periods > 100
    assert len(quiet(woken)) == len(quiet(ap)) + 1  # a wake-up is never taken for an answer


def test_a_new_fault_table_and_an_airborne_vehicle_end_the_offer():
    tables = [wire.FaultCommand(1, gps=(wire.FAULT_WRONG, 5.0)).encode()]
    polls = []

    def faults():
        polls.append(1)
        return tables.pop() if len(polls) == 30 and tables else None  # mid-chunk, period 30 = 0.116 s
    ap = _Autopilot(span=10.0)
    clock, _ = _run(ap, n=4, faults=faults)
    exchanged = [round(s.t, 6) for s in ap.sent if not s.held]
    assert 0.116 in exchanged and clock.quiet_periods > 0  # the period the table took effect

    from simulator.worldconfig import Start, WorldConfig
    air = WorldConfig(start=Start((0.0, 0.0, 3.0), (0.0, 0.0, 0.0)))  # falls: not at rest until down
    ap = _Autopilot(span=10.0)
    clock, record = _run(ap, world=air, n=20)
    landed = next(i for i, line in enumerate(record) if float(line.split(",")[5]) == 0.0)  # z = 0
    sent = {round(s.t, 6) for s in ap.sent if not s.held}
    assert all(round(i * 0.004, 6) in sent for i in range(landed))  # every airborne period exchanged
    assert clock.quiet_periods > 0


def test_a_short_wait_after_a_long_one_ends_on_time():
    """The quiescent sleep is a short receive after the lockstep's long ones: the receiver's
    watchdog, asleep toward the long wait's deadline, must wake for the short one's."""
    import time

    import zenoh

    from sil_contract.bus import link

    session = zenoh.open(link.session_config(listen=[], connect=[]))
    try:
        rx = link.LockstepReceiver(session, "sil/97/actuators")
        pub = session.declare_publisher("sil/97/actuators")
        assert rx.recv(0.05) is None  # the shortest timeout so far: no nudge for the next ones
        threading.Timer(0.1, lambda: pub.put(b"answer")).start()
        assert rx.recv(3.0) == b"answer"  # a long wait, ended by data: the watchdog sleeps toward 3 s
        t0 = time.monotonic()
        assert rx.recv(0.05) is None
        assert time.monotonic() - t0 < 1.0  # not at the long wait's deadline, 2.9 s away
        rx.close()
        pub.undeclare()
    finally:
        session.close()


# --- the autopilot's side ----------------------------------------------------------------------

def _stack(quiescence=True):
    import socket

    from autopilot.process import build_vehicle
    from autopilot.control import registry
    from autopilot.flight import FlightStack
    from autopilot.guidance.commander import Commander
    from sil_contract.mavudp import MavUdpLink

    ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ground.bind(("127.0.0.1", 0))
    ground.settimeout(0.5)
    link = MavUdpLink("gcs", ground.getsockname(), ("127.0.0.1", 0), 1, 1)
    af, cmd = load(), Commander()
    controller = registry.make(registry.DEFAULT, af)
    vehicle = build_vehicle(1, [link], cmd, af, controller=controller)
    vehicle.params.configure(vehicle.params.store.values)
    cmd.injection.outgoing(0.0)  # the table a simulator gets at start (the process sends it)
    return FlightStack(cmd, controller, vehicle, quiescence=quiescence), ground, link


def _stamps(ground, mav):
    """(message type, time_boot_ms) of every telemetry message the ground received so far."""
    out = []
    while True:
        try:
            data = ground.recv(65536)
        except (BlockingIOError, OSError):
            return out
        for m in mav.parse_buffer(data) or []:
            if hasattr(m, "time_boot_ms"):
                out.append((m.get_type(), m.time_boot_ms))


def _sample(k, gated=True, held=False):
    return wire.StateSample(k, k * 0.004, (0.0,) * 12, STOPPED, True, (12.0, 0.3, 1.0, 0.9), gated=gated, held=held)


def test_the_autopilot_offers_only_at_rest_and_only_after_reading_what_came():
    stack, ground, link = _stack()
    ground.setblocking(False)
    try:
        answers = []
        for k in range(3):
            answers.append(stack.control(_sample(k), k * 0.004))
            stack.service(k * 0.004)
        assert answers[0].quiet_until == 0.0  # the first sample: the stream was not live yet
        assert answers[2].quiet_until == pytest.approx(0.008 + QUIET_SPAN_S)
        stack.hold(_sample(30, held=True), 1.0)  # a gated clock's hold: input may come now
        assert stack.control(_sample(30), 0.12).quiet_until == 0.0
        stack.service(0.12)
        assert stack.control(_sample(31), 0.124).quiet_until > 0.0
        stack.commander.arm()
        stack.service(0.124)
        assert stack.control(_sample(32), 0.128).quiet_until == 0.0  # armed: never quiescent
        off, ground2, link2 = _stack(quiescence=False)
        for k in range(3):
            assert off.control(_sample(k), 0.0).quiet_until == 0.0
            off.service(0.0)
        link2.close()
        ground2.close()
    finally:
        link.close()
        ground.close()


def test_skipped_periods_get_their_telemetry_stamped_as_in_lockstep():
    """Quiescent (samples 5 and 30 only, a hold at 60) or every sample: the same messages
    with the same sim-time stamps reach the ground, in the same order."""
    from sil_contract.mavudp import mavlink

    stamps = []
    for skip in (False, True):
        stack, ground, link = _stack()
        ground.setblocking(False)
        try:
            for k in range(61):
                if k == 60:
                    stack.hold(_sample(60, held=True), 1.0)
                elif not skip or k in (0, 1, 2, 3, 4, 5, 30):
                    stack.control(_sample(k), k * 0.004)
                    stack.service(k * 0.004)
            stamps.append(_stamps(ground, mavlink.MAVLink(None)))
        finally:
            link.close()
            ground.close()
    lockstep, quiet = stamps
    assert len(lockstep) > 20 and quiet == lockstep


# --- end to end: the same flight with quiescence on and off ----------------------------------------

def _fly(factory, tmp_path, quiescence: str, body, **options):
    """One gated stack flying ``body(stack)``; its record and vehicle 1's lockstep statistics."""
    record, stats = tmp_path / f"record-{quiescence}.csv", tmp_path / f"stats-{quiescence}.json"
    stack = factory(sim_args=["--record", str(record), *options.pop("sim_args", [])],
                    up_args=["--quiescence", quiescence, "--stats-file", str(stats)], **options)
    assert stack.gated
    body(stack)
    stack.stop()
    return record.read_text().splitlines(), json.loads(stats.read_text())


def _same(factory, tmp_path, body, speed=0, **options):
    """The flight with quiescence on, at ``speed``, equals the lockstep flight with it off at
    --speed 0 (the trajectory does not depend on the speed), period for period."""
    quiet, stats = _fly(factory, tmp_path, "on", body, speed=speed, **options)
    every, plain = _fly(factory, tmp_path, "off", body, speed=0, **options)
    n = min(len(quiet), len(every))
    first = next((i for i in range(n) if quiet[i] != every[i]), None)
    assert first is None, f"the runs part at period {first}: {quiet[first]} vs {every[first]}"
    assert len(quiet) == len(every) > 250
    assert plain["quiet_periods"] == 0 and stats["quiet_periods"] > 100, stats
    return quiet, stats


def _rotors(line):
    return [float(x) for x in line.split(",")[13:17]]


def test_disarm_rest_rearm_fly_is_the_same_flight_to_the_bit(sil_stack_factory, tmp_path):
    """Noise, wind, turbulence: fly, land and disarm, rest (quiescent), arm again and fly."""
    def body(stack):
        v, truth = stack.vehicle(), stack.truth()
        v.takeoff()
        v.goto(1.0, 0.5, -2.5, sim_timeout=20)
        v.land()  # until disarmed on the ground
        truth.sleep(3.0)
        v.takeoff()
        v.goto(-0.5, 1.0, -2.0, sim_timeout=20)
        truth.sleep(0.5)
    record, stats = _same(sil_stack_factory, tmp_path, body, world="moderate", seed=3)
    assert stats["quiet_periods"] > 600  # the rest on the ground, about 3 s


CAUSES = {
    "arm": lambda v, s: v.arm(),
    "command": lambda v, s: v.takeoff(),
    "setpoint": lambda v, s: (v.setpoint(0.0, 0.0, -1.5), s.truth().sleep(0.3), v.arm(), v.start_offboard((0.0, 0.0, -1.5))),
    "mission": lambda v, s: (v.upload_mission(_mission()), v.set_mode("AUTO.MISSION"), v.arm()),
    "fault": lambda v, s: (v.command(M.MAV_CMD_INJECT_FAILURE, 4, 4, 0), s.truth().sleep(0.3), v.takeoff()),
    "parameter": lambda v, s: (v.set_param("MIS_TAKEOFF_ALT", 1.2), s.truth().sleep(0.3), v.takeoff()),
}


def _mission():
    """Take off to 1.5 m, 1 m north, land (global frames at the default home)."""
    from mavclient.missions import MissionItem
    lat, lon = 47.397742, 8.545594
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    return [MissionItem(M.MAV_CMD_NAV_TAKEOFF, rel, [0.0, 0.0, 0.0, math.nan], lat, lon, 1.5),
            MissionItem(M.MAV_CMD_NAV_WAYPOINT, rel, [0.0, 0.0, 0.0, math.nan], lat + 1.0 / 111_195.0, lon, 1.5),
            MissionItem(M.MAV_CMD_NAV_LAND, rel, [0.0, 0.0, 0.0, math.nan], lat + 1.0 / 111_195.0, lon, 0.0)]


@pytest.mark.parametrize("speed", [0, 1])
@pytest.mark.parametrize("cause", sorted(CAUSES))
def test_each_wake_up_cause_acts_in_the_same_step(sil_stack_factory, tmp_path, cause, speed):
    """At rest (quiescent) for a second, then the cause: the same record with quiescence on
    and off, so the vehicle reacted in the same sim step; and it did react (rotors turn)."""
    def body(stack):
        v, truth = stack.vehicle(), stack.truth()
        truth.sleep(1.0)
        CAUSES[cause](v, stack)
        truth.sleep(1.0)
    params = {"SYS_FAILURE_EN": 1} if cause == "fault" else {}
    record, _ = _same(sil_stack_factory, tmp_path, body, speed=speed, params=params)
    assert any(max(_rotors(line)) > 0.0 for line in record[250:])


@pytest.mark.parametrize("speed", [0, 1])
def test_wind_on_an_airborne_start_and_the_fall_are_the_same(sil_stack_factory, tmp_path, speed):
    """A vehicle that starts in the air, disarmed, in a gust: never quiescent until it lies
    on the ground, and the same fall either way."""
    world = tmp_path / "air.toml"
    world.write_text('[world]\nname = "air"\n[initial]\npos_ned = [0.0, 0.0, -4.0]\n'
                     '[wind]\nmean_ned = [2.0, 1.0, 0.0]\n[gust]\nenabled = true\nstart = 0.2\n'
                     'duration = 1.0\namplitude_ned = [0.0, 3.0, 0.0]\n')

    def body(stack):
        stack.truth().sleep(3.0)
    record, stats = _same(sil_stack_factory, tmp_path, body, world=str(world), speed=speed)
    down = next(i for i, line in enumerate(record) if float(line.split(",")[5]) == 0.0)
    assert down > 100 and math.isclose(float(record[0].split(",")[5]), 4.0)


# --- restarts: either process dies while the pair is quiescent --------------------------------------

@pytest.fixture
def resting(sil_stack_factory, tmp_path):
    """A stack at --speed 1 (paced, not gated: the test's client runs on its own clock),
    the vehicle disarmed on the ground for 1.5 s: quiescent."""
    from sil_tools.testing import Gcs

    stats = tmp_path / "stats.json"
    stack = sil_stack_factory(link=None, truth=False, speed=1, up_args=["--stats-file", str(stats)])
    gcs = Gcs(stack)
    gcs.wait(lambda: gcs.hb is not None and gcs.pos is not None and gcs.hb.system_status != M.MAV_STATE_CRITICAL,
             what="stack up")
    t0 = gcs.truth_ms
    gcs.wait(lambda: gcs.truth_ms - t0 > 1500, sim_budget=5.0, what="1.5 s at rest")
    yield stack, gcs, stats
    gcs.close()


def _take_off(gcs):
    gcs.wait(lambda: gcs.hb.system_status != M.MAV_STATE_CRITICAL and not gcs.armed, what="a fresh, live vehicle")
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: abs(gcs.pos.z + 2.5) < 0.15, sim_budget=10.0, what="takeoff (truth)")


def test_an_autopilot_killed_while_quiescent_is_lost_and_its_successor_flies(resting):
    stack, gcs, stats = resting
    stack.kill("autopilot")
    gcs.wait(lambda: "autopilot lost" in stack.log("simulator"), sim_budget=5.0, what="the simulator's verdict")
    stack.restart("autopilot")
    gcs.hb = None
    gcs.wait(lambda: gcs.hb is not None, what="the new autopilot's heartbeat")
    _take_off(gcs)
    assert stack.log("simulator").count("lockstep running") >= 2
    stack.stop()
    assert json.loads(stats.read_text())["quiet_periods"] > 250  # it was quiescent, 1 s at least


def test_a_simulator_killed_while_quiescent_is_reported_and_its_successor_flies(resting):
    stack, gcs, _ = resting
    stack.kill("simulator")
    gcs.wait(lambda: gcs.hb.system_status == M.MAV_STATE_CRITICAL, what="HEARTBEAT CRITICAL")
    gcs.wait(lambda: any("State stream lost" in t for t in gcs.texts), what="STATUSTEXT state lost")
    gcs.pos = None
    stack.restart("simulator")  # a new world at t = 0
    gcs.wait(lambda: gcs.pos is not None, what="truth from the new simulator")
    _take_off(gcs)


def test_an_ekf_vehicle_never_offers_quiescence():
    """The EKF integrates every IMU sample, at rest too: the estimator path exchanges every
    period (docs/lockstep.md "Quiescence"); the same resting step on the truth path offers."""
    from types import SimpleNamespace

    from autopilot.guidance.types import Motors
    from autopilot.navigation import Navigation
    from autopilot.quiet import at_rest

    stack, ground, link = _stack()
    ground.setblocking(False)
    try:
        for k in range(3):
            stack.control(_sample(k), k * 0.004)
            stack.service(k * 0.004)
        resting = SimpleNamespace(motors=Motors.OFF)
        assert at_rest(stack, _sample(3), resting)
        stack.navigation = Navigation(stack.controller.airframe, "ekf")
        assert not at_rest(stack, _sample(3), resting)
    finally:
        link.close()
        ground.close()
