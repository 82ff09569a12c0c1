"""Failsafes: what triggers them, and the one decision taken per control step.

Every failsafe of the vehicle is detected here. Triggers that arrive by input (a battery
sample, a motor failure) are recorded; once per step :meth:`Failsafes.update` evaluates
every row of :data:`CHECKS` and returns one :class:`Decision`: the trigger whose action
ranks highest in :data:`PRECEDENCE` (PX4's order: an action further down takes precedence),
ties going to the row listed first. The commander only carries it out (a mode change, a
warning, or motors off). Pure and on sim time; wall time counts where a client's own clock
does (heartbeats and setpoint streams are sent on the wall clock: at ``--speed 0`` sim time
may run 20x faster).

The actions, PX4's numbering of them and the parameters are
:mod:`autopilot.guidance.failsafe_params`; the trigger/action/recovery matrix and the
precedence table are ``docs/failsafes.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

from autopilot.guidance.failsafe_params import (
    BATTERY_LEVELS, CBRK_FLIGHTTERM_OFF, RANK, RCL_EXCEPT_HOLD, RCL_EXCEPT_MISSION, RCL_EXCEPT_OFFBOARD, Action,
    FailsafeSettings)
from autopilot.guidance.geofence import Fence, screen
from autopilot.guidance.modes import Mode
from autopilot.guidance.types import NotNow


@dataclass(frozen=True)
class Trigger:
    """A failsafe that fired: what to do and why (the start of the STATUSTEXT)."""

    action: Action
    reason: str
    timed: bool = False  # a hold that lands after SIL_OBL_LAND_T (the offboard-loss hold)


@dataclass(frozen=True)
class Decision:
    """The one thing the failsafes decided this step: ``act`` (None: nothing), and every
    trigger that fired, in row order (the others are reported as warnings)."""

    act: Trigger | None = None
    fired: tuple = ()
    winner: Trigger | None = None  # the trigger of ``fired`` that ``act`` carries out


NOTHING = Decision()


@dataclass
class Failsafes:
    """The detectors; their state lives here, the commander applies what they return."""

    settings: FailsafeSettings = field(default_factory=FailsafeSettings)
    fence_breached: bool = False  # outside the fence, action taken (until back inside)
    gcs_seen: tuple | None = None  # (sim t, wall) of the last GCS heartbeat
    link_lost: bool = False  # data link declared lost (until a GCS heartbeat returns)
    battery_level: int = 0  # 0 ok, 1 low, 2 critical, 3 emergency
    battery_level_armed: int = 0  # the level at arming: only worse levels act (PX4)
    deferred: tuple | None = None  # (Trigger, sim t due): a deferrable action held for COM_FAIL_ACT_T
    attitude_bad_since: float | None = None  # sim time roll/pitch went beyond FD_FAIL_R/P
    attitude_failed: bool = False  # the attitude failure fired (until level again)
    manual_seen: tuple | None = None  # (sim t, wall) of the last MANUAL_CONTROL (None: never)
    manual_lost: bool = False  # manual control declared lost (until it returns)
    fence: Fence = field(default_factory=Fence)  # uploaded polygons and circles (mission type FENCE)
    fence_active: Fence = field(default_factory=Fence)  # the shapes enforced (screen() kept them)
    pending: dict = field(default_factory=dict)  # row name -> [Trigger]: arrived by input, not decided yet
    rotor_lost: int = 0  # the rotor (1..4) found lost in this flight, 0 = none (until disarmed)

    # --- geofence (PX4 GF_*: a cylinder around home, and the uploaded shapes) ---------

    def set_fence(self, fence: Fence, home: tuple | None, pos: tuple | None = None) -> tuple:
        """A new uploaded fence, screened shape by shape as PX4 does
        (:func:`~autopilot.guidance.geofence.screen`): against ``home`` (NWU), and against
        ``pos`` (None when landed) unless ``GF_ACTION`` is none. Returns the critical texts of
        the shapes discarded ("Geofence invalid, doesn't contain Home position ...")."""
        self.fence = fence
        if self.settings.fence_action is Action.NONE:
            pos = None
        self.fence_active, texts = screen(fence, home, pos)
        return texts

    def check_fence_home(self, home: tuple | None) -> tuple:
        """Re-screen the uploaded fence against a new home (at arming); the texts of the
        shapes discarded."""
        self.fence_active, texts = screen(self.fence, home)
        return texts

    def fence_violation(self, pos: tuple, home: tuple | None) -> str | None:
        """Why ``pos`` (NWU; None items are not checked) is outside the fence, or None."""
        s, home = self.settings, home or (0.0, 0.0, 0.0)
        if s.fence_hor > 0 and pos[0] is not None and pos[1] is not None:
            d = math.hypot(pos[0] - home[0], pos[1] - home[1])
            if d > s.fence_hor:
                return f"{d:.1f} m from home, fence {s.fence_hor:g} m"
        if s.fence_ver > 0 and pos[2] is not None and pos[2] - home[2] > s.fence_ver:
            return f"{pos[2] - home[2]:.1f} m above home, fence {s.fence_ver:g} m"
        if not self.fence_active.empty and pos[0] is not None and pos[1] is not None:
            return self.fence_active.violation(pos[0], pos[1])
        return None

    # --- data link (PX4 NAV_DLL_ACT) ----------------------------------------------------

    def gcs_heartbeat(self, t: float, wall: float) -> str | None:
        """A ground station's HEARTBEAT; returns the event text when the link comes back."""
        self.gcs_seen = (t, wall)
        if self.link_lost:
            self.link_lost = False
            return "Data link regained"
        return None

    # --- manual control (PX4 COM_RC_LOSS_T, NAV_RCL_ACT, COM_RCL_EXCEPT) ---------------

    def manual_input(self, t: float, wall: float) -> str | None:
        """MANUAL_CONTROL arrived; the event text when it comes back after a loss."""
        self.manual_seen = (t, wall)
        if self.manual_lost:
            self.manual_lost = False
            return "Manual control regained"
        return None

    def manual_alive(self, t: float, wall: float | None) -> bool:
        """Sticks are live: seen within COM_RC_LOSS_T of sim time or of wall time (a client
        sends them on the wall clock)."""
        if self.manual_seen is None:
            return False
        t_seen, wall_seen = self.manual_seen
        timeout = self.settings.rc_loss_timeout
        return t - t_seen <= timeout or (wall is not None and wall - wall_seen <= timeout)

    def manual_check(self, t: float, wall: float | None, mode) -> Trigger | None:
        """NAV_RCL_ACT once when sticks seen before go silent for COM_RC_LOSS_T (both clocks),
        unless COM_RCL_EXCEPT exempts the mode (bit 0 mission, 1 hold, 2 offboard)."""
        if self.manual_seen is None or self.manual_lost or self.manual_alive(t, wall):
            return None
        self.manual_lost = True
        exempt = {Mode.MISSION: RCL_EXCEPT_MISSION, Mode.LOITER: RCL_EXCEPT_HOLD,
                  Mode.OFFBOARD: RCL_EXCEPT_OFFBOARD}.get(mode, 0)
        if exempt & self.settings.rc_loss_except:
            return Trigger(Action.WARN, "Manual control lost")
        return Trigger(self.settings.rc_loss_action, "Manual control lost")

    # --- failure detector (PX4 FD_FAIL_R/P, FD_FAIL_R_TTRI, CBRK_FLIGHTTERM) -----------

    def attitude_check(self, t: float, phi: float, theta: float) -> Trigger | None:
        """Roll or pitch beyond FD_FAIL_R / FD_FAIL_P for FD_FAIL_R_TTRI: terminate, or only warn
        while CBRK_FLIGHTTERM is 121212 (PX4's default)."""
        s = self.settings
        bad = (s.fd_roll > 0 and abs(phi) > s.fd_roll) or (s.fd_pitch > 0 and abs(theta) > s.fd_pitch)
        if not bad:
            self.attitude_bad_since = None
            self.attitude_failed = False
            return None
        if self.attitude_bad_since is None:
            self.attitude_bad_since = t
        if self.attitude_failed or t - self.attitude_bad_since < s.fd_time:
            return None
        self.attitude_failed = True
        why = f"Attitude failure (roll {math.degrees(phi):.0f}, pitch {math.degrees(theta):.0f} deg)"
        if s.flight_term_breaker == CBRK_FLIGHTTERM_OFF:
            return Trigger(Action.WARN, why + ": termination disabled (CBRK_FLIGHTTERM)")
        return Trigger(Action.TERMINATE, why)

    def motor_failure(self, text: str) -> None:
        """A motor failure became known in flight (injected: PX4 learns it from ESC
        telemetry): COM_ACT_FAIL_ACT, decided at the next step."""
        self.pending.setdefault("motor failure", []).append(
            Trigger(self.settings.actuator_action, f"Motor failure ({text})"))

    # --- every control step in flight -------------------------------------------------

    def fence_check(self, pos: tuple, home: tuple | None) -> Trigger | None:
        """GF_ACTION once when the vehicle leaves the fence (call while airborne)."""
        s = self.settings
        why = self.fence_violation(pos, home)
        if why is None:
            self.fence_breached = False
        elif not self.fence_breached and s.fence_action is not Action.NONE:
            self.fence_breached = True
            return Trigger(s.fence_action, f"Geofence breached ({why})")
        return None

    def link_check(self, t: float, wall: float | None) -> Trigger | None:
        """NAV_DLL_ACT once when GCS heartbeats seen before stop for COM_DL_LOSS_T (call while
        airborne); clients send them on the wall clock: lost only when both clocks agree."""
        s = self.settings
        if s.dl_loss_action is Action.NONE or self.gcs_seen is None or self.link_lost:
            return None
        t_seen, wall_seen = self.gcs_seen
        if t - t_seen > s.dl_loss_timeout and (wall is None or wall - wall_seen > s.dl_loss_timeout):
            self.link_lost = True
            return Trigger(s.dl_loss_action, "Data link lost")
        return None

    # --- offboard setpoint stream (PX4 COM_OF_LOSS_T, COM_OBL_RC_ACT) -----------------

    def offboard_lost(self, t: float) -> Trigger:
        """The offboard stream stopped: COM_OBL_RC_ACT; a hold lands after SIL_OBL_LAND_T."""
        action = self.settings.offboard_loss_action
        return Trigger(action, "Failsafe: offboard lost", timed=action is Action.HOLD)

    def hold_expired(self, t: float, since: float | None) -> Trigger | None:
        """An offboard-loss hold (begun at ``since``) that has lasted SIL_OBL_LAND_T: land now."""
        delay = self.settings.offboard_loss_land_delay
        if since is None or delay < 0 or t - since < delay:
            return None
        return Trigger(Action.LAND, "Failsafe: offboard lost")

    # --- battery (PX4 BAT_*_THR, COM_LOW_BAT_ACT) -------------------------------------

    def battery(self, remaining: float, flying: bool = True) -> None:
        """A battery sample's remaining charge (0..1, NaN = unknown): a trigger when the
        level worsens (low, critical, emergency), each level once. The action is
        ``COM_LOW_BAT_ACT``'s for that level, only in flight and only for a level worse than
        at arming (PX4: arming while low is allowed, later escalations act); else a warning.
        Recorded: decided at the next step."""
        if not math.isfinite(remaining):
            return None
        s = self.settings
        # strictly below a threshold, as PX4's battery.cpp determineWarning
        level = (3 if remaining < s.battery_emergency else 2 if remaining < s.battery_critical
                 else 1 if remaining < s.battery_low else 0)
        worse = level > self.battery_level
        self.battery_level = level
        if not worse:
            return
        action = s.battery_action[level - 1]
        if not flying or level <= self.battery_level_armed:
            action = Action.WARN
        self.pending.setdefault("battery", []).append(
            Trigger(action, f"{BATTERY_LEVELS[level]}: {remaining * 100:.0f}% remaining"))

    def armed(self) -> None:
        """Arming: the battery level now is the reference later levels are compared with."""
        self.battery_level_armed = self.battery_level
        self.deferred = None

    # --- deferral (PX4 COM_FAIL_ACT_T) ------------------------------------------------

    def defer(self, trigger: Trigger, t: float) -> Trigger:
        """A deferrable trigger: at once without COM_FAIL_ACT_T, else a hold now and the
        action when the delay has passed (:meth:`due`), unless the pilot takes over."""
        delay = self.settings.action_delay
        if delay <= 0 or trigger.action in (Action.NONE, Action.WARN, Action.HOLD):
            return trigger
        self.deferred = (trigger, t + delay)
        return Trigger(Action.HOLD, f"{trigger.reason}: {trigger.action.value} in {delay:g} s")

    def due(self, t: float) -> Trigger | None:
        """The deferred action whose delay has passed, once."""
        if self.deferred is None or t < self.deferred[1]:
            return None
        trigger, self.deferred = self.deferred[0], None
        return trigger

    def pilot_took_over(self) -> None:
        """A mode requested from the ground: a deferred action is dropped (as PX4's user
        takeover during the hold)."""
        self.deferred = None

    def reset(self) -> None:
        """A new world (the simulator restarted): nothing of the old flight applies."""
        self.fence_breached = self.link_lost = False
        self.deferred = None
        self.manual_lost = False
        self.disarmed()

    def disarmed(self) -> None:
        """Motors stopped: what was recorded in flight and not decided yet no longer applies
        (a mode action on a disarmed vehicle would make it unarmable), nor a lost rotor."""
        self.pending = {}
        self.rotor_lost = 0

    def landing_lock(self, what: str) -> None:
        """Refuse a request that would leave the landing a lost rotor forced (PX4 refuses
        the user's takeover of such a failsafe): on three rotors the vehicle can only land."""
        if self.rotor_lost:
            raise NotNow(f"{what} denied: motor {self.rotor_lost} failed, landing")

    # --- the one decision per step ----------------------------------------------------

    def update(self, ctx) -> Decision:
        """Evaluate every row of :data:`CHECKS` once (``ctx``: the commander) and decide:
        the trigger whose action ranks highest in :data:`PRECEDENCE`, the first row on a
        tie; a deferrable winner holds first (COM_FAIL_ACT_T)."""
        fired = [(check, trigger) for check in CHECKS for trigger in check.detect(self, ctx)]
        if not fired:
            return NOTHING
        check, winner = max(fired, key=lambda f: RANK[f[1].action])  # max keeps the first
        act = self.defer(winner, ctx.t) if check.deferrable else winner
        return Decision(act, tuple(trigger for _, trigger in fired), winner)


