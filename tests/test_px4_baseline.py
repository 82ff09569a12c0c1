"""The PX4-style baseline (autopilot/control/px4.py, px4_laws.py): each law against
hand-computed values, the scaling to this airframe, the parameters, and flights on the plant."""

from __future__ import annotations

import dataclasses
import math

import pytest

from autopilot.control import px4_laws as law
from autopilot.control.px4 import Px4Baseline, Px4Gains
from autopilot.guidance.commander import Commander
from autopilot.params import table
from sil_contract.airframe import load
from sil_contract.state import State
from simulator.plant import inputs
from simulator.world import World

AF = load()
G = AF.g
HOVER = AF.m * AF.g / AF.thrust_max  # 0.468 on os4


# --- position control -------------------------------------------------------------------------

def test_thrust_vector_is_the_hover_thrust_at_zero_acceleration_and_scales_with_climb():
    assert law.thrust_vector((0.0, 0.0, 0.0), G, 0.5, math.radians(35), 0.12) == pytest.approx((0, 0, 0.5))
    # 1 m/s^2 up: hover (1 + 1/g), straight up
    assert law.thrust_vector((0.0, 0.0, 1.0), G, 0.5, math.radians(35), 0.12)[2] == pytest.approx(0.5 * (1 + 1 / G))
    # falling at 2 g asked: the collective floor MPC_THR_MIN
    assert law.thrust_vector((0.0, 0.0, -2 * G), G, 0.5, math.radians(35), 0.12) == pytest.approx((0, 0, 0.12))


def test_thrust_vector_tilts_toward_the_acceleration_and_is_tilt_limited():
    a = G * math.tan(math.radians(20))  # 20 deg of tilt asked, under the 35 deg limit
    t = law.thrust_vector((0.0, a, 0.0), G, 0.5, math.radians(35), 0.12)
    c = 0.5 / math.cos(math.radians(20))  # vertical thrust stays the hover thrust
    assert t == pytest.approx((0.0, c * math.sin(math.radians(20)), c * math.cos(math.radians(20))))
    t = law.thrust_vector((G, 0.0, 0.0), G, 0.5, math.radians(35), 0.12)  # 45 deg asked
    c = 0.5 / math.cos(math.radians(35))
    assert t == pytest.approx((c * math.sin(math.radians(35)), 0.0, c * math.cos(math.radians(35))))


def test_thrust_limits_keep_vertical_first_with_the_horizontal_margin():
    # 0.95 up fits under sqrt(1 - 0.3^2) = 0.954: kept; horizontal cut to sqrt(1 - 0.95^2) = 0.312
    t = law.thrust_limits((0.5, 0.0, 0.95), 1.0, 0.3)
    assert t == pytest.approx((math.sqrt(1 - 0.95**2), 0.0, 0.95))
    # 1.2 up: cut to 0.954, the 0.3 margin left to horizontal
    t = law.thrust_limits((0.3, 0.4, 1.2), 1.0, 0.3)
    assert t[2] == pytest.approx(math.sqrt(1 - 0.09)) and math.hypot(t[0], t[1]) == pytest.approx(0.3)
    assert t[0] / t[1] == pytest.approx(0.75)  # direction kept
    assert law.thrust_limits((0.1, 0.2, 0.5), 1.0, 0.3) == (0.1, 0.2, 0.5)  # inside: untouched


def test_attitude_from_thrust_is_the_zyx_attitude_with_the_setpoint_yaw():
    s = math.sin(0.3)
    assert law.attitude_from_thrust((s, 0.0, math.cos(0.3)), 0.0) == pytest.approx(law.q_from_euler(0, 0.3, 0))
    for phi, theta, psi in [(0.2, -0.1, 0.7), (-0.4, 0.3, -2.5), (0.0, 0.0, 3.0)]:
        q = law.q_from_euler(phi, theta, psi)
        z = law.q_z_axis(q)
        got = law.attitude_from_thrust(tuple(0.7 * v for v in z), psi)
        assert law.q_to_euler(got) == pytest.approx((phi, theta, psi), abs=1e-12)


# --- attitude control -------------------------------------------------------------------------

RMAX = (math.radians(220), math.radians(220), math.radians(200))


