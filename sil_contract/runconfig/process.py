"""What every process does with its run options at start: apply ``--cpus`` (before the Zenoh
session opens), set up logging, refuse at once a file argument or Zenoh config that can never
work (one line, exit 2), settle what it built before its loop, and stop cleanly on
SIGINT/SIGTERM.
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import sys
import threading

from sil_runtime import placement
from sil_contract.runconfig.generate import fail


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


def open_zenoh(prog: str, failure: str, **settings):
    """The process's Zenoh session, opened with ``link.session_config(**settings)``; if Zenoh
    refuses it, one line (``failure: why``), exit 2."""
    import zenoh

    from sil_contract.bus.link import session_config

    try:
        return zenoh.open(session_config(**settings))
    except zenoh.ZError as e:
        fail(prog, f"{failure}: {e}")


def apply_cpus(prog: str, cpus: frozenset[int] | None) -> None:
    """Apply ``--cpus`` to every thread of the process, and (inherited) to those it starts
    later: before the Zenoh session opens; a CPU this process may not use is one line, exit 2."""
    if cpus is None:
        return
    try:
        placement.apply(cpus)
    except placement.PlacementError as e:
        fail(prog, str(e))


def setup_logging(level: str, name: str) -> None:
    logging.basicConfig(level=getattr(logging, level),
                        format=f"%(asctime)s {name} %(levelname)s %(message)s",
                        datefmt="%H:%M:%S", stream=sys.stderr)


def settle() -> None:
    """The process is built and its loop is next: what it has made so far (numba's compiled
    kernels and type system, the MAVLink dialect, the world, the parameter table) lives until
    it exits. Collect once, then move all of it out of the cyclic garbage collector's reach
    (``gc.freeze``): the loop's full collections no longer walk those ~110,000 objects (a
    pause of 30-55 ms in the lockstep each), and the interpreter's shutdown no longer
    collects them one by one (0.3-0.6 s of CPU per process exit, measured: what every
    stop of a stack, every test's teardown, paid)."""
    gc.collect()
    gc.freeze()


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

    def stopping(self) -> None:
        """The process's work is done and it is on its way out: a SIGINT or SIGTERM from now
        on is ignored. Python restores the default action of a signal with a Python handler
        when it finalizes, so a SIGTERM sent by a supervisor (``sil up``, the pytest plugin)
        that stops a process already exiting by itself (``--duration`` over) would otherwise
        kill it mid-exit and its exit status would read as a crash."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
