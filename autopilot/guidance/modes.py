"""Flight modes with PX4's custom_mode encoding (docs/mavlink.md "Connection and identity").

PX4 packs ``custom_mode = main_mode << 16 | sub_mode << 24``; QGC, MAVSDK and MAVProxy
name modes from that word when HEARTBEAT.autopilot is MAV_AUTOPILOT_PX4.
"""

from __future__ import annotations

from enum import Enum

# PX4 main modes (px4_custom_mode.h)
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD = 1, 2, 3, 4, 5, 6
MAIN_STABILIZED, MAIN_TERMINATION = 7, 10
# PX4 AUTO sub modes
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6
SUB_POSCTL_ORBIT = 1  # POSCTL sub mode: PX4's Orbit


class Mode(Enum):
    """The modes this vehicle flies, valued (main_mode, sub_mode)."""

    POSCTL = (MAIN_POSCTL, 0)  # position hold, stick velocity commands (MANUAL_CONTROL)
    ALTCTL = (MAIN_ALTCTL, 0)  # altitude hold, sticks tilt the vehicle
    STABILIZED = (MAIN_STABILIZED, 0)  # attitude from the sticks, thrust from the throttle
    ORBIT = (MAIN_POSCTL, SUB_POSCTL_ORBIT)  # MAV_CMD_DO_ORBIT
    TERMINATION = (MAIN_TERMINATION, 0)  # after flight termination: reported, never requested
    TAKEOFF = (MAIN_AUTO, SUB_TAKEOFF)
    LOITER = (MAIN_AUTO, SUB_LOITER)  # PX4 "Hold"
    MISSION = (MAIN_AUTO, SUB_MISSION)
    RTL = (MAIN_AUTO, SUB_RTL)
    LAND = (MAIN_AUTO, SUB_LAND)
    OFFBOARD = (MAIN_OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @property
    def px4_name(self) -> str:
        return _NAMES[self]

    @property
    def is_auto(self) -> bool:
        return self.value[0] in (MAIN_AUTO, MAIN_OFFBOARD) or self is Mode.ORBIT

    @property
    def manual(self) -> bool:
        """Flown from the sticks: needs MANUAL_CONTROL (PX4's mode requirements)."""
        return self in (Mode.POSCTL, Mode.ALTCTL, Mode.STABILIZED)


_NAMES = {
    Mode.POSCTL: "POSCTL", Mode.TAKEOFF: "AUTO.TAKEOFF", Mode.LOITER: "AUTO.LOITER",
    Mode.MISSION: "AUTO.MISSION", Mode.RTL: "AUTO.RTL", Mode.LAND: "AUTO.LAND",
    Mode.OFFBOARD: "OFFBOARD", Mode.ALTCTL: "ALTCTL", Mode.STABILIZED: "STABILIZED",
    Mode.ORBIT: "ORBIT", Mode.TERMINATION: "TERMINATION",
}


def from_main_sub(main: int, sub: int) -> Mode | None:
    """The mode for PX4 main/sub numbers (DO_SET_MODE params 2 and 3), or None."""
    for m in Mode:
        if m.value == (main, sub):
            return m
    if main == MAIN_AUTO and sub == SUB_READY:
        return Mode.LOITER  # PX4 treats AUTO.READY as hold
    return None


def from_custom_mode(custom_mode: int) -> Mode | None:
    """The mode for a packed custom_mode word (SET_MODE message), or None."""
    return from_main_sub((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
