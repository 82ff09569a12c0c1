"""One autopilot, independent of transport: a state sample in, rotor speeds out.

:class:`FlightStack` is what the autopilot process runs per lockstep exchange, and what an
in-process loop (tests, the lab, benchmarks) runs without Zenoh, so both fly the same code:

- :meth:`FlightStack.control`: one control step for one :class:`~sil_contract.bus.wire.StateSample`
  (the estimator chain :class:`~autopilot.navigation.Navigation`: the EKF on the sample's
  sensors or the sample's state, then the state filter; commander, controller); deterministic
  given the sample and what the commander was told;
- :meth:`FlightStack.service`: MAVLink input and telemetry after that step (while the
  simulator integrates);
- :meth:`FlightStack.idle`: called when no sample came: state-stream watchdog, and MAVLink
  on the wall clock so ground stations still see the vehicle.

At rest (disarmed on the ground, motors stopped) an answer may offer quiescence: the
simulator then skips the samples before its ``quiet_until``, and :meth:`FlightStack.service`
sends the telemetry of the periods skipped, stamped with their times (:mod:`autopilot.quiet`,
docs/lockstep.md "Quiescence").

New parameter values go into effect through the vehicle's ``ParamService`` (the typed
configure step ``table.apply``), not through the stack.
"""

from __future__ import annotations

import logging
import math
from typing import Callable

from autopilot.control.interface import ControlOutput, Controller
from autopilot.guidance.commander import Commander
from autopilot.guidance.rotor_failure import RotorFailure
from autopilot.guidance.types import Guidance, Motors
from autopilot.mavlink.telemetry import FlightView
from autopilot.mavlink.vehicle import Vehicle
from autopilot.navigation import Navigation
from autopilot.quiet import QUIET_SPAN_S, at_rest
from sil_contract.bus import wire
from sil_contract.runconfig import CONTROL_PERIOD_S
from sil_contract.mavudp import mavlink
from sil_contract.state import State

log = logging.getLogger("autopilot")

_OFF = (0.0,) * 4
CATCH_UP_MAX_S = 1.0  # a gap longer than a quiescent stretch can be: no catch-up telemetry


