"""The plant against hand-computed values of eqs. 7 and 13 (docs/model.md "Plant")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sil_contract.airframe import load
from sil_contract.frames import rotation_zyx
from simulator.plant import Friction, derivatives, ground_contact, inputs, rk4_step
from simulator.world import World

AF = load()
# a non-trivial state: moving, tilted, rotating (paper eq. 15 order)
X = (1.0, 0.8, -2.0, -0.5, 3.0, 0.3, 0.2, 0.5, -0.15, -0.4, 0.7, 0.9)
W = (230.0, 210.0, 250.0, 200.0)


def test_inputs_match_eq_17_and_12():
    u1, u2, u3, u4, om = inputs(W, AF)
    b, l, d = AF.b, AF.l, AF.d
    assert u1 == pytest.approx(b * (230**2 + 210**2 + 250**2 + 200**2))
    assert u2 == pytest.approx(l * b * (200**2 - 210**2))  # motor 4 (left) - motor 2 (right)
    assert u3 == pytest.approx(l * b * (250**2 - 230**2))  # motor 3 (back) - motor 1 (front)
    assert u4 == pytest.approx(d * (230**2 - 210**2 + 250**2 - 200**2))
    assert om == pytest.approx(230 - 210 + 250 - 200)


def test_translational_rows_are_thrust_along_body_z_minus_drag_minus_gravity():
    """Eq. 7 equals R(phi, theta, psi) [0 0 u1] / m - Cd v / m - g e_z: checked via numpy."""
    dX = derivatives(X, W, AF)
    u1 = inputs(W, AF)[0]
    R = np.array(rotation_zyx(X[6], X[8], X[10]))
    acc = R @ np.array([0.0, 0.0, u1]) / AF.m
    acc -= np.array([AF.Cdx * X[1], AF.Cdy * X[3], AF.Cdz * X[5]]) / AF.m
    acc[2] -= AF.g
    assert dX[1] == pytest.approx(acc[0], rel=1e-12)
    assert dX[3] == pytest.approx(acc[1], rel=1e-12)
    assert dX[5] == pytest.approx(acc[2], rel=1e-12)
    assert (dX[0], dX[2], dX[4]) == (X[1], X[3], X[5])


def test_rotational_rows_match_eq_13_with_corrections():
    dX = derivatives(X, W, AF)
    u1, u2, u3, u4, om = inputs(W, AF)
    Ix, Iy, Iz, Jr = AF.Ix, AF.Iy, AF.Iz, AF.Jr
    dphi, dth, dpsi = 0.5, -0.4, 0.9
    # term by term: torque, friction -Ca w|w| (correction 2), gyroscopic, coupling (correction 1)
    roll = u2 / Ix - AF.Cax * (0.5 * 0.5) / Ix - Jr * om * dth / Ix - (Iz - Iy) * dth * dpsi / Ix
    pitch = u3 / Iy - AF.Cay * (-(0.4 * 0.4)) / Iy + Jr * om * dphi / Iy - (Ix - Iz) * dphi * dpsi / Iy
    yaw = u4 / Iz - AF.Caz * (0.9 * 0.9) / Iz - (Iy - Ix) * dphi * dth / Iz
    assert dX[7] == pytest.approx(roll, rel=1e-12)
    assert dX[9] == pytest.approx(pitch, rel=1e-12)
    assert dX[11] == pytest.approx(yaw, rel=1e-12)
    assert (dX[6], dX[8], dX[10]) == (dphi, dth, dpsi)


def test_paper_literal_friction_opposes_positive_rotation_only():
    q = derivatives(X, W, AF, Friction.QUADRATIC)
    p = derivatives(X, W, AF, Friction.PAPER)
    # theta' = -0.4 < 0: w|w| pushes back (+), the printed w^2 pushes further (-)
    assert p[9] - q[9] == pytest.approx(-2 * AF.Cay * 0.16 / AF.Iy)
    assert p[7] == pytest.approx(q[7])  # phi' > 0: both forms agree


def test_wind_acts_through_air_relative_drag():
    still = derivatives(X, W, AF)
    windy = derivatives(X, W, AF, wind=(5.0, 0.0, 0.0))
    assert windy[1] - still[1] == pytest.approx(AF.Cdx * 5.0 / AF.m)


def test_hover_is_an_equilibrium():
    wh = AF.w_hover
    X0 = (0.0, 0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0)
    d = derivatives(X0, (wh,) * 4, AF)
    assert max(abs(v) for v in d) < 1e-12
    X1 = X0
    for _ in range(1000):
        X1 = rk4_step(X1, (wh,) * 4, 0.001, AF)
    assert max(abs(a - b) for a, b in zip(X0, X1)) < 1e-9


def test_rk4_matches_free_fall_exactly():
    X0 = (0.0,) * 4 + (100.0, 0.0) + (0.0,) * 6
    X1 = X0
    for _ in range(1000):
        X1 = rk4_step(X1, (0.0,) * 4, 0.001, AF)
    # with linear drag: z'' = -g - (Cdz/m) z', solved in closed form
    k = AF.Cdz / AF.m
    v = -AF.g / k * (1 - math.exp(-k))
    z = 100.0 - AF.g / k * (1.0 - (1 - math.exp(-k)) / k)
    assert X1[5] == pytest.approx(v, abs=1e-9)
    assert X1[4] == pytest.approx(z, abs=1e-9)


def test_ground_holds_a_vehicle_that_cannot_lift_and_releases_one_that_can():
    below = (0.3, 1.0, 0.0, 0.0, -0.01, -2.0, 0.1, 0.2, 0.0, 0.0, 0.5, 0.1)
    X1, landed = ground_contact(below, (100.0,) * 4, AF)
    assert landed and X1[4] == 0.0 and X1[5] == 0.0 and X1[1] == 0.0
    assert X1[6] == 0.0 and X1[10] == 0.5  # levelled, heading kept
    w = World(AF)
    for _ in range(50):
        w.advance((0.0,) * 4)
    assert w.landed and w.X[4] == 0.0  # resting, never below ground
    for _ in range(50):
        w.advance((AF.w_hover * 1.1,) * 4)
    assert not w.landed and w.X[4] > 0.0  # lifts off


def test_world_clamps_rotors_to_the_motor_range():
    w = World(AF)
    assert w.clamp_rotors((-5.0, 1e6, math.nan, 100.0)) == (0.0, AF.w_max, 0.0, 100.0)


def test_world_rejects_physics_rate_not_multiple_of_control_rate():
    with pytest.raises(ValueError, match="whole multiple"):
        World(AF, physics_rate=1000.0, control_rate=300.0)
