"""``sil-sim`` / ``python -m simulator``: the simulator process.

Lockstep (docs/lockstep.md "Time: the simulator is the clock"): publish the state sample
for sim time t, wait for the autopilot's actuator message with the same sequence number,
integrate one control period, repeat. The simulator is the clock; ``--speed`` paces it
against the wall clock.

Until an autopilot first answers, the sim clock is paused; an autopilot lost later
(``--peer-timeout`` or its liveliness token) leaves the world free-running with the
motors' failsafe until one answers again: see :mod:`simulator.lockstep`.

This module is the command line only: it parses the arguments, places the process and sets up
logging, then loads the world (:mod:`simulator.process`, where numba's compiled plant loads),
so ``--help`` and a bad flag answer at once.
"""

from __future__ import annotations

import argparse
import sys

from sil_contract import runconfig
from simulator.friction import Friction

SUPPLIED = {"friction": ([f.value for f in Friction], Friction.QUADRATIC.value)}  # its forms: simulator.friction


def build_parser() -> argparse.ArgumentParser:
    """``sil-sim``'s parser, generated from the run configuration (sil_contract.runconfig)."""
    return runconfig.parser(
        runconfig.SIM, supplied=SUPPLIED,
        description="Quadrotor simulator (the paper's Newton-Euler plant, RK4) in lockstep with "
                    "the autopilot over Zenoh; streams MAVLink ground truth over UDP.")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # the world, loaded once the arguments are good and before --cpus: the two processes of a
    # pair that sil up pins to one CPU load their modules on any CPU, side by side (0.7 s
    # sooner to the first HEARTBEAT on two CPUs); --cpus then pins every thread
    from simulator import process

    runconfig.apply_cpus("sil-sim", args.cpus)  # every thread started from here inherits it
    runconfig.setup_logging(args.log_level, f"sim[{args.vehicle_id}]")
    return process.start(args)


if __name__ == "__main__":
    sys.exit(main())
