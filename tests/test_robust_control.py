"""The robust inner loop (issue 17): each augmentation's law against hand-computed values,
then on the plant: integral action against a constant torque, anti-windup at saturation,
the delay budget the scheduled gains fly through, and the paper's laws still there, pure."""

from __future__ import annotations

import dataclasses
import math

import pytest

from autopilot.control import backstepping as bs
from autopilot.control import registry, robust
from autopilot.control.cascade import BacksteppingCascade, PaperCascade
from sil_contract.airframe import load
from sil_contract.state import State
from simulator.world import World
from simulator.worldconfig import WorldConfig

AF = load()


def test_model_accel_is_the_rotational_rows_forward_by_hand():
    """os4: l b = 0.23 * 3.13e-5, rotor 1 alone at 100 rad/s (w^2 = 1e4), pitch rate 1 rad/s,
    roll rate 2 rad/s."""
    X = (0.0,) * 7 + (2.0, 0.0, 1.0, 0.0, 0.0)
    a_phi, a_th, a_psi = robust.model_accel(X, (100.0, 0.0, 0.0, 0.0), AF.vector, True)
    # roll: no torque; friction -Cax 2|2| / Ix = -4e-3/7.5e-3; gyroscopic -Jr Omega_r theta'/Ix
    # = -6e-5 * 100 * 1 / 7.5e-3 = -0.8; coupling -(Iz - Iy) theta' psi' / Ix = 0
    assert a_phi == pytest.approx(-4e-3 / 7.5e-3 - 0.8, rel=1e-12)
    # pitch: u3 = l b (w3^2 - w1^2) = -0.23 * 3.13e-5 * 1e4 = -0.071990 N m -> / 7.5e-3;
    # friction -Cay 1/Iy; gyroscopic +Jr 100 * 2 / Iy = 1.6; coupling -(Ix - Iz) 2 * 0 = 0
    assert a_th == pytest.approx((-0.07199 - 1e-3) / 7.5e-3 + 1.6, rel=1e-12)
    # yaw: u4 = d w1^2 = 7.5e-3 N m over Iz = 1.3e-2; coupling -(Iy - Ix) 2 * 1 / Iz = 0
    assert a_psi == pytest.approx(7.5e-3 / 1.3e-2, rel=1e-12)
    # hover speeds, no rates: nothing
    assert robust.model_accel((0.0,) * 12, (AF.w_hover,) * 4, AF.vector, True) == (0.0, 0.0, 0.0)


def test_model_accel_inverts_the_attitude_law():
    """Rotor speeds from the law's torques (mixer inside its limits) give back the law's v."""
    from autopilot.control.mixer import allocate
    X = (0.0,) * 6 + (0.1, 0.5, -0.05, -0.3, 0.2, 0.4)
    v = (3.0, -2.0, 0.5)
    u2, u3, u4 = bs.attitude_torques(v, X, 0.0, AF.vector)
    w = allocate(AF.m * AF.g, u2, u3, u4, AF.vector).w
    omega_r = w[0] - w[1] + w[2] - w[3]
    u2, u3, u4 = bs.attitude_torques(v, X, omega_r, AF.vector)  # with the gyroscopic term of w
    w = allocate(AF.m * AF.g, u2, u3, u4, AF.vector).w
    a = robust.model_accel(X, w, AF.vector, True)
    # omega_r moved a little between the two allocations: agree to its effect (Jr ~ 1e-5)
    assert a == pytest.approx(v, abs=0.05)


def test_dob_step_by_hand_and_off():
    # r^ = 0, d = 0, a = 1 over the period, measured rate 0.01, dt 4 ms, wn 20:
    # r_pred = 0.004, e = 0.006, d = 400 * 0.004 * 0.006 = 0.0096, r^ = 0.004 + 40 * 0.004 * 0.006
    r, d = robust.dob_step(0.0, 0.0, 1.0, 1.0, 0.01, 0.004, 20.0, 100.0)
    assert (r, d) == pytest.approx((0.00496, 0.0096), rel=1e-12)
    assert robust.dob_step(0.3, 5.0, 1.0, 2.0, 0.7, 0.004, 0.0, 100.0) == (0.7, 0.0)  # off: reset
    assert robust.dob_step(0.0, 0.0, 0.0, 0.0, 100.0, 0.004, 20.0, 7.0)[1] == 7.0  # bounded


