"""Commander: arming and the modes, as a pure state machine on sim time.

It decides *where* the vehicle should be (a :class:`Guidance`: target position, heading,
and whether motors are off, idling or flying); the controller (:mod:`autopilot.control`)
decides *how*. Behaviour follows PX4 where clients rely on it (MAVLINK.md):

- a finished AUTO.TAKEOFF holds in AUTO.LOITER at the takeoff altitude;
- AUTO.LAND descends at ``land_speed``, detects touchdown and disarms ``disarm_land_delay``
  seconds later; an armed vehicle that never takes off disarms after ``disarm_preflight``;
- AUTO.RTL climbs to ``rtl_alt`` (if lower), flies home, lands;
- OFFBOARD flies the external setpoint stream (:mod:`~autopilot.guidance.offboard`) and can
  only be entered while setpoints stream;
- AUTO.MISSION flies the mission through :class:`~autopilot.guidance.navigator.Navigator`;
  arming in AUTO.MISSION starts it (QGC's order), on the ground it takes off first;
- DO_REPOSITION holds (AUTO.LOITER) at a new position;
- a takeoff or mode request while disarmed is accepted and flown once armed (QGC's order).

Failsafes are detected by :mod:`~autopilot.guidance.failsafe`; the commander applies the
action they return (:meth:`Commander.apply`). Positions are NWU [m], headings the paper's
psi [rad]; all times are sim seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

from autopilot.guidance.failsafe import Action, Failsafes, FailsafeSettings, Trigger
from autopilot.guidance.injection import Injection, InjectionError, InjectionSettings
from autopilot.guidance.manual import ManualFlight, ManualSettings, Sticks
from autopilot.guidance.modes import Mode
from autopilot.guidance.navigator import ROI_NEXT_WAYPOINT, MissionState, NavContext, Navigator
from autopilot.guidance.offboard import NONE3, Offboard, Setpoint
from autopilot.guidance.orbit import YAW_UNCHANGED, Orbit
from autopilot.params.spec import param
from sil_contract.state import REST, State


NOT_ARMABLE = (Mode.RTL, Mode.LAND, Mode.ORBIT)  # PX4's mode_req_prevent_arming (TERMINATION: re-armable here)


class Motors(Enum):
    OFF = 0  # disarmed: rotors stopped
    IDLE = 1  # armed on the ground, nothing to fly yet: rotors at w_min
    FLY = 2  # the controller flies


@dataclass(frozen=True)
class Guidance:
    """What to fly this control step."""

    pos: tuple  # target position (x, y, z) NWU [m]
    yaw: float | None  # heading psi [rad]; None = face the target (eq. 42)
    motors: Motors
    vel: tuple | None = None  # velocity feedforward NWU [m/s]; None = reference model
    acc: tuple | None = None  # acceleration feedforward NWU [m/s^2]; None = reference model
    speed: float | None = None  # horizontal reference speed cap [m/s] (set by the commander)
    yaw_rate: float | None = None  # the heading's rate [rad/s], fed forward (an orbit's turn)
    # the inner loop only (attitude offboard, manual modes): attitude (phi, theta, psi) [rad]
    # with Euler-rate feedforward, and a collective thrust (fraction of full thrust) or, when
    # thrust is None, the altitude loop toward z_ref = (z, z', z'') [m, m/s, m/s^2]
    att: tuple | None = None
    rates: tuple | None = None
    thrust: float | None = None
    z_ref: tuple | None = None


class Rejected(Exception):
    """A request refused now; the message is the STATUSTEXT sent to the ground."""


class Unsupported(Rejected):
    """Not something this vehicle does (MAV_RESULT_UNSUPPORTED), with the reason."""


class NotNow(Rejected):
    """Refused for now, possible later (MAV_RESULT_TEMPORARILY_REJECTED): e.g. a manual mode
    requested before any MANUAL_CONTROL arrived (PX4's mode requirements)."""


@dataclass(frozen=True)
class Settings:
    """The commander's parameters (PX4 names); the two plain fields are fixed choices."""

    takeoff_alt: float = param("MIS_TAKEOFF_ALT", 2.5, 0.2, 100.0, "m", "takeoff altitude above home")
    land_speed: float = param("MPC_LAND_SPEED", 0.7, 0.1, 5.0, "m/s", "AUTO.LAND descent speed")
    rtl_alt: float = param("RTL_RETURN_ALT", 5.0, 0.5, 500.0, "m",
                           "RTL return altitude above home (PX4: 60)")
    acceptance_radius: float = param("NAV_ACC_RAD", 0.3, 0.05, 50.0, "m", "waypoint acceptance radius")
    disarm_land_delay: float = param("COM_DISARM_LAND", 2.0, 0.0, 30.0, "s", "disarm this long after landing")
    disarm_preflight: float = param("COM_DISARM_PRFLT", 10.0, 0.0, 300.0, "s",
                                    "disarm when armed without takeoff")
    cruise_speed: float = param("MPC_XY_CRUISE", 2.0, 0.1, 20.0, "m/s",
                                "mission cruise speed, capped by MPC_XY_VEL_MAX")
    xy_vel_max: float = param("MPC_XY_VEL_MAX", 2.0, 0.1, 20.0, "m/s",
                              "horizontal speed cap of every mode (the reference model's)")
    rtl_type: int = param("RTL_TYPE", 0, 0, 3, "", "RTL destination: 0 closest of home and rally "
                          "points, 1 the closest rally point (home without one); 2, 3 (mission "
                          "landing) fly as 0", integer=True)
    orbit_rad_max: float = param("MC_ORBIT_RAD_MAX", 100.0, 1.0, 10000.0, "m",
                                 "largest orbit radius (PX4: 1000)")
    orbit_yaw_mode: int = param("MC_ORBIT_YAW_MOD", 0, 0, 4, "", "orbit yaw when DO_ORBIT says "
                                "unchanged: 0 front to centre, 1 initial heading, 2 uncontrolled, "
                                "3 tangent, 4 RC (held)", integer=True)
    takeoff_accept: float = 0.10  # altitude error at which a takeoff is done [m]
    offboard_z_speed: float = 1.0  # a position-only z among feedforward axes moves this fast [m/s]


@dataclass
class Events:
    """What happened since the last :meth:`Commander.drain`, for the ground."""

    texts: list[str] = field(default_factory=list)  # STATUSTEXT
    reached: list[int] = field(default_factory=list)  # MISSION_ITEM_REACHED seqs
    mission_changed: bool = False  # MISSION_CURRENT is due (current item or state changed)


class Commander:
    """Arming and mode logic for one vehicle."""

    def __init__(self, settings: Settings | None = None, failsafe: FailsafeSettings | None = None,
                 manual: ManualSettings | None = None, injection: InjectionSettings | None = None):
        self.settings = settings or Settings()
        self.failsafes = Failsafes(failsafe or FailsafeSettings())
        self.manual_settings = manual or ManualSettings()
        self.sticks = Sticks()  # the latest MANUAL_CONTROL
        self.manual = ManualFlight()
        self.climb_limits = (1.5, 1.0)  # MPC_Z_VEL_MAX_UP / _DN [m/s] (set from the controller's)
        self.injection = Injection()  # failures injected (MAV_CMD_INJECT_FAILURE)
        self.injection_settings = injection or InjectionSettings()
        self.pos_valid = True  # the sample's horizontal position is measured (not a GPS loss)
        self._descend = False  # LAND without position: level descent (PX4's DESCEND)
        self.offboard = Offboard()
        self.nav = Navigator()
        self.armed = False
        self.mode = Mode.LOITER
        self.home: tuple | None = None  # NWU position of home (set at first state, at arming)
        self.state: State = REST  # latest vehicle state (the estimate the controllers see)
        self.landed = True
        self.t = 0.0  # latest sim time
        self._events: list[str] = []  # STATUSTEXT since the last drain
        self._hold: tuple = (0.0, 0.0, 0.0)  # position held in LOITER/POSCTL
        self._hold_yaw = 0.0
        self._hold_speed: float | None = None  # DO_REPOSITION speed [m/s]
        self._takeoff_target: tuple | None = None
        self._takeoff_rel: float | None = None  # requested takeoff altitude above home [m]
        self._land_xy: tuple = (0.0, 0.0)
        self._land_z = 0.0  # descending altitude reference in LAND
        self._rtl_phase = 0  # 0 climb, 1 return, 2 land
        self._rtl_dest: tuple = (0.0, 0.0)  # x/y RTL returns to and lands at (home or a rally point)
        self.rally: tuple = ()  # rally points ((x, y), ...) NWU (mission type RALLY)
        self.orbit_state: Orbit | None = None  # the orbit flown in Mode.ORBIT
        self.hover_thrust = 0.5  # collective thrust fraction that hovers (set from the model)
        self.failsafe_active = False  # a failsafe's action is in effect (until the pilot takes over)
        self.terminated = False  # flight terminated (until armed again)
        self._paused_mode: Mode | None = None  # the mode DO_PAUSE_CONTINUE paused
        self._landed_since: float | None = None  # sim time the vehicle was first seen landed
        self._has_flown = False  # since arming
        self._mission_landing = False  # the mission's NAV_LAND is descending

    # --- what it knows ------------------------------------------------------------------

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
        """Where AUTO.LOITER / POSCTL hold (NWU [m])."""
        return self._hold

    @property
    def takeoff_target(self) -> tuple | None:
        """Where AUTO.TAKEOFF climbs to (NWU [m]); None until armed."""
        return self._takeoff_target

    @property
    def landing(self) -> bool:
        """Descending to land (EXTENDED_SYS_STATE LANDING)."""
        return self.mode is Mode.LAND or (self.mode is Mode.MISSION and self._mission_landing)

    # --- inputs -------------------------------------------------------------------------

    def configure(self, settings: Settings | None = None, failsafe: FailsafeSettings | None = None,
                  manual: ManualSettings | None = None,
                  injection: InjectionSettings | None = None) -> None:
        """New parameter values (the typed configure step)."""
        if settings is not None:
            self.settings = settings
        if failsafe is not None:
            self.failsafes.settings = failsafe
        if manual is not None:
            self.manual_settings = manual
        if injection is not None:
            self.injection_settings = injection

    def inject_failure(self, unit: int, kind: int, instance: int, state_live: bool) -> None:
        """MAV_CMD_INJECT_FAILURE (:mod:`autopilot.guidance.injection`); a motor failure in
        flight triggers COM_ACT_FAIL_ACT."""
        was_failed = self.injection.motor_failed
        try:
            text = self.injection.inject(unit, kind, instance, self.injection_settings, state_live)
        except InjectionError as e:
            cls = {"denied": Rejected, "unsupported": Unsupported, "later": NotNow}[e.kind]
            raise cls(str(e)) from None
        self._event(text)
        if self.injection.motor_failed and not was_failed and self.armed and not self.landed:
            self.apply(self.failsafes.motor_failure(text[len("Injected: "):]))
    def manual_input(self, sticks: Sticks, wall: float) -> None:
        """A MANUAL_CONTROL's sticks (:func:`autopilot.guidance.manual.decode`)."""
        self.sticks = sticks
        text = self.failsafes.manual_input(self.t, wall)
        if text:
            self._event(text)

    def manual_alive(self, wall: float | None) -> bool:
        return self.failsafes.manual_alive(self.t, wall)

    def on_state(self, t: float, X: State, landed: bool, pos_valid: bool = True) -> None:
        """The latest state sample (a :class:`State`, or any 12 floats in its order);
        ``pos_valid`` False: its horizontal position is not measured (GPS lost)."""
        self.t = t
        if pos_valid != self.pos_valid:
            self.pos_valid = pos_valid
            self._event("Position regained" if pos_valid else "Position lost (GPS)")
        self.state = X = X if type(X) is State else State.of(X)
        if self.home is None:
            self.home = X.pos
        if landed and not self.landed:
            self._landed_since = t
        elif not landed:
            self._landed_since = None
            if self.armed:
                self._has_flown = True
        self.landed = landed

    def arm(self, force: bool = False) -> None:
        """Arm on the ground; ``force`` (PX4's force-arm, param2 21196) arms in the air too."""
        if self.armed:
            return
        if not self.landed and not force:
            raise Rejected("Arming denied: not landed")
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
        warning = self.failsafes.check_fence_home(self.home)
        if warning:
            self._event(warning)
        self._enter(self.mode)  # re-capture targets from where the vehicle stands now
        self._event("Armed by external command")

    def disarm(self, force: bool = False) -> None:
        if not self.armed:
            return
        if not self.landed and not force:
            raise Rejected("Disarming denied: not landed (use force to kill)")
        self.armed = False
        self._event("Disarmed" + (" (kill)" if force and not self.landed else ""))
        self._after_disarm()

    def _after_disarm(self) -> None:
        """Disarmed in a mode PX4 cannot arm in (RTL, LAND, ORBIT): back to Hold, so the next
        arm does not climb back out (PX4's user mode intention falls back the same way)."""
        if self.mode in NOT_ARMABLE:
            self._leave(self.mode)
            self.mode = Mode.LOITER
            self._event("Mode AUTO.LOITER")

    def set_mode(self, mode: Mode, wall: float | None = None) -> None:
        """A mode requested from the ground (the pilot takes over a deferred failsafe)."""
        self._check_mode(mode, wall)
        self.failsafes.pilot_took_over()
        self.failsafe_active = False
        if mode is not self.mode:
            if mode is Mode.TAKEOFF:
                self._takeoff_rel = None  # the mode without a command: MIS_TAKEOFF_ALT
            self._enter(mode)
            self._event(f"Mode {mode.px4_name}")

    def _check_mode(self, mode: Mode, wall: float | None) -> None:
        """Refuse a mode that cannot be flown now (:class:`Rejected`)."""
        if mode is Mode.TERMINATION:
            raise Rejected("Mode TERMINATION denied: only a failsafe terminates")
        if mode is Mode.ORBIT and self.mode is not Mode.ORBIT:
            raise Rejected("Mode ORBIT denied: start an orbit with MAV_CMD_DO_ORBIT")
        if mode.manual and not self.manual_alive(wall):
            raise NotNow(f"Switching to {mode.px4_name} denied: no manual control")
        if not self.pos_valid and mode not in (Mode.ALTCTL, Mode.STABILIZED, Mode.LAND, Mode.OFFBOARD):
            raise NotNow(f"Switching to {mode.px4_name} denied: no position")
        if mode is Mode.MISSION and not self.nav.items:
            raise Rejected("AUTO.MISSION denied: no mission uploaded")
        if mode is Mode.OFFBOARD and not self.offboard_alive(wall):
            raise Rejected("Switching to OFFBOARD denied: no setpoint stream")
        if mode is Mode.RTL and self.home is None:
            raise Rejected("RTL denied: no home position")

    def takeoff(self, alt_rel: float | None) -> None:
        """Climb to ``alt_rel`` metres above home (None: MIS_TAKEOFF_ALT)."""
        alt = self.settings.takeoff_alt if alt_rel is None else alt_rel
        if not (math.isfinite(alt) and alt > 0.0):
            raise Rejected(f"Takeoff denied: altitude {alt} m is not above home")
        home_z = self.home[2] if self.home else 0.0
        self._takeoff_target = (self.pos[0], self.pos[1], home_z + alt)
        self._takeoff_rel = alt  # kept for a takeoff requested while disarmed (QGC, MAVProxy)
        if self.mode is not Mode.TAKEOFF:
            self._leave(self.mode)
            self.mode = Mode.TAKEOFF
            self._event("Mode AUTO.TAKEOFF")
        self._hold_yaw = self.psi

    def land(self) -> None:
        if self.mode is not Mode.LAND:
            self._enter(Mode.LAND)
            self._event("Mode AUTO.LAND")

    def offboard_setpoint(self, pos: tuple, yaw: float | None, wall: float, vel: tuple = NONE3,
                          acc: tuple = NONE3, yaw_rate: float | None = None,
                          stamp: float | None = None) -> None:
        """A new offboard target (refused outside the geofence); see :meth:`Offboard.accept`."""
        self.check_target(pos)
        self.offboard.accept(pos, yaw, self.t, wall, vel, acc, yaw_rate, stamp)

    def offboard_attitude(self, target, wall: float) -> None:
        """A SET_ATTITUDE_TARGET (:class:`~autopilot.guidance.offboard.AttitudeTarget`)."""
        self.offboard.accept_attitude(target, self.t, wall)

    def reposition(self, pos: tuple, yaw: float | None, speed: float | None = None) -> None:
        """DO_REPOSITION: hold at ``pos`` (NWU; None items keep the current value).

        All None is QGC's pause: hold where the vehicle is. Otherwise a None item keeps the
        *setpoint* when already holding (QGC's change altitude keeps the held x/y, as PX4
        keeps its setpoint's lat/lon), the current position in any other mode."""
        if not self.armed or self.landed:
            raise Rejected("Reposition denied: not flying")
        self.check_target(pos)
        keep = self._hold if self.mode is Mode.LOITER and any(v is not None for v in pos) else self.pos
        tgt = tuple(keep[i] if pos[i] is None else pos[i] for i in range(3))
        if self.mode is not Mode.LOITER:
            self._enter(Mode.LOITER)
            self._event("Mode AUTO.LOITER")
        self.failsafes.hold_ended()
        self._hold = tgt
        self._hold_yaw = self.psi if yaw is None else yaw
        self._hold_speed = speed
        self._event("Reposition" if tgt != self.pos else "Pause: holding")

    def orbit(self, centre: tuple | None, z: float | None, radius: float | None,
              speed: float | None, yaw_mode: int | None) -> None:
        """MAV_CMD_DO_ORBIT: circle ``centre`` (x, y NWU) at altitude ``z`` (NWU), ``radius``
        [m] (> 0 clockwise) and tangential ``speed`` [m/s]; None keeps the current orbit's
        value (or PX4's defaults: here, 1 m, 1 m/s, MC_ORBIT_YAW_MOD)."""
        if not self.armed or self.landed:
            raise Rejected("Orbit denied: not flying")
        old = self.orbit_state if self.mode is Mode.ORBIT else None
        if radius is None:
            radius = old.signed_radius if old else 1.0
        if speed is None:
            speed = old.speed if old else 1.0
        if not 1.0 <= abs(radius) <= self.settings.orbit_rad_max:
            raise Rejected(f"Orbit denied: radius {abs(radius):g} m outside 1..{self.settings.orbit_rad_max:g} m")
        if not 0.0 < abs(speed) <= 50.0:
            raise Rejected(f"Orbit denied: velocity {speed:g} m/s")
        if yaw_mode is None or yaw_mode == YAW_UNCHANGED:
            yaw_mode = old.yaw_mode if old else self.settings.orbit_yaw_mode
        if not 0 <= yaw_mode <= 4:
            raise Rejected(f"Orbit denied: yaw behaviour {yaw_mode} unknown")
        if centre is None:
            centre = old.centre if old else (self.pos[0], self.pos[1])
        if z is None:
            z = old.z if old else self.pos[2]
        if self.home is not None and z < self.home[2] + 0.5:
            raise Rejected("Orbit denied: altitude below home")
        self.check_target((centre[0], centre[1], z))
        self.orbit_state = Orbit.start(centre, z, radius, speed, yaw_mode, self.pos, self.psi)
        if self.mode is not Mode.ORBIT:
            self._enter(Mode.ORBIT)
            self._event("Mode ORBIT")

    def set_roi(self, roi) -> None:
        """Region of interest: (x, y, z) NWU to face, :data:`ROI_NEXT_WAYPOINT` (with a yaw
        offset [rad]: ``(ROI_NEXT_WAYPOINT, offset)``), or None (a hold keeps the heading the
        ROI gave it)."""
        if roi is None and self.nav.roi is not None:
            self._hold_yaw = self.psi
        self.nav.roi = roi

    def pause(self) -> None:
        """DO_PAUSE_CONTINUE 0: hold here; continue resumes the mode paused."""
        mode = self.mode
        self.reposition((None, None, None), None)
        if mode is not Mode.LOITER:
            self._paused_mode = mode

    def resume(self) -> None:
        """DO_PAUSE_CONTINUE 1: back to the mode the pause interrupted."""
        mode, self._paused_mode = self._paused_mode, None
        if mode is None or self.mode is not Mode.LOITER:
            raise Rejected("Continue denied: nothing paused")
        self.set_mode(mode)

    def set_geofence(self, fence) -> None:
        """A new uploaded fence (:class:`~autopilot.guidance.geofence.Fence`, NWU shapes)."""
        warning = self.failsafes.set_fence(fence, self.home)
        if warning:
            self._event(warning)

    def set_rally(self, points: tuple) -> None:
        """New rally points ((x, y), ...) NWU; an RTL under way keeps its destination."""
        self.rally = tuple(points)

    def rtl_destination(self) -> tuple:
        """Where RTL lands (x, y), as PX4's ``findRtlDestination`` (1.15): RTL_TYPE 0 the
        closest of home and the rally points, 1 the closest rally point (home if none);
        rally points within 10 m of home are ignored, and one must be closer by more than
        2 m than the best so far."""
        home = self.home or self.pos
        here = self.pos
        best, best_d = (home[0], home[1]), math.hypot(here[0] - home[0], here[1] - home[1])
        prefer_rally = self.settings.rtl_type == 1
        first = True
        for x, y in self.rally:
            if math.hypot(x - home[0], y - home[1]) < 10.0:
                continue
            d = math.hypot(here[0] - x, here[1] - y)
            if (prefer_rally and first) or d < best_d - 2.0:
                best, best_d, first = (x, y), d, False
        return best

    def change_speed(self, speed: float | None) -> None:
        """DO_CHANGE_SPEED as a command: mission and reposition speed [m/s]; None = cruise."""
        self.nav.speed = speed
        self._hold_speed = speed

    def mission_changed(self, items: list) -> None:
        """A new (or cleared) mission: AUTO.MISSION holds if its mission went away."""
        self.nav.set_mission(items)
        if self.mode is Mode.MISSION:
            if items:
                self.nav.start()
            else:
                self._enter(Mode.LOITER)
                self._event("Mission cleared: Mode AUTO.LOITER")

    def set_mission_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT; False (and MISSION_CURRENT resent
        unchanged) for an item that does not exist."""
        if self.nav.set_current(seq):
            return True
        self.nav.changed = True
        return False

    def offboard_alive(self, wall: float | None) -> bool:
        """Setpoints arrive (COM_OF_LOSS_T, of sim time or of wall time)."""
        return self.offboard.alive(self.t, wall, self.failsafes.settings.offboard_loss_timeout)

    def check_target(self, pos: tuple) -> None:
        """Refuse a target outside the fence (setpoints, reposition)."""
        why = self.failsafes.fence_violation(pos, self.home)
        if why is not None:
            raise Rejected(f"Target outside geofence: {why}")

    def gcs_heartbeat(self, wall: float) -> None:
        """A ground station's HEARTBEAT arrived (any link)."""
        text = self.failsafes.gcs_heartbeat(self.t, wall)
        if text:
            self._event(text)

    def on_battery(self, remaining: float) -> None:
        """The battery's remaining charge (0..1, NaN = unknown) from the latest sample."""
        trigger = self.failsafes.battery(remaining, self.armed and not self.landed)
        if trigger is not None:
            self.apply(self.failsafes.defer(trigger, self.t))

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
        self._takeoff_target = None
        self.mode = Mode.LOITER
        self._event("Simulator restarted: " + ("disarmed, " if was_armed else "") + "home reset")

    # --- failsafe actions -------------------------------------------------------------------

    def apply(self, trigger: Trigger) -> None:
        """Carry out a failsafe's action: a mode, a warning, or motors off."""
        action, why = trigger.action, trigger.reason
        if action is Action.NONE:
            return
        if action is Action.WARN:
            self._event(why)
            return
        self.failsafe_active = True
        if action in (Action.TERMINATE, Action.DISARM):  # motors off, the vehicle falls
            self.armed = False
            self._leave(self.mode)
            if action is Action.TERMINATE:
                self.terminated = True
                self.mode = Mode.TERMINATION
            self._event(f"{why}, " + ("flight terminated" if action is Action.TERMINATE else "disarmed"))
            self._after_disarm()
            return
        if action in (Action.POSCTL, Action.ALTCTL, Action.STABILIZED):
            if self.manual_alive(None) and not self.failsafes.manual_lost:
                mode = {Action.POSCTL: Mode.POSCTL, Action.ALTCTL: Mode.ALTCTL,
                        Action.STABILIZED: Mode.STABILIZED}[action]
                if self.mode is not mode:
                    self._enter(mode)
                self._event(f"{why}, Mode {mode.px4_name}")
                return
            # no sticks: the manual-control loss action (PX4's mode fallback)
            self.apply(Trigger(self.failsafes.settings.rc_loss_action, f"{why}, no manual control"))
            return
        target = {Action.HOLD: Mode.LOITER, Action.RTL: Mode.RTL, Action.LAND: Mode.LAND}[action]
        if target is Mode.RTL and self.home is None:
            target = Mode.LAND
        if self.mode is not target:
            hold_since = self.failsafes.hold_since
            self._enter(target)  # entering resets the failsafe hold; an offboard-loss hold keeps it
            self.failsafes.hold_since = hold_since if target is Mode.LOITER else None
        self._event(f"{why}, Mode {target.px4_name}")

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

    def _event(self, text: str) -> None:
        self._events.append(text)

    # --- mode logic ---------------------------------------------------------------------

    def _leave(self, old: Mode) -> None:
        if old is Mode.MISSION:
            self.nav.pause()
        self.failsafes.hold_ended()

    def _enter(self, mode: Mode) -> None:
        self._leave(self.mode)
        self.mode = mode
        self._hold_speed = None
        if mode is Mode.LOITER:
            self._hold, self._hold_yaw = self.pos, self.psi
        elif mode.manual:
            self._hold, self._hold_yaw = self.pos, self.psi
            self.manual.reset(self.pos, self.psi)
        elif mode is Mode.LAND:
            self._descend = False
            self._land_xy, self._land_z, self._hold_yaw = (self.pos[0], self.pos[1]), self.pos[2], self.psi
        elif mode is Mode.RTL:
            self._rtl_phase, self._hold_yaw = 0, self.psi
            self._hold = self.pos
            self._rtl_dest = self.rtl_destination()
            if self._rtl_dest != ((self.home or self.pos)[0], (self.home or self.pos)[1]):
                self._event("RTL: landing at rally point %.1f, %.1f" % self._rtl_dest)
        elif mode is Mode.TAKEOFF:
            self._hold_yaw = self.psi
            if self._takeoff_target is None or self.landed:
                self._takeoff_target = None  # computed when armed, from where it stands then
        elif mode is Mode.MISSION:
            self._mission_landing = False
            self._hold, self._hold_yaw = self.pos, self.psi
            if self.armed:
                self.nav.start()
        elif mode is Mode.OFFBOARD:
            self.offboard.enter(self.pos, self.state.vel, self.psi, self.state.att)

    def update(self, dt: float, wall: float | None = None) -> Guidance:
        """Advance one control period; returns what to fly (its ``speed`` always set)."""
        g = self._update(dt, wall)
        if g.speed is None:
            g = replace(g, speed=self.settings.xy_vel_max)
        return g

    def _update(self, dt: float, wall: float | None) -> Guidance:
        s = self.settings
        if not self.armed:
            return Guidance(self.pos, self.psi, Motors.OFF)
        if not self.landed:
            for trigger in self.failsafes.check(self.t, wall, self.pos, self.home):
                self.apply(trigger)
            trigger = self.failsafes.manual_check(self.t, wall, self.mode)
            if trigger is not None:
                self.apply(self.failsafes.defer(trigger, self.t))
            trigger = self.failsafes.attitude_check(self.t, self.state.phi, self.state.theta)
            if trigger is not None:
                self.apply(trigger)
            if not self.pos_valid:
                self._position_lost()
            trigger = self.failsafes.due(self.t)
            if trigger is not None:
                self.apply(trigger)
        if not self.armed:  # terminated
            return Guidance(self.pos, self.psi, Motors.OFF)
        g = self._guidance(dt, wall)
        if self.landed and g.motors is Motors.FLY and g.att is None and g.pos[2] <= self.pos[2] + 0.05:
            g = Guidance(self.pos, self.psi, Motors.IDLE)  # nothing above us to fly to
        if self.landed and g.motors is Motors.IDLE and self._landed_since is not None:
            delay = s.disarm_land_delay if self._has_flown else s.disarm_preflight
            if self.t - self._landed_since >= delay:
                self.armed = False
                self._leave(self.mode)
                self._event("Disarmed: " + ("landed" if self._has_flown else "no takeoff"))
                self._after_disarm()
                return Guidance(self.pos, self.psi, Motors.OFF)
        return g

    def _guidance(self, dt: float, wall: float | None) -> Guidance:
        s = self.settings
        mode = self.mode
        if mode is Mode.TAKEOFF:
            if self._takeoff_target is None:
                home_z = self.home[2] if self.home else 0.0
                alt = s.takeoff_alt if self._takeoff_rel is None else self._takeoff_rel
                self._takeoff_target = (self.pos[0], self.pos[1], home_z + alt)
            tgt = self._takeoff_target
            if not self.landed and abs(self.pos[2] - tgt[2]) < s.takeoff_accept \
                    and abs(self.state.dz) < 0.2:
                self.mode = Mode.LOITER
                self._hold = tgt
                self._event("Takeoff complete: Mode AUTO.LOITER")
            return Guidance(tgt, self._hold_yaw, Motors.FLY)
        if mode.manual:
            return self._manual(dt)
        if mode is Mode.LOITER:
            trigger = self.failsafes.hold_expired(self.t)
            if trigger is not None:
                self.apply(trigger)
                return self._land(dt)
            return Guidance(self._hold, self._roi_yaw(self._hold_yaw), Motors.FLY,
                            speed=self._speed(self._hold_speed))
        if mode is Mode.LAND:
            return self._land(dt)
        if mode is Mode.RTL:
            return self._rtl(dt)
        if mode is Mode.OFFBOARD:
            if not self.offboard_alive(wall):
                self.apply(self.failsafes.offboard_lost(self.t))
                return self._guidance(dt, wall) if self.mode is not Mode.OFFBOARD else \
                    Guidance(self._hold, self._hold_yaw, Motors.FLY)
            if self.offboard.attitude_mode:
                att, ff, thrust = self.offboard.fly_attitude(dt, self.hover_thrust)
                return Guidance(self.pos, att[2], Motors.FLY, att=att, rates=ff, thrust=thrust)
            pos, yaw, vel, acc = self.offboard.fly(self.t, dt, s.xy_vel_max, s.offboard_z_speed)
            return Guidance(pos, yaw, Motors.FLY, vel=vel, acc=acc)
        if mode is Mode.MISSION:
            return self._mission(dt)
        if mode is Mode.ORBIT and self.orbit_state is not None:
            o = self.orbit_state
            tgt, vel, acc, yaw = o.step(self.pos, dt, s.xy_vel_max, 2.0)
            return Guidance(tgt, yaw, Motors.FLY, vel=vel, acc=acc, yaw_rate=o.yaw_rate)
        return Guidance(self.pos, self.psi, Motors.FLY)

    def _position_lost(self) -> None:
        """No horizontal position: a mode that needs it falls to ALTCTL with live sticks, else
        descends level and lands (PX4's DESCEND, reported AUTO.LAND)."""
        if not self.armed or self.mode in (Mode.ALTCTL, Mode.STABILIZED, Mode.TERMINATION):
            return
        if self.mode is Mode.OFFBOARD and self.offboard.attitude_mode:
            return
        if self.mode is Mode.LAND and self._descend:
            return
        self.failsafe_active = True
        if self.manual_alive(None) and not self.failsafes.manual_lost:
            self._enter(Mode.ALTCTL)
            self._event("Failsafe: no position, Mode ALTCTL")
            return
        self._enter(Mode.LAND)
        self._descend = True
        self._event("Failsafe: no position, descending: Mode AUTO.LAND")

    def _manual(self, dt: float) -> Guidance:
        """POSCTL / ALTCTL / STABILIZED from the sticks (:mod:`autopilot.guidance.manual`);
        sticks lost: centred (the loss failsafe decides what follows)."""
        ms, mf = self.manual_settings, self.manual
        sticks = self.sticks if not self.failsafes.manual_lost else Sticks()
        if self.landed and sticks.throttle <= ms.hold_dz:
            mf.reset(self.pos, self.psi)  # on the ground without throttle: nothing to fly yet
            return Guidance(self.pos, self.psi, Motors.IDLE)
        if self.mode is Mode.POSCTL:
            pos, vel, acc, yaw, rate = mf.posctl(sticks, ms, dt, self.climb_limits, self.settings.xy_vel_max)
            return Guidance(pos, yaw, Motors.FLY, vel=vel, acc=acc, yaw_rate=rate)
        if self.mode is Mode.ALTCTL:
            att, ff, z_ref = mf.altctl(sticks, ms, dt, self.climb_limits)
            return Guidance(self.pos, att[2], Motors.FLY, att=att, rates=ff, z_ref=z_ref)
        att, ff, thrust = mf.stabilized(sticks, ms, dt, self.hover_thrust)
        return Guidance(self.pos, att[2], Motors.FLY, att=att, rates=ff, thrust=thrust)

    def _speed(self, want: float | None) -> float:
        """Horizontal reference speed cap: ``want`` (or cruise), never above MPC_XY_VEL_MAX."""
        s = self.settings
        return min(s.xy_vel_max, want if want and want > 0 else s.cruise_speed)

    def _mission(self, dt: float) -> Guidance:
        s = self.settings
        home = self.home or self.pos
        if self.nav.state is MissionState.COMPLETE and self._mission_landing:
            return self._land(dt)
        out = self.nav.step(NavContext(self.t, self.pos, self.psi, self.landed, home,
                                       s.takeoff_alt, s.acceptance_radius))
        if out.rtl:
            self._enter(Mode.RTL)
            self._event("Mission: Mode AUTO.RTL")
            return self._rtl(dt)
        if out.land:
            if not self._mission_landing:
                self._mission_landing = True
                self._land_xy, self._land_z = (out.pos[0], out.pos[1]), self.pos[2]
                self._hold_yaw = self.psi
            return self._land(dt)
        self._mission_landing = False
        return Guidance(out.pos, self._roi_yaw(out.yaw, out.pos), Motors.FLY,
                        speed=self._speed(out.speed or self.nav.speed))

    def _roi_yaw(self, yaw: float | None, next_wp: tuple | None = None) -> float | None:
        """The heading that faces the region of interest (missions and hold), else ``yaw``."""
        roi = self.nav.roi
        if roi is None:
            return yaw
        if roi[0] == ROI_NEXT_WAYPOINT:
            if next_wp is None:
                return yaw
            target, offset = next_wp, roi[1]
        else:
            target, offset = roi, 0.0
        dx, dy = target[0] - self.pos[0], target[1] - self.pos[1]
        if math.hypot(dx, dy) < 0.5:
            return yaw if yaw is not None else self._hold_yaw
        return math.remainder(math.atan2(dy, dx) + offset, 2 * math.pi)

    def _land(self, dt: float) -> Guidance:
        if self.landed:
            return Guidance(self.pos, self._hold_yaw, Motors.IDLE)
        # the altitude reference sinks at land_speed, never far below the vehicle
        self._land_z = max(self._land_z - self.settings.land_speed * dt, self.pos[2] - 1.0)
        if self._descend and not self.pos_valid:  # no position: level, the altitude loop alone
            return Guidance(self.pos, self._hold_yaw, Motors.FLY, att=(0.0, 0.0, self._hold_yaw),
                            rates=(0.0, 0.0, 0.0), z_ref=(self._land_z, -self.settings.land_speed, 0.0))
        return Guidance((self._land_xy[0], self._land_xy[1], self._land_z), self._hold_yaw, Motors.FLY)

    def _rtl(self, dt: float) -> Guidance:
        s = self.settings
        home = self.home or self.pos
        ret_z = max(home[2] + s.rtl_alt, self._hold[2])
        if self._rtl_phase == 0:
            tgt = (self._hold[0], self._hold[1], ret_z)
            if self.landed and not self.armed:
                return Guidance(self.pos, self.psi, Motors.OFF)
            if abs(self.pos[2] - ret_z) < s.acceptance_radius:
                self._rtl_phase = 1
            return Guidance(tgt, self._hold_yaw, Motors.FLY)
        if self._rtl_phase == 1:
            dest = self._rtl_dest
            tgt = (dest[0], dest[1], ret_z)
            if math.dist(self.pos, tgt) < s.acceptance_radius:
                self._rtl_phase = 2
                self._land_xy, self._land_z = dest, self.pos[2]
            return Guidance(tgt, None, Motors.FLY)
        return self._land(dt)