def _flying(ctx) -> bool:
    return ctx.armed and not ctx.landed


def _pending(name: str):
    def detect(fs: Failsafes, ctx) -> list:
        return fs.pending.pop(name, [])
    return detect


def _fence(fs: Failsafes, ctx) -> list:
    trigger = fs.fence_check(ctx.pos, ctx.home) if _flying(ctx) else None
    return [trigger] if trigger else []


def _link(fs: Failsafes, ctx) -> list:
    trigger = fs.link_check(ctx.t, ctx.wall) if _flying(ctx) else None
    return [trigger] if trigger else []


def _manual(fs: Failsafes, ctx) -> list:
    trigger = fs.manual_check(ctx.t, ctx.wall, ctx.mode) if _flying(ctx) else None
    return [trigger] if trigger else []


def _attitude(fs: Failsafes, ctx) -> list:
    trigger = fs.attitude_check(ctx.t, ctx.state.phi, ctx.state.theta) if _flying(ctx) else None
    return [trigger] if trigger else []


def _position(fs: Failsafes, ctx) -> list:
    """No horizontal position while the task needs one: ALTCTL with live sticks, else a
    level descent (PX4's Descend); re-evaluated every step while it lasts."""
    if not _flying(ctx) or ctx.pos_valid or not ctx.task.uses_position(ctx):
        return []
    sticks = ctx.manual_alive(None) and not fs.manual_lost
    return [Trigger(Action.ALTCTL if sticks else Action.DESCEND, "Failsafe: no position")]


