"""Commander: arming, the choice of mode and the failsafes' decision, as a pure state
machine on sim time.

It decides *where* the vehicle should be (a :class:`~autopilot.guidance.types.Guidance`);
the controller (:mod:`autopilot.control`) decides *how*. Each mode is a task
(:mod:`autopilot.guidance.tasks`, one module per mode, PX4's navigator modes and flight
tasks as the model): the commander checks a request against the task's ``can_enter``,
switches, and every control step asks :meth:`Failsafes.update
<autopilot.guidance.failsafe.Failsafes.update>` for the one failsafe decision, carries it
out, and runs the current task's ``step``. Behaviour follows PX4 where clients rely on it
(docs/mavlink.md): a takeoff or mode request while disarmed is accepted and flown once
armed (QGC's order); an armed vehicle that never takes off disarms after
``COM_DISARM_PRFLT``, a landed one ``COM_DISARM_LAND`` after touchdown.

Positions are NWU [m], headings the paper's psi [rad]; all times are sim seconds.
"""

from __future__ import annotations

from dataclasses import replace

from autopilot.control.cascade import Limits
from autopilot.guidance import actions, estimator_checks, tasks
from autopilot.guidance.failsafe import Failsafes, Trigger
from autopilot.guidance.failsafe_params import Action, FailsafeSettings
from autopilot.guidance.injection import Injection, InjectionError, InjectionSettings
from autopilot.guidance.manual import ManualSettings, Sticks
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import Navigator
from autopilot.guidance.offboard import NONE3, Offboard, Setpoint
from autopilot.guidance.types import Critical, Events, Guidance, Motors, NotNow, Rejected, Unsupported
from autopilot.guidance.settings import Settings, hover_thrust as model_hover_thrust
from sil_contract import airframe
from sil_contract.state import REST, State


NOT_ARMABLE = (Mode.RTL, Mode.LAND, Mode.ORBIT)  # PX4's mode_req_prevent_arming (TERMINATION: re-armable here)


def _declared_limits() -> tuple:
    """(climb limits [m/s], hover thrust fraction) from the declarations: MPC_Z_VEL_MAX_UP/_DN
    and the default airframe's nominal model (the parameters replace them, ``configure``)."""
    lim, model = Limits(), airframe.load()
    return (lim.v_up_max, lim.v_down_max), model_hover_thrust(model)


