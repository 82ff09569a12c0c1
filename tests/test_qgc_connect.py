"""QGroundControl's connect sequence replayed with pymavlink; persistence across restarts;
the flight log read back by pymavlink's mavlogdump.

The replay follows InitialConnectStateMachine.cc (docs/mavlink.md "Connecting: what
QGroundControl does"): AUTOPILOT_VERSION by REQUEST_MESSAGE (ack and message), the
metadata requests QGC makes (answered UNSUPPORTED at once), the full parameter list with
gaps re-requested by index, the mission list. At --speed 1 sim time is wall time, so the
budget is in sim seconds all the same.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from autopilot.params.spec import INT32, REAL32
from autopilot.params.table import PARAMS
from sil_tools.testing.gcs import WALL_CAP

M = mavutil.mavlink
CONNECT_BUDGET = 3.0  # sim s: "within a few seconds" (QGC itself waits 9 s per silent request)


def _pid(m) -> str:
    return m.param_id if isinstance(m.param_id, str) else m.param_id.decode()


class QgcReplay:
    def __init__(self, port: int):
        self.c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                            source_component=190)
        self.vehicle_ms = 0
        self._hb = 0.0
        self.hb = None  # the vehicle's last HEARTBEAT

    def recv(self, types, timeout=3.0):
        end = time.monotonic() + min(timeout, WALL_CAP)
        while time.monotonic() < end:
            if time.monotonic() - self._hb > 1.0:  # QGC's GCS heartbeat, 1 Hz
                self.c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
                self._hb = time.monotonic()
            m = self.c.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            if hasattr(m, "time_boot_ms") and m.get_srcComponent() == 1:
                self.vehicle_ms = m.time_boot_ms
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.hb = m
            if m.get_type() in types:
                return m
        raise AssertionError(f"no {types}")

    def request_message(self, mid: int):
        self.c.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, mid, 0, 0, 0, 0, 0, 0)

    def ack_for(self, mid: int):
        while True:
            a = self.recv(["COMMAND_ACK"])
            if a.command == M.MAV_CMD_REQUEST_MESSAGE:
                return a

    def connect(self):
        """The whole sequence; returns (autopilot_version, params by name, mission count)."""
        while self.hb is None:
            self.recv(["HEARTBEAT"], timeout=WALL_CAP)
        hb = self.hb
        assert (hb.autopilot, hb.type) == (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR)
        self.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        got = {self.recv(["AUTOPILOT_VERSION", "COMMAND_ACK"]).get_type() for _ in range(2)}
        assert got == {"AUTOPILOT_VERSION", "COMMAND_ACK"}
        self.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)  # a retry is answered again
        version = self.recv(["AUTOPILOT_VERSION"])
        assert self.ack_for(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
        for mid in (300, 435, 397, 395):  # PROTOCOL_VERSION, AVAILABLE_MODES, COMPONENT_METADATA, _INFORMATION
            self.request_message(mid)
            assert self.ack_for(mid).result == M.MAV_RESULT_UNSUPPORTED
        self.c.mav.param_request_list_send(1, 1)
        params, count = {}, None
        for _ in range(3):  # QGC re-requests the missing indices
            end = time.monotonic() + 1.0
            while (count is None or len(params) < count) and time.monotonic() < end:
                try:
                    m = self.recv(["PARAM_VALUE"], timeout=0.3)
                except AssertionError:
                    break
                count = m.param_count
                params[m.param_index] = m
            if count is not None and len(params) == count:
                break
            for i in range(count or 0):
                if i not in params:
                    self.c.mav.param_request_read_send(1, 1, b"", i)
        assert count is not None and sorted(params) == list(range(count))
        self.c.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
        n = self.recv(["MISSION_COUNT"]).count
        for seq in range(n):
            self.c.mav.mission_request_int_send(1, 1, seq, 0)
            assert self.recv(["MISSION_ITEM_INT"]).seq == seq
        if n:
            self.c.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, 0)
        return version, {_pid(m): m for m in params.values()}, n


def _mission_file(path: Path, n: int) -> None:
    items = [dict(seq=i, frame=6, command=16, current=0, autocontinue=1, param1=0.0, param2=0.0,
                  param3=0.0, param4=math.nan, x=473977420 + 100 * i, y=85455940, z=3.0) for i in range(n)]
    path.write_text(json.dumps({"format": "sil-quad mission 1", "items": items}).replace("NaN", "NaN"))


def _data_dir(tmp_path: Path) -> list[str]:
    """The autopilot's --data-dir (parameters, mission, tlogs) in ``tmp_path``, made before it
    starts; given last, it overrides the stack's own."""
    (tmp_path / "data").mkdir(exist_ok=True)
    return ["--data-dir", str(tmp_path / "data")]


