"""Commander: arming and mode logic on sim time (pure, no I/O)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.guidance.commander import Commander
from autopilot.guidance.types import Motors, Rejected
from autopilot.guidance.failsafe_params import COM_OBL_RC_ACT, GF_ACTION, NAV_DLL_ACT, Action, FailsafeSettings
from autopilot.params.table import BY_NAME
from autopilot.guidance.manual import Sticks
from autopilot.guidance.modes import Mode, from_custom_mode, from_main_sub
from autopilot.guidance.tasks.rtl import destination

GROUND = (0.0,) * 12
PARAM_DEFAULTS = {name: p.default for name, p in BY_NAME.items() if p.default is not None}


def at(z: float, x: float = 0.0, y: float = 0.0, vz: float = 0.0) -> tuple:
    return (x, 0.0, y, 0.0, z, vz, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0)


def test_px4_custom_mode_words_match_mavlink_md():
    assert Mode.TAKEOFF.custom_mode == 33816576
    assert Mode.LOITER.custom_mode == 50593792
    assert Mode.MISSION.custom_mode == 67371008
    assert Mode.RTL.custom_mode == 84148224
    assert Mode.LAND.custom_mode == 100925440
    assert Mode.OFFBOARD.custom_mode == 393216
    assert Mode.POSCTL.custom_mode == 196608
    assert all(from_custom_mode(m.custom_mode) is m for m in Mode)
    assert from_main_sub(4, 1) is Mode.LOITER and from_main_sub(9, 0) is None


def test_the_vehicle_and_the_ground_client_name_px4_modes_alike():
    """The vehicle's numbers (modes.py) and the ground side's (mavclient.px4, which imports
    nothing of the project and flies PX4 SITL too) are the same PX4 table."""
    from mavclient import px4

    for m in Mode:
        if m is Mode.ORBIT:  # POSCTL's sub mode: the ground names the main mode
            assert px4.px4_mode_name(m.custom_mode) == "POSCTL"
            continue
        assert px4.px4_mode_name(m.custom_mode) == m.px4_name
        assert px4.px4_mode_numbers(m.px4_name) == m.value
    assert px4.px4_mode_numbers("hold") == Mode.LOITER.value and px4.px4_mode_numbers("AUTO") is None


def test_disarmed_motors_are_off_and_armed_on_ground_idles_then_disarms():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    assert c.update(0.004).motors is Motors.OFF
    c.arm()
    t = 0.0
    while c.armed and t < 20.0:
        t += 0.004
        c.on_state(t, GROUND, True)
        g = c.update(0.004)
        assert g.motors in (Motors.IDLE, Motors.OFF)
    assert not c.armed and t == pytest.approx(c.settings.disarm_preflight, abs=0.01)


def test_takeoff_climbs_to_mis_takeoff_alt_then_loiters():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    c.takeoff(None)  # accepted while disarmed (QGC's order)
    assert c.mode is Mode.TAKEOFF
    assert c.update(0.004).motors is Motors.OFF
    c.arm()
    g = c.update(0.004)
    assert g.motors is Motors.FLY and g.pos[2] == pytest.approx(2.5)
    c.on_state(1.0, at(2.45), False)
    c.update(0.004)
    assert c.mode is Mode.LOITER
    assert c.update(0.004).pos == pytest.approx((0.0, 0.0, 2.5))


def test_land_descends_at_land_speed_and_disarms_after_touchdown():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    c.arm()
    c.on_state(0.1, at(3.0), False)
    c.land()
    z0 = c.update(0.004).pos[2]
    z1 = c.update(0.004).pos[2]
    assert z0 - z1 == pytest.approx(c.settings.land_speed * 0.004)
    t = 1.0
    c.on_state(t, GROUND, True)
    while c.armed and t < 5.0:
        t += 0.004
        c.on_state(t, GROUND, True)
        c.update(0.004)
    assert not c.armed and t - 1.0 == pytest.approx(c.settings.disarm_land_delay, abs=0.01)


def test_offboard_needs_a_live_setpoint_stream():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    with pytest.raises(Rejected, match="OFFBOARD"):
        c.set_mode(Mode.OFFBOARD, wall=100.0)
    c.offboard_setpoint((1.0, 2.0, 3.0), None, wall=100.0)
    c.set_mode(Mode.OFFBOARD, wall=100.2)
    c.arm()
    g = c.update(0.004, wall=100.2)
    assert g.pos == (1.0, 2.0, 3.0) and g.yaw is None and g.motors is Motors.FLY


def test_offboard_liveness_counts_sim_or_wall_time():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    c.offboard_setpoint((0, 0, 1), 0.0, wall=10.0)
    c.on_state(5.0, GROUND, True)  # 5 s of sim time later (fast sim) ...
    assert c.offboard_alive(wall=10.5)  # ... but only 0.5 s of wall time
    assert not c.offboard_alive(wall=12.0)


def test_disarm_in_the_air_needs_force():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    c.arm()
    c.on_state(1.0, at(2.0), False)
    with pytest.raises(Rejected):
        c.disarm()
    c.disarm(force=True)
    assert not c.armed


def test_takeoff_refuses_a_non_positive_altitude():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    with pytest.raises(Rejected):
        c.takeoff(-1.0)
    with pytest.raises(Rejected):
        c.takeoff(math.nan)


def test_rtl_climbs_returns_and_lands():
    c = Commander()
    c.on_state(0.0, GROUND, True)
    c.arm()
    c.on_state(1.0, at(2.0, x=10.0), False)
    c.set_mode(Mode.RTL)
    g = c.update(0.004)
    assert g.pos == pytest.approx((10.0, 0.0, 5.0))  # climb first, in place
    c.on_state(2.0, at(5.0, x=10.0), False)
    c.update(0.004)
    g = c.update(0.004)
    assert g.pos == pytest.approx((0.0, 0.0, 5.0))  # then home
    c.on_state(3.0, at(5.0), False)
    c.update(0.004)
    g = c.update(0.004)
    assert g.pos[2] < 5.0  # then land


def flying_commander(**failsafe) -> Commander:
    """Hovering at 2 m in AUTO.LOITER, with these failsafe settings (parameter values)."""
    from autopilot.params.spec import values_to

    c = Commander(failsafe=values_to(FailsafeSettings(), {**PARAM_DEFAULTS, **failsafe}))
    c.on_state(0.0, GROUND, True)
    c.arm()
    c.on_state(1.0, at(2.0), False)
    c.set_mode(Mode.LOITER)
    return c


def test_setpoints_and_reposition_outside_the_geofence_are_refused():
    c = flying_commander(GF_MAX_HOR_DIST=10.0, GF_MAX_VER_DIST=5.0)
    with pytest.raises(Rejected, match="geofence"):
        c.offboard_setpoint((20.0, 0.0, 2.0), None, wall=0.0)
    with pytest.raises(Rejected, match="above home"):
        c.offboard_setpoint((0.0, 0.0, 8.0), None, wall=0.0)
    with pytest.raises(Rejected, match="geofence"):
        c.reposition((0.0, 15.0, None), None)
    assert c.setpoint is None  # nothing half-applied
    c.offboard_setpoint((5.0, 5.0, 4.0), None, wall=0.0)  # inside: fine
    assert c.setpoint.pos == (5.0, 5.0, 4.0)


@pytest.mark.parametrize("action,mode", [(3, Mode.RTL), (5, Mode.LAND), (2, Mode.LOITER)])
def test_a_geofence_breach_in_flight_triggers_the_configured_action(action, mode):
    c = flying_commander(GF_MAX_HOR_DIST=10.0, GF_ACTION=action, COM_RC_LOSS_T=5.0)
    c.manual_input(Sticks(), wall=1.0)  # POSCTL needs manual control (PX4)
    c.set_mode(Mode.POSCTL, wall=1.0)
    c.on_state(2.0, at(2.0, x=12.0), False)  # blown outside
    c.update(0.004)
    assert c.mode is mode and any("Geofence breached" in e for e in c.events)


def test_geofence_terminate_cuts_the_motors():
    c = flying_commander(GF_MAX_VER_DIST=3.0, GF_ACTION=4)
    c.on_state(2.0, at(4.0), False)
    assert c.update(0.004).motors is Motors.OFF and not c.armed


def test_data_link_loss_is_off_by_default_like_px4():
    c = flying_commander()
    c.gcs_heartbeat(wall=0.0)
    c.on_state(100.0, at(2.0), False)
    c.update(0.004, wall=100.0)
    assert c.mode is Mode.LOITER and c.armed


def test_data_link_loss_needs_both_clocks_then_acts_and_recovers():
    c = flying_commander(NAV_DLL_ACT=2, COM_DL_LOSS_T=5)  # RTL
    c.gcs_heartbeat(wall=0.0)
    c.on_state(20.0, at(2.0, x=3.0), False)  # 19 s of sim time, but only 1 s of wall time
    c.update(0.004, wall=1.0)
    assert c.mode is Mode.LOITER
    c.update(0.004, wall=6.0)  # both clocks past COM_DL_LOSS_T
    assert c.mode is Mode.RTL and any("Data link lost" in e for e in c.events)
    c.gcs_heartbeat(wall=7.0)
    assert any("Data link regained" in e for e in c.events)


def test_a_stamped_trajectory_setpoint_is_advanced_from_its_stamp_not_its_arrival():
    c = flying_commander()
    c.offboard_setpoint((1.0, 0.0, 2.0), None, 0.0, (0.0,) * 3, (0.0,) * 3)
    c.set_mode(Mode.OFFBOARD, wall=0.0)
    c.on_state(5.0, at(2.0), False)
    c.offboard_setpoint((1.0, 0.0, 2.0), None, 0.0, (2.0, 0.0, 0.0), (0.0,) * 3, stamp=4.9)
    assert c.update(0.004, wall=0.0).pos[0] == pytest.approx(1.2)  # 0.1 s of transport delay
    c.offboard_setpoint((1.0, 0.0, 2.0), None, 0.0, (2.0, 0.0, 0.0), (0.0,) * 3, stamp=123.0)
    assert c.update(0.004, wall=0.0).pos[0] == pytest.approx(1.0)  # implausible stamp: arrival


@pytest.mark.parametrize("name,table", [("GF_ACTION", GF_ACTION), ("NAV_DLL_ACT", NAV_DLL_ACT),
                                        ("COM_OBL_RC_ACT", COM_OBL_RC_ACT)])
def test_every_value_of_a_failsafe_parameter_means_an_action_in_its_own_numbering(name, table):
    p = BY_NAME[name]
    allowed = list(p.values) if p.values else list(range(int(p.lo), int(p.hi) + 1))
    assert sorted(table) == allowed
    assert GF_ACTION[4] is Action.TERMINATE and COM_OBL_RC_ACT[4] is Action.LAND  # PX4's clash


def test_offboard_loss_holds_then_lands_after_sil_obl_land_t():
    c = flying_commander(SIL_OBL_LAND_T=2.0)
    c.offboard_setpoint((0.0, 0.0, 2.0), None, wall=0.0)
    c.set_mode(Mode.OFFBOARD, wall=0.0)
    c.on_state(3.0, at(2.0), False)  # 2 s of silence on both clocks
    c.update(0.004, wall=3.0)
    assert c.mode is Mode.LOITER and "Failsafe: offboard lost, Mode AUTO.LOITER" in c.events
    c.on_state(4.5, at(2.0), False)
    c.update(0.004, wall=4.5)
    assert c.mode is Mode.LOITER  # 1.5 s into the hold
    c.on_state(5.1, at(2.0), False)
    c.update(0.004, wall=5.1)
    assert c.mode is Mode.LAND


def test_a_new_mode_during_the_offboard_loss_hold_cancels_the_landing():
    c = flying_commander(SIL_OBL_LAND_T=2.0)
    c.offboard_setpoint((0.0, 0.0, 2.0), None, wall=0.0)
    c.set_mode(Mode.OFFBOARD, wall=0.0)
    c.on_state(3.0, at(2.0), False)
    c.update(0.004, wall=3.0)
    c.set_mode(Mode.MISSION) if c.nav.items else c.set_mode(Mode.RTL)
    c.on_state(9.0, at(2.0), False)
    c.update(0.004, wall=9.0)
    assert c.mode is Mode.RTL


def battery(c: Commander, remaining: float) -> None:
    """A sample's battery charge, decided at its control step (as the flight loop does)."""
    c.on_battery(remaining)
    c.update(0.004)


