"""PX4 conventions a ground station relies on: who the vehicle is, what its modes are called."""

from __future__ import annotations

from pymavlink import mavutil

mavlink = mavutil.mavlink

VEHICLE_COMPID = 1  # PX4/ArduPilot autopilot component; only compid 1 is "the vehicle"
SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED

# PX4 main modes (px4_custom_mode.h) and AUTO sub modes.
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO",
                  6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE", 9: "SIMPLE",
                  10: "TERMINATION"}
PX4_AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL",
                      6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_AUTO = 4
# short names ground stations also use -> the full PX4 name
PX4_MODE_ALIASES = {"HOLD": "AUTO.LOITER", "MISSION": "AUTO.MISSION", "RTL": "AUTO.RTL",
                    "LAND": "AUTO.LAND", "TAKEOFF": "AUTO.TAKEOFF"}


def px4_mode(custom_mode: int) -> tuple[int, int]:
    """Split a PX4 custom_mode word into (main_mode, sub_mode)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str:
    """Human name of a PX4 custom_mode, e.g. 'AUTO.TAKEOFF', 'OFFBOARD', 'MODE(12/0)'."""
    main, sub = px4_mode(custom_mode)
    name = PX4_MAIN_MODES.get(main)
    if name is None:
        return f"MODE({main}/{sub})"
    if main == PX4_MAIN_AUTO:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, str(sub))}"
    return name


def px4_mode_names() -> list[str]:
    """Every PX4 mode name :func:`px4_mode_numbers` knows, aliases last."""
    names = [n for m, n in PX4_MAIN_MODES.items() if m != PX4_MAIN_AUTO]
    return names + [f"AUTO.{n}" for n in PX4_AUTO_SUB_MODES.values()] + list(PX4_MODE_ALIASES)


def px4_mode_numbers(name: str) -> tuple[int, int] | None:
    """(main_mode, sub_mode) of a PX4 mode name ('AUTO.LOITER', 'HOLD', 'POSCTL'), or None."""
    name = PX4_MODE_ALIASES.get(name.upper(), name.upper())
    for main, main_name in PX4_MAIN_MODES.items():
        if main != PX4_MAIN_AUTO and name == main_name:
            return main, 0
    for sub, sub_name in PX4_AUTO_SUB_MODES.items():
        if name == f"AUTO.{sub_name}":
            return PX4_MAIN_AUTO, sub
    return None


def enum_name(enum: str, value: int) -> str:
    """Name of a MAVLink enum value ('MAV_RESULT', 4 -> 'FAILED'), or the number."""
    entry = mavlink.enums.get(enum, {}).get(value)
    if entry is None:
        return str(value)
    prefix = enum + "_"
    return entry.name[len(prefix):] if entry.name.startswith(prefix) else entry.name
