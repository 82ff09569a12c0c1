"""A motor injected off over MAVLink (MAVSDK's failure plugin) while hovering: the vehicle
finds the lost rotor, says so, and lands upright on three rotors (real processes, judged
from the simulator's truth)."""

from __future__ import annotations

import math

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="pip install mavsdk (the test extra)")
from mavsdk.plugins.failure import Failure, FailureType, FailureUnit  # noqa: E402

ALT = 4.0  # m


@pytest.mark.sil(seed=2, params={"SYS_FAILURE_EN": 1, "MIS_TAKEOFF_ALT": ALT})
def test_motor_off_in_hover_is_found_and_flown_to_an_upright_landing(sil_mavsdk, sil_vehicle, sil_truth):
    v = sil_vehicle
    v.takeoff()
    sil_truth.sleep(1.0)
    t_fail = sil_truth.t
    # MAVSDK's plugin reads SYS_FAILURE_EN when it is created: the marker set it before
    Failure(sil_mavsdk).inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 2)
    v.wait_until(lambda: any("Motor 2 failure: landing" in t for t in v.texts), 10.0,
                 "the rotor-loss failsafe's STATUSTEXT")
    assert any("Injected: motor 2 off" in t for t in v.texts)
    v.wait_until(lambda: v.mode == "AUTO.LAND", 5.0, "AUTO.LAND")
    sil_truth.wait_landed()
    flight = sil_truth.between(t_fail)
    air = [s for s in flight if not s.on_ground]
    assert air, "it never left the ground?"
    last = air[-1]  # the last truth sample before touchdown
    tilt = math.degrees(math.acos(math.cos(last.roll) * math.cos(last.pitch)))
    assert tilt <= 30.0, f"touched down tilted {tilt:.1f} deg"
    assert last.vd <= 1.5, f"touched down at {last.vd:.2f} m/s"
    spin = max(abs(s.yaw - p.yaw) for p, s in zip(air, air[1:]) if abs(s.yaw - p.yaw) < math.pi)
    assert spin > 0.05  # it gave yaw up: turning ~10 rad/s (0.2 rad per 20 ms truth sample)
    sil_truth.assert_not_crashed()
    v.wait_until(lambda: not v.armed, 10.0, "disarmed after the landing")
