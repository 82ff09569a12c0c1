"""One autopilot, independent of transport: a state sample in, rotor speeds out.

:class:`FlightStack` is what the autopilot process runs per lockstep exchange, and what an
in-process loop (tests, the lab, benchmarks) runs without Zenoh, so both fly the same code:

- :meth:`FlightStack.control`: one control step for one :class:`~sil_contract.bus.StateSample`
  (commander, then controller); deterministic given the sample and what the commander
  was told;
- :meth:`FlightStack.service`: MAVLink input and telemetry after that step (while the
  simulator integrates);
- :meth:`FlightStack.idle`: called when no sample came: state-stream watchdog, and MAVLink
  on the wall clock so ground stations still see the vehicle.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Callable

from autopilot.guidance.commander import Commander, Motors
from autopilot.control.cascade import Controller
from autopilot.control.estimator import StateFilter
from autopilot.control.pid import PidController
from autopilot.mavlink.vehicle import Vehicle
from sil_contract import bus
from sil_contract.mavudp import mavlink

log = logging.getLogger("autopilot")


CONTROLLERS = ("backstepping", "pid")


def make_controller(kind: str, airframe) -> Controller:
    """The flight controller by name: the paper's backstepping cascade or the PID baseline."""
    if kind == "backstepping":
        return Controller(airframe)
    if kind == "pid":
        return PidController(airframe)
    raise ValueError(f"unknown controller {kind!r} (one of {', '.join(CONTROLLERS)})")


class FlightStack:
    def __init__(self, vehicle: Vehicle, controller: Controller, state_timeout: float = 0.5,
                 script: Callable[[Commander, float, float], None] | None = None):
        self.vehicle = vehicle
        self.controller = controller
        self.estimator = StateFilter(controller.airframe)  # what the controllers see (noise)
        # sim-time-driven input to the commander (the lab's scripted flights), called per
        # sample with (commander, t, wall) after the state reached it, before it decides
        self.script = script
        self._last_answer: bus.ActuatorCommand | None = None
        self.state_timeout = state_timeout  # wall seconds without a sample = stream lost
        self._off = (0.0,) * 4
        self.last_t: float | None = None  # sim time of the previous sample [s]
        self.last_wall: float | None = None  # wall time of the previous sample [s]
        self.clock = 0.0  # telemetry clock: sim time while live, advanced by wall time while stale
        self.flying = False  # the controller is engaged (references initialised)
        self.dt_nominal = 0.004  # last regular control period [s]
        self.last_output = None  # ControlOutput of the last flying step
        self._rejected_reported = 0  # signing rejections already reported
        self._rejected_wall = 0.0  # wall time of that report

    def control(self, sample: bus.StateSample, wall: float) -> bus.ActuatorCommand:
        """One control step: the answer to ``sample``.

        A re-sent sample (same seq and time, e.g. the simulator repeating itself while the
        autopilot started) gets the same answer without stepping anything twice, so a run
        does not depend on how many repeats the transport delivered.
        """
        cmd, vehicle, controller = self.vehicle.cmd, self.vehicle, self.controller
        t = sample.t
        last = self._last_answer
        if last is not None and last.seq == sample.seq and last.t == t:
            return last
        last_t = self.last_t
        if last_t is None or not (0.0 < t - last_t <= 0.1):
            if last_t is not None and t <= last_t:
                log.warning("sim time went back (%.3f -> %.3f s): simulator restarted", last_t, t)
                cmd.new_world()
            self.flying = False  # resynchronise: references restart from the state
            dt = self.dt_nominal
        else:
            dt = t - last_t
            self.dt_nominal = dt
        self.last_t, self.last_wall = t, wall
        X = self.estimator.update(sample.x, sample.w, dt, sample.landed)
        cmd.on_state(t, X, sample.landed)
        if self.script is not None:
            self.script(cmd, t, wall)
        guidance = cmd.update(dt, wall)
        vehicle.guidance = guidance
        vehicle.X, vehicle.w = X, sample.w  # telemetry reports the estimate, as PX4
        vehicle.on_battery(sample.battery)
        if guidance.motors is Motors.FLY:
            self._speed_limit(guidance.speed if guidance.speed is not None else cmd.settings.xy_vel_max)
            if not self.flying:
                controller.reset(X)
                self.flying = True
            out = controller.update(X, sample.w, guidance.pos, guidance.yaw, dt,
                                    guidance.vel, guidance.acc, self.estimator.disturbance)
            self.last_output = out
            w = out.w
        else:
            self.flying = False
            w = (controller.airframe.w_min,) * 4 if guidance.motors is Motors.IDLE else self._off
        self._last_answer = bus.ActuatorCommand(sample.seq, t, w, cmd.armed)
        return self._last_answer

    def _speed_limit(self, v_xy: float) -> None:
        """The reference model's horizontal speed (mission cruise speed, DO_CHANGE_SPEED)."""
        lim = self.controller.limits
        if lim.v_xy_max != v_xy:
            self.controller.configure(limits=dataclasses.replace(lim, v_xy_max=v_xy))

    def service(self, wall: float) -> None:
        """MAVLink input and telemetry after a control step (sim-time rates)."""
        vehicle = self.vehicle
        if not vehicle.state_live:
            vehicle.state_live = True
            vehicle.statustext(None, "State stream from the simulator is live",
                               mavlink.MAV_SEVERITY_INFO, wall)
            log.info("state stream live at sim t=%.3f s", self.last_t)
        self.clock = self.last_t
        vehicle.poll(wall)
        vehicle.stream(self.last_t, wall)
        self._report_rejections(wall)

    def _report_rejections(self, wall: float) -> None:
        """STATUSTEXT (at most every 5 s) when MAVLink signing rejected packets."""
        if wall - self._rejected_wall < 5.0:
            return
        total = sum(lk.signing.rejected for lk in self.vehicle.links)
        if total > self._rejected_reported:
            self._rejected_wall = wall
            self._rejected_reported = total
            parts = [f"{lk.name} {lk.signing.rejected_unsigned}/{lk.signing.rejected_signature}/"
                     f"{lk.signing.rejected_replay}" for lk in self.vehicle.links]
            self.vehicle.statustext(None, "Signing rejected unsigned/bad/replay: " + ", ".join(parts),
                                    mavlink.MAV_SEVERITY_WARNING, wall)

    def idle(self, wall: float) -> None:
        """No sample arrived: watchdog, then MAVLink on the wall clock while stale."""
        vehicle = self.vehicle
        if self.last_wall is None:
            self.last_wall = wall
        if vehicle.state_live and wall - self.last_wall > self.state_timeout:
            vehicle.state_live = False
            vehicle.statustext(None, "State stream lost: simulator not answering",
                               mavlink.MAV_SEVERITY_CRITICAL, wall)
            log.warning("state stream lost at sim t=%.3f s", self.last_t or 0.0)
        if not vehicle.state_live:
            self.clock += wall - self.last_wall
            self.last_wall = wall
            vehicle.poll(wall)
            vehicle.stream(self.clock, wall)