def test_battery_levels_warn_once_each():
    c = flying_commander()
    c.drain()
    for remaining in (0.5, 0.14, 0.13, 0.06, 0.04, 0.04):
        c.on_battery(remaining)  # several samples before one step: each level reported, in order
    c.update(0.004)
    assert c.events == ["Low battery: 14% remaining", "Critical battery: 6% remaining",
                        "Emergency battery: 4% remaining"]
    assert c.failsafes.battery_level == 3


def test_events_are_drained_once_with_the_navigators():
    c = flying_commander()
    c.drain()
    c.nav.events.append("Mission finished, holding")
    ev = c.drain()
    assert ev.texts == ["Mission finished, holding"] and c.drain().texts == []


@pytest.mark.parametrize("act,critical,emergency", [
    (0, Mode.LOITER, Mode.LOITER),  # warnings only
    (2, Mode.LAND, Mode.LAND),
    (3, Mode.RTL, Mode.LAND),
])
def test_com_low_bat_act_acts_per_level_in_px4_numbering(act, critical, emergency):
    c = flying_commander(COM_LOW_BAT_ACT=act)
    battery(c, 0.9)
    battery(c, 0.14)  # low: a warning whatever the action
    assert c.mode is Mode.LOITER and c.events[-1] == "Low battery: 14% remaining"
    battery(c, 0.069)  # strictly below BAT_CRIT_THR 0.07
    assert c.mode is critical
    battery(c, 0.049)
    assert c.mode is emergency and "Emergency battery: 5% remaining" in c.events[-1]