def test_attitude_p_on_the_quaternion_error():
    q = law.q_from_euler(0.0, 0.0, 0.0)
    rates = law.attitude_rates(q, law.q_from_euler(0.1, 0.0, 0.0), (6.5, 6.5, 2.8), 0.4, (0, 0, 0), RMAX)
    assert rates == pytest.approx((2 * math.sin(0.05) * 6.5, 0.0, 0.0), abs=1e-12)  # 0.6497 rad/s
    # a pure yaw error: blended in at the weight, gain divided by it -> still ~ MC_YAW_P x error
    rates = law.attitude_rates(q, law.q_from_euler(0.0, 0.0, 0.2), (6.5, 6.5, 2.8), 0.4, (0, 0, 0), RMAX)
    assert rates == pytest.approx((0.0, 0.0, 2 * math.sin(0.4 * 0.2 / 2) * 2.8 / 0.4), abs=1e-12)  # 0.5598


def test_attitude_corrects_the_tilt_in_full_whatever_the_yaw_error():
    """Roll/pitch first: with a large yaw error on top, the body z is still turned onto the
    desired one at the full roll/pitch gain (the reduced attitude), the yaw comes on top."""
    q = law.q_from_euler(0.0, 0.0, 0.0)
    alone = law.attitude_rates(q, law.q_from_euler(0.3, 0.0, 0.0), (6.5, 6.5, 2.8), 0.4, (0, 0, 0), RMAX)
    assert alone == pytest.approx((2 * math.sin(0.15) * 6.5, 0.0, 0.0), abs=1e-12)
    for weight in (0.4, 1.0):
        both = law.attitude_rates(q, law.q_from_euler(0.3, 0.0, 1.0), (6.5, 6.5, 2.8), weight, (0, 0, 0), RMAX)
        assert math.hypot(both[0], both[1]) == pytest.approx(alone[0], rel=1e-9)
        assert both[2] > 2.8 * 0.8  # and the heading is being fixed


def test_attitude_rates_are_limited_and_take_the_feedforward():
    q = law.q_from_euler(0.0, 0.0, 0.0)
    rates = law.attitude_rates(q, law.q_from_euler(1.5, 0.0, 0.0), (6.5, 6.5, 2.8), 0.4, (0, 0, 0), RMAX)
    assert rates[0] == pytest.approx(math.radians(220))  # 2 sin(0.75) 6.5 = 8.9 rad/s asked
    rates = law.attitude_rates(q, q, (6.5, 6.5, 2.8), 0.4, (0.1, -0.2, 0.5), RMAX)
    assert rates == pytest.approx((0.1, -0.2, 0.5))


# --- rate control -----------------------------------------------------------------------------

def test_rate_pid_with_d_on_the_measurement_and_feedforward():
    # e = 2 - 1 = 1 rad/s: 0.15 + I 0.05 - D 0.003 x 10 rad/s^2 + FF 0.1 x 2
    assert law.rate_torque(1.0, 2.0, 10.0, 0.05, 0.15, 0.003, 0.1, 1.0) == pytest.approx(0.37)
    assert law.rate_torque(1.0, 2.0, 10.0, 0.05, 0.15, 0.003, 0.1, 2.0) == pytest.approx(0.74)  # K
    # a setpoint step leaves the D term alone (it sees the measured acceleration only)
    assert law.rate_torque(0.0, 5.0, 0.0, 0.0, 0.15, 0.003, 0.0, 1.0) == pytest.approx(0.75)


def test_rate_integrator_fades_with_large_errors_freezes_at_saturation_and_is_clamped():
    assert law.rate_integral(0.0, 1.0, 0.2, 1.0, 0.3, False, False, 0.004) == pytest.approx(
        0.2 * 1.0 * 0.004 * (1 - (1.0 / math.radians(400)) ** 2))
    e = math.radians(200)  # half of 400 deg/s: fade 1 - 0.25
    assert law.rate_integral(0.1, e, 0.2, 1.0, 0.3, False, False, 0.01) == pytest.approx(0.1 + 0.75 * 0.2 * e * 0.01)
    assert law.rate_integral(0.1, math.radians(500), 0.2, 1.0, 0.3, False, False, 0.01) == 0.1  # faded out
    assert law.rate_integral(0.1, 1.0, 0.2, 1.0, 0.3, True, False, 0.01) == 0.1  # could not go more positive
    assert law.rate_integral(0.1, -1.0, 0.2, 1.0, 0.3, True, False, 0.01) < 0.1  # may unwind
    assert law.rate_integral(0.1, -1.0, 0.2, 1.0, 0.3, False, True, 0.01) == 0.1
    assert law.rate_integral(0.29, 2.0, 5.0, 1.0, 0.3, False, False, 0.01) == 0.3  # MC_RR_INT_LIM