def test_dob_learns_a_constant_disturbance_and_does_not_wind_up_at_saturation():
    """A double integrator r' = a + d, d = 3 rad/s^2: the estimate settles on d (error poles at
    -wn twice: within 1 % after ~ 6.6 / wn). Then the actuator saturates: the commanded
    acceleration is 50, the applied one (what the measured rotor speeds give) 10; the
    observer is fed the applied one and its estimate stays on d."""
    dt, wn = 0.004, 20.0
    rate, r_hat, d_hat, a_prev = 0.0, 0.0, 0.0, 0.0
    for k in range(int(0.5 / dt)):
        a = -0.5 * rate  # some applied acceleration
        rate += (a + 3.0) * dt
        r_hat, d_hat = robust.dob_step(r_hat, d_hat, a_prev, a, rate, dt, wn, 60.0)
        a_prev = a
    assert d_hat == pytest.approx(3.0, abs=0.03)
    for k in range(int(0.5 / dt)):
        applied = min(50.0, 10.0)  # the mixer and motors deliver 10 of the 50 asked
        rate += (applied + 3.0) * dt
        r_hat, d_hat = robust.dob_step(r_hat, d_hat, a_prev, applied, rate, dt, wn, 60.0)
        a_prev = applied
    assert d_hat == pytest.approx(3.0, abs=0.03)


def test_predict_by_hand():
    assert robust.predict(1.0, 2.0, 4.0, 0.5) == (2.5, 4.0)  # 1 + 0.5 * 2 + 0.125 * 4, 2 + 0.5 * 4
    assert robust.predict(1.0, 2.0, 4.0, 0.0) == (1.0, 2.0)


def test_phase_budget_of_the_paper_attitude_gains():
    """Roll/pitch C1 = 12, C2 = 20: Kd = 32, Kp = 241, wc^2 = (1024 + sqrt(1024^2 + 4 * 241^2))/2
    = 1077.9, wc = 32.83 rad/s; PM = atan(32 * 32.83 / 241) = 77.1 deg; DM = PM/wc = 41 ms."""
    wc, pm, dm = robust.delay_margin(12.0, 20.0)
    assert wc == pytest.approx(32.831, abs=1e-3)
    assert math.degrees(pm) == pytest.approx(77.08, abs=0.01)
    assert dm == pytest.approx(0.04098, abs=1e-5)
    # C1 = C2 = 1: Kd = Kp = 2, wc^2 = 2 + sqrt(8), PM = atan(wc)
    wc, pm, dm = robust.delay_margin(1.0, 1.0)
    assert wc == pytest.approx(math.sqrt(2.0 + math.sqrt(8.0)), rel=1e-12)
    assert pm == pytest.approx(math.atan(wc), rel=1e-12)


def test_schedule_scales_the_pair_to_the_wanted_delay_margin():
    assert robust.schedule(12.0, 20.0, 0.0) == 1.0
    assert robust.schedule(12.0, 20.0, 0.03) == 1.0  # it has 41 ms already
    k = robust.schedule(12.0, 20.0, 0.08)
    assert 0.4 < k < 0.6
    assert robust.delay_margin(k * 12.0, k * 20.0)[2] == pytest.approx(0.08, abs=1e-6)
    g = bs.gains_vector(dataclasses.replace(bs.Gains(), att_dm=0.08))
    assert g[bs.CPHI1] == pytest.approx(k * 12.0) and g[bs.CTH2] == pytest.approx(k * 20.0)
    assert g[bs.CZ1] == 3.0 and g[bs.CX2] == 3.0  # only roll and pitch move


def test_the_paper_variant_flies_the_pure_laws_whatever_the_parameters():
    pure = PaperCascade(AF)
    pure.configure(gains=bs.Gains())  # the robust defaults as parameters
    assert pure._K == bs.gains_vector(bs.Gains().pure())
    assert pure._K[bs.CPHI1] == 12.0 and pure._K[bs.DOB_WN] == 0.0 and pure._K[bs.PRED_T] == 0.0
    assert registry.controller_class("backstepping-paper") is PaperCascade
    assert registry.DEFAULT == "backstepping"


