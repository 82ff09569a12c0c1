"""The pure control pieces: backstepping loops, decoupling, mixer, reference, cascade."""

from __future__ import annotations

import math

import pytest

from autopilot.control import backstepping as bs
from autopilot.control import registry
from autopilot.control.cascade import BacksteppingCascade
from autopilot.control.interface import Controller
from autopilot.control.decoupling import desired_attitude
from autopilot.control.mixer import allocate
from autopilot.control.reference import CommandFilter, ReferenceModel
from sil_contract.airframe import load
from sil_contract.state import State
from simulator.plant import inputs
from simulator.world import World

AF = load()


@pytest.mark.parametrize("C1,C2", [(1.5, 3.0), (3.0, 5.0), (12.0, 20.0), (0.5, 0.5)])
def test_each_loop_drives_the_ideal_double_integrator_to_zero_and_v_decreases(C1, C2):
    """q1'' = v: e1 -> 0 and V = (e1^2 + e2^2)/2 strictly decreases (V' = -C1 e1^2 - C2 e2^2)."""
    q1, q2 = 1.0, -0.5  # start off the reference
    dt = 1e-4
    t = 0.0
    ref = lambda t: (0.2 * math.sin(t), 0.2 * math.cos(t), -0.2 * math.sin(t))  # noqa: E731
    r, dr, ddr = ref(t)
    e1, e2 = bs.errors(q1, q2, r, dr, C1)
    V_prev = bs.lyapunov(e1, e2)
    for _ in range(int(20.0 / dt)):
        v = bs.virtual_accel(q1, q2, r, dr, ddr, C1, C2)
        # V' along the trajectory equals -C1 e1^2 - C2 e2^2 (the paper's Lyapunov argument)
        e1, e2 = bs.errors(q1, q2, r, dr, C1)
        Vdot = e1 * (e2 - C1 * e1) + e2 * ((v - ddr) + C1 * (q2 - dr))
        assert Vdot == pytest.approx(-C1 * e1**2 - C2 * e2**2, abs=1e-12)
        q2 += v * dt  # semi-implicit Euler of q1'' = v
        q1 += q2 * dt
        t += dt
        r, dr, ddr = ref(t)
        V = bs.lyapunov(*bs.errors(q1, q2, r, dr, C1))
        assert V <= V_prev + 1e-9  # integration error only
        V_prev = V
    assert abs(q1 - r) < 1e-4


def test_altitude_law_cancels_gravity_and_drag_at_hover_and_tilt():
    u1 = bs.altitude_thrust(0.0, 0.0, 0.0, 0.0, AF.vector)
    assert u1 == pytest.approx(AF.m * AF.g)
    tilted = bs.altitude_thrust(0.0, 0.0, 0.3, -0.2, AF.vector)
    assert tilted * math.cos(0.3) * math.cos(-0.2) == pytest.approx(AF.m * AF.g)
    climbing = bs.altitude_thrust(0.0, 1.0, 0.0, 0.0, AF.vector)
    assert climbing - u1 == pytest.approx(AF.Cdz * 1.0)


def test_attitude_law_inverts_the_rotational_plant_exactly():
    """Plant angular accelerations under (u2, u3, u4) equal the demanded accelerations."""
    from simulator.plant import derivatives

    X = State.of((0, 0, 0, 0, 5.0, 0, 0.1, 0.6, -0.1, -0.3, 0.4, 0.8))
    v = (1.5, -2.0, 0.7)
    u2, u3, u4 = bs.attitude_torques(v, X, 0.0, AF.vector)
    mix = allocate(AF.m * AF.g, u2, u3, u4, AF.vector)
    assert not mix.saturated
    omega_r = inputs(mix.w, AF)[4]
    u2, u3, u4 = bs.attitude_torques(v, X, omega_r, AF.vector)  # with the rotor speeds that result
    mix = allocate(AF.m * AF.g, u2, u3, u4, AF.vector)
    d = derivatives(X, mix.w, AF)
    assert (d[7], d[9], d[11]) == pytest.approx(v, rel=1e-3)


def test_decoupling_inverts_eq_17_directions():
    for phi, theta, psi in [(0.2, -0.1, 0.5), (-0.3, 0.25, -2.0), (0.0, 0.4, 3.0)]:
        ux = math.cos(psi) * math.sin(theta) * math.cos(phi) + math.sin(psi) * math.sin(phi)
        uy = math.sin(psi) * math.sin(theta) * math.cos(phi) - math.cos(psi) * math.sin(phi)
        assert desired_attitude(ux, uy, psi, math.radians(60)) == pytest.approx((phi, theta))


