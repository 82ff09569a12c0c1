"""Flood UDP ports with mixed MAVLink garbage and valid-but-hostile frames (a test helper).

    python -m tests.flooder --seconds 3 --rate 10000 --seed 1 HOST:PORT [HOST:PORT ...]

Sends ``rate`` datagrams per wall second in total, spread over the targets, for ``seconds``
(bounded), from one socket; prints ``sent=N seconds=S`` at the end. Datagrams are drawn
(seeded) from: random bytes, truncated frames, bad CRCs, wrong length bytes, unknown message
ids, MAVLink 1 and 2 frames, and valid frames carrying NaN/inf/out-of-range values or aimed
at other systems/components -- nothing a legitimate client would send. (DO_REPOSITION with
all NaN is *not* in the mix: NaN there means "keep", so it is a valid "hold here" request.)
"""

from __future__ import annotations

import argparse
import math
import os
import random
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402

NAN, INF = math.nan, math.inf


def hostile_messages(rnd: random.Random) -> list:
    bad = [NAN, INF, -INF]
    r = rnd.choice
    return [
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0x0DF8, r(bad), 0, -2, *[0] * 8),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0, *[r(bad)] * 11),
        M.MAVLink_set_position_target_local_ned_message(0, 2, 1, 1, 0x0DF8, 50, 50, -30, *[0] * 8),  # other sys
        M.MAVLink_set_position_target_local_ned_message(0, 1, 7, 1, 0x0DF8, 50, 50, -30, *[0] * 8),  # other comp
        M.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, 0x0DF8, 2**31 - 1, -2**31, r(bad), *[0] * 8),
        M.MAVLink_command_long_message(2, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0),  # kill, other system
        M.MAVLink_command_long_message(1, 2, 400, 0, 0, 21196, 0, 0, 0, 0, 0),  # kill, other component
        M.MAVLink_command_long_message(1, 1, 176, 0, r(bad), r(bad), r(bad), 0, 0, 0, 0),  # DO_SET_MODE NaN
        M.MAVLink_command_long_message(1, 1, 178, 0, 1, r(bad), 0, 0, 0, 0, 0),  # CHANGE_SPEED NaN
        M.MAVLink_command_long_message(1, 1, 31999, 0, *[r(bad)] * 7),  # unknown command
        M.MAVLink_command_long_message(1, 1, 192, 0, r(bad), 0, 0, r(bad), 1e3, -1e3, r(bad)),  # REPOSITION off-Earth
        M.MAVLink_command_long_message(1, 1, 192, 0, 0, 0, 0, 0, 47.39, 8.54, -1e4),  # REPOSITION underground
        M.MAVLink_command_int_message(1, 1, 99, 192, 0, 0, 0, 0, 0, 0, 2**31 - 1, 5, r(bad)),  # bad frame
        M.MAVLink_set_mode_message(1, 1, 0xFFFFFFFF),  # unknown custom mode
        M.MAVLink_set_mode_message(3, 1, 6 << 16),  # other system
        M.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", r(bad), 9),
        M.MAVLink_param_set_message(1, 1, b"MPC_XY_VEL_MAX", 1e30, 9),
        M.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1, 9),
        M.MAVLink_param_set_message(2, 1, b"MPC_XY_VEL_MAX", 0.5, 9),  # other system
        M.MAVLink_param_request_read_message(1, 1, b"", 30000),
        M.MAVLink_mission_item_int_message(1, 1, 3, 6, 16, 0, 1, *[r(bad)] * 4, 0, 0, r(bad), 0),  # no upload
        M.MAVLink_mission_request_int_message(1, 1, 60000, 0),
        M.MAVLink_mission_count_message(1, 1, 65535, 0),  # too many items: NO_SPACE
        M.MAVLink_mission_clear_all_message(9, 1, 0),  # other system
        M.MAVLink_mission_set_current_message(1, 1, 65000),
        M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
    ]


def datagrams(seed: int, n: int = 3000) -> list[bytes]:
    rnd = random.Random(seed)
    out = []
    for i in range(n):
        tx = M.MAVLink(None, srcSystem=rnd.randrange(1, 256), srcComponent=rnd.randrange(0, 256))
        frame = bytearray(rnd.choice(hostile_messages(rnd)).pack(tx, force_mavlink1=rnd.random() < 0.3))
        kind = rnd.randrange(7)
        if kind == 0:
            out.append(rnd.randbytes(rnd.randrange(1, 280)))
        elif kind == 1:
            out.append(bytes(frame[:rnd.randrange(1, len(frame))]))  # truncated
        elif kind == 2:
            frame[rnd.randrange(1, len(frame))] ^= rnd.randrange(1, 256)  # bad CRC (or header)
            out.append(bytes(frame))
        elif kind == 3:
            frame[1] = rnd.randrange(256)  # wrong length
            out.append(bytes(frame))
        elif kind == 4:
            if frame[0] == 0xFD:
                frame[7:10] = rnd.randrange(2**24).to_bytes(3, "little")  # unknown id
            else:
                frame[5] = rnd.randrange(256)
            out.append(bytes(frame))
        else:
            out.append(bytes(frame))  # valid, hostile
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="flooder")
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--rate", type=float, default=10000.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("targets", nargs="+")
    a = p.parse_args(argv)
    targets = [(h, int(port)) for h, port in (t.rsplit(":", 1) for t in a.targets)]
    data = datagrams(a.seed)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setblocking(False)
    sent = dropped = i = 0
    t0 = time.monotonic()
    end = t0 + min(a.seconds, 30.0)  # bounded whatever the caller says
    while True:
        now = time.monotonic()
        if now >= end:
            break
        due = int((now - t0) * a.rate)
        while sent + dropped < due:
            try:
                s.sendto(data[i % len(data)], targets[i % len(targets)])
                sent += 1
            except OSError:  # ENOBUFS / EAGAIN / ECONNREFUSED
                dropped += 1
            i += 1
        time.sleep(0.001)
    print(f"sent={sent} dropped={dropped} seconds={time.monotonic() - t0:.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
