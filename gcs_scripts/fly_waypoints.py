#!/usr/bin/env python3
"""Take off, fly local NED waypoints in OFFBOARD, land: PX4 offboard over MAVLink 2.

Talks PX4 semantics over plain MAVLink 2 (pymavlink only), so it flies PX4 SITL as well
as this project's autopilot:

  1. wait for the vehicle HEARTBEAT, LOCAL_POSITION_NED and HOME_POSITION
  2. arm (COMPONENT_ARM_DISARM) and take off (NAV_TAKEOFF) as takeoff_land.py does
  3. stream SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED, type_mask 0x9F8 with yaw,
     0xDF8 without) at --setpoint-rate, starting at the takeoff point, for 0.5 s
  4. MAV_CMD_DO_SET_MODE p1=1 (custom) p2=6 (OFFBOARD) p3=0, confirmed by HEARTBEAT
  5. for each waypoint: stream it until LOCAL_POSITION_NED stays within --acceptance
     for --hold seconds of vehicle time
  6. MAV_CMD_NAV_LAND, wait until HEARTBEAT shows disarmed

waypoints: N,E,D[,yaw_deg] in metres, local NED (D negative is up), as positional
arguments or one per line in --file ("N E D [yaw_deg]" or "N,E,D[,yaw_deg]"; '#' starts
a comment; blank lines are skipped).  Negative north values may be given directly
(-2,0,-2.5) or after '--'.  Without yaw the vehicle keeps its heading.

example:
  python gcs_scripts/fly_waypoints.py --connect udpin:0.0.0.0:14540 2,0,-2.5 2,2,-2.5
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from dataclasses import dataclass
from typing import Optional

try:  # `python gcs_scripts/fly_waypoints.py` (this folder on sys.path), or the package installed
    from mavclient import arguments, flight, link, runner
except ImportError:  # `python -m gcs_scripts.fly_waypoints` without it installed
    from .mavclient import arguments, flight, link, runner

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
# A command-line token that is a waypoint (so '-2,0,-2.5' is not taken for an option).
_WAYPOINT_TOKEN = re.compile(rf"^{_NUMBER}(?:,{_NUMBER}){{2,3}}$")


@dataclass(frozen=True)
class Waypoint:
    """A local NED position target; yaw in degrees, None = keep heading."""

    north_m: float
    east_m: float
    down_m: float
    yaw_deg: Optional[float] = None

    def setpoint(self) -> link.Setpoint:
        yaw = None if self.yaw_deg is None else math.radians(self.yaw_deg)
        return link.Setpoint(self.north_m, self.east_m, self.down_m, yaw)

    def __str__(self) -> str:
        yaw = "" if self.yaw_deg is None else f" yaw {self.yaw_deg:g} deg"
        return f"N {self.north_m:g} E {self.east_m:g} D {self.down_m:g}{yaw}"


def parse_waypoint_fields(fields: list[str]) -> Waypoint:
    """Waypoint from 3 or 4 number strings; ValueError with a readable reason."""
    if len(fields) not in (3, 4):
        raise ValueError(f"expected 3 or 4 numbers (N E D [yaw_deg]), got {len(fields)}")
    values = []
    for field in fields:
        try:
            value = float(field)
        except ValueError:
            raise ValueError(f"not a number: {field!r}") from None
        if not math.isfinite(value):
            raise ValueError(f"not a finite number: {field!r}")
        values.append(value)
    return Waypoint(*values)


def waypoint_arg(text: str) -> Waypoint:
    """argparse type for a positional N,E,D[,yaw_deg] waypoint."""
    try:
        return parse_waypoint_fields(text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"bad waypoint {text!r}: {exc}") from None


def read_waypoint_file(path: str) -> list[Waypoint]:
    """Waypoints from a text file; ValueError 'PATH:LINE: reason' on the first bad line."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read waypoint file {path!r}: {exc}") from None
    waypoints = []
    for number, line in enumerate(lines, start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        fields = [f for f in re.split(r"[,\s]+", body) if f]
        try:
            waypoints.append(parse_waypoint_fields(fields))
        except ValueError as exc:
            raise ValueError(f"{path}:{number}: {exc}: {line.strip()!r}") from None
    if not waypoints:
        raise ValueError(f"{path}: no waypoints in file")
    return waypoints


def build_parser() -> argparse.ArgumentParser:
    parser = arguments.Parser(
        prog="fly_waypoints.py", description=__doc__, epilog=arguments.COMMON_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False)  # exact option names keep negative waypoints unambiguous
    parser.add_argument("waypoints", nargs="*", type=waypoint_arg, metavar="N,E,D[,YAW]",
                        help="waypoints in metres, local NED, optional yaw in degrees")
    parser.add_argument("--file", metavar="F", default=None,
                        help="read waypoints from F instead, one per line")
    arguments.add_common_arguments(parser)
    parser.add_argument("--acceptance", type=arguments.positive_float, default=0.15, metavar="R",
                        help="waypoint acceptance radius in metres (3-D distance) "
                             "(default: %(default)s)")
    parser.add_argument("--hold", type=arguments.non_negative_float, default=0.5, metavar="S",
                        help="seconds of vehicle time the position must stay inside the "
                             "acceptance radius before the waypoint counts as reached "
                             "(default: %(default)s)")
    parser.add_argument("--setpoint-rate", type=arguments.positive_float, default=20.0,
                        metavar="HZ", help="SET_POSITION_TARGET_LOCAL_NED stream rate "
                                           "(default: %(default)s; PX4 needs > 2 Hz)")
    parser.add_argument("--wp-timeout", type=arguments.positive_float, default=60.0, metavar="S",
                        help="wall-clock limit per waypoint in seconds "
                             "(default: %(default)s)")
    parser.preprocess = lambda argv: _split_waypoint_tokens(parser, argv)
    parser.validate = lambda args: _collect_waypoints(parser, args)
    return parser


def _split_waypoint_tokens(parser: argparse.ArgumentParser, argv: list[str]):
    """Take waypoint-shaped tokens out of argv before argparse sees them.

    argparse reads '-2,0,-2.5' as an unknown option; lifting every N,E,D token out (in
    order, except values of options and anything after '--') avoids that.
    """
    value_options = {opt for action in parser._actions if action.option_strings
                     and action.nargs != 0 for opt in action.option_strings}
    tokens, rest = [], []
    expect_value = False
    for i, token in enumerate(argv):
        if token == "--":
            rest.extend(argv[i:])
            break
        if expect_value:
            rest.append(token)
            expect_value = False
        elif token in value_options:
            rest.append(token)
            expect_value = True
        elif _WAYPOINT_TOKEN.match(token):
            tokens.append(token)
        else:
            rest.append(token)
    return rest, tokens


def _collect_waypoints(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Merge lifted tokens, positionals and --file into args.waypoints (exit 2 if bad)."""
    def fail(message: str) -> None:
        print(f"{parser.prog}: error: {message}", file=sys.stderr, flush=True)
        sys.exit(2)

    try:
        lifted = [parse_waypoint_fields(t.split(",")) for t in args.preprocessed or []]
    except ValueError as exc:
        fail(str(exc))
    waypoints = lifted + list(args.waypoints)
    if args.file is not None:
        if waypoints:
            fail("give waypoints either as arguments or with --file, not both")
        try:
            waypoints = read_waypoint_file(args.file)
        except ValueError as exc:
            fail(str(exc))
    if not waypoints:
        fail("no waypoints given (N,E,D arguments or --file F)")
    args.waypoints = waypoints


def fly_to(v: link.Vehicle, wp: Waypoint, label: str, acceptance: float, hold: float,
           timeout: float) -> None:
    """Stream `wp` until the vehicle stays within `acceptance` m for `hold` s."""
    flight.fly_to(v, wp.setpoint(), label, acceptance, hold, timeout, shown=str(wp))


def fly(v: link.Vehicle, args: argparse.Namespace) -> None:
    v.setpoint_period_s = 1.0 / args.setpoint_rate
    v.discover(args.timeout)
    flight.wait_ready(v, need_home=args.alt is not None)
    plan = flight.plan_takeoff(v, args.alt)
    flight.arm(v)
    flight.takeoff(v, plan)
    flight.enter_offboard(v, link.Setpoint(v.lpos.x, v.lpos.y, plan.target_z))
    total = len(args.waypoints)
    for index, wp in enumerate(args.waypoints, start=1):
        fly_to(v, wp, f"waypoint {index}/{total}", args.acceptance, args.hold,
               args.wp_timeout)
    flight.land(v)


def main(argv=None) -> int:
    return runner.run(build_parser(), fly, argv)


if __name__ == "__main__":
    sys.exit(main())
