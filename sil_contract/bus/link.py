"""The Zenoh link: session settings, publisher settings, the lockstep receiver.

Why each setting is what it is (explicit endpoints and no multicast, the low-latency
transport, the lockstep publishers' BLOCK / express / REAL_TIME) is written in
docs/zenoh.md "Session settings" and "Publishers".
"""

from __future__ import annotations

import json
import math
import os
import threading
import time


# Every Zenoh runtime of the process handed over to one ("net": its single worker thread also
# drives the sockets' I/O). Zenoh's default spreads the work of one received message over
# three threads (the socket's reactor on "net", the link's reader on one of two "rx" workers,
# the accepted link on "acc"), each woken in turn: ~5 context switches per lockstep exchange
# and side, ~2.8 with one runtime; measured, a third less CPU per exchange and a shorter
# round trip (docs/zenoh.md "Session settings").
RUNTIME = "(rx: (handover: net), tx: (handover: net), acc: (handover: net), app: (handover: net))"
RUNTIME_ENV = "ZENOH_RUNTIME"


def single_runtime() -> bool:
    """Run this process's Zenoh on one runtime (:data:`RUNTIME`), unless ``ZENOH_RUNTIME``
    says otherwise. Zenoh reads it when the process opens its first session, once: call
    before that. True if this process now asks for :data:`RUNTIME`."""
    os.environ.setdefault(RUNTIME_ENV, RUNTIME)
    return os.environ[RUNTIME_ENV] == RUNTIME


def session_config(listen: list[str] | None = None, connect: list[str] | None = None,
                   lease_ms: int = 1000, mode: str = "peer", base_file: str | None = None,
                   explicit: frozenset[str] = frozenset({"listen", "connect", "mode"}),
                   lowlatency: bool = True):
    """A Zenoh config with explicit endpoints and no multicast scouting (docs/zenoh.md
    "Session settings": why).

    ``listen`` / ``connect`` are Zenoh endpoints such as ``tcp/127.0.0.1:7447``. A session
    with no listen endpoint listens nowhere (Zenoh's default would be every interface).
    ``mode`` is "peer" for the default direct simulator <-> autopilot link, "client" for a
    process that reaches the other only through a router (a peer that listens nowhere gets
    no traffic routed to it by a Zenoh 1.10 router: measured), "router" for `sil router`.
    ``lease_ms`` bounds how long a frozen peer's liveliness token survives.

    ``lowlatency``: Zenoh's low-latency unicast transport (the caller's thread writes the
    message to the socket: no hand-over to a TX thread, no batching), which requires QoS
    off; measured it halves the lockstep round trip on one CPU (docs/performance.md).
    Both ends must have it, or the link silently falls back to the normal transport (the
    extension is negotiated per link, an AND of both sides); a router on the path needs it
    too (``sil router`` and docker/zenoh-router.json5 set it). A ``--zenoh-config`` file
    that sets either ``transport/unicast/lowlatency`` or ``transport/unicast/qos`` decides
    both itself.

    A peer or client session also runs the process's Zenoh on one runtime
    (:func:`single_runtime`; a router keeps Zenoh's threads: it carries many links).

    ``base_file`` is a Zenoh JSON5 config to start from (``--zenoh-config``): TLS
    certificates, user/password authentication and any other setting pass through.
    Precedence: a value given on the command line wins over the file, a value in the file
    wins over these defaults. ``explicit`` names which of ``listen``, ``connect`` and
    ``mode`` came from the command line; the others, and every other setting made here
    (scouting, connect retry and timeout, lease), are defaults a file may set otherwise.
    """
    import zenoh

    if mode != "router":
        single_runtime()
    cfg = zenoh.Config.from_file(base_file) if base_file else zenoh.Config()
    in_file = config_file_keys(base_file) if base_file else set()

    def put(key: str, value: str, flag: str | None = None) -> None:
        given = any(k == key or k.startswith(key + "/") for k in in_file)  # the file sets it, or part of it
        if (flag is not None and flag in explicit) or not given:
            cfg.insert_json5(key, value)

    put("mode", json.dumps(mode), "mode")
    put("scouting/multicast/enabled", "false")
    put("listen/endpoints", json.dumps(list(listen or [])), "listen")
    put("connect/endpoints", json.dumps(list(connect or [])), "connect")
    # Start order must not matter: open() gives up waiting after 1 s (timeout_ms 0 would
    # mean "try once", measured) and Zenoh keeps retrying a connect endpoint that is not up
    # yet, every 250 ms at first and at least once a second, so a restarted peer is found.
    put("connect/timeout_ms", "1000")
    put("connect/exit_on_failure", "false")
    put("connect/retry", '{"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}')
    put("transport/link/tx/lease", str(int(lease_ms)))
    if lowlatency and not any(k.startswith(("transport/unicast/lowlatency", "transport/unicast/qos"))
                              for k in in_file):
        cfg.insert_json5("transport/unicast/lowlatency", "true")
        cfg.insert_json5("transport/unicast/qos/enabled", "false")
    return cfg


def config_file_keys(path: str) -> set[str]:
    """Every key path a Zenoh JSON5 config file sets ("listen/endpoints", "mode", ...)."""
    import json5

    with open(path, encoding="utf-8") as f:
        data = json5.load(f)
    out: set[str] = set()

    def walk(node, prefix: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                key = f"{prefix}/{k}" if prefix else str(k)
                out.add(key)
                walk(v, key)
    walk(data, "")
    return out


def lockstep_publisher(session, key: str):
    """A publisher for a lockstep key, with the settings measured to matter for its latency:
    congestion control BLOCK (a sample is never dropped), express (never batched), priority
    REAL_TIME (docs/zenoh.md "Publishers")."""
    import zenoh

    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK,
        express=True,
        priority=zenoh.Priority.REAL_TIME,
    )



