"""Echo peers for ``sil bench``: the far end of the raw UDP and raw Zenoh round trips.

Run as ``python -m sil_tools.bench_echo udp PORT`` or ``python -m sil_tools.bench_echo zenoh ENDPOINT``;
each echoes until it receives the payload ``b"stop"`` (or 60 s pass without traffic).
"""

from __future__ import annotations

import socket
import sys

from sil_contract import bus

STOP = b"stop"
PING, PONG = "bench/ping", "bench/pong"


def udp_echo(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        s.settimeout(60.0)
        while True:
            data, addr = s.recvfrom(2048)
            s.sendto(data, addr)
            if data == STOP:
                return


def zenoh_echo(endpoint: str, spin: float) -> None:
    import zenoh

    with zenoh.open(bus.session_config(listen=[endpoint])) as session:
        pub = bus.lockstep_publisher(session, PONG)
        rx = bus.LockstepReceiver(session, PING, spin=spin)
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


if __name__ == "__main__":
    kind, where = sys.argv[1], sys.argv[2]
    if kind == "udp":
        udp_echo(int(where))
    else:
        zenoh_echo(where, float(sys.argv[3]) if len(sys.argv) > 3 else 0.0)
