"""The live view: one more Zenoh subscriber, of the observer keys only.

It never subscribes to the lockstep keys (``sil/<id>/state``, ``/actuators``): each
subscriber there would add a synchronous write to every lockstep exchange, and one that
falls behind would stall the simulator's BLOCK publisher. It reads ``sil/<id>/truth``
(simulator), ``/status`` and ``/mission`` (autopilot), which their publishers drop under
congestion and decimate at the source (``--observe-rate``). Its own subscribers are ring
buffers (the oldest sample goes when the view falls behind, Zenoh's thread never waits);
lost samples show up as gaps in the sequence numbers and are counted.

Topology: as a Zenoh peer it connects to each simulator and also listens on a loopback
port of its own, so the autopilots (which listen nowhere) connect to it when Zenoh's
gossip tells them about it; through a router (``--zenoh-connect``) it is a client and the
router routes everything.
"""

from __future__ import annotations

import math
import sys
import time

from sil_contract.bus import keys, link, observers, wire
from sil_contract.runconfig import CliError
from sil_tools.view import log

RING = 512  # samples per key the view buffers before dropping the oldest
FLUSH_S = 0.3  # wall seconds between batches sent to Rerun (fewer, bigger chunks render faster)


def open_session(args):
    """The view's Zenoh session (raises CliError)."""
    import zenoh

    if args.zenoh_connect:
        listen, connect, mode = [], list(args.zenoh_connect), "client"
    else:
        port = args.zenoh_port
        listen = ["tcp/127.0.0.1:0"]  # so that the autopilots can reach the view (module doc)
        connect = [f"tcp/127.0.0.1:{port + k}" for k in range(args.vehicles)]
        mode = "peer"
    explicit = frozenset({"listen", "connect", "mode"})
    try:
        return zenoh.open(link.session_config(listen=listen, connect=connect, mode=mode,
                                              base_file=args.zenoh_config, explicit=explicit))
    except zenoh.ZError as e:
        raise CliError(f"cannot open the Zenoh session to {connect}: {e}") from None


def where(args) -> str:
    if args.zenoh_connect:
        return "router " + ", ".join(args.zenoh_connect)
    ports = [str(args.zenoh_port + k) for k in range(args.vehicles)]
    return "tcp/127.0.0.1:" + ",".join(ports)


def find_vehicles(session, wait: float, stop=None, expect: int = 1) -> list[int]:
    """Vehicle ids whose simulator's liveliness token is visible, asking for up to ``wait``
    wall seconds until ``expect`` of them answered (connecting takes a moment; a stack that
    is starting comes up meanwhile); what answered by then."""
    end = time.monotonic() + wait
    while not stop:
        ids = set()
        for reply in session.liveliness().get(keys.alive("*", keys.SIMULATOR), timeout=1.0):
            vid = keys.vehicle_of(reply.ok.key_expr) if reply.ok is not None else None
            if vid is not None:
                ids.add(vid)
        if len(ids) >= expect or time.monotonic() >= end:
            return sorted(ids)
        time.sleep(0.2)
    return []


class _Vehicle:
    def __init__(self, rec, vid: int):
        self.log = log.FlightLog(rec, vid)
        self.truth = self.status = 0  # samples received
        self.dropped = 0  # samples lost (publisher dropped, or the view's ring overflowed)
        self._last_seq: int | None = None
        self._step: int | None = None  # seq step between truth samples (the decimation)
        self.t = -math.inf  # newest sim time [s]

    def count(self, seq: int) -> None:
        last, self._last_seq = self._last_seq, seq
        if last is None or seq <= last:  # first sample, or a restarted simulator
            return
        gap = seq - last
        self._step = gap if self._step is None else min(self._step, gap)
        if gap > self._step:
            self.dropped += gap // self._step - 1


def run(args, rec, session, vehicle_ids: list[int], stop, alive, on_blueprint,
        on_ready=lambda: None) -> dict[int, _Vehicle]:
    """Log every observer sample into ``rec`` until ``stop``, ``--duration`` sim seconds, or
    ``alive()`` (the viewers) turns false; ``on_blueprint(ids)`` when a new vehicle shows up,
    ``on_ready()`` once subscribed."""
    import zenoh

    wanted = set(args.vehicle_id) if args.vehicle_id else None
    vehicles: dict[int, _Vehicle] = {}
    shown = set(vehicle_ids)
    subs = [(kind, session.declare_subscriber(keys.every(kind), zenoh.handlers.RingChannel(RING)))
            for kind in keys.OBSERVED]
    on_ready()
    bad = 0
    last_flush = time.monotonic()
    try:
        while not stop:
            got = 0
            for kind, sub in subs:
                for _ in range(RING):
                    sample = sub.try_recv()
                    if sample is None:
                        break
                    got += 1
                    vid = keys.vehicle_of(sample.key_expr)
                    if vid is None:
                        continue
                    if wanted is not None and vid not in wanted:
                        continue
                    v = vehicles.get(vid)
                    if v is None:
                        v = vehicles[vid] = _Vehicle(rec, vid)
                        if vid not in shown:
                            shown.add(vid)
                            on_blueprint(sorted(shown))
                    try:
                        _handle(v, kind, sample.payload.to_bytes())
                    except wire.CodecError as e:
                        bad += 1
                        if bad in (1, 100, 10000):
                            print(f"sil view: ignoring a bad {kind} payload ({bad} so far): {e}",
                                  file=sys.stderr, flush=True)
            now = time.monotonic()
            if now - last_flush >= FLUSH_S:
                last_flush = now
                for v in vehicles.values():
                    if v.dropped and v.log.last_t is not None:
                        v.log.dropped(v.log.last_t, v.dropped)
                    v.log.flush()
                if args.duration > 0 and vehicles and all(v.t >= args.duration for v in vehicles.values()):
                    break
                if not alive():
                    break
            if not got:
                time.sleep(0.005)
    finally:
        for v in vehicles.values():
            v.log.flush()
        for _, sub in subs:
            sub.undeclare()
    return vehicles


def _handle(v: _Vehicle, kind: str, payload: bytes) -> None:
    if kind == "truth":
        s = observers.TruthSample.decode(payload)
        v.truth += 1
        v.count(s.seq)
        v.t = s.t
        v.log.truth(s)
    elif kind == "status":
        st = observers.PilotStatus.decode(payload)
        v.status += 1
        v.log.status(st)
    else:
        path = observers.MissionPath.decode(payload)
        # stamped with the status the autopilot sent just before it (the same answer's): the
        # newest truth is as late as the view's delivery, 0.8 s of sim time at --speed 0 under load
        v.log.mission_path(v.log.status_t or v.log.last_t or 0, path)