def observer_publisher(session, key: str):
    """A publisher for an observer key: congestion control DROP (a slow or frozen observer
    loses samples, the publisher never waits), not express (Zenoh may batch), ordinary
    DATA priority, below the lockstep's REAL_TIME."""
    import zenoh

    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.DROP,
        express=False,
        priority=zenoh.Priority.DATA,
    )


class LockstepReceiver:
    """FIFO subscriber with a wall-clock timeout and an optional spin phase.

    Zenoh's ``recv()`` has no timeout and a callback subscriber costs more per round trip
    (measured), so the loop's own thread blocks in ``recv()`` and a watchdog thread injects
    an empty session-local sample when a wait has lasted longer than its timeout;
    :meth:`recv` then returns ``None``. The watchdog sleeps until the current wait's
    deadline, or ``tick`` while nothing waits; a wait whose deadline comes before the
    watchdog's next wake-up wakes it to sleep until that deadline. So it costs a few wake-ups
    per second, not one per exchange, and fires on time whatever the mix of timeouts.

    Waking a blocked Python thread costs ~40 us per hop on these machines, so for ``spin``
    seconds the receiver first polls ``try_recv()``, yielding the CPU between polls so that
    the peer (or Zenoh's own threads) can run. It spins only while waits are short: after a
    wait longer than the spin window it blocks at once, and the owner turns the spin off
    (:attr:`spin` = 0) where it cannot pay: a simulator that paces to the wall clock, and an
    autopilot whose simulator says it does (``StateSample.paced``).
    """

    def __init__(self, session, key: str, tick: float = 0.5, capacity: int = 256,
                 spin: float = 0.0):
        import zenoh

        self.spin = spin  # seconds to poll before blocking
        self._spin_ok = True  # the last wait was short enough to be worth spinning for

        self._sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))
        self._wake = session.declare_publisher(key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        # wake() comes from other threads (a Zenoh liveliness callback): the wake publisher is
        # never used while close() undeclares it (Zenoh refuses that: "Already borrowed")
        self._wake_lock = threading.Lock()
        self._deadline = math.inf  # wall-clock time.monotonic() after which to wake recv
        self._woken = False  # the watchdog fired for the current wait
        self._stale = 0  # watchdog samples still to come for waits that real data ended
        self._lock = threading.Lock()
        self._idle = tick  # the watchdog's sleep while nothing waits (an earlier deadline nudges it)
        self._nudge = threading.Event()  # wakes the watchdog early: closing, or a shorter timeout
        self._wake_at = math.inf  # when the watchdog wakes next (a deadline before it nudges it)
        self._closing = False
        self._thread = threading.Thread(target=self._watch, name=f"wake:{key}", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while True:
            with self._lock:
                now, deadline = time.monotonic(), self._deadline
                fire = now >= deadline and not self._woken
                self._woken = self._woken or fire
                waiting = deadline != math.inf and not self._woken
                wait = max(deadline - now if waiting else self._idle, 0.001)
                self._wake_at = now + wait
            if fire:
                self._put_wake()
            if self._nudge.wait(wait):
                if self._closing:
                    return
                self._nudge.clear()

    def recv(self, timeout: float) -> bytes | None:
        """Next payload, or ``None`` after ``timeout`` wall seconds without one (or wake())."""
        try_recv = self._sub.try_recv
        while True:
            sample = try_recv()
            if sample is None:
                t0 = time.perf_counter()
                if self.spin > 0.0 and self._spin_ok:
                    end = t0 + self.spin
                    yield_cpu = os.sched_yield
                    while sample is None and time.perf_counter() < end:
                        yield_cpu()
                        sample = try_recv()
                if sample is None:
                    with self._lock:
                        self._woken = False
                        self._deadline = time.monotonic() + timeout
                        early = self._deadline < self._wake_at  # the watchdog would sleep past it
                    if early:
                        self._nudge.set()
                    sample = self._sub.recv()
                    data = sample.payload.to_bytes()
                    with self._lock:
                        self._deadline = math.inf
                        if self._woken and data:
                            self._stale += 1  # the watchdog fired too, its sample is on its way
                    self._spin_ok = time.perf_counter() - t0 <= self.spin
                    if data:
                        return data
                    if self._stale:
                        self._stale -= 1
                        continue
                    return None
                self._spin_ok = time.perf_counter() - t0 <= self.spin
            data = sample.payload.to_bytes()
            if data:
                return data
            if self._stale:  # a wake-up that lost the race against real data: not a timeout
                self._stale -= 1
                continue
            return None

    def poll(self) -> bytes | None:
        """A payload if one is waiting, else ``None`` at once (wake-ups are skipped)."""
        while True:
            sample = self._sub.try_recv()
            if sample is None:
                return None
            data = sample.payload.to_bytes()
            if data:
                return data

    def wake(self) -> None:
        """Make a blocked :meth:`recv` return ``None`` now (thread-safe; nothing once closed)."""
        self._put_wake()

    def _put_wake(self) -> None:
        with self._wake_lock:
            if self._wake is not None:
                self._wake.put(b"")

    def close(self) -> None:
        self._closing = True
        self._nudge.set()
        self._thread.join(timeout=1.0)
        with self._wake_lock:
            wake, self._wake = self._wake, None
        wake.undeclare()
        self._sub.undeclare()


def wait_matching(publisher, timeout: float) -> bool:
    """Wait (wall clock) until ``publisher`` has a matching subscriber; True if it has."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if publisher.matching_status.matching:
            return True
        time.sleep(0.005)
    return publisher.matching_status.matching
