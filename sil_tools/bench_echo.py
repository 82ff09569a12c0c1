"""The two ends of ``sil bench``'s raw round trips, each its own process (so each can be
placed on CPUs before its Zenoh threads start, as ``sil up`` places the stack).

    python -m sil_tools.bench_echo udp-echo PORT [--cpus LIST]
    python -m sil_tools.bench_echo udp-ping PORT N [--cpus LIST]
    python -m sil_tools.bench_echo zenoh-echo ENDPOINT [--listen] [--spin S] [--lowlatency 0|1] [--cpus LIST]
    python -m sil_tools.bench_echo zenoh-ping ENDPOINT N [--listen] [--spin S] [--lowlatency 0|1] [--cpus LIST]
    python -m sil_tools.bench_echo zenoh-router ENDPOINT [--lowlatency 0|1] [--cpus LIST]

An echo answers until it receives ``b"stop"`` (or 60 s pass without traffic). A ping sends
a state-sample-sized message, waits for the echo, N times after a warm-up, and prints one
JSON line: the round trips [s] and the CPU time its process used per round trip.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time

from sil_runtime import placement
from sil_contract.bus import keys, link, wire

STOP = b"stop"
PING, PONG = keys.BENCH_PING, keys.BENCH_PONG
WARMUP = 300


def _payload() -> bytes:
    return wire.StateSample(0, 0.0, (0.0,) * 12, (0.0,) * 4).encode()


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def udp_echo(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        s.settimeout(60.0)
        while True:
            data, addr = s.recvfrom(2048)
            s.sendto(data, addr)
            if data == STOP:
                return


def udp_ping(port: int, n: int) -> dict:
    payload = _payload()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(200):  # until the echo is bound
            try:
                s.sendto(payload, ("127.0.0.1", port))
                s.settimeout(0.1)
                s.recvfrom(2048)
                break
            except OSError:
                time.sleep(0.05)
        s.settimeout(5.0)
        for _ in range(WARMUP):
            s.sendto(payload, ("127.0.0.1", port))
            s.recvfrom(2048)
        out = []
        c0 = _cpu()
        for _ in range(n):
            t0 = time.perf_counter()
            s.sendto(payload, ("127.0.0.1", port))
            s.recvfrom(2048)
            out.append(time.perf_counter() - t0)
        cpu = _cpu() - c0
        s.sendto(STOP, ("127.0.0.1", port))
    return {"round_trips_s": out, "cpu_per_round_trip_s": cpu / n}


def _session(endpoint: str, listen: bool, lowlatency: bool, mode: str = "peer"):
    import zenoh

    if listen:
        cfg = link.session_config(listen=[endpoint], mode=mode, lowlatency=lowlatency)
    else:
        cfg = link.session_config(connect=[endpoint], mode=mode, lowlatency=lowlatency)
    return zenoh.open(cfg)


def zenoh_echo(endpoint: str, listen: bool, spin: float, lowlatency: bool, mode: str) -> None:
    with _session(endpoint, listen, lowlatency, mode) as session:
        pub = link.lockstep_publisher(session, PONG)
        rx = link.LockstepReceiver(session, PING, spin=spin)
        try:
            while True:
                data = rx.recv(60.0)
                if data is None:
                    return
                pub.put(data)
                if data == STOP:
                    return
        finally:
            rx.close()
            pub.undeclare()


def zenoh_ping(endpoint: str, n: int, listen: bool, spin: float, lowlatency: bool, mode: str,
               pace_hz: float = 0.0, quantum: float = 0.02) -> dict:
    with _session(endpoint, listen, lowlatency, mode) as session:
        pub = link.lockstep_publisher(session, PING)
        rx = link.LockstepReceiver(session, PONG, spin=spin)
        try:
            if not link.wait_matching(pub, 20.0):
                raise SystemExit("zenoh echo peer did not come up")
            payload = _payload()
            for _ in range(100):  # the echo's publisher must match our subscriber too
                pub.put(payload)
                if rx.recv(0.2) is not None:
                    break
            else:
                raise SystemExit("zenoh echo peer does not answer")
            for _ in range(WARMUP):
                pub.put(payload)
                if rx.recv(5.0) is None:
                    raise SystemExit("zenoh echo peer stopped answering")
            out = []
            c0, w0 = _cpu(), time.monotonic()
            for k in range(n):
                t0 = time.perf_counter()
                pub.put(payload)
                if rx.recv(5.0) is None:
                    raise SystemExit("zenoh echo peer stopped answering")
                out.append(time.perf_counter() - t0)
                if pace_hz > 0:  # paced as the simulator at --speed 1: a quantum ahead, then sleep
                    delay = w0 + (k + 1) / pace_hz - time.monotonic()
                    if delay > quantum:
                        time.sleep(delay)
            cpu = _cpu() - c0
            wall = time.monotonic() - w0
            pub.put(STOP)
            time.sleep(0.05)
        finally:
            rx.close()
            pub.undeclare()
    return {"round_trips_s": out, "cpu_per_round_trip_s": cpu / n, "wall_s": wall, "cpu_s": cpu}


def zenoh_router(endpoint: str, lowlatency: bool) -> None:
    with _session(endpoint, True, lowlatency, "router"):
        sys.stdin.read()  # until the bench closes our stdin


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sil_tools.bench_echo")
    p.add_argument("kind", choices=["udp-echo", "udp-ping", "zenoh-echo", "zenoh-ping", "zenoh-router"])
    p.add_argument("where")
    p.add_argument("n", type=int, nargs="?", default=0)
    p.add_argument("--listen", action="store_true", help="listen on the endpoint instead of connecting")
    p.add_argument("--client", action="store_true", help="Zenoh client mode (through a router)")
    p.add_argument("--spin", type=float, default=0.0)
    p.add_argument("--lowlatency", type=int, default=1)
    p.add_argument("--cpus", type=placement.parse_cpus, default=None)
    p.add_argument("--pace-hz", type=float, default=0.0, help="pace the pings at this rate (0: back to back)")
    a = p.parse_args(argv)
    if a.cpus is not None:
        placement.apply(a.cpus)  # before any Zenoh thread exists
    mode = "client" if a.client else "peer"
    ll = bool(a.lowlatency)
    if a.kind == "udp-echo":
        udp_echo(int(a.where))
    elif a.kind == "udp-ping":
        print(json.dumps(udp_ping(int(a.where), a.n)), flush=True)
    elif a.kind == "zenoh-echo":
        zenoh_echo(a.where, a.listen, a.spin, ll, mode)
    elif a.kind == "zenoh-ping":
        print(json.dumps(zenoh_ping(a.where, a.n, a.listen, a.spin, ll, mode, a.pace_hz)), flush=True)
    else:
        zenoh_router(a.where, ll)
    return 0


if __name__ == "__main__":
    sys.exit(main())
