#!/usr/bin/env python3
"""Live status line of a vehicle: mode, armed, position, battery, current waypoint.

Listens only (plus a GCS heartbeat, as QGC sends): HEARTBEAT, GLOBAL_POSITION_INT,
LOCAL_POSITION_NED, BATTERY_STATUS / SYS_STATUS, MISSION_CURRENT, STATUSTEXT. One line per
--period seconds (wall clock), rewritten in place on a terminal; STATUSTEXT on lines of
their own. pymavlink only: works with PX4 SITL too.

example:
  python gcs_scripts/monitor.py --connect udpin:0.0.0.0:14540
  python gcs_scripts/monitor.py --lines 5        # five status lines, then exit
"""

from __future__ import annotations

import argparse
import sys
import time

try:  # `python gcs_scripts/monitor.py` (this folder on sys.path), or the package installed
    from mavclient import arguments, link, runner
except ImportError:  # `python -m gcs_scripts.monitor` without it installed
    from .mavclient import arguments, link, runner


def status_line(v: link.Vehicle, seen: dict) -> str:
    hb = v.heartbeat
    parts = [f"{v.mode_name:<13}", "ARMED   " if v.armed else "disarmed"]
    lp = v.lpos
    parts.append(f"N {lp.x:7.2f} E {lp.y:7.2f} D {lp.z:6.2f} m" if lp else "position ?")
    gp = seen.get("GLOBAL_POSITION_INT")
    if gp:
        parts.append(f"{gp.lat / 1e7:.6f},{gp.lon / 1e7:.6f} rel {gp.relative_alt / 1000:.1f} m")
    bat = seen.get("BATTERY_STATUS")
    ss = seen.get("SYS_STATUS")
    if bat is not None and bat.voltages[0] != 0xFFFF:
        parts.append(f"bat {bat.voltages[0] / 1000:.2f} V {bat.battery_remaining}%")
    elif ss is not None and ss.voltage_battery != 0xFFFF:
        parts.append(f"bat {ss.voltage_battery / 1000:.2f} V {ss.battery_remaining}%")
    else:
        parts.append("bat ?")
    mc = seen.get("MISSION_CURRENT")
    parts.append(f"wp {mc.seq + 1}/{mc.total}" if mc and mc.total else "wp -")
    if hb is None:
        return "no heartbeat yet"
    return " | ".join(parts)


def build_parser() -> argparse.ArgumentParser:
    parser = arguments.Parser(prog="monitor.py", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter,
                              epilog="exit status: 0 done (Ctrl-C or --lines reached), "
                                     "1 link lost, 2 bad input.")
    arguments.add_link_arguments(parser)
    parser.add_argument("--period", type=arguments.positive_float, default=1.0, metavar="S",
                        help="seconds between status lines (default: %(default)s)")
    parser.add_argument("--lines", type=int, default=0, metavar="N",
                        help="exit after N status lines (default: 0 = run until Ctrl-C)")
    parser.add_argument("--timeout", type=arguments.positive_float, default=10 ** 9, metavar="S",
                        help="overall wall-clock limit in seconds (default: none)")
    return parser


def monitor(v: link.Vehicle, args) -> None:
    v.discover(min(args.timeout, 30.0))
    seen: dict = {}
    tty = sys.stdout.isatty()
    printed = 0
    next_line = time.monotonic()
    while args.lines <= 0 or printed < args.lines:
        m = v.pump(0.05)
        if m is not None:
            seen[m.get_type()] = m
            if m.get_type() == "STATUSTEXT" and tty:
                print()  # keep the status line; _absorb printed the text
        if time.monotonic() >= next_line:
            line = status_line(v, seen)
            print(("\r" + line + "\x1b[K") if tty else line, end="" if tty else "\n", flush=True)
            printed += 1
            next_line += args.period
    if tty:
        print()


def main(argv=None) -> int:
    try:
        return runner.run(build_parser(), monitor, argv, land_on_failure=False)
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