def test_decoupling_limits_tilt_and_keeps_direction():
    phi, theta = desired_attitude(5.0, 0.0, 0.0, math.radians(35))  # asin argument > 1
    assert phi == pytest.approx(0.0) and theta == pytest.approx(math.radians(35))


def test_mixer_is_the_exact_inverse_of_eq_17_inside_limits():
    for u in [(6.4, 0.05, -0.03, 0.002), (5.0, -0.1, 0.1, -0.004), (8.0, 0.0, 0.0, 0.0)]:
        r = allocate(*u, AF.vector)
        assert not r.saturated
        assert inputs(r.w, AF)[:4] == pytest.approx(u, rel=1e-12, abs=1e-15)


def test_mixer_drops_yaw_before_roll_pitch_and_thrust():
    u1 = AF.m * AF.g
    r = allocate(u1, 0.2, 0.0, 0.2, AF.vector)  # far more yaw than fits
    assert r.saturated and 0.0 <= r.yaw_scale < 1.0
    got = inputs(r.w, AF)
    assert got[0] == pytest.approx(u1, rel=1e-9) and got[1] == pytest.approx(0.2, rel=1e-9)
    assert all(AF.w_min - 1e-9 <= w <= AF.w_max + 1e-9 for w in r.w)


def test_mixer_keeps_roll_authority_at_full_thrust():
    r = allocate(AF.thrust_max, 0.2, 0.0, 0.0, AF.vector)
    got = inputs(r.w, AF)
    assert r.saturated and got[1] == pytest.approx(0.2, rel=1e-9)  # collective gave way
    assert got[0] < AF.thrust_max


def test_reference_model_is_smooth_limited_and_does_not_overshoot():
    rm = ReferenceModel()
    rm.reset((0.0, 0.0, 0.0))
    dt, peak, vmax = 0.004, 0.0, 0.0
    for _ in range(int(15 / dt)):
        p, v, a = rm.update((10.0, 0.0, 1.0), dt)
        peak, vmax = max(peak, p[0]), max(vmax, math.hypot(v[0], v[1]))
        assert abs(a[0]) <= rm.a_xy_max + 1e-12 and abs(a[2]) <= rm.a_z_max + 1e-12
    assert vmax <= rm.v_xy_max + 1e-12
    assert peak <= 10.0 + 1e-6 and p[0] == pytest.approx(10.0, abs=1e-3)
    assert p[2] == pytest.approx(1.0, abs=1e-3)


def test_reference_model_takes_the_commanders_speed_cap_per_step():
    rm = ReferenceModel()
    rm.reset((0.0, 0.0, 0.0))
    for _ in range(1000):
        _, v, _ = rm.update((10.0, 10.0, 0.0), 0.004, v_xy_max=0.7)  # cruise 0.7 m/s
    assert math.hypot(v[0], v[1]) == pytest.approx(0.7, rel=1e-9)


def test_command_filter_tracks_with_consistent_derivatives():
    f = CommandFilter(50.0)
    f.reset(0.0)
    dt = 0.004
    prev = f.update(0.3, dt)
    for _ in range(200):
        cur = f.update(0.3, dt)
        assert cur[0] - prev[0] == pytest.approx(cur[1] * dt, abs=1e-12)  # x' is the slope
        prev = cur
    assert prev[0] == pytest.approx(0.3, abs=1e-6)


def test_yaw_filter_takes_the_short_way_round():
    f = CommandFilter(3.0, rate_max=math.radians(90), angular=True)
    f.reset(math.radians(170))
    for _ in range(2000):
        p, v, a = f.update(math.radians(-170), 0.004)
        assert v >= -1e-9  # turns through 180 deg, never back through 0
    assert abs(math.degrees(p) + 170) < 0.01


def hovering(altitude: float = 2.0) -> tuple[World, BacksteppingCascade]:
    """A world hovering at ``altitude`` and a controller engaged on it."""
    world, ctl = World(AF), BacksteppingCascade(AF)
    world.X = State.of((0.0,) * 4 + (altitude,) + (0.0,) * 7)
    world.w = (AF.w_hover,) * 4
    world.landed = False
    ctl.reset(world.X)
    return world, ctl