def _due(fs: Failsafes, ctx) -> list:
    trigger = fs.due(ctx.t) if _flying(ctx) else None
    return [trigger] if trigger else []


def _hold_expired(fs: Failsafes, ctx) -> list:
    if not ctx.armed or ctx.mode is not Mode.LOITER:
        return []
    trigger = fs.hold_expired(ctx.t, ctx.task.failsafe_since)
    return [trigger] if trigger else []


def _offboard(fs: Failsafes, ctx) -> list:
    if not ctx.armed or ctx.mode is not Mode.OFFBOARD or ctx.offboard_alive(ctx.wall):
        return []
    return [fs.offboard_lost(ctx.t)]


@dataclass(frozen=True)
class Check:
    """One row of the failsafe table: a condition, how it is detected, whether its action
    may wait COM_FAIL_ACT_T in a hold first."""

    name: str  # as docs/failsafes.md names it
    detect: Callable[[Failsafes, object], list]  # (failsafes, ctx) -> the triggers firing now
    deferrable: bool = False


# Every failsafe, in the order ties are broken (docs/failsafes.md "Precedence"). Adding one:
# its detector (or Failsafes.pending for one that arrives by input) and one row here.
CHECKS = (
    Check("battery", _pending("battery"), deferrable=True),
    Check("motor failure", _pending("motor failure")),
    Check("rotor loss", _pending("rotor loss")),  # LAND (autopilot/guidance/rotor_failure.py)
    Check("geofence", _fence),
    Check("data link", _link),
    Check("manual control loss", _manual, deferrable=True),
    Check("attitude failure", _attitude),
    Check("position loss", _position),
    Check("deferred action due", _due),
    Check("offboard hold expired", _hold_expired),
    Check("offboard loss", _offboard),
)