def _world(config: WorldConfig | None = None, airframe=AF, tilt: float = 0.0) -> World:
    world = World(airframe, config=config or WorldConfig())
    world.X = State.of((0.0,) * 4 + (2.0,) + (0.0,) + (tilt, 0.0) + (0.0,) * 4)
    world.w = (AF.w_hover,) * 4
    world.landed = False
    return world


def _hold(world: World, ctl, seconds: float) -> list:
    """Hold level at 2 m over the delayed samples; the roll angle per step."""
    ctl.reset(State.of(world.sense()[0]))
    phis = []
    for _ in range(int(seconds * world.control_rate)):
        Xs, ws, _ = world.sense()
        out = ctl.update_attitude(State.of(Xs), ws, (0.0, 0.0, 0.0), 1.0 / world.control_rate,
                                  z_ref=(2.0, 0.0, 0.0))
        world.advance(out.w)
        phis.append(world.X.phi)
        if not abs(world.X.phi) < 3.0:
            break
    return phis


def test_integral_action_removes_the_attitude_offset_of_a_centre_of_mass_offset():
    """com_y = 2 cm: roll torque -com_y m g, i.e. d = -0.02 * 0.65 * 9.81 / 7.5e-3 = -17.0
    rad/s^2. The paper's loop settles where -Kp phi + d = 0: phi = d / 241 = -0.0706 rad;
    with the observer it settles level."""
    plant = dataclasses.replace(AF, com_y=0.02)
    d = -0.02 * AF.m * AF.g / AF.Ix
    pure = _hold(_world(airframe=plant), PaperCascade(AF), 4.0)
    assert pure[-1] == pytest.approx(d / 241.0, rel=0.05)
    robust_ = _hold(_world(airframe=plant), BacksteppingCascade(AF), 4.0)
    assert abs(robust_[-1]) < 1e-4


@pytest.mark.parametrize("config", [
    WorldConfig(actuator_ms=25.0, sensing_ms=25.0),  # 50 ms: beyond the paper gains' 41 ms
    WorldConfig(tau_m=0.12),  # the sweep target's motor lag
], ids=["latency-50ms", "tau_m-0.12s"])
def test_the_delay_budget_the_pure_gains_lack_the_robust_default_flies(config):
    """From a 10 deg roll: the paper's gains (41 ms of delay margin) are still oscillating by
    more than 1.7 deg after 3 s (a limit cycle); the default's, scheduled to BS_ATT_DM, hold
    level within 0.3 deg."""
    pure = _hold(_world(config, tilt=0.17), PaperCascade(AF), 3.0)
    assert max(abs(p) for p in pure[-100:]) > 0.03 or len(pure) < 3 * 250  # or diverged
    rob = _hold(_world(config, tilt=0.17), BacksteppingCascade(AF), 3.0)
    assert len(rob) == 3 * 250 and max(abs(p) for p in rob[-100:]) < 0.005


def test_the_predictor_over_the_motor_lag_damps_a_slow_motor():
    """tau_m = 0.2 s (past every sweep): the default (no predictor) is stable but lightly
    damped, still swinging by > 0.3 deg after 3 s; with BS_TAU_M = 0.03 s in the predictor's
    span the swing is gone (< 0.06 deg) by then."""
    config = WorldConfig(tau_m=0.2)
    plain = _hold(_world(config, tilt=0.17), BacksteppingCascade(AF), 3.0)
    assert len(plain) == 750 and 0.005 < max(abs(p) for p in plain[-250:]) < 0.05
    ctl = BacksteppingCascade(AF, gains=dataclasses.replace(bs.Gains(), tau_m=0.03))
    assert ctl._K[bs.PRED_T] == 0.03
    pred = _hold(_world(config, tilt=0.17), ctl, 3.0)
    assert max(abs(p) for p in pred[-250:]) < 0.001
