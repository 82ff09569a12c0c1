"""MAVSDK (the `mavsdk` 4.x native binding from PyPI, its C++ core in-process) flies the stack.

Unmodified client code on the plugin's ``sil_mavsdk`` System (the stack's API link), real
processes, real sockets: wait for health,
read and set a parameter, arm, take off, offboard set_position_ned out and back (and a
velocity leg), upload, download and fly a 4-waypoint mission to completion (progress
reported), go to a location, return to launch and land.
Flight results are judged from the simulator's truth stream, budgets in sim time.
"""

from __future__ import annotations

import math
import time

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="pip install mavsdk (the test extra)")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionNedYaw, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402


HOME = (47.397742, 8.545594, 488.0)
TOLERANCE = 0.3  # m: offboard target reached (truth)
SQUARE = [(4.0, 0.0), (4.0, 4.0), (0.0, 4.0), (0.0, 0.0)]  # mission waypoints N, E [m]
ALT = 3.0  # mission altitude above home [m]


def _offset(n: float, e: float) -> tuple[float, float]:
    lat = HOME[0] + math.degrees(n / 6378137.0)
    lon = HOME[1] + math.degrees(e / (6378137.0 * math.cos(math.radians(HOME[0]))))
    return lat, lon


def reach(truth, pred, budget: float, what: str):
    """Until a truth sample satisfies ``pred(position)`` (every sample, sim-time budget)."""
    return truth.wait_until(lambda s: pred(s.pos), budget, what).pos


def test_mavsdk_connects_flies_offboard_and_a_mission_and_returns(sil_mavsdk, sil_truth):
    system = sil_mavsdk
    tel, action, param = Telemetry(system), Action(system), Param(system)
    offboard, mission = Offboard(system), Mission(system)
    end = time.monotonic() + 20.0
    while time.monotonic() < end:
        h = tel.health()
        if h.is_global_position_ok and h.is_home_position_ok and h.is_armable:
            break
        time.sleep(0.05)
    assert h.is_global_position_ok and h.is_home_position_ok and h.is_armable, vars(h)

    # parameters: read, set (MAVSDK checks the echo's type and value), read back
    assert param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
    param.set_param_float("MIS_TAKEOFF_ALT", ALT)
    assert param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(ALT)
    assert param.get_param_int("COM_RC_IN_MODE") == 1
    assert action.get_takeoff_altitude() == pytest.approx(ALT)

    action.arm()
    action.takeoff()
    reach(sil_truth, lambda p: abs(p[2] + ALT) < 0.15, 15.0, "takeoff to MIS_TAKEOFF_ALT (truth)")

    # offboard: stream first, then start; out to a point and back
    here = sil_truth.latest.pos
    offboard.set_position_ned(PositionNedYaw(here[0], here[1], -ALT, 0.0))
    offboard.start()
    for n, e in ((3.0, 2.0), (0.0, 0.0)):
        offboard.set_position_ned(PositionNedYaw(n, e, -ALT, 0.0))
        reach(sil_truth, lambda p: math.dist(p, (n, e, -ALT)) < TOLERANCE, 20.0, f"offboard {n},{e}")
    offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))  # 0x9C7: velocity + yaw
    reach(sil_truth, lambda p: p[0] > 2.0, 10.0, "offboard velocity north (truth)")
    offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -ALT, 0.0))
    reach(sil_truth, lambda p: math.dist(p, (0.0, 0.0, -ALT)) < TOLERANCE, 20.0, "offboard back home")
    offboard.stop()  # PX4: back to Hold

    # a 4-waypoint mission, progress reported, finished per MAVSDK
    items = [MissionItem(*_offset(n, e), ALT, 2.0, False, math.nan, math.nan,
                         MissionItem.CameraAction.NONE, math.nan, 1.0, math.nan, math.nan,
                         math.nan, MissionItem.VehicleAction.NONE) for n, e in SQUARE]
    progress = []
    mission.subscribe_mission_progress(lambda p, _: progress.append((p.current, p.total)))
    mission.upload_mission(MissionPlan(items))
    down = mission.download_mission().mission_items
    assert [(round(i.latitude_deg, 6), round(i.longitude_deg, 6)) for i in down] == \
        [(round(i.latitude_deg, 6), round(i.longitude_deg, 6)) for i in items]
    mission.start_mission()
    reached = 0
    for n, e in SQUARE:
        reach(sil_truth, lambda p: math.dist(p, (n, e, -ALT)) < 0.5, 30.0, f"mission waypoint {n},{e}")
        reached += 1
    end = time.monotonic() + 30.0
    while not mission.is_mission_finished() and time.monotonic() < end:
        time.sleep(0.05)
    assert mission.is_mission_finished() and reached == 4
    print("mission progress:", progress)
    assert (4, 4) in progress and any(c in (1, 2, 3) for c, _ in progress), progress

    # go-to (DO_REPOSITION as COMMAND_INT, AMSL), as QGC's "Go to location" does too
    action.goto_location(*_offset(2.0, -2.0), HOME[2] + ALT + 1.0, 0.0)
    reach(sil_truth, lambda p: math.dist(p, (2.0, -2.0, -ALT - 1.0)) < TOLERANCE, 20.0, "goto_location")

    # home and down
    action.return_to_launch()
    reach(sil_truth, lambda p: p[2] > -0.05 and math.hypot(p[0], p[1]) < 0.5, 60.0, "RTL landed at home")
    end = time.monotonic() + 30.0
    while tel.armed() and time.monotonic() < end:
        time.sleep(0.05)
    assert not tel.armed(), "auto-disarm after the RTL landing"