def test_butterworth_low_pass_unit_dc_gain_and_minus_3_db_at_the_cutoff():
    dt, fc = 0.004, 30.0
    f = law.LowPass2(fc)
    f.reset(0.0)
    for _ in range(200):
        y = f.apply(1.0, dt)
    assert y == pytest.approx(1.0, abs=1e-9)
    f.reset(0.0)
    peak = 0.0
    for k in range(2000):
        y = f.apply(math.sin(2 * math.pi * fc * k * dt), dt)
        if k > 1000:
            peak = max(peak, abs(y))
    assert peak == pytest.approx(1 / math.sqrt(2), abs=0.01)  # prewarped: exact at fc
    f.reset(2.5)  # started steady: a constant input comes out unchanged from the first step
    assert [f.apply(2.5, dt) for _ in range(3)] == pytest.approx([2.5] * 3, abs=1e-12)
    off = law.LowPass2(0.0)
    assert off.apply(3.0, dt) == 3.0 and law.LowPass2(200.0).apply(3.0, dt) == 3.0  # off, above Nyquist


# --- allocation and thrust curve --------------------------------------------------------------

LO = (AF.w_min / AF.w_max) ** 2  # idle thrust fraction, 0.033


def test_allocation_inside_the_limits_delivers_every_axis():
    t, got = law.allocate_airmode(0.5, 0.1, -0.05, 0.02, LO, 1.0, True)
    assert t == pytest.approx((0.5 + 0.05 + 0.02, 0.5 - 0.1 - 0.02, 0.5 - 0.05 + 0.02, 0.5 + 0.1 - 0.02))
    assert got == pytest.approx((0.1, -0.05, 0.02))


def test_airmode_shifts_the_collective_to_keep_roll_both_ways():
    t, got = law.allocate_airmode(0.95, 0.2, 0.0, 0.0, LO, 1.0, True)  # rotor 4 at 1.15: collective down
    assert t == pytest.approx((0.8, 0.6, 0.8, 1.0)) and got[0] == pytest.approx(0.2)
    t, got = law.allocate_airmode(0.1, 0.2, 0.0, 0.0, LO, 1.0, True)  # rotor 2 at -0.1: collective up
    assert t == pytest.approx((LO + 0.2, LO, LO + 0.2, LO + 0.4)) and got[0] == pytest.approx(0.2)


def test_without_airmode_the_collective_is_only_cut_and_roll_gives_way():
    t, got = law.allocate_airmode(0.95, 0.2, 0.0, 0.0, LO, 1.0, False)  # cutting is allowed
    assert t == pytest.approx((0.8, 0.6, 0.8, 1.0))
    t, got = law.allocate_airmode(0.1, 0.2, 0.0, 0.0, LO, 1.0, False)  # raising is not: roll reduced
    assert t == pytest.approx((0.1, LO, 0.1, 0.2 - LO)) and got[0] == pytest.approx((0.2 - 2 * LO) / 2)


def test_yaw_gets_what_roll_and_pitch_leave():
    t, got = law.allocate_airmode(0.5, 0.4, 0.0, 0.3, LO, 1.0, True)
    # roll puts rotors 2/4 at 0.1/0.9; yaw -1 on rotor 2 may only take it down to the idle
    k = 0.1 - LO
    assert got[0] == pytest.approx(0.4) and got[2] == pytest.approx(k)
    assert t == pytest.approx((0.5 + k, LO, 0.5 + k, 0.9 - k))


