"""Child processes and ports for the tools: start, stop and place on free ports.

Used by the launcher, the benchmark, the lab's MAVLink flights and the tests; the processes
themselves never need it.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time


def stop_processes(procs, grace: float = 10.0) -> None:
    """SIGTERM every child still running, then SIGKILL those not gone after ``grace`` s."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.terminate()
    end = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that is free right now (for tests and benchmarks)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_next_range = [20000 + (os.getpid() * 37) % 20000]  # spread parallel test runs apart


def free_port_range(n: int, kind: int = socket.SOCK_DGRAM) -> int:
    """A base port such that base .. base + n - 1 are all free on 127.0.0.1 right now.

    Successive calls return disjoint ranges.
    """
    base = _next_range[0]
    while base + n < 65000:
        socks = []
        try:
            for k in range(n):
                s = socket.socket(socket.AF_INET, kind)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            _next_range[0] = base + n
            return base
        except OSError:
            base += n
        finally:
            for s in socks:
                s.close()
    raise OSError("no free port range")