def test_qgc_connect_sequence_completes_within_a_few_seconds(sil_stack_factory, tmp_path):
    data = _data_dir(tmp_path)
    _mission_file(tmp_path / "data" / "mission.json", 3)  # a mission from a previous run
    stack = sil_stack_factory(link=None, truth=False, speed=1.0, autopilot_args=data)
    q = QgcReplay(stack.api_port)
    try:
        while q.hb is None or q.hb.system_status != M.MAV_STATE_STANDBY:  # simulator live
            q.recv(["HEARTBEAT"], timeout=WALL_CAP)
        q.recv(["ATTITUDE"])  # a fresh vehicle time
        t0_ms, w0 = q.vehicle_ms, time.monotonic()
        version, params, n_items = q.connect()
        took_sim = (q.vehicle_ms - t0_ms) / 1000.0
        print(f"QGC connect sequence: {time.monotonic() - w0:.2f} s wall, {took_sim:.2f} s sim, "
              f"{len(params)} parameters, {n_items} mission items")
        assert took_sim < CONNECT_BUDGET
        caps = version.capabilities
        for bit in (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2, M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
                    M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                    M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT):
            assert caps & bit
        assert len(params) == len(PARAMS) and n_items == 3
        # what QGC's PX4 plugin checks before it says "ready to fly"
        for name in ("SYS_AUTOSTART", "CAL_GYRO0_ID", "CAL_ACC0_ID", "CAL_MAG0_ID"):
            assert params[name].param_type == INT32 and params[name].param_value != 0.0
        assert params["MIS_TAKEOFF_ALT"].param_type == REAL32
        # telemetry QGC shows
        got = set()
        end = time.monotonic() + 5.0
        want = {"GLOBAL_POSITION_INT", "GPS_RAW_INT", "VFR_HUD", "BATTERY_STATUS", "HOME_POSITION",
                "MISSION_CURRENT", "SYS_STATUS", "EXTENDED_SYS_STATE"}
        while not want <= got and time.monotonic() < end:
            m = q.recv(list(want))
            got.add(m.get_type())
            if m.get_type() == "BATTERY_STATUS":
                assert 10.0 < m.voltages[0] / 1000.0 < 12.7 and 0 < m.battery_remaining <= 100
            if m.get_type() == "GLOBAL_POSITION_INT":
                assert abs(m.lat / 1e7 - 47.397742) < 1e-4 and abs(m.alt / 1000.0 - 488.0) < 0.5
            if m.get_type() == "MISSION_CURRENT":
                assert m.total == 3
        assert want <= got
    finally:
        q.c.close()


def test_parameters_and_mission_survive_a_restart_and_the_tlog_reads_back(sil_stack_factory, tmp_path):
    data = _data_dir(tmp_path)
    first = sil_stack_factory(link=None, truth=False, autopilot_args=data)
    q = QgcReplay(first.api_port)
    try:
        q.recv(["HEARTBEAT"], timeout=WALL_CAP)
        q.c.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 1.5, REAL32)
        echo = q.recv(["PARAM_VALUE"])
        assert _pid(echo) == "MPC_XY_CRUISE" and echo.param_value == 1.5
    finally:
        q.c.close()
        assert first.stop() == {"simulator": 0, "autopilot": 0}
    _mission_file(tmp_path / "data" / "mission.json", 2)
    second = sil_stack_factory(link=None, truth=False, autopilot_args=data)  # the same data directory
    q = QgcReplay(second.api_port)
    try:
        q.recv(["HEARTBEAT"], timeout=WALL_CAP)
        q.c.mav.param_request_read_send(1, 1, b"MPC_XY_CRUISE", -1)
        assert q.recv(["PARAM_VALUE"]).param_value == 1.5
        q.c.mav.mission_request_list_send(1, 1, 0)
        assert q.recv(["MISSION_COUNT"]).count == 2
    finally:
        q.c.close()
        second.stop()
    logs = sorted((tmp_path / "data" / "logs").glob("*.tlog"))
    assert len(logs) == 2
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "PARAM_SET,PARAM_VALUE",
                           str(logs[0])], capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    # both directions are in the log: the client's PARAM_SET and the vehicle's echo
    assert "PARAM_SET" in dump.stdout and "MPC_XY_CRUISE" in dump.stdout and "PARAM_VALUE" in dump.stdout
