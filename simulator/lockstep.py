"""The simulator's clock: lockstep with the autopilot, and what happens without one.

States (docs/lockstep.md "The clock's states"):

- ``WAITING``: no autopilot has answered yet. The sim clock is paused (nothing would move
  anyway: the vehicle rests, motors off), the current sample is re-sent every
  ``peer_timeout`` so an autopilot that starts later picks it up, and the truth heartbeat
  keeps going. Start order therefore never matters and runs stay deterministic.
- ``LOCKSTEP``: publish the sample for sim time t, wait for the answer with the same
  sequence number, integrate one control period with it, repeat; ``--speed`` paces it:
  the sim clock runs up to ``--pace-quantum`` wall milliseconds ahead of the wall clock, then
  sleeps until on time, so a few periods run back to back per wake-up (hot caches, one
  timer wake-up per quantum instead of per period; docs/performance.md "Idle CPU").
  Pacing never changes what is exchanged: a paced run equals an unpaced one bit for bit.
- ``HELD`` (``--gated`` only: a client gates the clock, as the pytest plugin does): the sim
  clock runs only up to the sim time a client granted on ``sil/<id>/clock/grant``. There it
  holds: it sends the autopilot a held sample (``STATE_FLAG_HELD``, steps nothing), whose
  answer says every output of the earlier steps has been sent (MAVLink telemetry included),
  then tells the client on ``sil/<id>/clock/held``. The client reads everything, sends its
  commands, grants the next chunk; the autopilot reads those commands at the first step
  after the hold. What happens at which sim step is then the client's decision alone, not
  the machine's scheduling: the same seed flies the same trajectory (docs/testing.md,
  "Determinism"). While held, the held sample is re-sent every ``HOLD_KEEPALIVE_S`` (the
  autopilot's state watchdog stays fed).
- quiescent (a sub-state of ``LOCKSTEP``, docs/lockstep.md "Quiescence"): the autopilot's
  answer offered quiescence (``ActuatorCommand.quiet_until``: the vehicle is disarmed on
  the ground, motors stopped, and its answers to the samples before that sim time would be
  the same stopped rotors). The world still integrates every period exactly as in lockstep
  (noise draws, wind, battery, truth, record), with those rotors, but the samples are not
  sent and no answer is awaited; the first period at or after ``quiet_until`` is exchanged
  again (the autopilot streams its telemetry from those, and renews the offer). It ends at
  once on the autopilot's wake-up (``ActuatorCommand.wake``: something reached it), a new
  fault table, a grant after a hold, the vehicle off the ground, the autopilot's
  liveliness token gone, and after ``QUIET_KEEPALIVE_S`` wall seconds without a sample (the
  autopilot's state watchdog). Paced, it sleeps through the offer and then integrates its
  periods in one burst (their truth a little late rather than early), until the exchange
  at its end, which is on time; a wake-up ends the sleep at once, the periods up to the
  wall clock's sim time go by quiet and the next is exchanged. Only paced or gated clocks go quiescent: at ``--speed 0`` without a gate the
  clock would run away from every client on a wall clock.
- ``FREE_RUN``: the autopilot stopped answering (no matching answer within
  ``peer_timeout`` wall seconds, or its liveliness token vanished: killed, frozen, network
  gone). The world keeps integrating, paced at ``--speed`` (real time when that is 0),
  with the motors' failsafe: the last command is held for ``esc_timeout`` sim seconds,
  then the rotors stop, like ESCs that lose their signal. Samples are still published
  every period; the first matching answer returns to ``LOCKSTEP``.
"""

from __future__ import annotations

import collections
import logging
import time
from enum import Enum

from sil_contract.bus import keys, link, wire
from simulator.truth import TruthStream
from simulator.world import World

log = logging.getLogger("simulator")

