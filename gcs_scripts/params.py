#!/usr/bin/env python3
"""Vehicle parameters over MAVLink: get, set, dump to a file, load from a file.

PX4 semantics (pymavlink only, works with PX4 SITL too): INT32 values travel bytewise in
PARAM_VALUE's float; a set is sent with the vehicle's own type and succeeds only when the
PARAM_VALUE echo carries the new value (a refused set echoes the old one: the vehicle's
STATUSTEXT says why). Dump/load use QGroundControl's .params text format
(``sysid compid name value type`` tab-separated, '#' comments).

examples:
  python gcs_scripts/params.py get MIS_TAKEOFF_ALT BS_CZ1
  python gcs_scripts/params.py set MIS_TAKEOFF_ALT 4
  python gcs_scripts/params.py dump vehicle.params
  python gcs_scripts/params.py load vehicle.params
"""

from __future__ import annotations

import argparse
import sys

try:  # `python gcs_scripts/params.py` (this folder on sys.path), or the package installed
    from mavclient import arguments, errors, link, params, px4, runner
except ImportError:  # `python -m gcs_scripts.params` without it installed
    from .mavclient import arguments, errors, link, params, px4, runner

TYPE_NAMES = {params.PARAM_INT32: "INT32", params.PARAM_REAL32: "REAL32"}


def fmt(msg) -> str:
    value = params.param_decode(msg)
    return f"{params.param_name(msg)} = {value:g}" if isinstance(value, float) else \
        f"{params.param_name(msg)} = {value}"


def read_params_file(path: str) -> list[tuple[str, str]]:
    out = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split()
            if len(parts) >= 5:  # QGC: sysid compid name value type
                out.append((parts[2], parts[3]))
            elif len(parts) == 2:  # NAME VALUE
                out.append((parts[0], parts[1]))
            else:
                raise ValueError(f"{path}:{n}: expected 'sysid compid name value type'")
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = arguments.Parser(prog="params.py", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter,
                              epilog="exit status: 0 success, 1 a parameter failed or "
                                     "the vehicle did not answer, 2 bad input.")
    arguments.add_link_arguments(parser)
    parser.add_argument("--timeout", type=arguments.positive_float, default=60.0, metavar="S",
                        help="overall wall-clock limit in seconds (default: %(default)s)")
    sub = parser.add_subparsers(dest="action", required=True)
    g = sub.add_parser("get", help="print parameters")
    g.add_argument("names", nargs="+", metavar="NAME")
    s = sub.add_parser("set", help="set one parameter")
    s.add_argument("name")
    s.add_argument("value")
    d = sub.add_parser("dump", help="fetch every parameter; write a .params file (or stdout)")
    d.add_argument("file", nargs="?", default="-")
    lo = sub.add_parser("load", help="set every parameter of a .params (or NAME VALUE) file")
    lo.add_argument("file")
    return parser


def action(v: link.Vehicle, args) -> None:
    v.discover(args.timeout)
    if args.action == "get":
        for name in args.names:
            print(fmt(params.read_param(v, name)), flush=True)
    elif args.action == "set":
        got = params.set_param(v, args.name, args.value)
        print(f"{args.name} = {got:g}" if isinstance(got, float) else f"{args.name} = {got}", flush=True)
    elif args.action == "dump":
        values = params.fetch_all_params(v)
        lines = ["# Onboard parameters for vehicle %d" % v.sysid, "#",
                 "# Vehicle-Id Component-Id Name Value Type"]
        for name in sorted(values):
            m = values[name]
            value = params.param_decode(m)
            text = repr(value) if isinstance(value, float) else str(value)
            lines.append(f"{v.sysid}\t{px4.VEHICLE_COMPID}\t{name}\t{text}\t{m.param_type}")
        out = "\n".join(lines) + "\n"
        if args.file == "-":
            sys.stdout.write(out)
        else:
            with open(args.file, "w") as f:
                f.write(out)
            v.progress.line(f"wrote {len(values)} parameters to {args.file}")
    elif args.action == "load":
        failed = []
        for name, value in args.entries:
            try:
                params.set_param(v, name, value)
            except errors.FlightError as e:
                failed.append(str(e))
        v.progress.line(f"loaded {len(args.entries) - len(failed)} of {len(args.entries)} parameters")
        if failed:
            raise errors.FlightError("; ".join(failed))


def main(argv=None) -> int:
    parser = build_parser()

    def validate(args):
        if args.action == "set":
            try:
                float(args.value)
            except ValueError:
                parser.error(f"not a number: {args.value!r}")
        if args.action == "load":
            try:
                args.entries = read_params_file(args.file)
            except (OSError, ValueError) as e:
                parser.error(str(e))
    parser.validate = validate
    return runner.run(parser, action, argv, land_on_failure=False)


if __name__ == "__main__":
    sys.exit(main())