def test_thrust_curve_and_its_inverse():
    assert law.thrust_to_output(0.25, 1.0) == pytest.approx(0.5)  # quadratic: u = sqrt(t)
    assert law.thrust_to_output(0.25, 0.0) == pytest.approx(0.25)  # linear
    assert law.thrust_to_output(0.375, 0.5) == pytest.approx(0.5)  # 0.5 u^2 + 0.5 u = 0.375
    for fac in (0.0, 0.3, 0.7, 1.0):
        for u in (0.0, 0.2, 0.6, 1.0):
            assert law.thrust_to_output(law.output_to_thrust(u, fac), fac) == pytest.approx(u, abs=1e-12)


def test_hover_thrust_estimate_converges_to_the_thrust_that_holds_altitude():
    """Level, not accelerating, at 0.55 of full thrust: the estimate goes from 0.45 to 0.55;
    a measured 1 m/s^2 climb at that thrust says the hover thrust is g/(g + 1) of it."""
    h, var = 0.45, 0.1 ** 2
    for _ in range(2000):
        h, var = law.hover_thrust_update(h, var, 0.55, 0.0, G, 0.004, 0.0036, 1.0, 3.0)
    assert h == pytest.approx(0.55, abs=1e-3) and var < 1e-4
    h, var = 0.5, 0.1 ** 2
    for _ in range(2000):
        h, var = law.hover_thrust_update(h, var, 0.55, 1.0, G, 0.004, 0.0036, 1.0, 3.0)
    assert h == pytest.approx(0.55 * G / (G + 1.0), abs=1e-3)
    # one step by hand: H = -g T / h^2, K = P H / (H^2 P + R), h += K (a - g (T/h - 1))
    P = 0.01 + 0.0036 ** 2 * 0.004
    H = -G * 0.55 / 0.25
    K = P * H / (H * H * P + 1.0)
    got = law.hover_thrust_update(0.5, 0.01, 0.55, 0.3, G, 0.004, 0.0036, 1.0, 3.0)
    assert got == pytest.approx((0.5 + K * (0.3 - G * (0.55 / 0.5 - 1.0)), (1 - K * H) * P))
    # an innovation beyond the gate is refused
    assert law.hover_thrust_update(0.5, 1e-6, 0.55, 30.0, G, 0.004, 0.0036, 1.0, 3.0)[0] == 0.5


# --- the controller on this airframe ----------------------------------------------------------

def hover_state(z: float = 2.0) -> State:
    return State.of((0.0,) * 4 + (z,) + (0.0,) * 7)


def test_scaling_one_normalised_unit_is_this_airframes_authority():
    """The reported (u1..u4) are the normalised demand times 4T, 2lT, 2lT, 4 d w_max^2, and the
    rotor speeds give exactly them on the plant (THR_MDL_FAC = 1: thrust ~ w^2)."""
    ctl = Px4Baseline(AF)
    X = hover_state()
    ctl.reset(X)
    out = ctl.update(X, (AF.w_hover,) * 4, (0.0, 0.0, 2.0), 0.0, 0.004)
    assert out.w == pytest.approx((AF.w_hover,) * 4, rel=1e-9)  # hover: collective = m g / full thrust
    assert out.u == pytest.approx((AF.m * AF.g, 0.0, 0.0, 0.0), abs=1e-12)
    ctl.reset(X)
    out = ctl.update_attitude(X, (AF.w_hover,) * 4, (0.05, -0.03, 0.02), 0.004, thrust=HOVER)
    assert not out.saturated
    assert inputs(out.w, AF)[:4] == pytest.approx(out.u, rel=1e-9, abs=1e-12)
    rotor = AF.b * AF.w_max ** 2
    # roll: P 0.15 x the rate setpoint 2 sin(0.025) 6.5 (no rate yet, no integral, no D)
    assert out.u[1] == pytest.approx(0.15 * 2 * math.sin(0.025) * 6.5 * 2 * AF.l * rotor, rel=1e-3)