class FlightStack:
    """The estimator chain, the commander and a controller, stepped on sim time; optionally the
    MAVLink vehicle that reports them (``vehicle`` None: an in-process loop without links).
    ``navigation`` None: the truth path (the sample's state, ``--estimator truth``)."""

    def __init__(self, commander: Commander, controller: Controller, vehicle: Vehicle | None = None,
                 state_timeout: float = 0.5,
                 script: Callable[[Commander, float, float], None] | None = None,
                 rotor_failure: RotorFailure | None = None, navigation: Navigation | None = None,
                 quiescence: bool = False):
        self.commander = commander
        self.controller = controller
        self.vehicle = vehicle
        # what the controllers see: the EKF or the sample's state, then the state filter
        self.navigation = navigation if navigation is not None else Navigation(controller.airframe)
        # sim-time-driven input to the commander (the lab's scripted flights), called per
        # sample with (commander, t, wall) after the state reached it, before it decides
        self.script = script
        self.state_timeout = state_timeout  # wall seconds without a sample = stream lost
        self.state_live = False  # samples arrive (set by service, cleared by idle's watchdog)
        self.last_t: float | None = None  # sim time of the previous sample [s]
        self.last_wall: float | None = None  # wall time of the previous sample [s]
        self.clock = 0.0  # telemetry clock: sim time while live, advanced by wall time while stale
        self.flying = False  # the controller is engaged (references initialised)
        self.dt_nominal = CONTROL_PERIOD_S  # last regular control period [s]
        self.estimate: State | None = None  # the state filter's output of the last sample
        self.rotors: tuple | None = None  # rotor speeds of the last sample [rad/s]
        self.battery: tuple | None = None  # battery of the last sample
        self.guidance: Guidance | None = None  # what the commander asked for, last step
        self.last_output: ControlOutput | None = None  # the controller's last flying step
        self._last_answer: wire.ActuatorCommand | None = None
        self.held = False  # the last sample was a gated clock's hold: frozen in sim time
        self._mismatch: str | None = None  # the samples do not fit --estimator: why (logged once)
        self._rejected_reported = 0  # signing rejections already reported
        self._rejected_wall = 0.0  # wall time of that report
        # the rotor-loss failsafe (its parameters reach it as a ParamService listener,
        # autopilot/process.py): flies instead of the controller once a rotor is found lost
        self.rotor_failure = rotor_failure if rotor_failure is not None else RotorFailure(controller.airframe)
        # the quiescent lockstep (autopilot/quiet.py): offers only to a paced or gated simulator
        self.quiescence = quiescence
        self.offered = False  # the last answer offered quiescence: periods may go by unseen
        self.wake_pending = False  # input waits unread (a hold, a wake-up): the next answer offers none
        self.must_wake = False  # service read input while an offer stands: end it (wake())
        self._told: float | None = None  # telemetry sent for every period up to this sim time

    def view(self, t: float) -> FlightView:
        """What telemetry reports at sim time ``t``."""
        nav = self.navigation
        return FlightView(t, self.state_live, self.estimate, self.rotors, self.battery, self.guidance,
                          nav.est, nav.sensors.view() if nav.ekf is not None else None)

    def hold(self, sample: wire.StateSample, watch: float) -> wire.ActuatorCommand:
        """The answer to a held sample (a gated clock): nothing steps, the state watchdog is
        fed (``watch``: wall time), and the answer says every earlier output is sent."""
        self.last_wall = watch
        if self._told is not None:  # quiescent up to the hold: what those periods would have sent
            self._catch_up(sample.t, watch)
        if not self.held and self.last_t is None and self.vehicle is not None:
            # a gated clock's first hold: what streamed so far was timed on the wall clock
            # (how long this process waited for it); the streams start over on sim time
            self.clock = sample.t
            self.vehicle.streams.schedules.restart()
        self.held = True
        last = self._last_answer
        w = last.w if last is not None else _OFF
        return wire.ActuatorCommand(sample.seq, sample.t, w, self.commander.armed, held=True)

    def control(self, sample: wire.StateSample, wall: float, watch: float | None = None) -> wire.ActuatorCommand:
        """One control step: the answer to ``sample``; ``wall`` is the clock failsafes and
        clients' streams are judged on (sim time under a gated clock), ``watch`` the wall
        time the state watchdog counts from (default ``wall``).

        A re-sent sample (same seq and time, e.g. the simulator repeating itself while the
        autopilot started) gets the same answer without stepping anything twice, so a run
        does not depend on how many repeats the transport delivered.
        """
        cmd, controller = self.commander, self.controller
        t = sample.t
        last = self._last_answer
        if last is not None and last.seq == sample.seq and last.t == t:
            return last
        was_held, self.held = self.held, False
        offered, self.offered = self.offered, False
        last_t = self.last_t
        if last_t is None or not (0.0 < t - last_t <= 0.1):
            if last_t is not None and t <= last_t:
                log.warning("sim time went back (%.3f -> %.3f s): simulator restarted", last_t, t)
                cmd.new_world()
                self.navigation.reset()
                self._told = None
            self.flying = False  # resynchronise: references restart from the state
            dt = self.dt_nominal
        elif offered and t - last_t > 1.5 * self.dt_nominal:
            dt = self.dt_nominal  # quiescent periods went by unseen: one period, as each of them
        else:
            dt = t - last_t
            self.dt_nominal = dt
        self.last_t, self.last_wall = t, wall if watch is None else watch
        nav = self.navigation
        X = nav.step(sample, dt)
        if nav.mismatch != self._mismatch:  # the two processes run different --estimator: say it once
            self._mismatch = nav.mismatch
            if nav.mismatch:
                log.warning("cannot fly: %s; start both with the same --estimator", nav.mismatch)
        cmd.arm_refusal = nav.arm_refusal
        cmd.on_state(t, X, sample.landed, nav.pos_valid)
        if self.script is not None:
            self.script(cmd, t, wall)
        cmd.on_battery(sample.battery[3])
        g = cmd.update(dt, wall)
        self.estimate, self.rotors, self.battery, self.guidance = X, sample.w, sample.battery, g
        failed = self.rotor_failure
        seen = sample.x if nav.ekf is None else X  # the EKF path: no truth in the sample
        trigger = failed.observe(seen, sample.w, dt, g.motors is Motors.FLY and not sample.landed)
        if trigger is not None:  # decided with the other failsafes at the next step
            log.warning("%s (sim t=%.3f s)", trigger.reason, t)
            failed.report(cmd.failsafes, trigger, failed.lost)
        if g.motors is Motors.FLY and failed.lost:  # three rotors: the relaxed hover, not the controller
            self.flying = False  # the controller restarts from the state if it flies again
            w = failed.fly(X, sample.w)
        elif g.motors is Motors.FLY:
            if not self.flying:
                controller.reset(X)
                self.flying = True
            if g.att is not None:  # attitude offboard, manual modes: the inner loop alone
                out = controller.update_attitude(X, sample.w, g.att, dt, g.rates, g.thrust, g.z_ref)
            else:
                out = controller.update(X, sample.w, g.pos, g.yaw, dt, g.vel, g.acc,
                                        nav.disturbance, g.speed, g.yaw_rate)
            self.last_output = out
            w = out.w
        else:
            self.flying = False
            failed.reset()
            w = (controller.airframe.w_min,) * 4 if g.motors is Motors.IDLE else _OFF
        quiet = 0.0
        if (self.quiescence and (sample.paced or sample.gated) and not was_held and not self.wake_pending
                and at_rest(self, sample, g)):
            quiet = t + QUIET_SPAN_S  # the samples before it may go unsent (autopilot/quiet.py)
        self.wake_pending = False
        self.offered = quiet > 0.0
        self._last_answer = wire.ActuatorCommand(sample.seq, t, w, cmd.armed, quiet_until=quiet)
        return self._last_answer

    def wake(self) -> wire.ActuatorCommand:
        """The end of the standing quiescence offer: input came (the next step reads it)."""
        self.must_wake = False
        self.wake_pending = True
        last = self._last_answer
        seq, t = (last.seq, last.t) if last is not None else (0, 0.0)
        return wire.ActuatorCommand(seq, t, _OFF, self.commander.armed, wake=True)

    def _catch_up(self, t_end: float, wall: float) -> None:
        """Send the telemetry due in the periods skipped after ``_told`` and before
        ``t_end``, each stamped with its period's time, from the state as it is (at rest)."""
        base, dt = self._told, self.dt_nominal
        n = int(round((t_end - base) / dt)) - 1 if dt > 0.0 else 0  # periods skipped before t_end
        if n < 1 or t_end - base > CATCH_UP_MAX_S:  # not a quiescent stretch: the autopilot was
            self._told = None if n >= 1 else base  # stalled, the stream lost; nothing to repeat
            return
        sched = self.vehicle.streams.schedules
        i = 1
        while i <= n:
            tv = base + i * dt
            nxt = sched.next_due()
            if nxt > tv + 1e-9:  # nothing due before nxt: on to its period
                i = max(i + 1, math.ceil((nxt - 1e-9 - base) / dt)) if nxt < math.inf else n + 1
                continue
            self.vehicle.stream(self.view(tv), wall, flush=False)  # the datagrams fill up
            i += 1
        for link in self.vehicle.links:
            link.flush()
        self._told = base + n * dt

    def service(self, wall: float) -> None:
        """MAVLink input and telemetry after a control step (sim-time rates)."""
        vehicle = self.vehicle
        if not self.state_live:
            self.state_live = True
            if vehicle is not None:
                vehicle.statustext(None, "State stream from the simulator is live",
                                   mavlink.MAV_SEVERITY_INFO, wall)
            log.info("state stream live at sim t=%.3f s", self.last_t)
        self.clock = self.last_t
        if vehicle is None:
            return
        if self._told is not None:  # periods went by unseen: their telemetry first
            self._catch_up(self.last_t, wall)
        view = self.view(self.clock)
        if self.offered:
            heard = sum(lk.rx_count for lk in vehicle.links)
            vehicle.poll(view, wall)
            # input under a standing offer: end it, so the next step reads it (wake())
            self.must_wake = heard != sum(lk.rx_count for lk in vehicle.links) or self.commander.injection.pending
        else:
            vehicle.poll(view, wall)
        vehicle.stream(view, wall)
        self._told = self.last_t if self.offered else None
        self._report_rejections(wall)

    def _report_rejections(self, wall: float) -> None:
        """STATUSTEXT (at most every 5 s) when MAVLink signing rejected packets."""
        if wall - self._rejected_wall < 5.0:
            return
        links = self.vehicle.links
        total = sum(lk.signing.rejected for lk in links)
        if total > self._rejected_reported:
            self._rejected_wall = wall
            self._rejected_reported = total
            parts = [f"{lk.name} {lk.signing.rejected_unsigned}/{lk.signing.rejected_signature}/"
                     f"{lk.signing.rejected_replay}" for lk in links]
            self.vehicle.statustext(None, "Signing rejected unsigned/bad/replay: " + ", ".join(parts),
                                    mavlink.MAV_SEVERITY_WARNING, wall)

    def idle(self, wall: float) -> None:
        """No sample arrived: watchdog, then MAVLink on the wall clock while stale."""
        vehicle = self.vehicle
        if self.last_wall is None:
            self.last_wall = wall
        lost = wall - self.last_wall > self.state_timeout
        if self.held and not lost:
            return  # a gated clock holds: the vehicle is frozen in sim time, nothing is due
        if self.state_live and lost:
            self.state_live = False
            self._told = None  # streamed on the wall clock from now on
            if vehicle is not None:
                vehicle.statustext(None, "State stream lost: simulator not answering",
                                   mavlink.MAV_SEVERITY_CRITICAL, wall)
            log.warning("state stream lost at sim t=%.3f s", self.last_t or 0.0)
        if not self.state_live:
            self.clock += wall - self.last_wall
            self.last_wall = wall
            if vehicle is not None:
                vehicle.poll(self.view(self.clock), wall)
                vehicle.stream(self.view(self.clock), wall)
