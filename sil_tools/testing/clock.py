"""The test's side of the gated clock (``sil up --gated``): sim time advances in chunks the
test grants, so what a test sends reaches the autopilot at a sim step its own decisions pick.

Each simulator holds at the sim time granted on ``sil/<id>/clock/grant``; once its autopilot
has sent every output of the steps before (``simulator/lockstep.py``, ``HELD``) it says so on
``sil/<id>/clock/held``. :meth:`ClockGate.advance` grants every vehicle the next multiple of
``chunk_s`` and returns when each is held there and the truth readers have every sample sent
before the hold. The ground stations then read everything pending, the test decides and
sends, and the next ``advance`` lets the vehicles act on it: the same seed flies the same
trajectory, whatever the machine's load (docs/testing.md, "Determinism").
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Optional

from sil_contract.bus import keys, link, wire

CHUNK_S = 0.05  # sim seconds per grant: 12.5 control periods at 250 Hz, the 20 Hz of a setpoint stream
CHUNK_WALL_S = 30.0  # wall seconds a simulator may take for one chunk before the test fails
GRANT_RESEND_S = 0.25  # wall seconds after which a grant not yet acted on is sent again
TRUTH_CATCH_UP_S = 2.0  # wall seconds the truth readers get to take what was sent before a hold


class ClockError(Exception):
    """A simulator did not reach the granted sim time (hung, dead, or unreachable)."""


class ClockGate:
    def __init__(self, vehicle_ids: list[int], connect: list[str], mode: str = "peer", *,
                 chunk_s: float = CHUNK_S, wall_factor: float = 1.0,
                 truth: Optional[Callable[[int], object]] = None):
        import zenoh

        self.chunk_s = chunk_s
        self.wall_factor = wall_factor
        self.truth = truth  # sysid -> its TruthSeries (or None): waited for after each hold
        self.k = 0  # grants so far: the clock is granted k * chunk_s
        self.held: dict[int, tuple] = {}  # sysid -> (seq, t, t_truth) of its newest hold
        self._cv = threading.Condition()
        self._session = zenoh.open(link.session_config(listen=[], connect=connect, mode=mode))
        self._grants = {v: self._session.declare_publisher(keys.clock_grant(v)) for v in vehicle_ids}
        self._subs = [self._session.declare_subscriber(keys.clock_held(v), self._on_held(v))
                      for v in vehicle_ids]

    def _on_held(self, sysid: int):
        def callback(sample) -> None:  # a Zenoh thread
            try:
                held = wire.ClockMessage.decode(sample.payload.to_bytes())
            except wire.CodecError:
                return
            with self._cv:
                old = self.held.get(sysid)
                # newer, or a restarted simulator (its samples count from 0 again: it runs
                # up to the time granted so far, then holds with the others)
                if old is None or held[1] >= old[1] or held[0] < old[0]:
                    self.held[sysid] = held
                self._cv.notify_all()
        return callback

    @property
    def t(self) -> float:
        """The sim time granted so far."""
        return self.k * self.chunk_s

    def _wait_held(self, until: float, wall_s: float, what: str, grant: Optional[bytes] = None) -> None:
        end = time.monotonic() + wall_s * self.wall_factor
        resend = time.monotonic() + GRANT_RESEND_S
        with self._cv:
            while True:
                behind = [v for v in self._grants if v not in self.held or self.held[v][1] < until - 1e-9]
                if not behind:
                    return
                left = end - time.monotonic()
                if left <= 0:
                    where = ", ".join(f"vehicle {v} at sim t={self.held[v][1]:.3f} s" if v in self.held
                                      else f"vehicle {v} never held" for v in behind)
                    raise ClockError(f"gated clock: {what} within {wall_s * self.wall_factor:g} s of wall "
                                     f"time ({where})")
                if grant is not None and time.monotonic() >= resend:
                    # a simulator that (re)connected after the grant went out has not heard it
                    for v in behind:
                        self._grants[v].put(grant)
                    resend = time.monotonic() + GRANT_RESEND_S
                self._cv.wait(min(left, GRANT_RESEND_S))

    def start(self, wall_s: float) -> None:
        """Wait for every simulator's first hold (sim time 0, its autopilot answering)."""
        self._wait_held(0.0, wall_s, "no simulator held its clock at the start")
        self._truth_catch_up()

    def advance(self) -> None:
        """Grant the next chunk to every vehicle; return once each is held there."""
        self.k += 1
        until = self.k * self.chunk_s
        payload = wire.ClockMessage(self.k, until).encode()
        for pub in self._grants.values():
            pub.put(payload)
        self._wait_held(until, CHUNK_WALL_S, f"the simulators did not reach sim t={until:.3f} s", payload)
        self._truth_catch_up()

    def _truth_catch_up(self) -> None:
        """The truth readers (threads) take every sample sent before the holds."""
        if self.truth is None:
            return
        end = time.monotonic() + TRUTH_CATCH_UP_S * self.wall_factor
        for sysid, (_, _, t_truth) in list(self.held.items()):
            series = self.truth(sysid)
            if series is None or t_truth < 0:
                continue
            want = round(t_truth * 1000.0) / 1000.0 - 1e-9  # the stream's time_boot_ms
            while not (series.samples and series.samples[-1].t >= want) and time.monotonic() < end:
                time.sleep(0.0001)

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        for pub in self._grants.values():
            pub.undeclare()
        self._session.close()
