"""The command-line conventions every process follows (``sil-sim``, ``sil-autopilot``, ``sil``).

One-line errors with exit code 2 (never a usage dump or a traceback), the argument types
and defaults the processes share (ports, rates, spin), logging setup, and the stop flag
that SIGINT/SIGTERM set.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import sys
import threading

from sil_runtime import placement

DEFAULT_GCS_PORT = 14550  # QGroundControl listens here (PX4 SITL convention)
DEFAULT_API_PORT = 14540  # MAVSDK / scripts listen here
DEFAULT_TRUTH_PORT = 14560  # simulator ground truth
DEFAULT_ZENOH_PORT = 7447  # simulator's Zenoh peer listens here (tcp)
DEFAULT_GCS_BIND_PORT = 18570  # PX4 SITL's local port of the GCS link
DEFAULT_API_BIND_PORT = 14580  # PX4 SITL's local port of the API (offboard) link
DEFAULT_SPIN_US = 300.0  # lockstep receive: poll this long before blocking (docs/performance.md)


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def fail(prog: str, message: str) -> "NoReturn":  # noqa: F821
    message = " ".join(part.strip() for part in str(message).splitlines() if part.strip())
    print(f"{prog}: error: {message}", file=sys.stderr)  # one line, even for Zenoh's errors
    raise SystemExit(2)


def check_file_arg(prog: str, path, what: str) -> None:
    """Fail fast (one line, exit 2) for a file argument that can never be written or read:
    a directory. Checked at start, not when the first save or the shutdown trips over it."""
    if path is not None and os.path.isdir(path):
        fail(prog, f"{what} {path} is a directory")


def check_zenoh_config(prog: str, path: str | None) -> None:
    """Parse ``--zenoh-config`` at start: a missing or malformed file is one line, exit 2."""
    if path is None:
        return
    import zenoh

    from sil_contract.bus.link import config_file_keys

    try:
        zenoh.Config.from_file(path)
        config_file_keys(path)
    except Exception as e:  # zenoh.ZError, or OSError/ValueError from the binding or json5
        fail(prog, f"bad --zenoh-config {path}: {e}")


class Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr (no usage dump), exit code 2."""

    def error(self, message: str) -> "NoReturn":  # noqa: F821
        fail(self.prog, f"{message} (see {self.prog} --help)")


def non_negative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return v


def positive_float(text: str) -> float:
    v = non_negative_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def whole_number(lo: int, hi: int, what: str = "value"):
    """An argparse type: a whole number ``lo..hi``, refused in one line otherwise."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a whole number, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what} must be {lo}..{hi}, got {v}")
        return v
    parse.__name__ = what.replace(" ", "_")  # argparse names the type in its messages
    return parse


port = whole_number(0, 65535, "port")
vehicle_id = whole_number(1, 254, "vehicle id (MAVLink sysid)")


def add_spin(parser: argparse.ArgumentParser) -> None:
    """``--spin-us``: the lockstep receive's polling window (sil_contract.bus.link.LockstepReceiver)."""
    parser.add_argument("--spin-us", type=non_negative_float, default=DEFAULT_SPIN_US,
                        help="poll this many microseconds for the lockstep peer's message before "
                             "blocking; saves ~40 us per exchange at the cost of CPU "
                             "(default: %(default)s; 0 = always block)")


def add_pace_quantum(parser: argparse.ArgumentParser) -> None:
    """``--pace-quantum``: how far the simulator's paced clock may run ahead (simulator.lockstep)."""
    parser.add_argument("--pace-quantum", type=non_negative_float, default=20.0, metavar="MS",
                        help="with --speed > 0: let the sim clock run up to this many wall "
                             "milliseconds ahead, then sleep until on time (a few periods per "
                             "wake-up: less idle CPU); 0 = sleep every period (default: 20)")


def cpu_list(text: str) -> frozenset[int]:
    try:
        return placement.parse_cpus(text)
    except placement.PlacementError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_cpus(parser: argparse.ArgumentParser) -> None:
    """``--cpus``: pin the process, every thread it will start included (sil_runtime.placement)."""
    parser.add_argument("--cpus", type=cpu_list, default=None, metavar="LIST",
                        help="run this process, Zenoh's threads included, on these CPUs only "
                             "(a Linux CPU list: 0, 0-3, 0,2); `sil up --pin` sets it "
                             "(default: wherever the kernel schedules it)")


def apply_cpus(prog: str, cpus: frozenset[int] | None) -> None:
    """Apply ``--cpus`` before any thread starts; a CPU this process may not use is one line, exit 2."""
    if cpus is None:
        return
    try:
        placement.apply(cpus)
    except placement.PlacementError as e:
        fail(prog, str(e))


def add_logging(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--log-level", default="INFO",
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                        help="logging threshold (default: %(default)s)")


def add_observe_rate(parser: argparse.ArgumentParser, what: str) -> None:
    """``--observe-rate``: how often a process publishes for observers (``sil view``)."""
    parser.add_argument("--observe-rate", type=non_negative_float, default=50.0, metavar="HZ",
                        help=f"{what} for observers such as `sil view` on Zenoh, per sim second "
                             "(off the lockstep path, dropped under load); 0 = off (default: 50)")


def setup_logging(level: str, name: str) -> None:
    logging.basicConfig(level=getattr(logging, level),
                        format=f"%(asctime)s {name} %(levelname)s %(message)s",
                        datefmt="%H:%M:%S", stream=sys.stderr)


class StopFlag:
    """Set by SIGINT/SIGTERM; loops poll it and shut down cleanly."""

    def __init__(self) -> None:
        self.event = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def _handler(self, signum, frame) -> None:
        self.event.set()

    def __bool__(self) -> bool:
        return self.event.is_set()
