"""Rotor loss: the detector, the relaxed-hover law, the failsafe and a landing in-process."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.control import registry
from autopilot.control.relaxed_hover import RelaxedHover, equilibrium, neighbours
from autopilot.control.rotor_loss import RotorLossDetector
from autopilot.guidance.failsafe_params import Action
from autopilot.guidance.rotor_failure import RotorFailure, RotorFailureSettings
from sil_contract import airframe as airframe_mod
from sil_contract.state import State
from simulator import plant
from simulator.faults import RotorFault
from simulator.world import World
from simulator.worldconfig import Start, load
from sil_tools.lab import rotorloss

AF = airframe_mod.load()


def test_relaxed_hover_equilibrium_of_the_os4_by_hand():
    # hand-computed: 2T = m g -> T = 0.65 * 9.81 / 2; yaw: (d/b) 2T = Caz r^2;
    # w = sqrt(T / b); K = (Jr Omega_r + (Iz - I) r) / I with Omega_r = -2 w
    e = equilibrium(AF, 1)
    assert e.side_thrust == pytest.approx(3.18825, rel=1e-9)
    assert e.opposite_thrust == 0.0
    assert e.r == pytest.approx(-10.0926, abs=1e-4)
    assert e.w_side == pytest.approx(319.156, abs=1e-3)
    assert e.omega_r == pytest.approx(-638.313, abs=1e-3)
    assert e.K == pytest.approx(-12.5077, abs=1e-4)
    assert equilibrium(AF, 2).r == pytest.approx(+10.0926, abs=1e-4)  # rotors 1, 3 left: spins the other way
    # descending at 0.7 m/s: drag carries Cdz * 0.7 of the weight
    assert 2 * equilibrium(AF, 1, -0.7).side_thrust == pytest.approx(0.65 * 9.81 - 0.30 * 0.7)


@pytest.mark.parametrize("lost", [1, 2, 3, 4])
def test_the_equilibrium_is_one_of_the_plant(lost):
    e = equilibrium(AF, lost)
    plus, minus, opp = neighbours(lost)
    w = [0.0] * 4
    w[plus - 1] = w[minus - 1] = e.w_side
    X = (0, 0, 0, 0, 2.0, 0, 0, 0, 0, 0, 0.3, e.r)
    d = plant.derivatives(X, w, AF)
    for i in (1, 3, 5, 7, 9, 11):  # no acceleration, linear or angular
        assert abs(d[i]) < 1e-9
    # and the law, at it, asks for exactly these rotor speeds
    out = RelaxedHover(AF, lost).update(X, tuple(w), 0.0)
    assert out.w == pytest.approx(tuple(w), abs=1e-6)
    assert out.torque_opp == 0.0 and abs(out.torque_side) < 1e-12


def test_neighbours_are_the_side_pair_and_the_opposite_rotor():
    assert [neighbours(k) for k in (1, 2, 3, 4)] == [(4, 2, 3), (1, 3, 4), (2, 4, 1), (3, 1, 2)]


@pytest.mark.parametrize("lost", [1, 2, 3, 4])
def test_law_settles_the_tilt_where_the_invariant_says(lost):
    # from the equilibrium tipped by 0.15 rad in pitch and roll, with rates: the controllable
    # chain goes to rest and the rotated roll settles at -c/K (docs/model.md), flown in the plant
    e = equilibrium(AF, lost)
    law = RelaxedHover(AF, lost)
    X = (0, 0, 0, 0, 20.0, 0, 0.15, 0.3, -0.15, -0.2, 0.0, e.r)
    plus, minus, _ = neighbours(lost)
    w = [0.0] * 4
    w[plus - 1] = w[minus - 1] = e.w_side
    w = tuple(w)
    c0 = law.update(X, w, 0.0).c
    for _ in range(1500):  # 6 s
        w = law.update(X, w, 0.0).w
        for _ in range(4):
            X = plant.rk4_step(X, w, 0.001, AF)
    out = law.update(X, w, 0.0)
    assert abs(X[7]) < 0.02 and abs(X[9]) < 0.02  # roll and pitch rates at rest
    tilt = math.acos(math.cos(X[6]) * math.cos(X[8]))
    if c0 >= 0.0:  # the opposite rotor cannot push this way: c kept (up to friction)
        assert tilt == pytest.approx(abs(out.c / out.K), abs=0.02)
    else:  # the opposite rotor drove c to 0: level
        assert tilt < 0.03
    assert abs(X[5]) < 0.05  # vertical speed held at 0


def _hover_world(fault=None, **kw):
    config = replace(load("moderate"), start=Start((0.0, 0.0, 2.0), (0.0, 0.0, 0.0)), fault=fault, **kw)
    return World(AF, config=config, seed=3)


def _detect(world, t_end):
    ctl = registry.make("backstepping", AF)
    det = RotorLossDetector(AF)
    ctl.reset(State.of(world.sense()[0]))
    while world.t < t_end:
        X, w, landed = world.sense()
        v = det.update(X, w, 0.004, not landed)
        if v.lost:
            return v.lost, world.t
        world.advance(ctl.update(State.of(X), w, (0.0, 0.0, 2.0), 0.0, 0.004).w)
    return 0, world.t


@pytest.mark.parametrize("rotor, lag, latency", [(1, 0.03, 0.0), (2, 0.03, 0.0), (3, 0.03, 0.0),
                                                 (4, 0.03, 0.0), (2, 0.05, 20.0)])
def test_detector_names_a_lost_rotor_within_0_3_s(rotor, lag, latency):
    # the last: the Monte Carlo's slowest motors and longest sensing and actuation latencies
    world = _hover_world(RotorFault(rotor, 1.0, 1.0), tau_m=lag, sensing_ms=latency, actuator_ms=latency)
    lost, t = _detect(world, 1.5)
    assert lost == rotor
    assert 1.0 <= t <= 1.0 + 0.3


def test_detector_quiet_with_a_partial_fault_weak_rotor_and_offset_centre_of_mass():
    # the campaign's Monte Carlo bounds at once: rotor_fault 0.3 on a rotor already 20 % weak,
    # a 20 mm centre-of-mass offset, motor lag and noise, the moderate world's wind
    plant_af = replace(AF, com_x=0.02)
    config = replace(load("moderate"), start=Start((0.0, 0.0, 2.0), (0.0, 0.0, 0.0)),
                     fault=RotorFault(3, 1.0, 0.3), rotor_efficiency=(1.0, 1.0, 0.8, 1.0), tau_m=0.05)
    world = World(plant_af, config=config, seed=5)
    assert _detect(world, 4.0)[0] == 0


def test_failsafe_names_the_rotor_and_lands_and_can_be_switched_off():
    rf = RotorFailure(AF)
    world = _hover_world(RotorFault(2, 0.5, 1.0))
    ctl = registry.make("backstepping", AF)
    ctl.reset(State.of(world.sense()[0]))
    trigger = None
    while world.t < 1.0 and trigger is None:
        X, w, landed = world.sense()
        trigger = rf.observe(X, w, 0.004, True)
        world.advance(rf.fly(X, w) if rf.lost else ctl.update(State.of(X), w, (0, 0, 2.0), 0.0, 0.004).w)
    assert trigger is not None and trigger.action is Action.LAND
    assert trigger.reason == "Motor 2 failure: landing" and rf.lost == 2
    assert rf.fly(world.sense()[0], world.sense()[1])[1] == 0.0  # the lost rotor is stopped
    rf.configure(RotorFailureSettings(enabled=0))  # detection off: a law flying stays (three rotors)
    assert rf.lost == 2 and rf.detector.update(X, w, 0.004, True).lost == 0
    rf.reset()  # the motors stopped
    assert rf.lost == 0 and rf.observe(X, w, 0.004, True) is None


def test_in_process_rotor_loss_lands_upright():
    d = rotorloss.Draw("hover-hold", 4, 4.5, (3.0, -2.0, 0.0), 5.0, 0.03)
    r = rotorloss.fly(d, seed=2)
    assert r.detected == 4 and r.delay <= 0.3
    assert r.tilt <= rotorloss.TILT_MAX and r.vz <= rotorloss.VZ_MAX, r
    assert r.text == "Motor 4 failure: landing, Mode AUTO.LAND"  # decided by the failsafe table


@pytest.mark.parametrize("inertia", [0.7, 1.3])
def test_detector_quiet_when_the_plant_inertia_is_off_and_the_start_is_tilted(inertia):
    # the Monte Carlo's inertia range with its largest initial tilt: the controller's
    # saturated recovery must not read as a lost rotor
    plant_af = replace(AF, Ix=AF.Ix * inertia, Iy=AF.Iy * inertia, Iz=AF.Iz * inertia)
    config = replace(load("moderate"), start=Start((0.0, 0.0, 2.0), (0.26, -0.26, 0.8)), tau_m=0.02,
                     sensing_ms=10.0, actuator_ms=5.0)
    assert _detect(World(plant_af, config=config, seed=9), 3.0)[0] == 0


def test_a_ground_contact_is_not_a_lost_rotor():
    # falling onto the ground (motors at idle): the contact stops the rates at once
    det = RotorLossDetector(AF)
    X = [0.0] * 12
    X[4], X[7], X[9] = 0.5, 2.0, -1.5
    w = (AF.w_min,) * 4
    for _ in range(5):
        assert det.update(tuple(X), w, 0.004).lost == 0
    X[7] = X[9] = 0.0  # the ground levelled it
    for _ in range(5):
        assert det.update(tuple(X), w, 0.004).lost == 0


def test_the_parameters_reach_the_failsafe_through_the_param_service():
    from autopilot.process import build_vehicle
    from autopilot.guidance.commander import Commander
    from autopilot.params import table

    rf = RotorFailure(AF)
    cmd = Commander()
    vehicle = build_vehicle(1, [], cmd, AF, listeners=(rf.tuned,))
    values = dict(table.defaults(AF), SIL_RL_EN=0, SIL_RL_DESC_SPD=1.2)
    vehicle.params.configure(values)
    assert rf.settings == RotorFailureSettings(enabled=0, descent=1.2)
    with pytest.raises(table.ParamError):  # all or nothing: a refused set changes nothing
        vehicle.params.configure(dict(values, SIL_RL_EN=1, MDL_W_MAX=100.0))
    assert rf.settings.enabled == 0
