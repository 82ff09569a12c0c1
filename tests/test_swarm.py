"""Many vehicles: `@pytest.mark.sil(vehicles=3)` starts what `sil up --vehicles 3` starts
(the launcher's command lines), three vehicles fly at once, and a command addressed to one
sysid never moves another (real processes, real UDP, real Zenoh)."""

from __future__ import annotations

import math
import socket
import subprocess
import sys

import pytest
from pymavlink import mavutil

from sil_tools.procs import free_port
from sil_tools.testing import Gcs
from tests import ROOT

M = mavutil.mavlink
N = 3
TARGETS = {1: (2.0, 0.0, -2.5), 2: (0.0, 2.0, -3.0), 3: (-2.0, -1.0, -2.0)}  # NED, one each
TOLERANCE = 0.15  # m, as the single-vehicle mission test


# vehicle 2 waits armed on the ground while the others take off one after another, on
# pairs that each run at their own pace: longer than the 10 s default pre-flight disarm
@pytest.mark.sil(vehicles=N, params={"COM_DISARM_PRFLT": 60})
def test_three_vehicles_fly_their_own_targets_and_ignore_each_others_commands(sil_stack):
    vehicles = {i: sil_stack.vehicle(i) for i in range(1, N + 1)}
    truth = {i: sil_stack.truth(i) for i in range(1, N + 1)}
    assert {v.heartbeat.get_srcSystem() for v in vehicles.values()} == {1, 2, 3}

    # ARM addressed to sysid 2, sent on every vehicle's link (as a GCS broadcasting on 14550)
    for v in vehicles.values():
        v.link.conn.mav.command_long_send(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    sil_stack.wait_until(lambda: [v.armed for v in vehicles.values()] == [False, True, False], 6.0,
                         "only sysid 2 armed")
    # and it stays that way (heartbeats at 1 Hz of sim time), on the armed one's clock
    truth[2].sleep(2.5)
    assert [v.armed for v in vehicles.values()] == [False, True, False]

    for v in vehicles.values():
        v.takeoff(sim_timeout=25.0)
    for i, v in vehicles.items():
        truth[i].wait_near(truth[i].latest.pos[:2] + (-2.5,), 0.3, sim_timeout=10.0)
        v.start_offboard()
    for i, v in vehicles.items():
        v.setpoint(*TARGETS[i], yaw_deg=0.0)
    for i in vehicles:
        truth[i].wait_near(TARGETS[i], TOLERANCE, hold=1.0, sim_timeout=40.0,
                           what=f"vehicle {i} at its target (truth)")
    truth[1].sleep(2.0)
    errors = {i: round(truth[i].distance_to(TARGETS[i]), 3) for i in vehicles}
    print("swarm errors from truth [m]:", errors)
    assert all(e < TOLERANCE for e in errors.values())

    # LAND addressed to sysid 1 on every link: only vehicle 1 lands
    for v in vehicles.values():
        v.link.conn.mav.command_long_send(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    vehicles[1].stop_setpoints()
    sil_stack.wait_until(lambda: not vehicles[1].armed, 15.0, "vehicle 1 landed")
    truth[1].assert_landed()
    for i in (2, 3):
        assert vehicles[i].armed
        truth[i].assert_near(TARGETS[i], TOLERANCE)
    assert not sil_stack.dead()


def test_processes_talk_only_through_a_zenoh_router_when_told(sil_stack_factory):
    """Multi-host setup on one machine: `sil router` + `sil up --zenoh-connect`; no peer
    listens, so when the router goes, the lockstep stops (sim time freezes)."""
    zport = free_port(socket.SOCK_STREAM)
    ep = f"tcp/127.0.0.1:{zport}"
    router = subprocess.Popen([sys.executable, "-m", "sil_tools", "router", "--listen", ep], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert "router listening" in router.stdout.readline()
    # the children `sil up --zenoh-connect` starts (the plugin's stacks use its command lines)
    stack = sil_stack_factory(link=None, truth=False, up_args=["--zenoh-connect", ep], log_level="WARNING")
    assert all(ep in cmd for cmd in map(" ".join, stack.commands.values())), stack.commands
    g = Gcs(stack)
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
        if router.poll() is None:
            router.kill()
