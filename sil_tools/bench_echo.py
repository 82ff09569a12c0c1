"""The two ends of ``sil bench``'s raw round trips, each its own process (so each can be
placed on CPUs before its Zenoh threads start, as ``sil up`` places the stack).

    python -m sil_tools.bench_echo udp-echo PORT [--cpus LIST]
    python -m sil_tools.bench_echo udp-ping PORT N [--cpus LIST]
    python -m sil_tools.bench_echo zenoh-echo ENDPOINT [--listen] [--spin S] [--lowlatency 0|1] [--answer actuator]
                                              [--cpus LIST]
    python -m sil_tools.bench_echo zenoh-ping ENDPOINT N [--listen] [--spin S] [--lowlatency 0|1] [--cpus LIST]
    python -m sil_tools.bench_echo zenoh-router ENDPOINT [--lowlatency 0|1] [--cpus LIST]

An echo answers until it receives ``b"stop"`` (or 60 s pass without traffic), with the
message itself or (``--answer actuator``) an actuator command of the wire's layout, as the
autopilot answers a state sample; then it prints one JSON line: the CPU time its process
used (all threads) while it answered. A ping sends a state sample of the wire's layout,
waits for the answer, N times after a warm-up, and prints one JSON line: the round trips
[s] and the CPU time its process used per round trip. ``sil bench``'s floor is the pair
placed as the stack's: the ping listens (the simulator's side), the echo connects and
answers actuator commands (the autopilot's), the receive is the stack's own
(:class:`sil_contract.bus.link.LockstepReceiver`), and nothing else runs.
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import time

from sil_runtime import placement
from sil_contract.bus import keys, link, wire

STOP = b"stop"
MARK = b"mark"  # the ping's warm-up is over: an echo counts its CPU and answers from here
PING, PONG = keys.BENCH_PING, keys.BENCH_PONG
WARMUP = 300


def _payload() -> bytes:
    """A state sample as the simulator sends it (the wire's current layout and size)."""
    return wire.StateSample(0, 0.0, (0.0,) * 12, (0.0,) * 4).encode()


def _answer() -> bytes:
    """An actuator command as the autopilot answers (the wire's current layout and size)."""
    return wire.ActuatorCommand(0, 0.0, (0.0,) * 4, True).encode()


_cpu = time.process_time  # CPU time of the whole process, every thread [s]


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


class BareReceiver:
    """Zenoh's own blocking receive and nothing else: a FIFO subscriber read with ``recv()``
    (no timeout, no watchdog, no spin) on the loop's thread. The floor under
    :class:`link.LockstepReceiver`, whose timeout machinery the stack needs."""

    def __init__(self, session, key: str, capacity: int = 256):
        import zenoh

        self._sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(capacity))

    def recv(self, timeout: float) -> bytes:  # no timeout: blocks until a payload comes
        return self._sub.recv().payload.to_bytes()

    def poll(self) -> bytes | None:
        sample = self._sub.try_recv()
        return None if sample is None else sample.payload.to_bytes()

    def close(self) -> None:
        self._sub.undeclare()


def _receiver(session, key: str, spin: float, bare: bool):
    return BareReceiver(session, key) if bare else link.LockstepReceiver(session, key, spin=spin)


def _handshake(pub, rx, payload: bytes) -> None:
    """Until the echo answers (its publisher must match our subscriber too), then drain the
    answers to earlier tries: every later receive is the answer to its own message."""
    for _ in range(100):
        pub.put(payload)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            if rx.poll() is not None:
                time.sleep(0.1)
                while rx.poll() is not None:
                    pass
                return
            time.sleep(0.001)
    raise SystemExit("zenoh echo peer does not answer")


def zenoh_echo(endpoint: str, listen: bool, spin: float, lowlatency: bool, mode: str,
               answer: bytes | None = None, bare: bool = False) -> dict:
    """Answer every message (with ``answer``, or the message itself) until STOP; the CPU
    used and the answers given since MARK."""
    c0, answers = _cpu(), 0
    with _session(endpoint, listen, lowlatency, mode) as session:
        pub = link.lockstep_publisher(session, PONG)
        rx = _receiver(session, PING, spin, bare)
        try:
            while True:
                data = rx.recv(60.0)
                if data is None:
                    break
                if data == STOP:
                    pub.put(data)
                    break
                if data == MARK:
                    c0, answers = _cpu(), -1
                pub.put(data if answer is None else answer)
                answers += 1
            cpu = _cpu() - c0
        finally:
            rx.close()
            pub.undeclare()
    return {"cpu_s": cpu, "answers": answers}


def zenoh_ping(endpoint: str, n: int, listen: bool, spin: float, lowlatency: bool, mode: str,
               pace_hz: float = 0.0, quantum: float = 0.02, bare: bool = False) -> dict:
    with _session(endpoint, listen, lowlatency, mode) as session:
        pub = link.lockstep_publisher(session, PING)
        rx = _receiver(session, PONG, spin, bare)
        try:
            if not link.wait_matching(pub, 20.0):
                raise SystemExit("zenoh echo peer did not come up")
            payload = _payload()
            _handshake(pub, rx, payload)
            for _ in range(WARMUP):
                pub.put(payload)
                if rx.recv(5.0) is None:
                    raise SystemExit("zenoh echo peer stopped answering")
            pub.put(MARK)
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
    p.add_argument("--answer", choices=["echo", "actuator"], default="echo",
                   help="zenoh-echo: answer with the message itself or with an actuator command")
    p.add_argument("--bare", action="store_true",
                   help="receive with Zenoh's own blocking recv() (no timeout) instead of the stack's receiver")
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
        print(json.dumps(zenoh_echo(a.where, a.listen, a.spin, ll, mode,
                                    _answer() if a.answer == "actuator" else None, a.bare)), flush=True)
    elif a.kind == "zenoh-ping":
        print(json.dumps(zenoh_ping(a.where, a.n, a.listen, a.spin, ll, mode, a.pace_hz, bare=a.bare)), flush=True)
    else:
        zenoh_router(a.where, ll)
    return 0


if __name__ == "__main__":
    sys.exit(main())
