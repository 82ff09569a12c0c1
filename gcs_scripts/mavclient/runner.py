"""The scripts' runner: parse, connect, fly, map the outcome to an exit code."""

from __future__ import annotations

import argparse
import sys
from typing import Callable

from pymavlink import mavutil

from .errors import FlightError
from .flight import land_best_effort
from .link import Progress, Vehicle
from .px4 import mavlink


def run(parser: argparse.ArgumentParser, flight: Callable, argv=None,
        land_on_failure: bool = True) -> int:
    """Parse arguments, open the link, run `flight(vehicle, args)`; return the exit code.

    `land_on_failure`: after a failure, send NAV_LAND once if the vehicle is armed (flight
    scripts); tools that do not fly (parameters, monitor) leave the vehicle alone.

    `parser` may carry a `preprocess(argv) -> (argv, extra)` attribute; `extra` is then
    stored as `args.preprocessed`.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = None
    if hasattr(parser, "preprocess"):
        argv, extra = parser.preprocess(argv)
    args = parser.parse_args(argv)  # exits 2 on bad input
    args.preprocessed = extra
    if hasattr(parser, "validate"):
        parser.validate(args)  # may call parser.error() -> exit 2

    progress = Progress()
    try:
        conn = mavutil.mavlink_connection(args.connect, source_system=args.source_system,
                                          source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    except Exception as exc:  # bad URL, port in use, unknown serial device ...
        print(f"{parser.prog}: error: cannot open --connect {args.connect!r}: {exc}",
              file=sys.stderr, flush=True)
        return 2
    vehicle = Vehicle(conn, progress, progress.t0 + args.timeout, args.sysid)
    progress.line(f"listening on {args.connect}")
    try:
        flight(vehicle, args)
        progress.line("success")
        return 0
    except FlightError as exc:
        progress.line(f"FAILED: {exc}", stream=sys.stderr)
        if land_on_failure:
            land_best_effort(vehicle)
        return 1
    except KeyboardInterrupt:
        progress.line("interrupted", stream=sys.stderr)
        if land_on_failure:
            land_best_effort(vehicle)
        return 130
    finally:
        try:
            conn.close()
        except Exception:
            pass
