"""``sil view``: watch a flight live in Rerun, or replay a tlog (the ``[view]`` extra).

Live: one more Zenoh subscriber of the stack's observer keys (``sil/<id>/truth``,
``/status``, ``/mission``; never the lockstep keys), logged to Rerun on sim time. By
default it serves Rerun's web viewer from the installed package on 127.0.0.1 and prints
the URL to open; ``--spawn`` opens the native viewer instead, ``--save FILE.rrd`` records
to a file (add ``--serve`` to do both). ``--tlog FILE`` turns a tlog of this vehicle into
the same views. ``rerun`` is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import os

from sil_contract import runconfig

PROG = "sil view"
EXTRA = "needs the [view] extra (rerun-sdk): pip install -e '.[view]'"


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_argument_group("what to show")
    src.add_argument("--zenoh-port", type=runconfig.port, default=runconfig.DEFAULT_ZENOH_PORT,
                     help="TCP port of the (first) simulator's Zenoh peer at 127.0.0.1, as given to "
                          "`sil up --zenoh-port` (default: %(default)s)")
    src.add_argument("--vehicles", type=_vehicle_count, default=1,
                     help="connect to N simulators on --zenoh-port .. --zenoh-port + N - 1, as "
                          "`sil up --vehicles N` starts them (default: 1)")
    src.add_argument("--zenoh-connect", action="append", metavar="ENDPOINT",
                     help="reach the stack through this Zenoh router instead (e.g. tcp/host:7447, "
                          "see `sil router`); repeatable")
    src.add_argument("--zenoh-config", metavar="FILE",
                     help="Zenoh JSON5 config to start from (TLS, authentication; docs/zenoh.md)")
    src.add_argument("--vehicle-id", type=runconfig.vehicle_id, action="append", metavar="ID",
                     help="show only this vehicle (repeatable; default: every vehicle found)")
    src.add_argument("--tlog", metavar="FILE",
                     help="replay this tlog (the autopilot's DATA_DIR/logs/*.tlog, or one QGC or "
                          "MAVProxy wrote flying this vehicle) instead of a live stack")
    src.add_argument("--wait", type=runconfig.non_negative_float, default=3.0, metavar="S",
                     help="wall seconds to look for a running stack (each of its --vehicles) before "
                          "giving up (default: 3)")
    src.add_argument("--duration", type=runconfig.non_negative_float, default=0.0, metavar="S",
                     help="stop after S sim seconds of flight (every vehicle); 0 = until Ctrl-C "
                          "(default: 0)")
    out = p.add_argument_group("where it goes")
    out.add_argument("--save", metavar="FILE.rrd",
                     help="record to this Rerun file instead of serving a viewer (open it later "
                          "with `rerun FILE.rrd`)")
    out.add_argument("--serve", action="store_true",
                     help="serve the web viewer too when --save or --spawn is given (it is the "
                          "default otherwise)")
    out.add_argument("--spawn", action="store_true",
                     help="open Rerun's native viewer (needs a display and a GPU driver) instead "
                          "of serving the web viewer")
    out.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                     help="address the web viewer and its data server listen on; 0.0.0.0 opens "
                          "them to the network (default: %(default)s, this machine only)")
    out.add_argument("--web-port", type=runconfig.port, default=9090,
                     help="HTTP port of the web viewer; 0 = any free port (default: %(default)s)")
    out.add_argument("--nice", type=_niceness, default=10, metavar="N",
                     help="lower this process's CPU priority (and its viewer's) by N, so that on a "
                          "busy machine the view yields to the lockstep and drops samples instead "
                          "of slowing the flight; 0 = unchanged (default: %(default)s)")
    out.add_argument("--viewer-exe", metavar="FILE",
                     help="the rerun executable to run (default: the one in the installed "
                          "rerun-sdk wheel)")


_vehicle_count = runconfig.whole_number(1, 254, "vehicles")
_niceness = runconfig.whole_number(0, 19, "niceness")


def register(sub) -> None:
    p = sub.add_parser("view", help="watch a flight live in 3D (Rerun), or replay a tlog",
                       description="A live 3D view of the stack's flight in Rerun (pose, trail, "
                                   "reference and setpoint, mission, attitude, rates, rotor speeds, "
                                   "thrust, tracking errors, mode/armed/battery) on sim time, fed "
                                   "from the Zenoh telemetry; or a tlog replayed into the same "
                                   "views. Needs the [view] extra. See docs/view.md.")
    add_arguments(p)
    p.set_defaults(run=main)


def check_extra(prog: str = PROG, what: str = "") -> None:
    """One line, exit 2, when rerun-sdk is not installed (``what``: the option that needs it)."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        runconfig.fail(prog, f"{what} {EXTRA}".strip())


def main(args) -> int:
    check_extra()
    try:
        _check(args)
        from sil_tools.view import run

        return run.run(args)
    except runconfig.CliError as e:
        runconfig.fail(PROG, str(e))


def _check(args) -> None:
    """Bad input that needs no stack, refused before anything starts (raises CliError)."""
    runconfig.check_file_arg(PROG, args.save, "--save file")
    runconfig.check_zenoh_config(PROG, args.zenoh_config)
    if args.save:
        parent = os.path.dirname(os.path.abspath(args.save))
        if not os.path.isdir(parent):
            raise runconfig.CliError(f"--save {args.save}: directory {parent} does not exist")
    if args.spawn and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise runconfig.CliError("--spawn needs a display (DISPLAY or WAYLAND_DISPLAY is not set): "
                           "serve the web viewer (the default) or --save a file instead")
    if args.viewer_exe and not os.access(args.viewer_exe, os.X_OK):
        raise runconfig.CliError(f"--viewer-exe {args.viewer_exe}: not an executable file")

