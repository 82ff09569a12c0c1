"""End to end on the pytest plugin: the real simulator and autopilot processes, real UDP,
real Zenoh sessions (sil_stack, sil_vehicle, sil_truth; docs/testing.md).

A ground station arms, takes off, flies a square of NED waypoints in OFFBOARD and lands;
every waypoint is judged from the simulator's truth stream, never from the autopilot's own
telemetry, with budgets in sim time.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import pytest
from pymavlink import mavutil

from tests import ROOT
from sil_tools.testing.gcs import WALL_CAP

M = mavutil.mavlink
SQUARE_NED = [(2.0, 0.0, -2.5), (2.0, 2.0, -2.5), (0.0, 2.0, -2.5), (0.0, 0.0, -2.5)]
TOLERANCE = 0.15  # issue 2: every waypoint within 0.15 m of truth
HOLD = 0.5  # truth must stay inside the tolerance this long [sim s] to count as reached
WAYPOINT_BUDGET = 15.0  # sim seconds per 2 m leg: the reference model needs ~5 s


def test_square_mission_reaches_every_waypoint(sil_stack, sil_vehicle, sil_truth):
    hb = sil_vehicle.heartbeat
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    sil_vehicle.takeoff(sim_timeout=10.0)
    sil_truth.wait_near((0.0, 0.0, -2.5), TOLERANCE, sim_timeout=5.0)
    sil_vehicle.wait_until(lambda: sil_vehicle.mode == "AUTO.LOITER", 5.0, "AUTO.LOITER after takeoff")

    sil_vehicle.start_offboard()  # streams the setpoint before switching, as PX4 wants
    errors = []
    for wp in SQUARE_NED:
        sil_vehicle.setpoint(*wp, yaw_deg=0.0)
        errors.append(sil_truth.wait_near(wp, TOLERANCE, hold=HOLD, sim_timeout=WAYPOINT_BUDGET,
                                          what=f"waypoint {wp} (truth)"))
    print("waypoint errors from truth [m]:", [round(x, 4) for x in errors])
    assert all(err < TOLERANCE for err in errors)

    sil_vehicle.land(sim_timeout=15.0)
    sil_truth.assert_landed()
    sil_truth.assert_not_crashed()
    last = sil_truth.latest
    assert math.hypot(last.n - SQUARE_NED[-1][0], last.e - SQUARE_NED[-1][1]) < TOLERANCE  # landed below it
    assert not sil_stack.dead()


@pytest.mark.sil(gated=False)  # the script flies the vehicle on its own clock: no gate
def test_fly_waypoints_script_flies_the_stack(sil_stack, sil_truth):
    """gcs_scripts/fly_waypoints.py as a user runs it (on the GCS link: the plugin's ground
    station holds the API port), judged from truth by this test."""
    since = sil_truth.t
    cmd = [sys.executable, str(ROOT / "gcs_scripts" / "fly_waypoints.py"),
           "--connect", f"udpin:127.0.0.1:{sil_stack.gcs_port}", "--timeout", str(WALL_CAP),
           *(f"{n},{e},{d}" for n, e, d in SQUARE_NED)]
    script = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out = script.communicate(timeout=WALL_CAP + 10)[0]
    finally:
        if script.poll() is None:
            script.kill()
    assert script.returncode == 0, out
    for wp in SQUARE_NED:  # reached in order, per truth
        sil_truth.assert_reached(wp, TOLERANCE, since=since)
        since = next(s.t for s in sil_truth.between(since) if s.distance_to(wp) < TOLERANCE)
    samples = sil_truth.samples
    assert samples[-1].t - samples[0].t < 90.0, out  # takeoff + four 2 m legs + landing, sim time
    sil_truth.assert_not_crashed()


def test_the_same_seed_flies_the_same_path(sil_stack_factory):
    """One seed, the moderate world (sensor noise, wind, turbulence: the same realization),
    the same flight twice, as fast as possible and at 10x real time: the plugin's stacks run
    on a gated clock (docs/testing.md, "Determinism"), so every command lands at the sim
    step the test's own reads decide and the two truth paths are equal to the bit."""
    paths = []
    for speed in (0, 10):
        stack = sil_stack_factory(world="moderate", seed=3, speed=speed)
        assert stack.gated
        vehicle, truth = stack.vehicle(), stack.truth()
        vehicle.takeoff()
        vehicle.goto(1.0, 0.5, -2.5, sim_timeout=20)
        truth.sleep(1.0)
        paths.append([dataclasses.astuple(s) for s in truth.samples])
        stack.stop()
    n = min(map(len, paths))
    assert n > 300  # takeoff, goto and a second of hover at 50 Hz
    first = next((i for i in range(n) if paths[0][i] != paths[1][i]), None)
    assert first is None, f"the flights part at sim t={paths[0][first][0]:.2f} s: {paths[0][first]} vs {paths[1][first]}"
    assert len(paths[0]) == len(paths[1])  # and the test decided the same things at the same times


@pytest.mark.sil(mission=ROOT / "gcs_scripts" / "examples" / "square.plan")  # preloaded over MAVLink
def test_a_preloaded_qgc_plan_flies_its_square_and_lands_home(sil_vehicle, sil_truth):
    sil_vehicle.fly_mission(sim_timeout=120.0)  # AUTO.MISSION + arm; until landed and disarmed
    for corner in ((5.0, 0.0, -3.0), (5.0, 5.0, -3.0), (0.0, 5.0, -3.0)):  # the plan's waypoints
        sil_truth.assert_reached(corner, 0.5)
    sil_truth.assert_inside((-0.5, -0.5, -3.5), (5.5, 5.5, 0.01))
    sil_truth.assert_landed()
    sil_truth.assert_near((0.0, 0.0, 0.0), 0.5)  # home


def test_parameters_goto_and_return_to_launch(sil_vehicle, sil_truth):
    assert sil_vehicle.set_param("RTL_RETURN_ALT", 4.0) == pytest.approx(4.0)
    assert sil_vehicle.param("RTL_RETURN_ALT") == pytest.approx(4.0)
    with pytest.raises(AssertionError, match="refused"):
        sil_vehicle.set_param("MIS_TAKEOFF_ALT", 999)  # out of range: the echo keeps the old value
    assert sil_vehicle.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == \
        M.MAV_RESULT_ACCEPTED
    sil_vehicle.wait_until(lambda: sil_vehicle.message("AUTOPILOT_VERSION"), 2.0, "AUTOPILOT_VERSION")
    sil_vehicle.takeoff()
    sil_vehicle.goto(3.0, -1.0, -2.5)
    sil_truth.wait_near((3.0, -1.0, -2.5), 0.15, hold=0.5)
    t0 = sil_truth.t
    sil_vehicle.rtl()  # climb to RTL_RETURN_ALT, fly home, land, disarm
    assert min(s.d for s in sil_truth.between(t0)) < -3.8  # it climbed to 4 m first (truth)
    sil_truth.assert_landed()
    sil_truth.assert_near((0.0, 0.0, 0.0), 0.3)
    sil_truth.assert_not_crashed()
