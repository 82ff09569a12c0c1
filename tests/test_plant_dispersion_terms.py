"""The plant and world terms the robustness campaigns disperse, against hand-computed values.

Reference airframe os4: m 0.65, l 0.23, b 3.13e-5, d 7.5e-7, Ix = Iy 7.5e-3, Iz 1.3e-2.
Hover: w_h^2 = m g / 4 b = 50930.511 rad^2/s^2, b w_h^2 = m g / 4 = 1.594125 N.
Every term is a no-op at its default, bit for bit (the last tests).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sil_contract import airframe
from simulator import worldconfig
from simulator.faults import RotorFault, RotorHealth
from simulator.latency import ActuatorDelay, SensingDelay, steps
from simulator.plant import derivatives, inputs
from simulator.sensors import NoiseSigma, Sensors, bias_vector
from simulator.world import World
from simulator.worldconfig import Start, WorldConfig, WorldError

AF = airframe.load()
WH = (AF.w_hover,) * 4
HOVER_AT_2 = (0.0, 0.0, 0.0, 0.0, 2.0) + (0.0,) * 7


def test_weak_front_rotor_loses_thrust_and_torque_together():
    k = (0.8, 1.0, 1.0, 1.0)  # rotor 1 (front) at 80 %
    u1, u2, u3, u4, om = inputs(WH, AF, k)
    assert u1 == pytest.approx(6.057675, rel=1e-12)  # 0.95 m g
    assert u2 == pytest.approx(0.0, abs=1e-15)
    assert u3 == pytest.approx(0.07332975, rel=1e-9)  # l (T3 - T1) = 0.23 * 0.2 * 1.594125
    assert u4 == pytest.approx(-7.6395767e-3, rel=1e-7)  # d w_h^2 (0.8 - 1)
    assert om == pytest.approx(0.0, abs=1e-12)  # the rotor speeds did not change
    dX = derivatives(HOVER_AT_2, WH, dataclasses.replace(AF))
    assert dX[5] == pytest.approx(0.0, abs=1e-12)  # healthy hover: z'' = 0
    from simulator.plant import dynamics
    dX = dynamics(HOVER_AT_2, (u1, u2, u3, u4, om), AF, True, (0.0, 0.0, 0.0))
    assert dX[5] == pytest.approx(-0.4905, rel=1e-9)  # 5 % of g short
    assert dX[9] == pytest.approx(9.7773, rel=1e-6)  # the nose drops (theta'' > 0)
    assert dX[11] == pytest.approx(-0.587660, rel=1e-5)


def test_lost_rotor():
    u1, _, u3, u4, _ = inputs(WH, AF, (0.0, 1.0, 1.0, 1.0))
    assert u1 == pytest.approx(4.782375, rel=1e-12)
    assert u3 == pytest.approx(0.36664875, rel=1e-9)
    assert u4 == pytest.approx(-0.0381979, rel=1e-5)


def test_rotor_fault_starts_at_the_first_step_at_or_after_its_time():
    h = RotorHealth((1.0, 0.9, 1.0, 1.0), RotorFault(3, 0.003, 0.5), dt=0.001)
    assert h.at(2) == (1.0, 0.9, 1.0, 1.0)
    assert h.at(3) == (1.0, 0.9, 0.5, 1.0)  # 3 * 1 ms >= 3 ms (no rounding slip)
    assert h.at(10_000) == (1.0, 0.9, 0.5, 1.0)
    assert RotorHealth(fault=RotorFault(1, 0.0025, 1.0)).at(2) == (1.0,) * 4
    assert RotorHealth(fault=RotorFault(1, 0.0025, 1.0)).at(3) == (0.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        RotorFault(5, 1.0, 0.5)
    with pytest.raises(ValueError):
        RotorHealth((1.0, 1.0, 1.2, 1.0))


def test_weak_rotor_cannot_lift_off_what_healthy_rotors_lift():
    from simulator.plant import ground_contact
    w = (AF.w_hover * 1.01,) * 4  # 2 % more thrust than weight: lifts
    X = (0.0,) * 5 + (0.1,) + (0.0,) * 6
    assert ground_contact(X, w, AF)[1] is False
    assert ground_contact(X, w, AF, (0.9, 1.0, 1.0, 1.0))[1] is True  # 2.5 % lost: rests


def test_centre_of_mass_offset_adds_thrust_torque():
    fwd = dataclasses.replace(AF, com_x=0.01).validate()
    u1, u2, u3, _, _ = inputs(WH, fwd)
    assert u1 == pytest.approx(6.3765, rel=1e-12)
    assert u3 == pytest.approx(0.063765, rel=1e-9)  # c_x m g
    assert derivatives(HOVER_AT_2, WH, fwd)[9] == pytest.approx(8.502, rel=1e-9)  # heavy nose drops
    left = dataclasses.replace(AF, com_y=0.01).validate()
    _, u2, _, _, _ = inputs(WH, left)
    assert u2 == pytest.approx(-0.063765, rel=1e-9)
    assert derivatives(HOVER_AT_2, WH, left)[7] == pytest.approx(-8.502, rel=1e-9)  # heavy left drops
    with pytest.raises(airframe.AirframeError, match="centre of mass"):
        dataclasses.replace(AF, com_x=0.2).validate()


def test_latency_steps_round_to_whole_physics_steps():
    assert steps(6.0, 1000.0) == 6 and steps(0.4, 1000.0) == 0 and steps(2.6, 1000.0) == 3
    assert steps(20.0, 500.0) == 10
    with pytest.raises(ValueError):
        steps(-1.0, 1000.0)


def test_actuator_delay_fifo():
    d = ActuatorDelay(6, (0.0,) * 4)
    d.push(0, (1.0,) * 4)
    assert [d.at(n)[0] for n in range(8)] == [0.0] * 6 + [1.0] * 2
    d.push(4, (2.0,) * 4)  # due at 10
    assert [d.at(n)[0] for n in range(8, 12)] == [1.0, 1.0, 2.0, 2.0]


def test_actuator_latency_on_the_ground_delays_the_spin_up():
    w = World(AF, config=WorldConfig(actuator_ms=6.0))
    w.advance((300.0,) * 4)
    assert w.w == (0.0,) * 4  # the command is due at step 6, after this period's 4 steps
    w.advance((300.0,) * 4)
    assert w.w == (300.0,) * 4


def test_actuator_latency_in_hover_free_fall_drop():
    cfg = WorldConfig(actuator_ms=6.0, start=Start((0.0, 0.0, 2.0)))
    w = World(AF, config=cfg)
    assert w.w == WH and not w.landed
    w.advance((0.0,) * 4)  # motors off, 6 ms late
    assert w.X[4] == pytest.approx(2.0, abs=1e-12)  # still hovering after 4 steps
    w.advance((0.0,) * 4)
    # 6 steps of hover, then 2 ms without thrust; linear drag k = Cdz / m:
    # (g / k) (t - (1 - e^{-k t}) / k) = 1.9613964471e-5 m at t = 2 ms
    kk, t = AF.Cdz / AF.m, 0.002
    drop = AF.g / kk * (t - (1.0 - math.exp(-kk * t)) / kk)
    assert drop == pytest.approx(1.9613964471e-5, rel=1e-9)
    assert w.X[4] == pytest.approx(2.0 - drop, abs=1e-12)
    assert w.X[4] == pytest.approx(1.99998038603553, abs=1e-13)


def test_sensing_delay_of_two_periods_returns_the_truth_of_two_periods_ago():
    ring = SensingDelay(2, "s0")
    assert ring.oldest() == "s0"
    for s in ("s1", "s2", "s3"):
        ring.record(s)
    assert ring.oldest() == "s1"
    cmd = (AF.w_hover * 1.1,) * 4
    late, now = World(AF, config=WorldConfig(sensing_ms=8.0)), World(AF)
    truths, samples = [], []
    for _ in range(12):
        truths.append((now.X, now.w, now.landed))
        samples.append(late.sense())
        now.advance(cmd)
        late.advance(cmd)
    assert late.X == now.X  # sensing latency does not touch the plant
    assert samples[0] == samples[1] == truths[0]
    assert samples[2:] == truths[:-2]  # exactly, floats and flags


def test_sensor_bias_is_added_exactly_and_does_not_move_the_noise():
    b = bias_vector(pos=(0.1, -0.2, 0.05), att=(0.01, -0.02, 0.0), rate=(0.001, 0.0, 0.0))
    assert b[0] == 0.1 and b[2] == -0.2 and b[4] == 0.05 and b[6] == 0.01 and b[7] == 0.001
    X = (1.0, 0.5, 2.0, 0.0, 3.0, 0.1, 0.2, 0.0, -0.1, 0.3, 0.7, 0.0)
    assert Sensors(NoiseSigma(), bias=b).measure(X) == tuple(x + e for x, e in zip(X, b))
    sig = NoiseSigma(0.02, 0.05, 0.0035, 0.003)
    plain = Sensors(sig, np.random.default_rng(3)).measure(X)
    biased = Sensors(sig, np.random.default_rng(3), b).measure(X)
    assert np.allclose(np.array(biased) - np.array(plain), b, rtol=0, atol=1e-12)


def test_world_starts_airborne_where_told_and_holds_hover_exactly():
    cfg = WorldConfig(start=Start((0.5, -0.3, 2.0), (0.1, -0.05, 0.3)))
    w = World(AF, config=cfg)
    assert w.X == (0.5, 0.0, -0.3, 0.0, 2.0, 0.0, 0.1, 0.0, -0.05, 0.0, 0.3, 0.0)
    assert not w.landed and w.w == WH
    level = World(AF, config=WorldConfig(start=Start((0.0, 0.0, 2.0))))
    level.advance(WH)
    assert level.X == pytest.approx(HOVER_AT_2, abs=1e-12)  # hover trim: nothing moves


def test_world_toml_sections_for_the_new_terms():
    cfg = worldconfig.from_mapping({
        "noise": {"bias_pos_ned": [0.1, 0.2, -0.3], "bias_att_deg": [1.0, 2.0, 3.0],
                  "bias_rate_deg_s": [0.5, 0.0, 0.0]},
        "latency": {"actuator_ms": 6, "sensing_ms": 4.0},
        "rotors": {"efficiency": [1.0, 0.8, 1.0, 1.0], "fault_rotor": 3, "fault_time": 12.5,
                   "fault_loss": 0.6},
        "initial": {"pos_ned": [1.0, 2.0, -2.0], "attitude_deg": [10.0, 5.0, 90.0]}}, "t")
    assert cfg.sensor_bias[0] == 0.1 and cfg.sensor_bias[2] == -0.2 and cfg.sensor_bias[4] == 0.3
    assert cfg.sensor_bias[6] == math.radians(1.0) and cfg.sensor_bias[8] == -math.radians(2.0)
    assert cfg.sensor_bias[10] == -math.radians(3.0) and cfg.sensor_bias[7] == math.radians(0.5)
    assert (cfg.actuator_ms, cfg.sensing_ms) == (6.0, 4.0)
    assert cfg.rotor_efficiency == (1.0, 0.8, 1.0, 1.0) and cfg.fault == RotorFault(3, 12.5, 0.6)
    assert cfg.start.pos == (1.0, -2.0, 2.0) and cfg.start.airborne
    assert cfg.start.att == (math.radians(10.0), -math.radians(5.0), -math.radians(90.0))
    for bad, what in (({"rotors": {"efficiency": [1.0, 1.0]}}, "efficiency"),
                      ({"rotors": {"fault_rotor": 7}}, "fault_rotor"),
                      ({"rotors": {"fault_rotor": 1, "fault_loss": 1.5}}, "fault_loss"),
                      ({"latency": {"actuator_ms": -2}}, "actuator_ms"),
                      ({"latency": {"jitter": 1}}, "unknown key"),
                      ({"initial": {"attitude_deg": [95.0, 0.0, 0.0]}}, "roll and pitch")):
        with pytest.raises(WorldError, match=what):
            worldconfig.from_mapping(bad, "bad")


def test_neutral_terms_fly_todays_plant_bit_for_bit():
    """Every new term at its neutral value, on the path that applies them, is the old loop."""
    base = worldconfig.load("moderate")
    neutral = dataclasses.replace(base, fault=RotorFault(2, 0.5, 0.0),  # a fault that loses 0 %
                                  rotor_efficiency=(1.0, 1.0, 1.0, 1.0))
    plant = dataclasses.replace(AF, com_x=0.0, com_y=0.0)
    a, b = World(AF, config=base, seed=4), World(plant, config=neutral, seed=4)
    assert b.rotors.onset is not None  # a fault is scheduled: the efficiencies switch mid-flight
    cmd = (AF.w_hover * 1.05, AF.w_hover * 1.04, AF.w_hover * 1.06, AF.w_hover * 1.05)
    for _ in range(300):
        assert a.sense() == b.sense()
        a.advance(cmd)
        b.advance(cmd)
    assert a.X == b.X and a.w == b.w
