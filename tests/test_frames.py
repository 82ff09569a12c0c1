"""Frames: paper NWU/FLU <-> MAVLink NED/FRD (docs/model.md "Frames")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sil_contract import frames

T = np.diag([1.0, -1.0, -1.0])


def test_position_and_velocity_map_by_t_and_back():
    assert frames.nwu_to_ned((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)
    assert frames.ned_to_nwu(frames.nwu_to_ned((1.0, 2.0, 3.0))) == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("phi,theta,psi", [(0.3, -0.2, 2.5), (-0.7, 0.6, -1.2), (0.05, 1.2, 3.1)])
def test_euler_angles_map_as_the_rotation_matrices_do(phi, theta, psi):
    """R_ned = T R_nwu T must be the ZYX matrix of (phi, -theta, -psi)."""
    R_nwu = np.array(frames.rotation_zyx(phi, theta, psi))
    R_ned = T @ R_nwu @ T
    roll, pitch, yaw = frames.euler_paper_to_ned(phi, theta, psi)
    assert np.allclose(np.array(frames.rotation_zyx(roll, pitch, yaw)), R_ned, atol=1e-12)
    assert frames.euler_from_rotation(tuple(map(tuple, R_ned))) == pytest.approx((roll, pitch, yaw))
    back = frames.euler_ned_to_paper(roll, pitch, yaw)
    assert back[0] == pytest.approx(phi) and back[1] == pytest.approx(theta)
    assert frames.wrap_pi(back[2] - psi) == pytest.approx(0.0, abs=1e-12)


def test_body_rates_from_euler_rates_match_the_rotation_derivative():
    """omega_body = R^T dR/dt (skew), checked by finite differences of the ZYX matrix."""
    ang = np.array([0.4, -0.3, 1.1])
    rates = np.array([0.5, -0.8, 1.3])
    h = 1e-6
    R0 = np.array(frames.rotation_zyx(*ang))
    R1 = np.array(frames.rotation_zyx(*(ang + h * rates)))
    W = R0.T @ (R1 - R0) / h
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    p, q, r = frames.euler_rates_to_body_rates(ang[0], ang[1], *rates)
    assert (p, q, r) == pytest.approx(tuple(omega), abs=1e-5)
    back = frames.body_rates_to_euler_rates(ang[0], ang[1], p, q, r)
    assert back == pytest.approx(tuple(rates), abs=1e-12)


def test_state_to_mavlink_flips_signs_for_ned_frd():
    X = (1.0, 0.1, 2.0, 0.2, 3.0, 0.3, 0.1, 0.0, 0.2, 0.0, 0.3, 0.4)
    pos, vel, att, rates = frames.state_to_mavlink(X)
    assert pos == (1.0, -2.0, -3.0) and vel == (0.1, -0.2, -0.3)
    assert att == pytest.approx((0.1, -0.2, -0.3))
    p, q, r = frames.euler_rates_to_body_rates(0.1, 0.2, 0.0, 0.0, 0.4)
    assert rates == pytest.approx((p, -q, -r))


def test_yaw_conversion_is_clockwise_from_north():
    # paper psi = +90 deg faces West (y is West in NWU) = MAVLink yaw -90 deg
    assert frames.yaw_paper_to_ned(math.pi / 2) == pytest.approx(-math.pi / 2)
    assert frames.yaw_ned_to_paper(-math.pi / 2) == pytest.approx(math.pi / 2)


def test_geodetic_round_trip_and_scale():
    home = (47.397742, 8.545594, 488.0)
    lat, lon, alt = frames.ned_to_geodetic(home, (111.32, 0.0, -10.0))
    assert lat - home[0] == pytest.approx(1e-3, rel=1e-2)  # ~111 m per millidegree
    assert alt == pytest.approx(498.0)
    assert frames.geodetic_to_ned(home, lat, lon, alt) == pytest.approx((111.32, 0.0, -10.0))


def test_ned_to_frd_is_the_transpose_of_the_mavlink_attitude():
    import random

    from sil_contract import frames as fr
    rnd = random.Random(4)
    for _ in range(50):
        X = tuple(rnd.uniform(-1.2, 1.2) for _ in range(12))
        v = (rnd.uniform(-1, 1), rnd.uniform(-1, 1), rnd.uniform(-1, 1))
        R = fr.rotation_zyx(*fr.euler_paper_to_ned(X[6], X[8], X[10]))  # body FRD -> NED
        b = fr.ned_to_frd(X, v)
        back = tuple(sum(R[i][j] * b[j] for j in range(3)) for i in range(3))
        assert back == pytest.approx(v, abs=1e-12)
    level_east = tuple(0.0 if i != 10 else -math.pi / 2 for i in range(12))  # yaw 90 deg: facing east
    assert fr.ned_to_frd(level_east, (1.0, 0.0, 0.0)) == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)  # north: left


def test_the_magnetometers_compiled_rotation_is_ned_to_frd():
    import random

    from sil_contract import frames as fr
    from simulator.mag import body_field
    rnd = random.Random(5)
    for _ in range(50):
        X = tuple(rnd.uniform(-1.2, 1.2) for _ in range(12))
        v = (rnd.uniform(-1, 1), rnd.uniform(-1, 1), rnd.uniform(-1, 1))
        assert body_field(X[6], X[8], X[10], v) == pytest.approx(fr.ned_to_frd(X, v), abs=1e-12)
