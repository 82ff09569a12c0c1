"""The gated clock (sil up --gated, the pytest plugin's stacks): its messages, the simulator's
hold with a stand-in autopilot, the autopilot's answer to a held sample, and the schedules
that start over when the clock does."""

from __future__ import annotations

import threading

import pytest

from sil_contract.bus import keys, wire
from sil_contract.airframe import load
from sil_contract.schedule import Periodic, Schedules


def test_clock_messages_and_flags_round_trip():
    assert wire.ClockMessage.decode(wire.ClockMessage(7, 1.25, 1.24).encode()) == (7, 1.25, 1.24)
    with pytest.raises(wire.CodecError, match="bytes"):
        wire.ClockMessage.decode(b"C" * 5)
    with pytest.raises(wire.CodecError, match="magic"):
        wire.ClockMessage.decode(wire.encode_state(1, 0.0, (0.0,) * 12, (0.0,) * 4)[:wire._CLOCK.size])
    with pytest.raises(wire.CodecError, match="non-finite"):
        wire.ClockMessage.decode(wire.ClockMessage(1, float("nan")).encode())
    s = wire.StateSample.decode(wire.encode_state(3, 0.5, (0.0,) * 12, (0.0,) * 4, gated=True, held=True))
    assert (s.gated, s.held, s.paced) == (True, True, False)
    assert not wire.StateSample.decode(wire.StateSample(3, 0.5, (0.0,) * 12, (0.0,) * 4).encode()).held
    a = wire.ActuatorCommand.decode(wire.ActuatorCommand(3, 0.5, (1.0,) * 4, True, held=True).encode())
    assert (a.armed, a.held) == (True, True)
    assert keys.clock_grant(2) == "sil/2/clock/grant" and keys.clock_held(2) == "sil/2/clock/held"


class _Autopilot:
    """Answers every sample at once: a held one with a held answer, the others normally."""

    spin = 0.0

    def __init__(self):
        self.pending = []
        self.sent = []  # decoded samples, in order

    def put(self, data):  # the simulator's state publisher
        s = wire.StateSample.decode(data)
        self.sent.append(s)
        self.pending.append(wire.ActuatorCommand(s.seq, s.t, (0.0,) * 4, held=s.held).encode())

    def recv(self, timeout):
        return self.pending.pop(0) if self.pending else None

    def poll(self):
        return self.recv(0.0)


class _Gate:
    """Grants 0.02 s more at each hold, three times, then stops the simulator."""

    def __init__(self, stop=None):
        self.stop = stop
        self.until = 0.0
        self.granted = threading.Event()
        self.holds = []

    def held(self, seq, t, t_truth):
        self.holds.append((seq, round(t, 6), t_truth))
        if len(self.holds) <= 3:
            self.until = round(len(self.holds) * 0.02, 6)
            self.granted.set()
        elif self.stop is not None:
            self.stop.event.set()


class _Stop:
    """A stop flag (truthy once set), as the processes' StopFlag."""

    def __init__(self, after_s: float | None = None):
        self.event = threading.Event()
        if after_s is not None:
            timer = threading.Timer(after_s, self.event.set)  # a bound, should a hold never end
            timer.daemon = True
            timer.start()

    def __bool__(self):
        return self.event.is_set()


class _Truth:
    last_t = -1.0

    def update(self, t, *a):
        self.last_t = t

    def heartbeat(self):
        pass


def test_the_simulator_holds_at_each_grant_and_steps_only_on_real_answers():
    from simulator.lockstep import Lockstep, State
    from simulator.world import World

    stop = _Stop(5.0)
    ap, gate = _Autopilot(), _Gate(stop)
    clock = Lockstep(World(load()), _Truth(), ap, ap, vehicle_id=1, speed=0.0, peer_timeout=0.5, gate=gate)
    clock.run(stop)
    # held at 0 (before any step), then at the first step at or after each grant
    assert [h[1] for h in gate.holds] == [0.0, 0.02, 0.04, 0.06]
    assert [h[0] for h in gate.holds] == [0, 5, 10, 15]
    held = [s for s in ap.sent if s.held]
    assert [round(s.t, 6) for s in held] == [0.0, 0.02, 0.04, 0.06]
    assert all(s.gated for s in ap.sent)
    steps = [s for s in ap.sent if not s.held]
    assert [s.seq for s in steps] == list(range(len(steps)))  # each step once, none skipped
    assert clock.state is State.LOCKSTEP


def test_a_held_answer_is_never_taken_for_a_step():
    from simulator.lockstep import Lockstep
    from simulator.world import World

    ap = _Autopilot()
    clock = Lockstep(World(load()), _Truth(), ap, ap, vehicle_id=1, speed=0.0, peer_timeout=0.5)
    ap.pending.append(wire.ActuatorCommand(0, 0.0, (900.0,) * 4, held=True).encode())  # stale keepalive answer
    clock.run(_Stop(), end_t=0.004)
    assert clock.last_cmd == (0.0,) * 4  # the real answer's, not the held one's 900 rad/s


def test_the_autopilot_answers_a_hold_without_stepping():
    from autopilot.control.registry import make
    from autopilot.flight import FlightStack
    from autopilot.guidance.commander import Commander

    airframe = load()
    stack = FlightStack(Commander(), make("backstepping", airframe))
    first = stack.control(wire.StateSample(0, 0.0, (0.0,) * 12, (0.0,) * 4, True, gated=True), 0.0)
    answer = stack.hold(wire.StateSample(1, 0.004, (0.0,) * 12, (0.0,) * 4, gated=True, held=True), 100.0)
    assert (answer.seq, answer.t, answer.held, answer.w) == (1, 0.004, True, first.w)
    assert stack.last_t == 0.0 and stack.held and stack.last_wall == 100.0  # watchdog fed, nothing stepped
    nxt = stack.control(wire.StateSample(1, 0.004, (0.0,) * 12, (0.0,) * 4, True, gated=True), 0.004, watch=100.1)
    assert not nxt.held and not stack.held and stack.last_t == 0.004 and stack.last_wall == 100.1


def test_schedules_start_over_when_the_clock_does():
    p = Periodic(1.0)
    assert p.due(5.3) and not p.due(5.9)
    p.restart()
    assert p.due(0.0)  # a clock that starts at 0 again: due at once, not at 6.3
    s = Schedules({"hb": Periodic(1.0), "pos": Periodic(0.1)})
    assert sorted(s.due(3.5)) == ["hb", "pos"] and s.due(3.55) == []
    s.restart()
    assert sorted(s.due(0.0)) == ["hb", "pos"]


def test_a_restarted_simulator_joins_the_gated_clock_again(sil_stack_factory):
    """Real processes: a gated stack's simulator killed and started again (a new world at
    t = 0) runs up to the time granted so far and then advances with the test's grants."""
    stack = sil_stack_factory()
    truth = stack.truth()
    stack.wait_until(lambda: truth.t > 6.0, 10.0, "6 s of sim time")
    granted = stack.clock.t
    stack.kill("simulator")
    stack.restart("simulator")
    # the new world's truth starts again at 0 (the series starts over); it catches up to the
    # grants, then moves only as the test waits
    stack.wait_until(lambda: truth.samples and truth.samples[0].t < 1.0 and truth.t > granted + 1.0,
                     30.0, "the restarted simulator past the time granted before")
    held = stack.clock.held[1][1]
    assert abs(held - stack.clock.t) < 0.01  # held where the test granted, with the clock
