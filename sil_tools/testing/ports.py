"""Port leases: blocks of loopback ports that no other test process on this machine uses.

``free_port()`` (bind to port 0, close, hand the number on) races: between the close and
the child's bind, a parallel worker (pytest-xdist ``-n auto``) can be handed the same number.
A lease instead takes an exclusive ``flock`` on one lock file per block of ``BLOCK`` ports
(``$TMPDIR/sil-quad-ports/block-<n>.lock``) and holds it for the life of the stack: every
process that leases this way skips the block, and the kernel drops the lock when the holder
dies (even by kill -9), so a lease never goes stale. Each port of a block is also checked
bindable (UDP and TCP) right then, which keeps clear of processes that do not lease.

Blocks are taken below the kernel's ephemeral range (``ip_local_port_range``, usually from
32768), where ``bind(0)`` and outgoing connections never land.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import tempfile
from pathlib import Path

BLOCK = 8  # ports per lock file
FIRST_PORT = 20000  # leases start here (below the ephemeral range)
LOCK_DIR = Path(tempfile.gettempdir()) / "sil-quad-ports"


class PortsUnavailable(Exception):
    """No block of free ports could be leased, or a requested port is in use."""


def _ephemeral_low() -> int:
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def _lock_dir() -> Path:
    """The shared lock directory (sticky, world-writable), or this user's own if another
    user's is not writable here (leases then only exclude this user's runs)."""
    try:
        LOCK_DIR.mkdir(exist_ok=True)
        if LOCK_DIR.stat().st_uid == os.getuid():
            os.chmod(LOCK_DIR, 0o1777)
        if os.access(LOCK_DIR, os.W_OK):
            return LOCK_DIR
    except OSError:
        pass
    own = LOCK_DIR.with_name(f"{LOCK_DIR.name}-{os.getuid()}")
    own.mkdir(exist_ok=True)
    return own


def port_free(port: int) -> bool:
    """Can this process bind ``port`` on 127.0.0.1 for both UDP and TCP right now?"""
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


class PortLease:
    """``count`` consecutive ports, ``base .. base + count - 1``, held until :meth:`release`."""

    def __init__(self, count: int):
        if count < 1:
            raise ValueError("count must be >= 1")
        self.count = count
        self._locks: list[int] = []  # file descriptors holding the flocks
        self.base = self._acquire()

    @property
    def ports(self) -> list[int]:
        return list(range(self.base, self.base + self.count))

    def _acquire(self) -> int:
        self._dir = _lock_dir()
        blocks = -(-self.count // BLOCK)  # blocks this lease spans
        top = min(_ephemeral_low(), 65536)
        first = FIRST_PORT // BLOCK
        n_slots = (top - FIRST_PORT) // BLOCK - blocks + 1
        if n_slots <= 0:
            raise PortsUnavailable(f"no room for {self.count} ports below the ephemeral range ({top})")
        # start where this process's pid points, so parallel workers rarely contend
        start = (os.getpid() * 7919) % n_slots
        for i in range(n_slots):
            slot = first + (start + i) % n_slots
            if self._lock_blocks(slot, blocks):
                base = slot * BLOCK
                if all(port_free(p) for p in range(base, base + self.count)):
                    return base
                self._unlock()
        raise PortsUnavailable(f"no block of {self.count} free loopback ports between {FIRST_PORT} and {top}")

    def _lock_blocks(self, slot: int, blocks: int) -> bool:
        for b in range(slot, slot + blocks):
            fd = os.open(self._dir / f"block-{b}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                os.close(fd)
                self._unlock()
                if e.errno in (errno.EWOULDBLOCK, errno.EACCES):
                    return False
                raise
            self._locks.append(fd)
        return True

    def _unlock(self) -> None:
        for fd in self._locks:
            os.close(fd)  # closing the descriptor drops the flock
        self._locks.clear()

    def release(self) -> None:
        self._unlock()

    def __enter__(self) -> "PortLease":
        return self

    def __exit__(self, *exc) -> None:
        self.release()