def test_parameters_reach_the_baseline_and_the_others_keep_theirs():
    values = dict(table.defaults(AF), MC_ROLLRATE_P=0.2, MC_AIRMODE=0, MPC_THR_MAX=0.9,
                  MC_ROLLRATE_MAX=100.0, BS_CZ1=1.0)
    tuning = table.build(values, AF)
    ctl = Px4Baseline(AF)
    ctl.reset(hover_state())
    table.apply(tuning, Commander(), ctl)
    g = ctl.gains
    assert g.rr_p == 0.2 and g.airmode == 0 and g.thr_max == 0.9
    assert g.roll_rate_max == pytest.approx(math.radians(100))
    assert table.build(table.defaults(AF), AF).px4 == Px4Gains()  # the defaults are the dataclass's
    from autopilot.control.cascade import BacksteppingCascade
    bs = BacksteppingCascade(AF)
    table.apply(tuning, Commander(), bs)
    assert bs.gains.Cz1 == 1.0


def flying(af=AF):
    world, ctl = World(af), Px4Baseline(AF)
    world.X = hover_state()
    world.w = (AF.w_hover,) * 4
    world.landed = False
    ctl.reset(world.X)
    return world, ctl


def test_hover_thrust_estimator_learns_a_heavier_vehicle():
    """20 % more mass than the nominal model: the estimate converges to the true hover thrust
    and the position is held (with MPC_USE_HTE off, the vertical integrator carries it alone)."""
    world, ctl = flying(dataclasses.replace(AF, m=AF.m * 1.2))
    for _ in range(int(10.0 / 0.004)):
        world.advance(ctl.update(world.X, world.w, (0.0, 0.0, 2.0), 0.0, 0.004).w)
    assert ctl.hover == pytest.approx(1.2 * HOVER, rel=0.01)
    assert abs(ctl.i_vel[2]) < 0.05 and abs(world.X.z - 2.0) < 0.01


def test_rate_integrator_takes_a_centre_of_mass_offset():
    """1.5 cm of CoM offset is a constant roll torque the model does not know (0.1 N m, 6 % of
    the authority): the rate integrator absorbs it and the vehicle holds its position."""
    world, ctl = flying(dataclasses.replace(AF, com_y=0.015))
    for _ in range(int(15.0 / 0.004)):
        world.advance(ctl.update(world.X, world.w, (0.0, 0.0, 2.0), 0.0, 0.004).w)
    X = world.X
    assert math.dist((X.x, X.y, X.z), (0.0, 0.0, 2.0)) < 0.02
    assert abs(ctl.i_rate[0]) > 0.5 * 0.015 * AF.m * AF.g / (2 * AF.l * AF.b * AF.w_max ** 2)


def test_flies_a_step_with_little_overshoot_and_turns_to_a_heading():
    world, ctl = flying()
    peak = 0.0
    for _ in range(int(10.0 / 0.004)):
        world.advance(ctl.update(world.X, world.w, (2.0, -1.0, 3.0), 1.0, 0.004).w)
        peak = max(peak, world.X.x)
    X = world.X
    assert math.dist((X.x, X.y, X.z), (2.0, -1.0, 3.0)) < 0.02
    assert X.psi == pytest.approx(1.0, abs=0.01)
    assert peak < 2.0 * 1.05


# --- end to end: the real processes flying --controller px4 ------------------------------------

from tests import ROOT  # noqa: E402


@pytest.mark.sil(controller="px4", mission=ROOT / "gcs_scripts" / "examples" / "square.plan")
def test_px4_baseline_flies_a_waypoint_mission_through_the_processes(sil_stack, sil_vehicle, sil_truth):
    """``sil-autopilot --controller px4``: its parameters are the vehicle's, and the preloaded
    QGC plan (takeoff, a 5 m square at 3 m, return, land) is flown, judged from truth."""
    assert sil_stack.config.controller == "px4"
    assert sil_vehicle.param("MC_ROLLRATE_P") == pytest.approx(0.15)
    assert sil_vehicle.param("MC_AIRMODE") == 1
    sil_vehicle.fly_mission(sim_timeout=120.0)
    for corner in ((5.0, 0.0, -3.0), (5.0, 5.0, -3.0), (0.0, 5.0, -3.0)):
        sil_truth.assert_reached(corner, 0.5)
    sil_truth.assert_inside((-0.5, -0.5, -3.5), (5.5, 5.5, 0.01))
    sil_truth.assert_landed()
    sil_truth.assert_near((0.0, 0.0, 0.0), 0.5)
    sil_truth.assert_not_crashed()