def test_battery_only_acts_on_a_level_worse_than_at_arming_and_in_flight():
    c = Commander(failsafe=values_to_fs(COM_LOW_BAT_ACT=3))
    c.on_state(0.0, GROUND, True)
    battery(c, 0.06)  # critical on the ground: a warning, and arming is allowed
    assert c.mode is Mode.LOITER
    c.arm()
    c.on_state(1.0, at(2.0), False)
    c.set_mode(Mode.LOITER)
    battery(c, 0.06)
    assert c.mode is Mode.LOITER  # the level it armed with does not act
    battery(c, 0.04)
    assert c.mode is Mode.LAND  # emergency: worse than at arming


def test_com_fail_act_t_holds_before_a_deferrable_action_unless_the_pilot_takes_over():
    c = flying_commander(COM_LOW_BAT_ACT=3, COM_FAIL_ACT_T=2.0)
    battery(c, 0.9)
    battery(c, 0.06)
    assert c.mode is Mode.LOITER and "return in 2 s" in c.events[-1]
    c.on_state(2.5, at(2.0), False)
    c.update(0.004)
    assert c.mode is Mode.LOITER
    c.on_state(3.1, at(2.0), False)
    c.update(0.004)
    assert c.mode is Mode.RTL
    c = flying_commander(COM_LOW_BAT_ACT=3, COM_FAIL_ACT_T=2.0)
    battery(c, 0.9)
    battery(c, 0.06)
    c.set_mode(Mode.LAND)  # the pilot takes over: no RTL later
    c.on_state(3.5, at(2.0), False)
    c.update(0.004)
    assert c.mode is Mode.LAND


