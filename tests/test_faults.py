"""Faults between the processes: kill -9 either one mid-flight; the other notices, says so,
keeps going by its documented policy, and the pair resynchronises when it comes back."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from sil_tools.testing import Gcs

M = mavutil.mavlink
TOLERANCE = 0.15


@pytest.fixture
def flying(sil_stack_factory):
    stack = sil_stack_factory(link=None, truth=False)
    gcs = Gcs(stack)
    gcs.wait(lambda: gcs.hb is not None and gcs.pos is not None and gcs.hb.system_status != M.MAV_STATE_CRITICAL,
             what="stack up")
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: abs(gcs.pos.z + 2.5) < TOLERANCE, sim_budget=10.0, what="takeoff (truth)")
    yield stack, gcs
    gcs.close()


def take_off_again(gcs: Gcs) -> None:
    gcs.wait(lambda: gcs.hb.system_status != M.MAV_STATE_CRITICAL and not gcs.armed, what="a fresh, live vehicle")
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda: abs(gcs.pos.z + 2.5) < TOLERANCE, sim_budget=10.0, what="takeoff after recovery (truth)")


def test_autopilot_killed_mid_flight_world_free_runs_then_lockstep_resumes(flying):
    stack, gcs = flying
    stack.kill("autopilot")
    t_kill = gcs.truth_ms
    # the simulator keeps integrating (sim time advances without an autopilot) and the
    # rotors stop after the ESC timeout: the vehicle falls and rests on the ground
    gcs.wait(lambda: gcs.pos.z > -0.01 and gcs.truth_ms - t_kill > 3000, what="fall to the ground, free-running")
    assert "autopilot lost" in stack.log("simulator")
    stack.restart("autopilot")
    gcs.hb = None
    gcs.wait(lambda: gcs.hb is not None, what="the new autopilot's heartbeat")
    take_off_again(gcs)
    assert stack.log("simulator").count("lockstep running") >= 2


def test_simulator_killed_autopilot_reports_critical_and_recovers(flying):
    stack, gcs = flying
    stack.kill("simulator")
    gcs.wait(lambda: gcs.hb.system_status == M.MAV_STATE_CRITICAL, what="HEARTBEAT CRITICAL")
    gcs.wait(lambda: any("State stream lost" in t for t in gcs.texts), what="STATUSTEXT state lost")
    gcs.pos = None
    stack.restart("simulator")  # a new world: vehicle on the ground at the origin, t = 0
    gcs.wait(lambda: gcs.pos is not None, what="truth from the new simulator")
    take_off_again(gcs)