def test_cascade_flies_the_plant_to_a_waypoint_without_overshoot():
    world, ctl = hovering()
    dt = 1.0 / world.control_rate
    target, peak = (3.0, -2.0, 4.0), 0.0
    for _ in range(int(12.0 / dt)):
        out = ctl.update(world.X, world.w, target, 0.5, dt)
        world.advance(out.w)
        peak = max(peak, world.X[0])
    X = world.X
    assert math.dist((X[0], X[2], X[4]), target) < 0.01
    assert X[10] == pytest.approx(0.5, abs=1e-3)
    assert peak < 3.0 + 0.02 * 3.0  # < 2 % overshoot on a 3 m step


def test_feedforward_references_bypass_the_reference_model():
    """A streamed trajectory (pos, vel, acc) is tracked directly: a 1 m/s line, no lag."""
    world, ctl = hovering()
    dt = 1.0 / world.control_rate
    worst = 0.0
    for k in range(int(10.0 / dt)):
        t = k * dt
        v = min(t, 1.0)  # accelerate at 1 m/s^2 to 1 m/s, then cruise
        xr = 0.5 * t * t if t < 1.0 else 0.5 + (t - 1.0)
        out = ctl.update(world.X, world.w, (xr, 0.0, 2.0), 0.0, dt,
                         vel_ff=(v, 0.0, 0.0), acc_ff=(1.0 if t < 1.0 else 0.0, 0.0, 0.0))
        world.advance(out.w)
        if t > 3.0:
            worst = max(worst, abs(world.X[0] - (xr + v * dt)))
    assert worst < 0.02  # the reference model alone would trail by ~1.7 m (2 zeta / wn * v)


def test_configure_changes_gains_live_and_keeps_filter_state():
    ctl = BacksteppingCascade(AF)
    X = State.of((0.0,) * 4 + (2.0,) + (0.0,) * 7)
    ctl.reset(X)
    ctl.update(X, (AF.w_hover,) * 4, (1.0, 0.0, 2.0), 0.0, 0.004)
    before = ctl.refs.model.axes[0].v
    soft = bs.Gains(Cx1=0.5, Cx2=1.0)
    from dataclasses import replace
    ctl.configure(gains=soft, limits=replace(ctl.limits, wn_xy=0.5))
    assert ctl.gains.Cx1 == 0.5 and ctl.refs.model.wn_xy == 0.5
    assert ctl.refs.model.axes[0].v == before  # the reference keeps going from where it was


@pytest.mark.parametrize("name", registry.NAMES)
def test_every_registered_controller_has_the_controller_interface(name):
    """The Protocol's members with the Protocol's signatures (no base class to inherit)."""
    import inspect

    ctl = registry.make(name, AF)
    assert type(ctl).name == name and ctl.airframe is AF
    for member in ("configure", "reset", "update", "update_attitude"):
        want = inspect.signature(getattr(Controller, member))
        got = inspect.signature(getattr(type(ctl), member))
        assert list(got.parameters) == list(want.parameters), (name, member)
    world, _ = hovering()
    ctl.reset(world.X)
    out = ctl.update(world.X, world.w, (0.0, 0.0, 2.0), 0.0, 0.004)
    assert len(out.w) == 4 and all(AF.w_min <= w <= AF.w_max for w in out.w)


@pytest.mark.parametrize("name", registry.NAMES)
def test_every_controller_tracks_an_attitude_with_a_thrust_or_an_altitude(name):
    """The attitude entry: 10 deg of roll held by thrust / cos(tilt), then level at 2 m by the
    altitude loop (z_ref), from hover, on the plant."""
    world, _ = hovering()
    ctl = registry.make(name, AF)
    ctl.reset(world.X)
    hover = AF.m * AF.g / AF.thrust_max
    dt = 0.004
    for _ in range(500):  # 2 s
        out = ctl.update_attitude(world.X, world.w, (math.radians(10), 0.0, 0.0), dt,
                                  thrust=hover / math.cos(math.radians(10)))
        world.advance(out.w)
    assert world.X.phi == pytest.approx(math.radians(10), abs=math.radians(0.5))
    assert abs(world.X.dz) < 0.1
    for _ in range(1000):  # 4 s
        out = ctl.update_attitude(world.X, world.w, (0.0, 0.0, 0.3), dt, z_ref=(2.0, 0.0, 0.0))
        world.advance(out.w)
    assert abs(world.X.phi) < 0.01 and world.X.psi == pytest.approx(0.3, abs=0.01)
    assert world.X.z == pytest.approx(2.0, abs=0.05)


def test_unknown_controller_is_refused_with_the_list():
    assert {"backstepping", "backstepping-paper", "pid"} <= set(registry.NAMES)
    with pytest.raises(ValueError, match="one of " + ", ".join(registry.NAMES)):
        registry.make("lqr", AF)
