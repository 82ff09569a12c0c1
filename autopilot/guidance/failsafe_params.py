"""The failsafe actions, PX4's numbering of them per parameter, and the failsafe parameters.

PX4 numbers the actions differently per parameter (``GF_ACTION`` 4 is terminate,
``COM_OBL_RC_ACT`` 4 is land), so each parameter has its own table, written as PX4
documents it; values this vehicle cannot fly (manual modes without sticks) say what they
do instead. What triggers them and which wins: :mod:`autopilot.guidance.failsafe`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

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
    DESCEND = "descend"  # AUTO.LAND level, without position (PX4's Descend)


# PX4's precedence (FailsafeBase::Action, commander/failsafe/framework.h): when several
# failsafes fire in one step, the action further down this tuple is taken
PRECEDENCE = (Action.NONE, Action.WARN, Action.POSCTL, Action.ALTCTL, Action.STABILIZED,
              Action.HOLD, Action.RTL, Action.LAND, Action.DESCEND, Action.DISARM, Action.TERMINATE)
RANK = {a: i for i, a in enumerate(PRECEDENCE)}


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