STOPPED = (0.0, 0.0, 0.0, 0.0)
_NO_STATE = (0.0,) * 12  # a held sample carries no state (the autopilot must not use it)
HOLD_KEEPALIVE_S = 0.2  # wall seconds between re-sent held samples and held messages
QUIET_KEEPALIVE_S = 0.3  # the longest a quiescent lockstep goes without sending the autopilot a
#                          sample [wall s]: its state watchdog (--state-timeout, 0.5 s) stays fed


class Gate:
    """The gated clock's two keys: the newest grant (a Zenoh callback stores it) and the
    held announcement."""

    def __init__(self, session, vehicle_id: int):
        import threading

        self.until = 0.0  # sim time granted so far: the clock holds at t = 0 until a grant
        self.granted = threading.Event()
        self._held = session.declare_publisher(keys.clock_held(vehicle_id))
        self._grants = session.declare_subscriber(keys.clock_grant(vehicle_id), self._on_grant)
        self.bad_payloads = 0

    def _on_grant(self, sample) -> None:  # a Zenoh thread
        try:
            _, until, _ = wire.ClockMessage.decode(sample.payload.to_bytes())
        except wire.CodecError as e:
            self.bad_payloads += 1
            log.warning("ignoring bad clock grant: %s", e)
            return
        if until > self.until:
            self.until = until
            self.granted.set()

    def held(self, seq: int, t: float, t_truth: float) -> None:
        self._held.put(wire.ClockMessage(seq, t, t_truth).encode())

    def close(self) -> None:
        self._grants.undeclare()
        self._held.undeclare()


class State(Enum):
    WAITING = "waiting"
    LOCKSTEP = "lockstep"
    FREE_RUN = "free-run"


