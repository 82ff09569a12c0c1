"""Command-line conventions of the scripts: one-line usage errors, argument types, shared options."""

from __future__ import annotations

import argparse
import math
import sys


class Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (no usage dump), exit code 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0: {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0: {text!r}")
    return value


def sysid_type(text: str) -> int:
    """argparse type: a MAVLink system id 1..255."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"must be 1..255: {text!r}")
    return value


COMMON_EPILOG = """\
exit status: 0 success, 1 flight failed (timeout, command denied, link lost, ...),
2 bad command-line input.  After a failure in the air the script sends NAV_LAND once.
Works with any PX4-compatible vehicle (PX4 SITL, this project's autopilot); needs only
pymavlink."""


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """Options every script shares: where the vehicle is, which one, who we are."""
    parser.add_argument("--connect", default="udpin:0.0.0.0:14540", metavar="URL",
                        help="pymavlink connection string (default: %(default)s, the PX4 "
                             "SITL API/offboard port; e.g. udpout:127.0.0.1:14580)")
    parser.add_argument("--sysid", type=sysid_type, default=None,
                        help="target system id (default: the first autopilot heartbeat "
                             "seen, i.e. compid 1 with autopilot != MAV_AUTOPILOT_INVALID)")
    parser.add_argument("--source-system", type=sysid_type, default=255, metavar="ID",
                        help="our own MAVLink system id (default: %(default)s, as QGC)")


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    """Options the flight scripts share: connection, target, limits, takeoff altitude."""
    add_link_arguments(parser)
    parser.add_argument("--timeout", type=positive_float, default=300.0, metavar="S",
                        help="overall wall-clock limit for the whole flight in seconds "
                             "(default: %(default)s)")
    parser.add_argument("--alt", type=positive_float, default=None, metavar="M",
                        help="takeoff altitude above home in metres; sent as AMSL "
                             "param7 = HOME_POSITION altitude + M (QGC style).  Default: "
                             "all-NaN NAV_TAKEOFF, the vehicle climbs to MIS_TAKEOFF_ALT "
                             "(read back, 2.5 m if unreadable)")
