"""Failsafes: what triggers them, what each PX4 parameter's number means, and what follows.

Every failsafe of the vehicle is detected here and answered with an :class:`Action`; the
commander only applies the action (a mode change, a warning, or motors off). Pure and on
sim time; wall time counts where a client's own clock does (heartbeats and setpoint
streams are sent on the wall clock: at ``--speed 0`` sim time may run 20x faster).

PX4 numbers the actions differently per parameter (``GF_ACTION`` 4 is terminate,
``COM_OBL_RC_ACT`` 4 is land), so each parameter has its own table below, written as PX4
documents it; values this vehicle cannot fly (manual modes without sticks) say what they
do instead. The trigger/action/recovery matrix with its tests is ``docs/failsafes.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from autopilot.guidance.geofence import Fence
from autopilot.guidance.modes import Mode
from autopilot.params.spec import param


class Action(Enum):
    """What a failsafe does (the commander applies it)."""

    NONE = "none"  # nothing, not even a message
    WARN = "warning"  # STATUSTEXT, the flight goes on
    HOLD = "hold"  # AUTO.LOITER where the vehicle is
    RTL = "return"  # AUTO.RTL (AUTO.LAND when there is no home)
    LAND = "land"  # AUTO.LAND where the vehicle is
    TERMINATE = "terminate"  # motors off at once: the vehicle falls
    DISARM = "disarm"  # motors off (PX4's disarm action: a kill, the vehicle falls if airborne)
    POSCTL = "position mode"  # a manual mode, flown from the sticks (only while they are live)
    ALTCTL = "altitude mode"
    STABILIZED = "stabilized mode"


# PX4's numbering, per parameter (PX4 parameter reference, v1.14/1.15)
GF_ACTION = {0: Action.NONE, 1: Action.WARN, 2: Action.HOLD, 3: Action.RTL, 4: Action.TERMINATE,
             5: Action.LAND}
NAV_DLL_ACT = {0: Action.NONE, 1: Action.HOLD, 2: Action.RTL, 3: Action.LAND, 5: Action.TERMINATE,
               6: Action.DISARM}
# PX4: 0 position mode, 1 altitude mode, 2 manual (stabilized here), 3 return, 4 land, 5 hold,
# 6 terminate, 7 disarm. A manual mode needs live sticks: without them the manual-control
# loss action NAV_RCL_ACT applies instead (PX4's checkModeFallback).
COM_OBL_RC_ACT = {0: Action.POSCTL, 1: Action.ALTCTL, 2: Action.STABILIZED, 3: Action.RTL,
                  4: Action.LAND, 5: Action.HOLD, 6: Action.TERMINATE, 7: Action.DISARM}
# PX4 1.14/1.15: 1 hold, 2 return, 3 land, 5 terminate, 6 disarm (0 is not offered)
NAV_RCL_ACT = {k: v for k, v in NAV_DLL_ACT.items() if k != 0}
RCL_EXCEPT_MISSION, RCL_EXCEPT_HOLD, RCL_EXCEPT_OFFBOARD = 1, 2, 4  # COM_RCL_EXCEPT bits
# PX4: 0 disabled (a warning here), 1 hold, 2 land, 3 return, 4 terminate
COM_ACT_FAIL_ACT = {0: Action.WARN, 1: Action.HOLD, 2: Action.LAND, 3: Action.RTL, 4: Action.TERMINATE}
CBRK_FLIGHTTERM_OFF = 121212  # the circuit breaker's value that disables flight termination
# PX4 1.14+ (failsafe.cpp fromBatteryWarningActParam), per level (low, critical, emergency):
# 0 warning, 2 land at critical, 3 return at critical and land at emergency (1 is undefined)
COM_LOW_BAT_ACT = {0: (Action.WARN, Action.WARN, Action.WARN),
                   2: (Action.WARN, Action.LAND, Action.LAND),
                   3: (Action.WARN, Action.RTL, Action.LAND)}

BATTERY_LEVELS = ("ok", "Low battery", "Critical battery", "Emergency battery")


@dataclass(frozen=True)
class FailsafeSettings:
    """The failsafe parameters (PX4 names and meanings)."""

    offboard_loss_timeout: float = param(
        "COM_OF_LOSS_T", 1.0, 0.1, 60.0, "s", "offboard setpoint stream loss timeout")
    offboard_loss_action: Action = param(
        "COM_OBL_RC_ACT", 5, 0, 7, "", "offboard loss action: 0 position, 1 altitude, 2 "
        "stabilized mode (with live sticks, else NAV_RCL_ACT), 3 RTL, 4 land, 5 hold, 6 terminate, "
        "7 disarm", integer=True, to_field=COM_OBL_RC_ACT.__getitem__)
    offboard_loss_land_delay: float = param(
        "SIL_OBL_LAND_T", 10.0, -1.0, 600.0, "s", "after an offboard-loss hold, land after this "
        "long; -1 = hold forever")
    fence_hor: float = param(
        "GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m", "geofence: max horizontal distance from home "
        "(0 = off)")
    fence_ver: float = param(
        "GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m", "geofence: max height above home (0 = off)")
    fence_action: Action = param(
        "GF_ACTION", 2, 0, 5, "", "geofence breach action: 0 none, 1 warn, 2 hold, 3 RTL, "
        "4 terminate, 5 land", integer=True, to_field=GF_ACTION.__getitem__)
    dl_loss_timeout: float = param(
        "COM_DL_LOSS_T", 10, 1, 300, "s", "GCS heartbeat silence that counts as data link loss",
        integer=True, to_field=float)
    dl_loss_action: Action = param(
        "NAV_DLL_ACT", 0, 0, 6, "", "data link loss action: 0 none (PX4's default), 1 hold, "
        "2 RTL, 3 land, 5 terminate, 6 disarm", integer=True, to_field=NAV_DLL_ACT.__getitem__,
        values=tuple(NAV_DLL_ACT))
    rc_loss_timeout: float = param(
        "COM_RC_LOSS_T", 0.5, 0.0, 35.0, "s", "manual control (MANUAL_CONTROL) silence that counts "
        "as lost, once it has been seen")
    rc_loss_action: Action = param(
        "NAV_RCL_ACT", 2, 1, 6, "", "manual control loss action: 1 hold, 2 RTL, 3 land, "
        "5 terminate, 6 disarm", integer=True, to_field=NAV_RCL_ACT.__getitem__,
        values=tuple(NAV_RCL_ACT))
    rc_loss_except: int = param(
        "COM_RCL_EXCEPT", 0, 0, 7, "", "modes without the manual control loss failsafe (bits): "
        "1 mission, 2 hold, 4 offboard", integer=True)
    flight_term_breaker: int = param(
        "CBRK_FLIGHTTERM", 121212, 0, 121212, "", "flight termination circuit breaker: 121212 = "
        "failsafes never terminate (attitude failure only warns), anything else enables it",
        integer=True)
    fd_roll: float = param("FD_FAIL_R", 60, 0, 180, "deg", "attitude failure: roll beyond this "
                           "(0 = off)", integer=True, to_field=math.radians)
    fd_pitch: float = param("FD_FAIL_P", 60, 0, 180, "deg", "attitude failure: pitch beyond this "
                            "(0 = off)", integer=True, to_field=math.radians)
    fd_time: float = param("FD_FAIL_R_TTRI", 0.3, 0.02, 5.0, "s", "attitude failure: for this long")
    actuator_action: Action = param(
        "COM_ACT_FAIL_ACT", 0, 0, 4, "", "motor failure action: 0 warning (PX4: disabled), 1 hold, "
        "2 land, 3 RTL, 4 terminate", integer=True, to_field=COM_ACT_FAIL_ACT.__getitem__)
    battery_low: float = param(
        "BAT_LOW_THR", 0.15, 0.12, 0.5, "", "low battery warning threshold (remaining fraction)")
    battery_critical: float = param(
        "BAT_CRIT_THR", 0.07, 0.05, 0.5, "", "critical battery threshold (remaining fraction)")
    battery_emergency: float = param(
        "BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "", "emergency battery threshold (remaining fraction)")
    battery_action: tuple = param(
        "COM_LOW_BAT_ACT", 0, 0, 3, "", "battery failsafe: 0 warning only, 2 land at critical, "
        "3 RTL at critical and land at emergency", integer=True, to_field=COM_LOW_BAT_ACT.__getitem__,
        values=tuple(COM_LOW_BAT_ACT))
    action_delay: float = param(
        "COM_FAIL_ACT_T", 0.0, 0.0, 25.0, "s", "hold this long before a deferrable failsafe action "
        "(battery, manual-control loss) takes over (PX4: 5; 0 = at once)")


@dataclass(frozen=True)
class Trigger:
    """A failsafe that fired: what to do and why (the start of the STATUSTEXT)."""

    action: Action
    reason: str


@dataclass
class Failsafes:
    """The detectors; their state lives here, the commander applies what they return."""

    settings: FailsafeSettings = field(default_factory=FailsafeSettings)
    fence_breached: bool = False  # outside the fence, action taken (until back inside)
    gcs_seen: tuple | None = None  # (sim t, wall) of the last GCS heartbeat
    link_lost: bool = False  # data link declared lost (until a GCS heartbeat returns)
    hold_since: float | None = None  # sim time an offboard-loss hold began
    battery_level: int = 0  # 0 ok, 1 low, 2 critical, 3 emergency
    battery_level_armed: int = 0  # the level at arming: only worse levels act (PX4)
    deferred: tuple | None = None  # (Trigger, sim t due): a deferrable action held for COM_FAIL_ACT_T
    attitude_bad_since: float | None = None  # sim time roll/pitch went beyond FD_FAIL_R/P
    attitude_failed: bool = False  # the attitude failure fired (until level again)
    manual_seen: tuple | None = None  # (sim t, wall) of the last MANUAL_CONTROL (None: never)
    manual_lost: bool = False  # manual control declared lost (until it returns)
    fence: Fence = field(default_factory=Fence)  # uploaded polygons and circles (mission type FENCE)
    fence_enforced: bool = True  # False: the uploaded fence does not contain home (PX4 ignores it)

    # --- geofence (PX4 GF_*: a cylinder around home, and the uploaded shapes) ---------

    def set_fence(self, fence: Fence, home: tuple | None) -> str | None:
        """A new uploaded fence; returns the critical text when it does not contain ``home``
        (NWU): PX4 then ignores it ("Geofence invalid, doesn't contain Home position")."""
        self.fence = fence
        return self.check_fence_home(home)

    def check_fence_home(self, home: tuple | None) -> str | None:
        """Re-check the uploaded fence against a (new) home; the text when it is ignored."""
        why = None if home is None or self.fence.empty else self.fence.violation(home[0], home[1])
        self.fence_enforced = why is None
        return None if why is None else f"Geofence invalid, doesn't contain Home position ({why}): ignored"

    def fence_violation(self, pos: tuple, home: tuple | None) -> str | None:
        """Why ``pos`` (NWU; None items are not checked) is outside the fence, or None."""
        s, home = self.settings, home or (0.0, 0.0, 0.0)
        if s.fence_hor > 0 and pos[0] is not None and pos[1] is not None:
            d = math.hypot(pos[0] - home[0], pos[1] - home[1])
            if d > s.fence_hor:
                return f"{d:.1f} m from home, fence {s.fence_hor:g} m"
        if s.fence_ver > 0 and pos[2] is not None and pos[2] - home[2] > s.fence_ver:
            return f"{pos[2] - home[2]:.1f} m above home, fence {s.fence_ver:g} m"
        if self.fence_enforced and not self.fence.empty and pos[0] is not None and pos[1] is not None:
            return self.fence.violation(pos[0], pos[1])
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

    def motor_failure(self, text: str) -> Trigger:
        """A motor failure became known (injected: PX4 learns it from ESC telemetry)."""
        return Trigger(self.settings.actuator_action, f"Motor failure ({text})")

    # --- every control step in flight -------------------------------------------------

    def check(self, t: float, wall: float | None, pos: tuple, home: tuple | None) -> list[Trigger]:
        """The geofence and data-link failsafes that fire now (call while airborne)."""
        s, out = self.settings, []
        why = self.fence_violation(pos, home)
        if why is None:
            self.fence_breached = False
        elif not self.fence_breached and s.fence_action is not Action.NONE:
            self.fence_breached = True
            out.append(Trigger(s.fence_action, f"Geofence breached ({why})"))
        if s.dl_loss_action is not Action.NONE and self.gcs_seen is not None and not self.link_lost:
            t_seen, wall_seen = self.gcs_seen
            sim_lost = t - t_seen > s.dl_loss_timeout
            # clients send heartbeats on the wall clock: lost only when both clocks agree
            wall_lost = wall is None or wall - wall_seen > s.dl_loss_timeout
            if sim_lost and wall_lost:
                self.link_lost = True
                out.append(Trigger(s.dl_loss_action, "Data link lost"))
        return out

    # --- offboard setpoint stream (PX4 COM_OF_LOSS_T, COM_OBL_RC_ACT) -----------------

    def offboard_lost(self, t: float) -> Trigger:
        """The offboard stream stopped: COM_OBL_RC_ACT; a hold lands after SIL_OBL_LAND_T."""
        action = self.settings.offboard_loss_action
        self.hold_since = t if action is Action.HOLD else None
        return Trigger(action, "Failsafe: offboard lost")

    def hold_expired(self, t: float) -> Trigger | None:
        """An offboard-loss hold that has lasted SIL_OBL_LAND_T: land now."""
        delay = self.settings.offboard_loss_land_delay
        if self.hold_since is None or delay < 0 or t - self.hold_since < delay:
            return None
        self.hold_since = None
        return Trigger(Action.LAND, "Failsafe: offboard lost")

    def hold_ended(self) -> None:
        """The vehicle left the failsafe hold (a new mode, a reposition): no landing later."""
        self.hold_since = None

    # --- battery (PX4 BAT_*_THR, COM_LOW_BAT_ACT) -------------------------------------

    def battery(self, remaining: float, flying: bool = True) -> Trigger | None:
        """A battery sample's remaining charge (0..1, NaN = unknown): a trigger when the
        level worsens (low, critical, emergency), each level once. The action is
        ``COM_LOW_BAT_ACT``'s for that level, only in flight and only for a level worse than
        at arming (PX4: arming while low is allowed, later escalations act); else a warning."""
        if not math.isfinite(remaining):
            return None
        s = self.settings
        # strictly below a threshold, as PX4's battery.cpp determineWarning
        level = (3 if remaining < s.battery_emergency else 2 if remaining < s.battery_critical
                 else 1 if remaining < s.battery_low else 0)
        worse = level > self.battery_level
        self.battery_level = level
        if not worse:
            return None
        action = s.battery_action[level - 1]
        if not flying or level <= self.battery_level_armed:
            action = Action.WARN
        return Trigger(action, f"{BATTERY_LEVELS[level]}: {remaining * 100:.0f}% remaining")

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
        self.hold_since = None
        self.deferred = None
        self.manual_lost = False