class Lockstep:
    def __init__(self, world: World, truth: TruthStream, pub, rx: link.LockstepReceiver, *,
                 vehicle_id: int, speed: float, peer_timeout: float, esc_timeout: float = 0.25,
                 keep_waits: bool = False, battery=None, record=None, faults=None,
                 pace_quantum: float = 0.02, observer=None, gate: Gate | None = None,
                 quiescence: bool = True):
        self.world, self.truth, self.pub, self.rx = world, truth, pub, rx
        self.observer = observer  # a simulator.truth.ZenohTruth (or anything with its update()), or None
        self.gate = gate  # --gated: the clock runs only as far as a client granted
        self.battery = battery  # simulator.battery.Battery or None (no battery model)
        self.record = record  # text file: one CSV line (t, truth state, rotor speeds) per sample
        self.faults = faults  # poll() -> payload | None: FaultCommands from the autopilot (sil/<id>/faults)
        self.fault_seq = -1  # seq of the fault table applied
        self.vehicle_id = vehicle_id
        self.speed = speed  # sim seconds per wall second; 0 = as fast as possible
        # paced (--speed > 0): run up to this far ahead of the wall clock [wall s], then sleep
        # until on time: a few periods back to back, hot, per wake-up instead of one each
        self.pace_quantum = pace_quantum
        self.peer_timeout = peer_timeout  # wall seconds without an answer = autopilot lost
        self.esc_timeout = esc_timeout  # sim seconds the last command outlives the autopilot
        self.state = State.WAITING
        self.seq = 0  # sequence number of the sample being answered
        self.last_cmd = STOPPED  # rotor speeds of the last real answer
        self.last_answer_t = 0.0  # sim time of that answer
        self.peer_gone = False  # the autopilot's liveliness token vanished
        self.bad_payloads = 0
        self.waits = collections.deque(maxlen=200_000) if keep_waits else None  # exchange waits [s]
        # the quiescent lockstep (docs/lockstep.md "Quiescence"): paced or gated clocks only
        self.quiescence = quiescence and (speed > 0 or gate is not None)
        self.quiet_until = 0.0  # the autopilot's offer in effect: skip periods before this sim time
        self.quiet_periods = 0  # periods integrated without an exchange
        self._put_wall = 0.0  # wall time of the last sample sent to the autopilot
        self._report_wall = -1e9
        self._anchor()

    def _anchor(self) -> None:
        """Pace from here: after a pause or a fall-behind, do not sprint to catch up."""
        self._wall0, self._sim0 = time.monotonic(), self.world.t

    def on_liveliness(self, sample) -> None:
        """Zenoh liveliness callback for ``sil/<id>/alive/autopilot`` (a Zenoh thread)."""
        import zenoh

        if sample.kind == zenoh.SampleKind.DELETE:
            self.peer_gone = True
            self.rx.wake()
        else:
            self.peer_gone = False

    def run(self, stop, end_t: float = float("inf")) -> None:
        world = self.world
        paced = self.speed > 0
        if paced:  # waits last until the next wall-clock slot: spinning would only burn CPU
            self.rx.spin = 0.0
        while not stop and world.t < end_t - 1e-9:
            if self.gate is not None and world.t >= self.gate.until - 1e-9:
                if not self._hold(stop):
                    break
                continue
            if self._poll_faults():
                self.quiet_until = 0.0  # a new fault table: the autopilot sees its effect now
            battery = self.battery.sample() if self.battery else wire.NO_BATTERY
            battery = world.injected.battery(battery)
            quiet = self.quiet_until > 0.0 and self._quiet()
            if not quiet:
                if world.suite is None:  # --estimator truth: the measured (noisy) state
                    X_s, w_s, landed_s = world.sense()
                    sample = wire.encode_state(self.seq, world.t, X_s, w_s, landed_s, battery, world.pos_valid,
                                               paced, self.gate is not None)
                else:  # --estimator ekf: what the sensors measured, no state (truth and record stay exact)
                    sample = wire.encode_state(self.seq, world.t, _NO_STATE, world.w, world.landed, battery, True,
                                               paced, self.gate is not None, sensors=world.sensor_frame(),
                                               has_state=False)
                self.pub.put(sample)
                t_put = time.perf_counter()
                self._put_wall = time.monotonic()
            elif world.suite is None:
                world.sense()  # the noise streams advance as if sent: a quiescent run stays the same
            self.truth.update(world.t, world.X, world.w)
            if self.observer is not None:  # observers on Zenoh (sil view): decimated, never blocks
                self.observer.update(self.seq, world.t, world.X, world.w, world.landed, battery)
            if self.record is not None:
                self.record.write(",".join(map(repr, (world.t, *world.X, *world.w))) + "\n")
            if quiet:  # the autopilot's offer: these stopped rotors are its answer
                w = STOPPED
                self.quiet_periods += 1
            elif self.state is State.FREE_RUN:
                w = self._free_run_command()
            else:
                w = self._wait_answer(sample, t_put, stop)
            if w is None:  # stopping
                break
            world.advance(w)
            if self.battery:
                self.battery.step(world.w, 1.0 / world.control_rate, world.airframe)
            self.seq += 1
            self._pace(quiet)

    def _hold(self, stop) -> bool:
        """Hold the clock at the current sim time until a later grant (False: stopping)."""
        gate, seq, t = self.gate, self.seq, self.world.t
        held = wire.encode_state(seq, t, _NO_STATE, STOPPED, gated=True, held=True)
        gate.granted.clear()
        self.pub.put(held)
        acked = self.state is State.FREE_RUN  # no autopilot to wait for
        asked = time.monotonic()
        if acked:
            gate.held(seq, t, self.truth.last_t)
        while not stop:
            if gate.until > t + 1e-9:
                self._drain_answers()
                self._anchor()  # pace from here: the hold is not time to catch up
                self.quiet_until = 0.0  # a grant wakes: the autopilot reads what came meanwhile
                return True
            if not acked:
                payload = self.rx.recv(HOLD_KEEPALIVE_S)
                cmd = self._decode(payload) if payload is not None else None
                if cmd is not None and cmd.held and cmd.seq == seq:
                    if self.state is not State.LOCKSTEP:  # an autopilot answers: it is there
                        log.info("autopilot answering: lockstep running (clock held at sim t=%.3f s)", t)
                        self.state = State.LOCKSTEP
                        self.peer_gone = False
                    acked = True
                    gate.held(seq, t, self.truth.last_t)
                    continue
                if payload is not None:
                    continue  # an older answer, or garbage
                now = time.monotonic()
                if self.state is State.LOCKSTEP and (self.peer_gone or now - asked > self.peer_timeout):
                    self.state = State.FREE_RUN
                    log.warning("autopilot lost at sim t=%.3f s while the clock was held", t)
                    acked = True
                    gate.held(seq, t, self.truth.last_t)
                    continue
                if self.state is State.WAITING and now - self._report_wall > 10.0:
                    log.info("no autopilot at sim t=%.3f s: clock held, waiting for an answer on %s",
                             t, keys.actuators(self.vehicle_id))
                    self._report_wall = now
            else:
                if gate.granted.wait(HOLD_KEEPALIVE_S):
                    gate.granted.clear()
                    continue
                self._drain_answers()
                gate.held(seq, t, self.truth.last_t)  # a client that subscribed late hears it
            self.truth.heartbeat()
            self.pub.put(held)  # keepalive (the autopilot's state watchdog), or a late starter's first
        return False

    def _drain_answers(self) -> None:
        """Drop the answers to keepalive held samples (never taken for a real answer)."""
        while self.rx.poll() is not None:
            pass

    def _poll_faults(self) -> bool:
        """Apply the newest fault table the autopilot sent, when it differs from the one in
        effect (a table, not events: a restarted autopilot or simulator converges); True
        when one took effect."""
        if self.faults is None:
            return False
        newest = None
        while (payload := self.faults()) is not None:
            try:
                newest = wire.FaultCommand.decode(payload)
            except wire.CodecError as e:
                self.bad_payloads += 1
                log.warning("ignoring bad fault payload: %s", e)
        if newest is None:
            return False
        self.fault_seq = newest.seq
        if not newest.same_table(self.world.injected.command):
            log.info("faults injected at sim t=%.3f s: %s", self.world.t, newest)
            self.world.inject(newest)
            return True
        return False

    def _decode(self, payload: bytes) -> wire.ActuatorCommand | None:
        try:
            return wire.ActuatorCommand.decode(payload)
        except wire.CodecError as e:
            self.bad_payloads += 1
            if self.bad_payloads in (1, 10, 100, 1000, 10000):
                log.warning("ignoring bad actuator payload (%d so far): %s", self.bad_payloads, e)
            return None

    def _answer(self, cmd: wire.ActuatorCommand) -> tuple:
        if self.state is not State.LOCKSTEP:
            log.info("autopilot answering: lockstep running at sim t=%.3f s", self.world.t)
            self.state = State.LOCKSTEP
            self.peer_gone = False
            self._anchor()
        self.last_cmd, self.last_answer_t = cmd.w, self.world.t
        if self.quiescence:
            self.quiet_until = cmd.quiet_until
        return cmd.w

    def _quiet(self) -> bool:
        """Whether this period goes without an exchange (an offer is in effect): the
        offer still covers it and nothing has ended it (see the module's states)."""
        world = self.world
        while (payload := self.rx.poll()) is not None:  # a wake-up (nothing else comes now)
            cmd = self._decode(payload)
            if cmd is not None and cmd.wake:
                self._woken()
        if (self.state is not State.LOCKSTEP or self.peer_gone or not world.landed
                or world.t >= self.quiet_until - 1e-9
                or time.monotonic() - self._put_wall > QUIET_KEEPALIVE_S):
            self.quiet_until = 0.0
            return False
        return True

    def _wait_answer(self, sample: bytes, t_put: float, stop) -> tuple | None:
        while not stop:
            payload = self.rx.recv(self.peer_timeout)
            if payload is not None:
                cmd = self._decode(payload)
                if cmd is None or cmd.seq != self.seq or cmd.held or cmd.wake:
                    continue  # garbage, an answer to an older (re-sent) or held sample, a wake-up
                if self.waits is not None and self.state is State.LOCKSTEP:
                    self.waits.append(time.perf_counter() - t_put)
                return self._answer(cmd)
            if stop:
                break
            if self.state is State.LOCKSTEP:  # timed out, or woken by the liveliness callback
                self.state = State.FREE_RUN
                self.quiet_until = 0.0
                log.warning("autopilot lost at sim t=%.3f s (%s): free-running at %gx real time, "
                            "last command held %.2f s then rotors stopped", self.world.t,
                            "liveliness token gone" if self.peer_gone else
                            f"no answer for {self.peer_timeout:g} s",
                            self.speed or 1.0, self.esc_timeout)
                self._anchor()
                return self._free_run_command(poll=False)
            now = time.monotonic()  # WAITING: paused until an autopilot answers
            if now - self._report_wall > 10.0:
                log.info("no autopilot at sim t=%.3f s: sim clock paused, waiting for actuator "
                         "answers on %s", self.world.t, keys.actuators(self.vehicle_id))
                self._report_wall = now
            self.truth.heartbeat()
            self.pub.put(sample)  # an autopilot that starts now answers this one
            self._put_wall = now
        return None

    def _free_run_command(self, poll: bool = True) -> tuple:
        """The rotors without an autopilot; returns to lockstep on a matching answer."""
        if poll:
            while True:
                payload = self.rx.poll()
                if payload is None:
                    break
                cmd = self._decode(payload)
                if cmd is not None and cmd.seq == self.seq and not cmd.held and not cmd.wake:
                    return self._answer(cmd)
        if self.world.t - self.last_answer_t < self.esc_timeout:
            return self.last_cmd
        return STOPPED

    def _pace(self, quiet: bool = False) -> None:
        speed = self.speed if self.speed > 0 else (1.0 if self.state is State.FREE_RUN else 0.0)
        if speed <= 0:
            return
        now = time.monotonic()
        delay = self._wall0 + (self.world.t - self._sim0) / speed - now
        if quiet and delay > 0.0:
            # quiescent: sleep through the offer (or to the keepalive), then integrate its
            # periods in one burst, late rather than early; a wake-up ends the sleep at once
            until = self.quiet_until if self.gate is None else min(self.quiet_until, self.gate.until)  # or the hold
            end = min(self._wall0 + (until - self._sim0) / speed, self._put_wall + QUIET_KEEPALIVE_S)
            if end - now > 0.002:  # a shorter one would only cost a wake-up
                self._sleep_quiet(end - now)
        elif delay > self.pace_quantum:  # ahead by a quantum: sleep until on time
            time.sleep(delay)
        elif delay < -0.5 and self.quiet_until <= 0.0:  # fell behind (slow machine): re-anchor
            self._anchor()  # instead of sprinting (quiescent, catching up costs next to nothing)

    def _woken(self) -> None:
        """A wake-up: the periods up to now still go quiet (paced: the sim time of the wall
        clock now), the one after is exchanged."""
        if self.speed > 0:
            self.quiet_until = min(self.quiet_until, self._sim0 + (time.monotonic() - self._wall0) * self.speed)
        else:
            self.quiet_until = 0.0

    def _sleep_quiet(self, delay: float) -> None:
        """Sleep ``delay`` wall seconds, or until a wake-up (or the liveliness callback)."""
        payload = self.rx.recv(delay)
        while payload is not None:
            cmd = self._decode(payload)
            if cmd is not None and cmd.wake:
                self._woken()
                return
            payload = self.rx.poll()
        if self.peer_gone:
            self.quiet_until = 0.0

    def stats(self, wall_s: float) -> dict:
        waits = sorted(self.waits or [])
        n = len(waits)
        return {
            "exchanges": n,
            "quiet_periods": self.quiet_periods,
            "exchange_wait_median_us": waits[n // 2] * 1e6 if n else None,
            "exchange_wait_p99_us": waits[min(n - 1, int(n * 0.99))] * 1e6 if n else None,
            "sim_s": self.world.t,
            "wall_s": wall_s,
            "real_time_factor": self.world.t / wall_s if wall_s > 0 else None,
        }
