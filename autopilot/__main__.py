"""``sil-autopilot`` / ``python -m autopilot``: the autopilot process.

Per state sample from the simulator (Zenoh ``sil/<id>/state``): run one control step, publish
the rotor speeds (``sil/<id>/actuators``) at once, then, while the simulator integrates,
handle MAVLink input and send the telemetry due (and, for observers such as ``sil view``, its
status on ``sil/<id>/status``: :mod:`autopilot.observe`). Everything runs on sim time; the only wall
clock is the state-stream watchdog: without a sample for ``--state-timeout`` seconds the
vehicle reports the stream lost (HEARTBEAT CRITICAL, STATUSTEXT), keeps its MAVLink links
alive on the wall clock, refuses to arm, and recovers when samples return.

State kept across restarts lives in ``--data-dir``: ``params.json`` (parameters that differ
from their defaults), ``mission.json`` (the last mission uploaded) and ``logs/*.tlog`` (every
MAVLink packet sent and received).

This module is the command line only: it parses the arguments, places the process and sets up
logging, then loads the flight stack (:mod:`autopilot.process`, where numba's compiled laws
load), so ``--help`` and a bad flag answer at once.
"""

from __future__ import annotations

import argparse
import sys

from autopilot.control import registry
from sil_contract import runconfig

SUPPLIED = {"controller": (registry.NAMES, registry.DEFAULT)}  # the controllers: autopilot.control.registry


def build_parser() -> argparse.ArgumentParser:
    """``sil-autopilot``'s parser, generated from the run configuration (sil_contract.runconfig)."""
    return runconfig.parser(
        runconfig.AUTOPILOT, supplied=SUPPLIED,
        description="Backstepping autopilot (the paper's cascade) as a PX4-compatible MAVLink "
                    "vehicle; flies the simulator over Zenoh in lockstep.")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # the flight stack, loaded once the arguments are good and before --cpus: the two
    # processes of a pair that sil up pins to one CPU load their modules on any CPU, side by
    # side (0.7 s sooner to the first HEARTBEAT on two CPUs); --cpus then pins every thread
    from autopilot import process

    runconfig.apply_cpus("sil-autopilot", args.cpus)  # every thread started from here inherits it
    runconfig.setup_logging(args.log_level, f"autopilot[{args.vehicle_id}]")
    return process.start(args)


if __name__ == "__main__":
    sys.exit(main())
