"""The MAVLink API link through a lossy loopback relay: 20 % loss each way, a few ms of jitter.

Real simulator and autopilot processes; between the autopilot's API link and the client a
relay thread (seeded RNG, bounded life) drops and delays datagrams. Mission upload and
download, full parameter download (QGC-style re-requests of missing indexes) and commands
complete through retries; an upload abandoned mid-way leaves the old mission; the offboard
stream survives the loss, and a real stop of it triggers the offboard-loss failsafe.
"""

from __future__ import annotations

import heapq
import math
import random
import select
import socket
import threading
import time

import pytest
from pymavlink import mavutil

from autopilot.params import store as params_mod
from autopilot.params import table
from sil_contract import airframe as airframe_mod
from sil_tools.procs import free_port
from sil_tools.testing import Gcs
from sil_tools.testing.gcs import WALL_CAP

M = mavutil.mavlink
LOSS = 0.20
JITTER = 0.008  # s, uniform 0..JITTER added to each datagram
LIFE = 150.0  # the relay stops by itself after this many wall seconds


class LossyRelay(threading.Thread):
    """Autopilot API link <-> relay <-> client; the client listens (udpin) on ``client_port``."""

    def __init__(self, vehicle_port: int, client_port: int, seed: int):
        super().__init__(daemon=True)
        self.rnd = random.Random(seed)
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where the autopilot sends
        self.a.bind(("127.0.0.1", vehicle_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # what the client hears from
        self.b.bind(("127.0.0.1", 0))
        self.client = ("127.0.0.1", client_port)
        self.vehicle = None  # learnt from the first datagram
        self.stats = {"up": 0, "up_lost": 0, "down": 0, "down_lost": 0}
        self._queue: list = []
        self._n = 0
        self._halt = threading.Event()

    def run(self) -> None:
        end = time.monotonic() + LIFE
        while not self._halt.is_set() and time.monotonic() < end:
            wait = 0.005
            if self._queue:
                wait = max(0.0, min(wait, self._queue[0][0] - time.monotonic()))
            ready, _, _ = select.select([self.a, self.b], [], [], wait)
            for s in ready:
                data, addr = s.recvfrom(65535)
                if s is self.a:
                    self.vehicle = addr
                    self._forward(data, self.b, self.client, "down")
                elif self.vehicle is not None:
                    self._forward(data, self.a, self.vehicle, "up")
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, data, sock, dst = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, dst)
                except OSError:
                    pass

    def _forward(self, data, sock, dst, way) -> None:
        self.stats[way] += 1
        if self.rnd.random() < LOSS:
            self.stats[way + "_lost"] += 1
            return
        self._n += 1
        heapq.heappush(self._queue, (time.monotonic() + self.rnd.uniform(0, JITTER), self._n, data, sock, dst))

    def close(self) -> None:
        self._halt.set()
        self.join(2.0)
        self.a.close()
        self.b.close()

    def summary(self) -> str:
        s = self.stats
        return (f"relay: up {s['up']} ({s['up_lost'] / max(1, s['up']):.0%} lost), "
                f"down {s['down']} ({s['down_lost'] / max(1, s['down']):.0%} lost)")


@pytest.fixture
def lossy(sil_stack_factory):
    stack = sil_stack_factory(link=None, truth=False)
    client_port = free_port()
    relay = LossyRelay(stack.api_port, client_port, seed=20)  # (what the autopilot sent before is lost)
    relay.start()
    gcs = QueueGcs(stack, api_port=client_port)
    gcs.wait(lambda: gcs.hb is not None and gcs.pos is not None and gcs.hb.system_status != M.MAV_STATE_CRITICAL,
             what="stack up through the relay")
    yield stack, gcs, relay
    print("\n" + relay.summary())
    gcs.close()
    relay.close()
    codes = stack.stop()
    assert codes == {"simulator": 0, "autopilot": 0}, codes
    assert relay.stats["up_lost"] > 0 and relay.stats["down_lost"] > 0  # the loss was real


def command(gcs: Gcs, cmd: int, *p, attempts: int = 12):
    """COMMAND_LONG until an ACK comes back (a client on a lossy radio does this)."""
    for _ in range(attempts):
        try:
            return gcs.command(cmd, *p, budget_wall=0.9)
        except AssertionError:
            continue
    raise AssertionError(f"no COMMAND_ACK for {cmd} in {attempts * 3} tries")


def _items(n: int, alt: float) -> list[tuple]:
    return [(1, 1, i, 6, 16, 0, 1, 0.0, 0.0, 0.0, math.nan, 473977420 + 300 * i, 85455940 - 200 * i, alt + i, 0)
            for i in range(n)]


class QueueGcs(Gcs):
    """A Gcs that also queues every protocol message it reads (Gcs.pump keeps only the last)."""

    KEEP = ("MISSION_", "PARAM_VALUE")

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.inbox: list = []
        read = self.link.recv_match

        def recv_match(*args, **kwargs):
            m = read(*args, **kwargs)
            if m is not None and m.get_type().startswith(self.KEEP):
                self.inbox.append(m)
            return m
        self.link.recv_match = recv_match


def _recv(gcs: QueueGcs, types, wall: float):
    """The first queued message of ``types`` within ``wall`` seconds, or None."""
    end = time.monotonic() + wall
    while True:
        for i, m in enumerate(gcs.inbox):
            if m.get_type() in types:
                del gcs.inbox[:i + 1]  # older ones are answered or stale
                return m
        gcs.inbox.clear()
        if time.monotonic() >= end:
            return None
        gcs.pump(0.005)


def upload(gcs: Gcs, items: list[tuple], stop_after: int | None = None):
    """QGC-style upload: COUNT, answer each request, resend what got no answer; the ACK.
    With ``stop_after``, walk away after sending that many items (abandoned mid-way)."""
    mav = gcs.link.mav
    mav.mission_count_send(1, 1, len(items), 0)
    last, sent = None, set()
    end = time.monotonic() + WALL_CAP
    while time.monotonic() < end:
        m = _recv(gcs, ["MISSION_REQUEST_INT", "MISSION_ACK"], 0.25)
        if m is None:  # our answer or their request was lost: say it again
            if last is None:
                mav.mission_count_send(1, 1, len(items), 0)
            else:
                mav.mission_item_int_send(*items[last])
            continue
        if m.get_type() == "MISSION_ACK":
            return m
        if stop_after is not None and len(sent | {m.seq}) > stop_after:
            return None
        last = m.seq
        sent.add(m.seq)
        mav.mission_item_int_send(*items[m.seq])
    raise AssertionError("upload: hang guard")


def download(gcs: Gcs) -> list:
    mav = gcs.link.mav
    cnt = None
    for _ in range(30):
        mav.mission_request_list_send(1, 1, 0)
        cnt = _recv(gcs, ["MISSION_COUNT"], 0.4)
        if cnt is not None:
            break
    assert cnt is not None, "no MISSION_COUNT"
    out = []
    for seq in range(cnt.count):
        for _ in range(30):
            mav.mission_request_int_send(1, 1, seq, 0)
            m = _recv(gcs, ["MISSION_ITEM_INT"], 0.4)
            if m is not None and m.seq == seq:
                out.append(m)
                break
        else:
            raise AssertionError(f"no item {seq}")
    mav.mission_ack_send(1, 1, 0, 0)
    return out


def _same(downloaded, items) -> bool:
    return [(m.seq, m.x, m.y, m.z) for m in downloaded] == [(i[2], i[11], i[12], i[13]) for i in items]


def download_params(gcs: Gcs) -> dict:
    """PARAM_REQUEST_LIST, then PARAM_REQUEST_READ of every missing index (QGC)."""
    mav = gcs.link.mav
    got, count = {}, None
    mav.param_request_list_send(1, 1)
    rounds = 0
    end = time.monotonic() + WALL_CAP
    while time.monotonic() < end:
        m = _recv(gcs, ["PARAM_VALUE"], 0.3)
        if m is not None:
            count = m.param_count
            got[m.param_index] = m
            continue
        if count is None:  # even the first answer was lost
            mav.param_request_list_send(1, 1)
            continue
        missing = [i for i in range(count) if i not in got]
        if not missing:
            return {"count": count, "rounds": rounds, "values": got}
        rounds += 1
        for i in missing:
            mav.param_request_read_send(1, 1, b"", i)
    raise AssertionError("param download: hang guard")


def test_mission_and_params_complete_through_loss_and_an_abandoned_upload_keeps_the_old_mission(lossy):
    stack, gcs, relay = lossy
    first = _items(10, 3.0)
    ack = upload(gcs, first)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert _same(download(gcs), first)
    # a second upload abandoned after 4 items: the vehicle gives up by itself...
    assert upload(gcs, _items(10, 20.0), stop_after=4) is None
    # ...meanwhile the whole parameter set comes down, re-requesting what was lost
    t_params = time.monotonic()
    got = download_params(gcs)
    t_params = time.monotonic() - t_params
    af = airframe_mod.load(None)
    want = params_mod.ParamStore(None, table.defaults(af, 1))
    assert got["count"] == len(want) and sorted(got["values"]) == list(range(len(want)))
    for i, p in enumerate(want.defs):
        m = got["values"][i]
        name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
        assert name == p.name
        assert params_mod.decode_value(m.param_type, m.param_value) == pytest.approx(want.values[p.name], rel=1e-6)
    # (its STATUSTEXT and MISSION_ACK go out once, on the lossy link: read the vehicle's log)
    gcs.wait(lambda: "old mission kept" in stack.log("autopilot"), what="abandoned upload timed out")
    assert _same(download(gcs), first)  # nothing half-applied
    print(f"\nparams: {got['count']} in {t_params:.1f} s wall, {got['rounds']} re-request rounds")


def test_offboard_stream_survives_loss_and_its_real_loss_triggers_the_failsafe(lossy):
    stack, gcs, relay = lossy
    # lossy PARAM_SETs: resend until the echo carries the new value (land on offboard loss; no
    # preflight disarm while a lost takeoff command is resent: at --speed 0 its 10 s of sim
    # time are well under a second of wall time on a loaded machine)
    for name, value in (("COM_OBL_RC_ACT", 4), ("COM_DISARM_PRFLT", 300.0)):
        p = table.BY_NAME[name]
        for _ in range(30):
            gcs.link.mav.param_set_send(1, 1, name.encode(), params_mod.encode_value(p, value), p.type)
            m = _recv(gcs, ["PARAM_VALUE"], 0.4)
            if m is not None and m.param_id == name and params_mod.decode_value(m.param_type, m.param_value) == value:
                break
        else:
            raise AssertionError(f"{name} not set")
    assert command(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert command(gcs, M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: abs(gcs.pos.z + 2.5) < 0.1, sim_budget=15.0, what="takeoff (truth)")
    hold = (gcs.pos.x + 1.0, gcs.pos.y, -2.5)
    gcs.setpoint = (*hold, None)
    # a client streams on the wall clock: give it half a second (~10 setpoints, 20 % lost)
    # before asking for OFFBOARD; 0.5 s of sim time is only ~30 ms of wall time at --speed 0
    wall0 = time.monotonic()
    gcs.wait(lambda: time.monotonic() - wall0 > 0.5, what="setpoints streaming")
    assert command(gcs, M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: gcs.hb.custom_mode == 6 << 16, what="OFFBOARD")
    # the lossy stream keeps it in OFFBOARD and flies it to the setpoint
    gcs.wait(lambda: gcs.truth_error(hold) < 0.1, sim_budget=10.0, what="at the offboard setpoint (truth)")
    wall0 = time.monotonic()
    gcs.wait(lambda: time.monotonic() - wall0 > 1.5, what="1.5 s (wall: the stream is) in OFFBOARD")
    # (STATUSTEXT goes out once, on the lossy link: the vehicle's own log is the witness)
    assert gcs.hb.custom_mode == 6 << 16 and "offboard lost" not in stack.log("autopilot")
    # the client stops streaming: failsafe (COM_OBL_RC_ACT = 4: land), then touchdown
    gcs.setpoint = None
    gcs.wait(lambda: gcs.hb.custom_mode == (4 << 16 | 6 << 24), what="AUTO.LAND (HEARTBEAT)")
    assert "Failsafe: offboard lost, Mode AUTO.LAND" in stack.log("autopilot")
    gcs.wait(lambda: gcs.pos.z > -0.05 and not gcs.armed, sim_budget=20.0, what="landed and disarmed (truth)")
