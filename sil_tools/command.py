"""``sil``: the command that holds every tool (``sil --help`` lists them).

Each tool module declares its subcommand with ``register(subparsers)`` and the function that
runs it (``set_defaults(run=...)``); this module only assembles them. Heavy imports (numpy,
matplotlib, pymavlink) happen inside the tools when they run, so ``sil up`` stays light.
"""

from __future__ import annotations

import argparse
import sys

from sil_contract import runconfig
from sil_tools import __version__, bench, compose, keys, launcher, router, warm
from sil_tools.lab import cli as lab_cli
from sil_tools.view import cli as view_cli


def build_parser() -> argparse.ArgumentParser:
    p = runconfig.Parser(
        prog="sil",
        description="MAVLink software-in-the-loop quadcopter: the paper's Newton-Euler plant "
                    "flown by a backstepping cascade, simulator and autopilot over Zenoh.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for tool in (launcher, view_cli, lab_cli, bench, compose, keys, router, warm):
        tool.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
