#!/usr/bin/env python3
"""Arm, take off, hover, land and wait for disarm: the smallest complete MAVLink flight.

Talks PX4 semantics over plain MAVLink 2 (pymavlink only), so it flies PX4 SITL as well
as this project's autopilot:

  1. wait for the vehicle HEARTBEAT, LOCAL_POSITION_NED and HOME_POSITION
  2. MAV_CMD_COMPONENT_ARM_DISARM p1=1            (ack ACCEPTED, armed bit in HEARTBEAT)
  3. MAV_CMD_NAV_TAKEOFF                          (all NaN, or p7 = home AMSL + --alt)
  4. wait until LOCAL_POSITION_NED z <= -(alt - 0.15 m)
  5. hover --hover seconds of vehicle time (time_boot_ms)
  6. MAV_CMD_NAV_LAND, wait until HEARTBEAT shows disarmed

example:
  python gcs_scripts/takeoff_land.py --connect udpin:0.0.0.0:14540 --alt 3 --hover 5
"""

from __future__ import annotations

import argparse
import sys
import time

try:  # run as `python gcs_scripts/takeoff_land.py` or as `-m gcs_scripts.takeoff_land`
    from . import _mav
except ImportError:
    import _mav


def build_parser() -> argparse.ArgumentParser:
    parser = _mav.Parser(
        prog="takeoff_land.py",
        description=__doc__,
        epilog=_mav.COMMON_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _mav.add_common_arguments(parser)
    parser.add_argument("--hover", type=_mav.non_negative_float, default=3.0, metavar="S",
                        help="seconds to hover at the takeoff altitude before landing, in "
                             "vehicle time (LOCAL_POSITION_NED time_boot_ms; wall clock if "
                             "the vehicle does not send it) (default: %(default)s)")
    return parser


def hover(v: _mav.Vehicle, seconds: float) -> None:
    """Stay for `seconds` of vehicle time, failing if the vehicle disarms meanwhile."""
    if seconds <= 0:
        return
    v.progress.line(f"hovering {seconds:g} s")
    start = v.vehicle_time_s()

    def hovered(m):
        if m.get_type() == "HEARTBEAT" and not m.base_mode & _mav.SAFETY_ARMED:
            raise _mav.FlightError(f"vehicle disarmed while hovering (mode {v.mode_name})")
        return v.vehicle_time_s() - start >= seconds

    v.wait_for(f"{seconds:g} s hover", hovered, v.deadline - time.monotonic())
    z = f" (D {v.lpos.z:.2f} m)" if v.lpos is not None else ""
    v.progress.line(f"hover done{z}")


def flight(v: _mav.Vehicle, args: argparse.Namespace) -> None:
    v.discover(args.timeout)
    _mav.wait_ready(v, need_home=args.alt is not None)
    plan = _mav.plan_takeoff(v, args.alt)
    _mav.arm(v)
    _mav.takeoff(v, plan)
    hover(v, args.hover)
    _mav.land(v)


def main(argv=None) -> int:
    return _mav.run(build_parser(), flight, argv)


if __name__ == "__main__":
    sys.exit(main())
