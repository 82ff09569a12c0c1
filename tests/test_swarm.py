"""Many vehicles: `sil up --vehicles 3` flies three vehicles at once, and a command addressed
to one sysid never moves another (real processes, real UDP, real Zenoh)."""

from __future__ import annotations

import math
import socket
import subprocess
import sys

import pytest
from pymavlink import mavutil

from sil_tools.procs import free_port, free_port_range
from tests.stack import ROOT, Gcs

M = mavutil.mavlink
N = 3
TARGETS = {1: (2.0, 0.0, -2.5), 2: (0.0, 2.0, -3.0), 3: (-2.0, -1.0, -2.0)}  # NED, one each
TOLERANCE = 0.15  # m, as the single-vehicle mission test
OFFBOARD = 6 << 16


@pytest.fixture
def swarm(tmp_path):
    api, truth = free_port_range(N), free_port_range(N)
    zen = free_port_range(N, socket.SOCK_STREAM)
    argv = [sys.executable, "-m", "sil_tools", "up", "--vehicles", str(N), "--speed", "0",
            "--api-port", str(api), "--truth-port", str(truth), "--zenoh-port", str(zen),
            "--gcs-port", str(free_port()), "--gcs-bind-port", "0", "--api-bind-port", "0",
            "--log-level", "WARNING"]
    log = open(tmp_path / "sil.log", "wb")
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    gcs = {i: Gcs(api_port=api + i - 1, truth_port=truth + i - 1, sysid=i) for i in range(1, N + 1)}
    gcs[1].proc = proc
    yield proc, gcs
    for g in gcs.values():
        g.close()
    proc.terminate()
    assert proc.wait(timeout=30) == 0, (tmp_path / "sil.log").read_text()


def pump_all(gcs):
    for g in gcs.values():
        g.pump(wait=0.0)
    if gcs[1].proc.poll() is not None:
        raise AssertionError(f"sil up exited with {gcs[1].proc.returncode}")


def wait_all(gcs, pred, budget: float, what: str):
    """Until pred(g) holds for every vehicle; budget in sim seconds of the slowest one."""
    first = list(gcs.values())[0]

    def all_ok():
        pump_all(gcs)
        return all(pred(g) for g in gcs.values())

    first.wait(all_ok, sim_budget=budget, what=what)


def test_three_vehicles_fly_their_own_targets_and_ignore_each_others_commands(swarm):
    proc, gcs = swarm
    wait_all(gcs, lambda g: g.hb is not None and g.pos is not None and g.hb.system_status != M.MAV_STATE_CRITICAL,
             budget=None, what="all three vehicles up")
    assert {g.hb.get_srcSystem() for g in gcs.values()} == {1, 2, 3}

    # ARM addressed to sysid 2, sent on every vehicle's link (as a GCS broadcasting on 14550)
    for g in gcs.values():
        g.link.mav.command_long_send(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    wait_all(gcs, lambda g: g.armed == (g.sysid == 2), budget=6.0, what="only sysid 2 armed")
    # and it stays that way for a while (heartbeats at 1 Hz of sim time)
    start = gcs[1].truth_ms
    gcs[1].wait(lambda: (pump_all(gcs), gcs[1].truth_ms - start > 2500)[1], what="2.5 s of sim time")
    assert [g.armed for g in gcs.values()] == [False, True, False]

    for i, g in gcs.items():
        assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert g.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    wait_all(gcs, lambda g: abs(g.pos.z + 2.5) < TOLERANCE, budget=25.0, what="all at takeoff altitude")
    for i, g in gcs.items():
        here = g.truth_ned()
        g.setpoint = (here[0], here[1], -2.5, 0.0)
    pump_all(gcs)
    for i, g in gcs.items():
        assert g.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
        g.setpoint = (*TARGETS[i], 0.0)
    wait_all(gcs, lambda g: g.hb.custom_mode == OFFBOARD and g.truth_error(TARGETS[g.sysid]) < TOLERANCE,
             budget=40.0, what="every vehicle at its own target (truth)")
    start = gcs[1].truth_ms
    gcs[1].wait(lambda: (pump_all(gcs), gcs[1].truth_ms - start > 3000)[1], what="3 s of sim time to settle")
    errors = {i: round(g.truth_error(TARGETS[i]), 3) for i, g in gcs.items()}
    print("swarm errors from truth [m]:", errors)
    assert all(e < TOLERANCE for e in errors.values())

    # LAND addressed to sysid 1 on every link: only vehicle 1 lands
    for g in gcs.values():
        g.link.mav.command_long_send(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    gcs[1].wait(lambda: (pump_all(gcs), not gcs[1].armed)[1], sim_budget=15.0, what="vehicle 1 landed")
    assert gcs[1].pos.z > -0.05
    for i in (2, 3):
        assert gcs[i].armed and gcs[i].truth_error(TARGETS[i]) < TOLERANCE
    assert proc.poll() is None


def test_processes_talk_only_through_a_zenoh_router_when_told(tmp_path):
    """Multi-host setup on one machine: `sil router` + `sil up --zenoh-connect`; no peer
    listens, so when the router goes, the lockstep stops (sim time freezes)."""
    zport = free_port(socket.SOCK_STREAM)
    ep = f"tcp/127.0.0.1:{zport}"
    router = subprocess.Popen([sys.executable, "-m", "sil_tools", "router", "--listen", ep], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert "router listening" in router.stdout.readline()
    api, truth = free_port(), free_port()
    stack = subprocess.Popen([sys.executable, "-m", "sil_tools", "up", "--speed", "0", "--zenoh-connect", ep,
                              "--api-port", str(api), "--truth-port", str(truth), "--gcs-port", str(free_port()),
                              "--gcs-bind-port", "0", "--api-bind-port", "0", "--log-level", "WARNING"],
                             cwd=ROOT, stdout=open(tmp_path / "sil.log", "wb"), stderr=subprocess.STDOUT)
    g = Gcs(api_port=api, truth_port=truth)
    try:
        g.wait(lambda: g.hb is not None and g.pos is not None and g.hb.system_status != M.MAV_STATE_CRITICAL,
               what="stack up through the router")
        assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert g.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
        g.wait(lambda: abs(g.pos.z + 2.5) < TOLERANCE, sim_budget=10.0, what="takeoff through the router")
        router.terminate()
        router.wait(timeout=10)
        # the autopilot reports the state stream lost (HEARTBEAT CRITICAL): lockstep is gone
        g.wait(lambda: g.hb.system_status == M.MAV_STATE_CRITICAL, what="state lost without the router")
        frozen = g.truth_ms
        g.wait(lambda: g.hb.get_srcSystem() == 1 and len(g.texts) and "lost" in " ".join(g.texts),
               what="STATUSTEXT about the lost stream")
        assert g.truth_ms - frozen < 100  # sim time no longer advances
    finally:
        g.close()
        stack.terminate()
        stack.wait(timeout=30)
        if router.poll() is None:
            router.kill()
