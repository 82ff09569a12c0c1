"""Flight logs: the ULog of a flight read back completely by pyulog, the LOG_* protocol over
real UDP (pymavlink), rotation."""

from __future__ import annotations

import os
import time

import pytest
from pymavlink import mavutil

from autopilot.control.cascade import BacksteppingCascade
from autopilot.flight import FlightStack
from autopilot.guidance.commander import Commander
from autopilot.mavlink import logs
from autopilot.mavlink.logs import LogSettings
from autopilot.process import build_vehicle
from autopilot.params.table import PARAMS
from sil_contract import airframe
from sil_contract.bus import wire
from sil_contract.mavudp import MavUdpLink
from simulator.world import World
from sil_tools.procs import free_port

pyulog = pytest.importorskip("pyulog", reason="pip install pyulog (the test extra)")
M = mavutil.mavlink
AF = airframe.load(None)


def fly(log_dir, port=None):
    """Arm, take off to 2.5 m, land, disarm: in-process, telemetry and logs as the process."""
    links = []
    if port is not None:
        links = [MavUdpLink("api", ("127.0.0.1", port), ("127.0.0.1", 0), sysid=1, compid=1)]
    world, cmd = World(AF), Commander()
    v = build_vehicle(1, links, cmd, AF, log_dir=log_dir)
    stack = FlightStack(cmd, BacksteppingCascade(AF), v)
    seq = 0

    def run(seconds, until=None):
        nonlocal seq
        end = world.t + seconds
        while world.t < end - 1e-9 and not (until and until()):
            out = stack.control(wire.StateSample(seq, world.t, world.X, world.w, world.landed), wall=world.t)
            stack.service(wall=world.t)
            world.advance(out.w)
            seq += 1
    run(0.2)
    cmd.arm()
    cmd.takeoff(2.5)
    run(8.0)
    v.statustext(None, "halfway there", M.MAV_SEVERITY_NOTICE)
    cmd.land()
    run(20.0, until=lambda: not cmd.armed)
    run(0.5)
    return v, links, world.t


def test_a_flight_ulog_reads_back_completely_with_pyulog(tmp_path):
    v, _, t_end = fly(tmp_path / "logs")
    files = list((tmp_path / "logs").glob("*.ulg"))
    assert len(files) == 1 and v.flightlog.writer is None  # closed at disarm (SDLOG_MODE 0)
    u = pyulog.ULog(str(files[0]))
    assert not u.file_corruption
    names = {d.name for d in u.data_list}
    assert {"vehicle_local_position", "vehicle_attitude", "vehicle_global_position", "actuator_motors",
            "vehicle_status", "trajectory_setpoint"} <= names
    lp = u.get_dataset("vehicle_local_position").data
    assert lp["z"].min() == pytest.approx(-2.5, abs=0.1) and abs(lp["z"][-1]) < 0.05
    assert 45 < len(lp["timestamp"]) / ((lp["timestamp"][-1] - lp["timestamp"][0]) * 1e-6) < 55  # 50 Hz
    q = u.get_dataset("vehicle_attitude").data
    assert abs(q["q[0]"][-1]) == pytest.approx(1.0, abs=1e-3)
    assert any(m.message == "halfway there" and m.log_level == ord("5") for m in u.logged_messages)
    assert any("Armed" in m.message for m in u.logged_messages)
    assert set(u.initial_parameters) == {p.name for p in PARAMS}
    assert u.initial_parameters["MIS_TAKEOFF_ALT"] == pytest.approx(2.5)
    assert u.msg_info_dict["sys_name"] == "sil-quad" and u.msg_info_dict["ver_sw_release"] == 0x010F00FF
    assert abs(u.last_timestamp * 1e-6 - t_end) < 1.0


def test_log_protocol_lists_downloads_refuses_bad_ids_and_erases(tmp_path):
    port = free_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        v, links, _ = fly(tmp_path / "logs", port)
        link = links[0]

        def ask(send, want, n=1, timeout=3.0):
            send()
            out, end = [], time.monotonic() + timeout
            while len(out) < n and time.monotonic() < end:
                v.poll(wall=time.monotonic())
                v.logs.tick()
                m = client.recv_match(type=want, blocking=True, timeout=0.002)
                while m is not None:
                    out.append(m)
                    m = client.recv_match(type=want, blocking=False)
            return out
        while client.recv_match(blocking=False) is not None:  # what the flight streamed
            pass
        entries = ask(lambda: client.mav.log_request_list_send(1, 1, 0, 0xFFFF), "LOG_ENTRY")
        path = next((tmp_path / "logs").glob("*.ulg"))
        e = entries[0]
        assert (e.id, e.num_logs, e.last_log_num, e.size) == (0, 1, 0, path.stat().st_size)
        assert abs(e.time_utc - time.time()) < 600
        data = b""
        want = -(-e.size // 90)
        got = ask(lambda: client.mav.log_request_data_send(1, 1, 0, 0, 0xFFFFFFFF), "LOG_DATA", want, 20.0)
        for m in got:
            assert m.ofs == len(data) and m.id == 0
            data += bytes(m.data[:m.count])
        whole = path.read_bytes()
        assert len(data) == len(whole) and data[:-200] == whole[:-200], (len(data), len(whole))
        assert data == whole
        # out of range: LOG_DATA count 0 and a STATUSTEXT
        bad = ask(lambda: client.mav.log_request_data_send(1, 1, 99, 0, 90), "LOG_DATA")[0]
        assert (bad.id, bad.count) == (99, 0)
        bad = ask(lambda: client.mav.log_request_data_send(1, 1, 0, e.size + 10, 90), "LOG_DATA")[0]
        assert bad.count == 0
        client.mav.log_erase_send(1, 1)
        ask(lambda: None, "STATUSTEXT")
        assert not list((tmp_path / "logs").glob("*.ulg"))
        none = ask(lambda: client.mav.log_request_list_send(1, 1, 0, 0xFFFF), "LOG_ENTRY")[0]
        assert (none.id, none.num_logs, none.size) == (0, 0, 0)
        link.close()
    finally:
        client.close()


def test_rotation_keeps_the_newest_flights_and_the_size_cap(tmp_path):
    d = tmp_path / "logs"
    d.mkdir()
    for i in range(6):
        for ext in ("ulg", "tlog"):
            p = d / f"f{i}.{ext}"
            p.write_bytes(b"x" * 1024 * 1024)
            os.utime(p, (1000 + i, 1000 + i))
    gone = logs.rotate(d, LogSettings(keep=4, max_mb=0))
    assert sorted(p.name for p in gone) == ["f0.tlog", "f0.ulg", "f1.tlog", "f1.ulg"]
    busy = d / "f5.ulg"
    gone = logs.rotate(d, LogSettings(keep=0, max_mb=3), keep_open=(busy,))
    assert busy.exists() and sum(p.stat().st_size for p in d.iterdir()) <= 3 * 1024 * 1024
    assert {p.name for p in d.iterdir()} == {"f5.ulg", "f4.tlog", "f5.tlog"}