def values_to_fs(**failsafe) -> FailsafeSettings:
    from autopilot.params.spec import values_to

    return values_to(FailsafeSettings(), {**PARAM_DEFAULTS, **failsafe})


def test_rtl_destination_follows_px4s_rally_rules():
    c = flying_commander()
    c.on_state(2.0, at(2.0, x=14.0), False)
    c.set_rally(((5.0, 0.0), (15.0, 0.0)))  # the first is within 10 m of home: ignored
    assert destination(c) == (15.0, 0.0)
    c.on_state(2.1, at(2.0, x=6.0), False)  # rally 9 m away, home 6 m: home
    assert destination(c) == (0.0, 0.0)
    c.configure(replace(c.settings, rtl_type=1))  # RTL_TYPE 1: a rally point if there is one
    assert destination(c) == (15.0, 0.0)
    c.set_mode(Mode.RTL)
    assert any("rally point 15.0, 0.0" in e for e in c.events)


def test_every_mode_has_its_task_and_a_task_keeps_its_state_between_entries():
    from autopilot.guidance.tasks import TASKS

    c = Commander()
    assert set(TASKS) == set(Mode) and all(c.tasks[m].mode is m for m in Mode)
    c.on_state(0.0, GROUND, True)
    c.arm()
    c.takeoff(3.0)
    assert c.task is c.tasks[Mode.TAKEOFF] and c.tasks[Mode.TAKEOFF].target == (0.0, 0.0, 3.0)
    c.on_state(1.0, at(2.0), False)
    c.set_mode(Mode.LOITER)
    c.set_mode(Mode.TAKEOFF)  # back in the air: the target it had
    assert c.tasks[Mode.TAKEOFF].target == (0.0, 0.0, 3.0) and c.tasks[Mode.TAKEOFF].rel is None
