"""Manual control (pure): MANUAL_CONTROL decoding as PX4, stick shaping, the manual modes'
requirements, the manual-control loss failsafe and the offboard-loss fallback to them."""

from __future__ import annotations

import math

import pytest

from autopilot.guidance import manual
from autopilot.guidance.manual import ManualSettings, Sticks
from autopilot.guidance.types import Motors, NotNow
from autopilot.guidance.modes import Mode
from tests.test_commander import at, flying_commander


def test_decode_is_px4s_and_centres_an_axis_out_of_range():
    s, bad = manual.decode(500, -1000, 750, 1000)
    assert (s.pitch, s.roll, s.throttle, s.yaw) == (0.5, -1.0, 0.5, 1.0) and bad is None
    assert manual.decode(0, 0, 500, 0)[0].throttle == 0.0  # z 500: the centre
    s, bad = manual.decode(5000, 0, 32767, -1001)
    assert (s.pitch, s.throttle, s.yaw) == (0.0, 0.0, 0.0)
    assert bad == "MANUAL_CONTROL x=5000 z=32767 r=-1001 invalid: centred"


def test_deadzone_and_expo_follow_px4s_functions():
    assert manual.deadzone(0.05, 0.1) == 0.0 and manual.deadzone(1.0, 0.1) == 1.0
    assert manual.deadzone(-0.55, 0.1) == pytest.approx(-0.5)
    assert manual.expo(0.5, 0.6) == pytest.approx(0.4 * 0.5 + 0.6 * 0.125)
    assert manual.expo_deadzone(1.0, 0.6, 0.1) == 1.0


def test_stabilized_thrust_curve_maps_throttle_to_hover_at_centre():
    f, s = manual.ManualFlight(), ManualSettings()
    thrust = lambda thr: f.stabilized(Sticks(throttle=thr), s, 0.004, 0.47)[2]  # noqa: E731
    assert thrust(-1.0) == pytest.approx(s.thr_min) and thrust(0.0) == pytest.approx(0.47)
    assert thrust(1.0) == pytest.approx(s.thr_max)
    att = f.stabilized(Sticks(pitch=1.0, roll=-1.0), s, 0.004, 0.47)[0]
    assert att[0] == pytest.approx(-s.tilt_max / math.sqrt(2)) and att[1] == pytest.approx(s.tilt_max / math.sqrt(2))


def test_manual_modes_need_live_sticks_temporarily_rejected_otherwise():
    c = flying_commander()
    for mode in (Mode.POSCTL, Mode.ALTCTL, Mode.STABILIZED):
        with pytest.raises(NotNow, match="no manual control"):
            c.set_mode(mode, wall=1.0)
    c.manual_input(Sticks(), wall=1.0)
    c.set_mode(Mode.ALTCTL, wall=1.0)
    g = c.update(0.004, wall=1.0)
    assert c.mode is Mode.ALTCTL and g.att is not None and g.z_ref[0] == pytest.approx(2.0, abs=0.01)
    c.set_mode(Mode.STABILIZED, wall=1.0)
    g = c.update(0.004, wall=1.0)
    assert g.thrust == pytest.approx(c.hover_thrust)


@pytest.mark.parametrize("act,exceptions,mode,expect", [
    (2, 0, Mode.POSCTL, Mode.RTL), (3, 0, Mode.MISSION, Mode.LAND), (1, 0, Mode.ALTCTL, Mode.LOITER),
    (2, 1, Mode.MISSION, Mode.MISSION),  # COM_RCL_EXCEPT bit 0: missions go on
])
def test_manual_control_loss_applies_nav_rcl_act_unless_excepted(act, exceptions, mode, expect):
    from autopilot.guidance.navigator import NavItem
    c = flying_commander(NAV_RCL_ACT=act, COM_RCL_EXCEPT=exceptions)
    c.nav.set_mission([NavItem(0, 16, 10.0, 0.0, 2.0, False)])
    c.manual_input(Sticks(), wall=1.0)
    c.set_mode(mode, wall=1.0)
    c.on_state(1.4, at(2.0), False)
    c.update(0.004, wall=1.4)
    assert c.mode is mode  # 0.4 s: still live (COM_RC_LOSS_T 0.5)
    c.on_state(1.6, at(2.0), False)
    c.update(0.004, wall=1.2)
    assert c.mode is mode  # the wall clock says it is live: both clocks must agree
    c.on_state(1.7, at(2.0), False)
    c.update(0.004, wall=1.7)
    assert c.mode is expect and any("Manual control lost" in e for e in c.events)
    c.manual_input(Sticks(), wall=2.0)
    assert c.events[-1] == "Manual control regained"


def test_offboard_loss_falls_to_a_manual_mode_only_with_live_sticks():
    c = flying_commander(COM_OBL_RC_ACT=0, COM_RC_LOSS_T=10.0)
    c.manual_input(Sticks(), wall=0.0)
    c.offboard_setpoint((0.0, 0.0, 2.0), None, wall=0.0)
    c.set_mode(Mode.OFFBOARD, wall=0.0)
    c.on_state(2.5, at(2.0), False)
    c.update(0.004, wall=2.5)
    assert c.mode is Mode.POSCTL
    c = flying_commander(COM_OBL_RC_ACT=1, NAV_RCL_ACT=3)  # no sticks: NAV_RCL_ACT (land)
    c.offboard_setpoint((0.0, 0.0, 2.0), None, wall=0.0)
    c.set_mode(Mode.OFFBOARD, wall=0.0)
    c.on_state(2.5, at(2.0), False)
    c.update(0.004, wall=2.5)
    assert c.mode is Mode.LAND


def test_posctl_on_the_ground_idles_until_the_throttle_rises():
    from tests.test_commander import GROUND
    from autopilot.guidance.commander import Commander
    c = Commander()
    c.on_state(0.0, GROUND, True)
    c.manual_input(Sticks(), wall=0.0)
    c.set_mode(Mode.POSCTL, wall=0.0)
    c.arm()
    assert c.update(0.004, wall=0.0).motors is Motors.IDLE
    c.manual_input(Sticks(throttle=1.0), wall=0.0)
    for _ in range(100):
        g = c.update(0.004, wall=0.0)
    assert g.motors is Motors.FLY and g.pos[2] > 0.05 and g.vel[2] > 0
