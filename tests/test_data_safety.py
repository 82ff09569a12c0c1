"""Data safety: parameters and missions survive kill -9 at any moment; the tlog is readable
after a kill -9 of the autopilot mid-flight.

The kill loop forks a writer that saves alternating complete sets through the project's own
store classes as fast as it can, SIGKILLs it after a random (seeded) few milliseconds, and
reads the file back: it must always be one complete set, old or new, never torn.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from autopilot.mavlink import mission as mission_mod
from autopilot.mavlink.mission import MissionItem
from autopilot.params.store import ParamStore
from sil_tools.testing import Gcs

M = mavutil.mavlink
KILLS = 100  # iterations of each kill loop


def _param_sets():
    a = {"MIS_TAKEOFF_ALT": 3.0, "MPC_XY_VEL_MAX": 1.5, "COM_OBL_RC_ACT": 4, "BS_CZ1": 2.0}
    b = {"MIS_TAKEOFF_ALT": 7.5, "MPC_XY_VEL_MAX": 3.5, "COM_OBL_RC_ACT": 3, "BS_CZ1": 4.0}
    return a, b


def _mission_sets():
    def items(n, alt):
        return [MissionItem(i, 6, 16, 0, 1, 0.0, 0.0, 0.0, math.nan, 473977420 + 100 * i, 85455940, alt)
                for i in range(n)]
    return items(40, 3.0), items(7, 9.0)


def _kill_loop(write_forever, read_back, seed: int) -> tuple[int, int]:
    """(kills, kills that landed mid-run of the writer) -- asserts on every read back."""
    rnd = random.Random(seed)
    killed_busy = 0
    for _ in range(KILLS):
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the writer: signal readiness, then write until killed
            try:
                os.close(r)
                os.write(w, b"x")
                write_forever()
            finally:
                os._exit(1)  # never return into pytest
        os.close(w)
        os.read(r, 1)  # the writer runs
        os.close(r)
        time.sleep(rnd.uniform(0.0005, 0.008))
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        killed_busy += os.WIFSIGNALED(status)
        read_back()
    return KILLS, killed_busy


def test_param_file_is_old_or_new_after_kill_9_during_writes(tmp_path):
    path = tmp_path / "params.json"
    a, b = _param_sets()
    ParamStore(path).set_many(a)  # the file exists before the first kill

    def write_forever():
        store = ParamStore(path)
        while True:
            store.set_many(b)
            store.set_many(a)

    def read_back():
        json.loads(path.read_text())  # complete JSON
        store = ParamStore(path)
        assert not store.load_warnings, store.load_warnings
        got = {k: store.values[k] for k in a}
        assert got in (a, b), got

    kills, busy = _kill_loop(write_forever, read_back, seed=11)
    print(f"\nparams: {kills} kill -9 during writes, {busy} killed mid-loop; file always old or new")
    assert busy == kills  # every kill hit a writer that was writing


def test_mission_file_is_old_or_new_after_kill_9_during_writes(tmp_path):
    path = tmp_path / "mission.json"
    a, b = _mission_sets()
    mission_mod.save(path, a)

    def write_forever():
        while True:
            mission_mod.save(path, b)
            mission_mod.save(path, a)

    def read_back():
        items, warning = mission_mod.load(path)
        assert warning is None, warning
        assert len(items) in (len(a), len(b))
        want = a if len(items) == len(a) else b
        assert [(it.seq, it.x, it.z) for it in items] == [(it.seq, it.x, it.z) for it in want]

    kills, busy = _kill_loop(write_forever, read_back, seed=12)
    print(f"\nmission: {kills} kill -9 during writes, {busy} killed mid-loop; file always old or new")
    assert busy == kills


def test_atomic_write_fsyncs_the_file_and_the_directory(tmp_path, monkeypatch):
    """temp + fsync(file) + rename + fsync(directory): a power cut keeps old or new too."""
    import stat

    synced = []
    real = os.fsync

    def spy(fd):
        synced.append(stat.S_ISDIR(os.fstat(fd).st_mode))
        real(fd)
    monkeypatch.setattr(os, "fsync", spy)
    ParamStore(tmp_path / "p.json").set_many({"MIS_TAKEOFF_ALT": 4.0})
    assert synced == [False, True]
    synced.clear()
    mission_mod.save(tmp_path / "m.json", _mission_sets()[1])
    assert synced == [False, True]


def test_tlog_is_readable_to_the_end_after_kill_9_mid_flight(sil_stack_factory):
    stack = sil_stack_factory(link=None, truth=False)
    gcs = Gcs(stack)
    try:
        gcs.wait(lambda: gcs.hb is not None and gcs.pos is not None and gcs.hb.system_status != M.MAV_STATE_CRITICAL,
                 what="stack up")
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: any("Takeoff complete" in t for t in gcs.texts), sim_budget=15.0, what="takeoff complete")
        done = time.monotonic()
        gcs.wait(lambda: time.monotonic() - done > 2.5, what="2.5 s more of flight")  # > 2 flush periods
        killed = time.time()
        stack.kill("autopilot")
    finally:
        gcs.close()
        stack.stop()  # every process reaped: the tlog is read as the killed autopilot left it
    logs = list((stack.vehicle_dir(1) / "logs").glob("*.tlog"))
    assert len(logs) == 1, logs
    conn = mavutil.mavlink_connection(str(logs[0]))
    types, n, last = set(), 0, 0.0
    while True:
        m = conn.recv_msg()
        if m is None:
            break
        n += 1
        types.add(m.get_type())
        last = getattr(m, "_timestamp", last)
        if m.get_type() == "STATUSTEXT" and "Takeoff complete" in m.text:
            types.add("takeoff complete")
    conn.close()
    print(f"\ntlog after kill -9: {n} packets, {logs[0].stat().st_size} bytes, last record "
          f"{killed - last:.2f} s before the kill")
    # sent 2.5 s before the kill: flushed (at least once a second), and everything parsed
    assert {"HEARTBEAT", "COMMAND_ACK", "COMMAND_LONG", "takeoff complete"} <= types, types
    assert "BAD_DATA" not in types


def test_a_write_cleans_up_temp_files_left_by_a_killed_writer(tmp_path):
    from autopilot.persist import atomic_write_json

    path = tmp_path / "params.json"
    (tmp_path / "params.json.abc123.tmp").write_text('{"half": ')  # a kill -9 mid-write left it
    atomic_write_json(path, {"A": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["params.json"]
