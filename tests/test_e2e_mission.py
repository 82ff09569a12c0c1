"""End to end: the real simulator and autopilot processes, real UDP, real Zenoh sessions.

A pymavlink ground station arms, takes off, flies a square of NED waypoints in OFFBOARD and
lands; every waypoint is judged from the simulator's truth stream, never from the
autopilot's own telemetry, with time budgets in sim time.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from tests.stack import ROOT, WALL_CAP, Gcs, Stack

M = mavutil.mavlink
TAKEOFF_ALT = 2.5  # MIS_TAKEOFF_ALT default [m]
SQUARE_NED = [(2.0, 0.0, -2.5), (2.0, 2.0, -2.5), (0.0, 2.0, -2.5), (0.0, 0.0, -2.5)]
TOLERANCE = 0.15  # issue 2: every waypoint within 0.15 m of truth
HOLD = 0.5  # truth must stay inside the tolerance this long [sim s] to count as reached
WAYPOINT_BUDGET = 15.0  # sim seconds per 2 m leg: the reference model needs ~5 s
OFFBOARD = 6 << 16
LOITER = (4 << 16) | (3 << 24)


@pytest.fixture
def stack(tmp_path):
    s = Stack(log_dir=tmp_path).start()
    yield s
    codes = s.stop()
    # a clean SIGTERM shutdown is exit code 0 for both processes
    assert codes == {"simulator": 0, "autopilot": 0}, (codes, s.log("simulator"), s.log("autopilot"))


def wait_ready(gcs: Gcs) -> None:
    gcs.wait_heartbeat()
    gcs.wait(lambda: gcs.pos is not None and gcs.hb.system_status != M.MAV_STATE_CRITICAL,
             what="state stream live")


def test_square_mission_reaches_every_waypoint(stack):
    gcs = Gcs(stack)
    try:
        wait_ready(gcs)
        assert gcs.hb.autopilot == M.MAV_AUTOPILOT_PX4 and gcs.hb.type == M.MAV_TYPE_QUADROTOR

        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: gcs.armed, what="armed in HEARTBEAT")
        nan = math.nan
        assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *([nan] * 7)).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: abs(gcs.pos.z + TAKEOFF_ALT) < TOLERANCE, sim_budget=10.0,
                 what="takeoff altitude (truth)")
        gcs.wait(lambda: gcs.hb.custom_mode == LOITER, sim_budget=5.0, what="AUTO.LOITER after takeoff")

        here = gcs.truth_ned()
        gcs.setpoint = (here[0], here[1], -TAKEOFF_ALT, 0.0)  # stream before switching, as PX4 wants
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            gcs.pump()
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: gcs.hb.custom_mode == OFFBOARD, sim_budget=3.0, what="OFFBOARD in HEARTBEAT")

        errors = []
        for n, e, d in SQUARE_NED:
            gcs.setpoint = (n, e, d, 0.0)
            inside_since = [None]

            def settled():
                err = gcs.truth_error((n, e, d))
                if err >= TOLERANCE:
                    inside_since[0] = None
                    return False
                if inside_since[0] is None:
                    inside_since[0] = gcs.truth_ms
                return gcs.truth_ms - inside_since[0] >= HOLD * 1000 and err

            errors.append(gcs.wait(settled, sim_budget=WAYPOINT_BUDGET, what=f"waypoint {(n, e, d)}"))
        print("waypoint errors from truth [m]:", [round(x, 4) for x in errors])
        assert all(err < TOLERANCE for err in errors)

        gcs.setpoint = None
        assert gcs.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: gcs.pos.z > -0.05, sim_budget=10.0, what="touchdown (truth)")
        gcs.wait(lambda: not gcs.armed, sim_budget=5.0, what="auto-disarm after landing")
        last = SQUARE_NED[-1]
        assert math.hypot(gcs.pos.x - last[0], gcs.pos.y - last[1]) < TOLERANCE  # landed below it
        assert all(p.poll() is None for p in stack.procs.values())
    finally:
        gcs.close()


def test_fly_waypoints_script_flies_the_stack(stack):
    """gcs_scripts/fly_waypoints.py as a user runs it, judged from truth by this test."""
    observer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{stack.truth_port}")
    cmd = [sys.executable, str(ROOT / "gcs_scripts" / "fly_waypoints.py"),
           "--connect", f"udpin:127.0.0.1:{stack.api_port}", "--timeout", str(WALL_CAP),
           *(f"{n},{e},{d}" for n, e, d in SQUARE_NED)]
    script = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    reached = 0  # waypoints reached in order, per truth
    first_ms = last_ms = None
    try:
        end = time.monotonic() + WALL_CAP
        while script.poll() is None and time.monotonic() < end:
            m = observer.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5)
            if m is None:
                continue
            first_ms = m.time_boot_ms if first_ms is None else first_ms
            last_ms = m.time_boot_ms
            if reached < len(SQUARE_NED) and math.dist((m.x, m.y, m.z), SQUARE_NED[reached]) < TOLERANCE:
                reached += 1
    finally:
        if script.poll() is None:
            script.kill()
        out = script.communicate()[0]
        observer.close()
    assert script.returncode == 0, out
    assert reached == len(SQUARE_NED), (reached, out)
    # takeoff + four 2 m legs + landing, in sim time
    assert (last_ms - first_ms) / 1000.0 < 90.0, out
