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

try:  # `python gcs_scripts/takeoff_land.py` (this folder on sys.path), or the package installed
    from mavclient import arguments, flight, link, runner
except ImportError:  # `python -m gcs_scripts.takeoff_land` without it installed
    from .mavclient import arguments, flight, link, runner


def build_parser() -> argparse.ArgumentParser:
    parser = arguments.Parser(
        prog="takeoff_land.py",
        description=__doc__,
        epilog=arguments.COMMON_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    arguments.add_common_arguments(parser)
    parser.add_argument("--hover", type=arguments.non_negative_float, default=3.0, metavar="S",
                        help="seconds to hover at the takeoff altitude before landing, in "
                             "vehicle time (LOCAL_POSITION_NED time_boot_ms; wall clock if "
                             "the vehicle does not send it) (default: %(default)s)")
    return parser


def fly(v: link.Vehicle, args: argparse.Namespace) -> None:
    v.discover(args.timeout)
    flight.wait_ready(v, need_home=args.alt is not None)
    plan = flight.plan_takeoff(v, args.alt)
    flight.arm(v)
    flight.takeoff(v, plan)
    flight.hover(v, args.hover)
    flight.land(v)


def main(argv=None) -> int:
    return runner.run(build_parser(), fly, argv)


if __name__ == "__main__":
    sys.exit(main())