class Commander:
    """Arming and mode logic for one vehicle; ``ctx`` of its tasks and failsafes."""

    def __init__(self, settings: Settings | None = None, failsafe: FailsafeSettings | None = None,
                 manual: ManualSettings | None = None, injection: InjectionSettings | None = None,
                 climb_limits: tuple | None = None, hover_thrust: float | None = None):
        self.settings = settings or Settings()
        self.failsafes = Failsafes(failsafe or FailsafeSettings())
        self.manual_settings = manual or ManualSettings()
        self.injection_settings = injection or InjectionSettings()
        climb, hover = _declared_limits() if climb_limits is None or hover_thrust is None else (None, None)
        self.climb_limits = climb if climb_limits is None else climb_limits  # MPC_Z_VEL_MAX_UP/_DN [m/s]
        self.hover_thrust = hover if hover_thrust is None else hover_thrust  # hovers the nominal model
        self.sticks = Sticks()  # the latest MANUAL_CONTROL
        self.offboard = Offboard()  # the latest offboard setpoints
        self.nav = Navigator()  # the mission
        self.rally: tuple = ()  # rally points ((x, y), ...) NWU (mission type RALLY)
        self.injection = Injection()  # failures injected (MAV_CMD_INJECT_FAILURE)
        self.tasks = tasks.build()  # one task per mode, each with its own state
        self.mode = Mode.LOITER
        self.armed = False
        self.home: tuple | None = None  # NWU position of home (set at first state, at arming)
        self.state: State = REST  # latest vehicle state (the estimate the controllers see)
        self.landed = True
        self.pos_valid = True  # the sample's horizontal position is measured (not a GPS loss)
        self.arm_refusal: str | None = None  # why the estimator forbids arming now (None: it allows)
        self.pos_known = False  # the position has been valid once since start
        self.t = 0.0  # latest sim time
        self.wall: float | None = None  # wall time of the request or step being handled
        self.commanded_speed: float | None = None  # DO_CHANGE_SPEED / DO_REPOSITION, until the next mode
        self.failsafe_active = False  # a failsafe's action is in effect (until the pilot takes over)
        self.terminated = False  # flight terminated (until armed again)
        self._events: list[str] = []  # STATUSTEXT since the last drain
        self._landed_since: float | None = None  # sim time the vehicle was first seen landed
        self._has_flown = False  # since arming

    # --- what it knows ------------------------------------------------------------------

    @property
    def task(self):
        """The current mode's task."""
        return self.tasks[self.mode]

    @property
    def pos(self) -> tuple:
        return self.state.pos

    @property
    def psi(self) -> float:
        return self.state.psi

    @property
    def setpoint(self) -> Setpoint | None:
        """The latest offboard setpoint (None before the first)."""
        return self.offboard.setpoint

    @property
    def hold_position(self) -> tuple:
        """Where AUTO.LOITER holds (NWU [m])."""
        return self.tasks[Mode.LOITER].pos

    @property
    def orbit_state(self):
        """The orbit flown in (or last flown before leaving) Mode.ORBIT."""
        return self.tasks[Mode.ORBIT].orbit

    @property
    def landing(self) -> bool:
        """Descending to land (EXTENDED_SYS_STATE LANDING)."""
        return self.mode is Mode.LAND or (self.mode is Mode.MISSION and self.task.landing)

    def manual_alive(self, wall: float | None) -> bool:
        return self.failsafes.manual_alive(self.t, wall)

    def offboard_alive(self, wall: float | None) -> bool:
        """Setpoints arrive (COM_OF_LOSS_T, of sim time or of wall time)."""
        return self.offboard.alive(self.t, wall, self.failsafes.settings.offboard_loss_timeout)

    def check_target(self, pos: tuple) -> None:
        """Refuse a target outside the fence (setpoints, reposition, orbit)."""
        why = self.failsafes.fence_violation(pos, self.home)
        if why is not None:
            raise Rejected(f"Target outside geofence: {why}")

    # --- inputs -------------------------------------------------------------------------

    def configure(self, settings: Settings | None = None, failsafe: FailsafeSettings | None = None,
                  manual: ManualSettings | None = None, injection: InjectionSettings | None = None,
                  climb_limits: tuple | None = None, hover_thrust: float | None = None) -> None:
        """New parameter values (the typed configure step); None keeps a value."""
        if settings is not None:
            self.settings = settings
        if failsafe is not None:
            self.failsafes.settings = failsafe
        if manual is not None:
            self.manual_settings = manual
        if injection is not None:
            self.injection_settings = injection
        if climb_limits is not None:
            self.climb_limits = climb_limits
        if hover_thrust is not None:
            self.hover_thrust = hover_thrust

    def on_state(self, t: float, X: State, landed: bool, pos_valid: bool = True) -> None:
        """The latest state sample (a :class:`State`, or any 12 floats in its order);
        ``pos_valid`` False: its horizontal position is not measured (GPS lost)."""
        self.t = t
        if pos_valid != self.pos_valid:
            self.pos_valid = pos_valid
            if self.pos_known:  # an estimator's first valid position at start is no news
                self.event("Position regained" if pos_valid else "Position lost (GPS)")
        self.pos_known = self.pos_known or pos_valid
        self.state = X = X if type(X) is State else State.of(X)
        if self.home is None and pos_valid:  # PX4: home needs a valid position (an EKF's, once converged)
            self.home = X.pos
        if landed and not self.landed:
            self._landed_since = t
        elif not landed:
            self._landed_since = None
            if self.armed:
                self._has_flown = True
        self.landed = landed

    def on_battery(self, remaining: float) -> None:
        """The battery's remaining charge (0..1, NaN = unknown) from the latest sample."""
        self.failsafes.battery(remaining, self.armed and not self.landed)

    def manual_input(self, sticks: Sticks, wall: float) -> None:
        """A MANUAL_CONTROL's sticks (:func:`autopilot.guidance.manual.decode`)."""
        self.sticks = sticks
        text = self.failsafes.manual_input(self.t, wall)
        if text:
            self.event(text)

    def gcs_heartbeat(self, wall: float) -> None:
        """A ground station's HEARTBEAT arrived (any link)."""
        text = self.failsafes.gcs_heartbeat(self.t, wall)
        if text:
            self.event(text)

    def inject_failure(self, unit: int, kind: int, instance: int, state_live: bool) -> None:
        """MAV_CMD_INJECT_FAILURE (:mod:`autopilot.guidance.injection`); a motor failure in
        flight triggers COM_ACT_FAIL_ACT at the next step."""
        was_failed = self.injection.motor_failed
        try:
            text = self.injection.inject(unit, kind, instance, self.injection_settings, state_live)
        except InjectionError as e:
            cls = {"denied": Rejected, "unsupported": Unsupported, "later": NotNow}[e.kind]
            raise cls(str(e)) from None
        self.event(text)
        if self.injection.motor_failed and not was_failed and self.armed and not self.landed:
            self.failsafes.motor_failure(text[len("Injected: "):])

    def offboard_setpoint(self, pos: tuple, yaw: float | None, wall: float, vel: tuple = NONE3,
                          acc: tuple = NONE3, yaw_rate: float | None = None,
                          stamp: float | None = None) -> None:
        """A new offboard target (refused outside the geofence); see :meth:`Offboard.accept`."""
        self.check_target(pos)
        self.offboard.accept(pos, yaw, self.t, wall, vel, acc, yaw_rate, stamp)

    def offboard_attitude(self, target, wall: float) -> None:
        """A SET_ATTITUDE_TARGET (:class:`~autopilot.guidance.offboard.AttitudeTarget`)."""
        self.offboard.accept_attitude(target, self.t, wall)

    def set_geofence(self, fence) -> None:
        """A new uploaded fence (:class:`~autopilot.guidance.geofence.Fence`, NWU shapes)."""
        for text in self.failsafes.set_fence(fence, self.home, None if self.landed else self.pos):
            self.event(Critical(text))

    def set_rally(self, points: tuple) -> None:
        """New rally points ((x, y), ...) NWU; an RTL under way keeps its destination."""
        self.rally = tuple(points)

    def mission_changed(self, items: list) -> None:
        """A new (or cleared) mission: AUTO.MISSION holds if its mission went away."""
        self.nav.set_mission(items)
        if self.mode is Mode.MISSION:
            if items:
                self.nav.start()
            else:
                self.switch(Mode.LOITER, "Mission cleared: Mode AUTO.LOITER")

    def set_mission_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT; False (and MISSION_CURRENT resent
        unchanged) for an item that does not exist."""
        if self.nav.set_current(seq):
            return True
        self.nav.changed = True
        return False

    def new_world(self) -> None:
        """The simulator restarted (its clock went back): the vehicle is somewhere new.

        Nothing of the old flight applies: disarm, forget home and the offboard setpoint,
        hold (the next state sample sets home again).
        """
        was_armed = self.armed
        self.armed = False
        self.home = None
        self.offboard.clear()
        self.failsafes.reset()
        self.tasks[Mode.TAKEOFF].target = None
        self.tasks[Mode.LOITER].failsafe_since = None
        self.mode = Mode.LOITER
        self.event("Simulator restarted: " + ("disarmed, " if was_armed else "") + "home reset")

    # --- arming -------------------------------------------------------------------------

    def arm(self, force: bool = False, state_live: bool = True) -> None:
        """Arm on the ground; ``force`` (PX4's force-arm, param2 21196) arms in the air too
        and without state from the simulator (``state_live``)."""
        if not state_live and not force:
            raise Rejected("Arming denied: no state from the simulator")
        if self.armed:
            return
        if not self.landed and not force:
            raise Rejected("Arming denied: not landed")
        estimator_checks.check_arming(self, force)  # converged, and a position if the mode needs one
        if self.mode in NOT_ARMABLE and self.landed:
            raise Rejected(f"Arming denied: {self.mode.px4_name} is not armable")
        self.armed = True
        self._has_flown = not self.landed
        self._landed_since = self.t if self.landed else None
        self.home = self.pos
        self.failsafes.armed()
        self.failsafe_active = self.terminated = False
        if self.mode is Mode.TERMINATION:
            self.mode = Mode.LOITER
        for text in self.failsafes.check_fence_home(self.home):
            self.event(Critical(text))
        self.switch(self.mode)  # re-capture targets from where the vehicle stands now
        self.event("Armed by external command")

    def disarm(self, force: bool = False) -> None:
        if not self.armed:
            return
        if not self.landed and not force:
            raise Rejected("Disarming denied: not landed (use force to kill)")
        self.armed = False
        self.event("Disarmed" + (" (kill)" if force and not self.landed else ""))
        self.after_disarm()

    def after_disarm(self) -> None:
        """Disarmed in a mode PX4 cannot arm in (RTL, LAND, ORBIT): back to Hold, so the next
        arm does not climb back out (PX4's user mode intention falls back the same way)."""
        self.failsafes.disarmed()
        if self.mode in NOT_ARMABLE:
            self.task.leave(self)
            self.mode = Mode.LOITER
            self.event("Mode AUTO.LOITER")

    # --- modes --------------------------------------------------------------------------

    def switch(self, mode: Mode, text: str | None = None, enter: bool = True) -> None:
        """Make ``mode``'s task the current one (no checks: the caller made them); ``enter``
        False keeps the targets it already has; ``text`` is reported after."""
        self.task.leave(self)
        self.mode = mode
        if enter:
            self.commanded_speed = None
            self.task.enter(self)
        if text:
            self.event(text)

    def set_mode(self, mode: Mode, wall: float | None = None) -> None:
        """A mode requested from the ground (the pilot takes over a deferred failsafe)."""
        self.wall = wall
        task = self.tasks[mode]
        if mode is not Mode.LAND:
            self.failsafes.landing_lock(f"Switching to {mode.px4_name}")
        task.can_enter(self)
        self.failsafes.pilot_took_over()
        self.failsafe_active = False
        if mode is not self.mode:
            task.requested(self)
            self.switch(mode, f"Mode {mode.px4_name}")

    def takeoff(self, alt_rel: float | None) -> None:
        """NAV_TAKEOFF: climb to ``alt_rel`` metres above home (None: MIS_TAKEOFF_ALT)."""
        self.failsafes.landing_lock("Takeoff")
        self.tasks[Mode.TAKEOFF].command(self, alt_rel)

    def land(self) -> None:
        """NAV_LAND: AUTO.LAND here."""
        task = self.tasks[Mode.LAND]
        task.can_command(self)
        if self.mode is not Mode.LAND:
            self.switch(Mode.LAND, "Mode AUTO.LAND")

    def return_to_launch(self, wall: float | None = None) -> None:
        """NAV_RETURN_TO_LAUNCH: AUTO.RTL, only in flight."""
        self.tasks[Mode.RTL].can_command(self)
        self.set_mode(Mode.RTL, wall)

    def reposition(self, pos: tuple, yaw: float | None, speed: float | None = None) -> None:
        """DO_REPOSITION (:meth:`autopilot.guidance.tasks.hold.Hold.reposition`)."""
        self.failsafes.landing_lock("Reposition")
        self.tasks[Mode.LOITER].reposition(self, pos, yaw, speed)

    def change_altitude(self, z: float) -> None:
        """DO_CHANGE_ALTITUDE: hold at altitude ``z`` (NWU), x/y kept."""
        self.failsafes.landing_lock("Altitude change")
        self.tasks[Mode.LOITER].change_altitude(self, z)

    def pause(self) -> None:
        """DO_PAUSE_CONTINUE 0: hold here; continue resumes the mode paused."""
        self.failsafes.landing_lock("Pause")
        self.tasks[Mode.LOITER].pause(self)

    def resume(self) -> None:
        """DO_PAUSE_CONTINUE 1: back to the mode the pause interrupted."""
        self.failsafes.landing_lock("Continue")
        self.tasks[Mode.LOITER].resume(self)

    def orbit(self, centre: tuple | None, z: float | None, radius: float | None,
              speed: float | None, yaw_mode: int | None) -> None:
        """MAV_CMD_DO_ORBIT (:meth:`autopilot.guidance.tasks.orbit.OrbitTask.command`)."""
        self.failsafes.landing_lock("Orbit")
        self.tasks[Mode.ORBIT].command(self, centre, z, radius, speed, yaw_mode)

    def start_mission(self, first: int | None, wall: float | None = None, state_live: bool = True) -> None:
        """MISSION_START from item ``first`` (None: the current one) = AUTO.MISSION + arm, as PX4."""
        self.failsafes.landing_lock("Mission start")
        self.tasks[Mode.MISSION].check_start(self, first)
        if self.mode is Mode.MISSION and self.armed and first in (None, self.nav.current):
            return
        if not state_live or (self.arm_refusal is not None and not self.armed):  # nothing half-applied
            raise Rejected(f"Arming denied: {self.arm_refusal if state_live else 'no state from the simulator'}")
        if first is not None:
            self.set_mission_current(first)
        self.set_mode(Mode.MISSION, wall)
        self.arm()

    def change_speed(self, speed: float | None) -> None:
        """DO_CHANGE_SPEED as a command: mission and reposition speed [m/s]; None = cruise."""
        self.nav.speed = speed
        self.commanded_speed = speed

    def set_roi(self, roi) -> None:
        """Region of interest: (x, y, z) NWU to face, ``ROI_NEXT_WAYPOINT`` (with a yaw
        offset [rad]: ``(ROI_NEXT_WAYPOINT, offset)``), or None (the task keeps the heading
        the ROI gave it)."""
        if roi is None and self.nav.roi is not None:
            self.task.face(self.psi)
        self.nav.roi = roi

    def terminate(self, reason: str) -> None:
        """DO_FLIGHTTERMINATION: motors off now (armed only)."""
        if not self.armed:
            raise Rejected("Flight termination denied: not armed")
        actions.act(self, Trigger(Action.TERMINATE, reason))

    # --- the control step ---------------------------------------------------------------

    def update(self, dt: float, wall: float | None = None) -> Guidance:
        """Advance one control period; returns what to fly (its ``speed`` always set)."""
        g = self._update(dt, wall)
        if g.speed is None:
            g = replace(g, speed=self.settings.xy_vel_max)
        return g

    def _update(self, dt: float, wall: float | None) -> Guidance:
        s = self.settings
        self.wall = wall
        actions.carry_out(self, self.failsafes.update(self))
        if not self.armed:
            return Guidance(self.pos, self.psi, Motors.OFF)
        g = self.task.step(self, dt)
        if self.landed and g.motors is Motors.FLY and g.att is None and g.pos[2] <= self.pos[2] + 0.05:
            g = Guidance(self.pos, self.psi, Motors.IDLE)  # nothing above us to fly to
        if self.landed and g.motors is Motors.IDLE and self._landed_since is not None:
            delay = s.disarm_land_delay if self._has_flown else s.disarm_preflight
            if self.t - self._landed_since >= delay:
                self.armed = False
                self.task.leave(self)
                self.event("Disarmed: " + ("landed" if self._has_flown else "no takeoff"))
                self.after_disarm()
                return Guidance(self.pos, self.psi, Motors.OFF)
        return g

    # --- events ---------------------------------------------------------------------------

    def has_events(self) -> bool:
        """Whether :meth:`drain` has anything to give (cheap: asked every control step)."""
        nav = self.nav
        return bool(self._events or nav.events or nav.reached or nav.changed)

    def drain(self) -> Events:
        """Everything to tell the ground since the last call (the one place events are taken)."""
        nav = self.nav
        out = Events(self._events + nav.events, list(nav.reached), nav.changed)
        self._events, nav.events, nav.reached, nav.changed = [], [], [], False
        return out

    @property
    def events(self) -> list[str]:
        """The STATUSTEXTs not drained yet (read-only view, for tests and the lab)."""
        return self._events + self.nav.events

    def event(self, text: str) -> None:
        """Report ``text`` to the ground (STATUSTEXT)."""
        self._events.append(text)
