"""The estimator (issue 20): an error-state EKF judged against a test-local truth.

The truth flights and the sensor generator are tests/ekf_sim.py (seeded; noise drawn at the
EKF's default parameters, ``Levels()``, or at a moderate world's, ``MODERATE``). Targets of
the issue: hover errors (horizontal <= 0.3 m RMS, vertical <= 0.2 m, attitude <= 1 deg), GPS
lost 10 s (drift <= 5 m), a 20 m glitch rejected (the estimate moves < 0.5 m).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.estimation import Ekf, EkfSettings, Estimate, paper_state
from autopilot.estimation import estimate as E
from autopilot.params import table
from sil_contract import frames
from sil_contract.sensing import BaroSample, GpsSample, ImuSample, MagSample, SensorFrame
from tests import ekf_sim as S

DT = S.DT


def _at(ts, t):
    return int(round(t / DT)) - 1


def _herr(e: Estimate, truth) -> float:
    return math.hypot(e.pos[0] - truth[0][0], e.pos[1] - truth[0][1])


def _att_deg(e: Estimate, truth) -> float:
    return math.degrees(float(np.linalg.norm(S.att_error(e.q, truth[2]))))


def test_aligns_at_rest_then_converges_once_gps_aiding_starts():
    ts, es, tr = S.fly(S.hover, 14.0, 1, S.MODERATE)
    first = es[0]
    assert not first.attitude_valid and not first.converged and first.flags == 0
    aligned = es[_at(ts, 1.0)]
    assert aligned.attitude_valid and aligned.flags & E.ESTIMATOR_ATTITUDE
    assert _att_deg(aligned, tr[_at(ts, 1.0)]) < 2.0  # tilt from the accelerometer, heading from the mag
    assert not aligned.xy_valid and not aligned.converged and aligned.flags & E.ESTIMATOR_CONST_POS_MODE
    assert aligned.z_valid and aligned.baro_fused  # height from the barometer at once
    # GPS aiding starts after 10 s of passing checks (PX4's health time): position valid, converged
    before, after = es[_at(ts, 10.0)], es[_at(ts, 11.0)]
    assert not before.gps_fused and after.gps_fused and after.xy_valid and after.converged
    want = (E.ESTIMATOR_ATTITUDE | E.ESTIMATOR_VELOCITY_HORIZ | E.ESTIMATOR_VELOCITY_VERT
            | E.ESTIMATOR_POS_HORIZ_REL | E.ESTIMATOR_POS_HORIZ_ABS | E.ESTIMATOR_POS_VERT_ABS
            | E.ESTIMATOR_PRED_POS_HORIZ_REL | E.ESTIMATOR_PRED_POS_HORIZ_ABS)
    assert after.flags == want
    end = es[-1]
    assert _herr(end, tr[-1]) < 0.5 and abs(end.pos[2] - tr[-1][0][2]) < 0.5
    assert all(r < 1.0 for r in (end.vel_ratio, end.pos_horiz_ratio, end.pos_vert_ratio, end.mag_ratio))


@pytest.mark.parametrize("lv,att_target", [(S.MODERATE, 1.0), (S.Levels(), 1.5)], ids=["moderate", "default-levels"])
def test_hover_errors_meet_the_targets(lv, att_target):
    """Moderate world: the issue's targets. At the parameters' own (conservative) levels the
    attitude error is ~1 deg: its bound is looser."""
    ts, es, tr = S.fly(S.hover, 60.0, 5, lv)
    sel = [(e, p) for t, e, p in zip(ts, es, tr) if t >= 20.0]
    h = np.sqrt(np.mean([_herr(e, p) ** 2 for e, p in sel]))
    v = np.sqrt(np.mean([(e.pos[2] - p[0][2]) ** 2 for e, p in sel]))
    a = np.sqrt(np.mean([_att_deg(e, p) ** 2 for e, p in sel]))
    assert h <= 0.3 and v <= 0.2 and a <= att_target, (h, v, a)
    # and the filter says about as much: its 1-sigma accuracies are of the errors' size
    e = sel[-1][0]
    assert 0.3 * h < e.pos_horiz_accuracy / math.sqrt(2) < 3.0 * h
    assert 0.3 * v < e.pos_vert_accuracy < 3.0 * v


def _nees(traj, runs: int, seconds: float):
    out = []
    for seed in range(runs):
        ekf = Ekf(EkfSettings(), S.HOME)
        for t, fr, (p, v, q, bg, ba) in S.frames(traj, seconds, 100 + seed):
            est = ekf.step(t, fr)
            if t >= 20.0 and int(round(t / DT)) % 250 == 0:
                err = np.concatenate((np.array(est.pos) - p, np.array(est.vel) - v, S.att_error(est.q, q)))
                out.append(float(err @ np.linalg.solve(ekf.P[:9, :9], err)))
    return np.array(out).reshape(runs, -1)


@pytest.mark.parametrize("traj", [S.hover, S.circle], ids=["hover", "circle"])
def test_nees_is_within_the_chi_square_bounds_over_20_seeded_runs(traj):
    """Consistency: the position, velocity and attitude errors against the filter's own
    covariance (9 degrees of freedom). The mean over 20 runs at each time is chi-square with
    180 dof / 20: its two-sided 99 % interval is [6.8, 11.7]; the grand mean's is tighter."""
    nees = _nees(traj, 20, 40.0)
    per_time = nees.mean(axis=0)
    inside = np.mean((per_time > 6.8) & (per_time < 11.7))
    assert inside >= 0.9, per_time
    assert 8.0 < nees.mean() < 10.5, nees.mean()


def test_gps_lost_10s_dead_reckons_then_recovers():
    ts, es, tr = S.fly(S.hover, 45.0, 6, S.MODERATE, S.Events(gps_off=((25.0, 35.0),)))
    s = EkfSettings()
    assert es[_at(ts, 24.9)].gps_fused and es[_at(ts, 24.9)].xy_valid
    lost = es[_at(ts, 26.5)]  # the data stopped 1 s ago: aiding stops, dead reckoning
    assert not lost.gps_fused and lost.dead_reckoning and lost.flags & E.ESTIMATOR_CONST_POS_MODE
    assert not lost.flags & E.ESTIMATOR_POS_HORIZ_ABS and lost.xy_valid
    # xy_valid drops EKF2_NOAID_TOUT (5 s) after the last fusion (the last fix came at 24.9x s)
    assert es[_at(ts, 24.9 + s.noaid_tout - 0.1)].xy_valid
    assert not es[_at(ts, 25.0 + s.noaid_tout + 0.1)].xy_valid
    drift = max(_herr(e, p) for t, e, p in zip(ts, es, tr) if 25.0 <= t < 35.0)
    assert drift <= 5.0
    back = es[_at(ts, 35.5)]
    assert back.gps_fused and back.xy_valid and back.converged and _herr(back, tr[_at(ts, 35.5)]) < 1.0
    assert es[-1].z_valid and all(e.z_valid for t, e in zip(ts, es) if t > 12.0)  # baro kept height


def test_gps_failing_its_checks_stops_aiding_after_5s_and_restarts_after_10s_of_passing():
    ts, es, tr = S.fly(S.hover, 50.0, 12, S.MODERATE, S.Events(gps_poor=((20.0, 30.0),)))
    assert es[_at(ts, 24.5)].gps_fused  # failing, not yet 5 s
    assert not es[_at(ts, 25.5)].gps_fused and not es[_at(ts, 29.9)].gps_fused
    assert not es[_at(ts, 39.5)].gps_fused and es[_at(ts, 40.5)].gps_fused  # 10 s of passing checks
    assert es[-1].xy_valid and _herr(es[-1], tr[-1]) < 0.5


def test_a_20m_gps_glitch_is_rejected_by_the_gate_and_flagged():
    ts, es, tr = S.fly(S.hover, 40.0, 7, S.MODERATE, S.Events(glitch=((25.0, 30.0, 20.0),)))
    ref = es[_at(ts, 24.9)]
    during = [e for t, e in zip(ts, es) if 25.0 <= t < 30.0]
    moved = max(math.hypot(e.pos[0] - ref.pos[0], e.pos[1] - ref.pos[1]) for e in during)
    assert moved < 0.5
    flagged = [e for e in during if e.t >= 25.2]  # from the first glitched fix on
    assert all(e.gps_glitch and e.flags & E.ESTIMATOR_GPS_GLITCH for e in flagged)
    assert all(e.pos_horiz_ratio > 1.0 for e in flagged) and all(e.xy_valid for e in during)
    assert not es[-1].gps_glitch and _herr(es[-1], tr[-1]) < 0.5


def test_gps_rejected_for_long_resets_to_it_as_ekf2_does():
    """A shift that stays: position fusion rejected 14 s (twice the reset timeout, velocity
    still fused) -> the position is reset to the GPS."""
    ts, es, tr = S.fly(S.hover, 45.0, 7, S.MODERATE, S.Events(glitch=((20.0, 45.0, 20.0),)))
    assert _herr(es[_at(ts, 33.0)], tr[_at(ts, 33.0)]) < 0.5  # still rejecting
    i = _at(ts, 44.9)  # (the fix at 45.0 is the first unshifted one again)
    late = es[i]
    assert abs(late.pos[0] - (tr[i][0][0] + 20.0)) < 1.0 and not late.gps_glitch
    assert es[_at(ts, 34.5)].pos[0] > 19.0  # reset 14 s after the last position fusion


def test_baro_lost_height_comes_from_gps():
    ts, es, tr = S.fly(S.climb, 50.0, 8, S.MODERATE, S.Events(baro_off=((15.0, 50.0),)))
    after = [(e, p) for t, e, p in zip(ts, es, tr) if 16.0 <= t < 49.9]
    assert all(not e.baro_fused and e.z_valid and e.flags & E.ESTIMATOR_POS_VERT_ABS for e, _ in after)
    assert max(abs(e.pos[2] - p[0][2]) for e, p in after) < 1.0  # a 20 m climb on GPS height


@pytest.mark.parametrize("ref", [0, 1], ids=["baro-reference", "gps-reference"])
def test_the_height_reference_is_ekf2_hgt_ref(ref):
    """A GPS whose altitude is 3 m high: with the barometer as the reference (0) the height
    stays on it and GPS height is fused only without a barometer; with the GPS (1, PX4's
    default) the GPS sets the height and the barometer's offset follows."""
    ev = S.Events(gps_alt_offset=3.0, baro_off=((30.0, 45.0),))
    ts, es, tr = S.fly(S.hover, 45.0, 11, S.MODERATE, ev, EkfSettings(hgt_ref=ref))
    i = _at(ts, 29.9)
    err = es[i].pos[2] - tr[i][0][2]  # down: the GPS says 3 m higher, i.e. -3 m down
    if ref == 0:
        assert abs(err) < 0.3 and abs(es[i].baro_offset - es[_at(ts, 5.0)].baro_offset) < 0.3
        assert es[_at(ts, 44.9)].pos[2] - tr[_at(ts, 44.9)][0][2] < -2.0  # baro lost: GPS height
    else:
        assert abs(err + 3.0) < 0.3 and abs(es[i].baro_offset - (es[_at(ts, 5.0)].baro_offset - 3.0)) < 0.5
    assert all(e.z_valid for t, e in zip(ts, es) if t > 1.0)


def test_mag_lost_heading_stays_bounded_when_moving_and_is_held_in_a_hover():
    ts, es, tr = S.fly(S.circle, 70.0, 9, S.MODERATE, S.Events(mag_off=((20.0, 70.0),)))
    yaw = [abs(math.degrees(S.att_error(e.q, p[2])[2])) for t, e, p in zip(ts, es, tr) if t >= 20.0]
    assert max(yaw) < 5.0 and not es[-1].mag_fused and es[_at(ts, 19.9)].mag_fused
    ts, es, tr = S.fly(S.hover, 60.0, 9, S.MODERATE, S.Events(mag_off=((20.0, 60.0),)))
    var0, var1 = es[_at(ts, 20.0)].att_var[2], es[-1].att_var[2]
    assert var1 > 4.0 * var0  # nothing observes it: the variance grows
    assert abs(math.degrees(S.att_error(es[-1].q, tr[-1][2])[2])) < 3.0


def test_garbage_inputs_never_give_a_nan_and_are_flagged():
    ts, es, tr = S.fly(S.hover, 38.0, 10, S.MODERATE, S.Events(garbage=((25.0, 26.0),)))
    for e in es:
        vals = (*e.pos, *e.vel, *e.q, *e.rates, *e.accel, *e.pos_var, *e.vel_var, *e.att_var,
                e.vel_ratio, e.pos_horiz_ratio, e.pos_vert_ratio, e.mag_ratio)
        assert all(math.isfinite(v) for v in vals), e
    bad = [e for e in es if 25.0 <= e.t < 26.0]
    assert all(e.rejected & E.REJECT_IMU and e.flags & E.ESTIMATOR_ACCEL_ERROR for e in bad)
    assert any(e.rejected & E.REJECT_GPS for e in bad) and any(e.rejected & E.REJECT_MAG for e in bad)
    assert any(e.rejected & E.REJECT_BARO for e in bad)
    # a garbage fix fails the GPS checks: aiding restarts after 10 s of passing ones (PX4)
    assert not es[_at(ts, 35.5)].gps_fused and es[_at(ts, 36.5)].gps_fused
    assert _herr(es[-1], tr[-1]) < 0.5 and es[-1].converged and es[-1].rejected == 0


def test_a_broken_frame_from_the_start_is_refused_not_aligned_on():
    ekf = Ekf(EkfSettings(), S.HOME)
    junk = SensorFrame(ImuSample(0.004, (math.nan,) * 3, (math.inf, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3))
    for k in range(200):
        e = ekf.step((k + 1) * DT, junk)
        assert e.rejected & E.REJECT_IMU and not e.attitude_valid and e.pos == (0.0, 0.0, 0.0)
    weird = SensorFrame(ImuSample("x", None, (1, 2), (0.0,) * 3, (0.0,) * 3))
    assert ekf.step(1.0, weird).rejected & E.REJECT_IMU
    ekf = Ekf(EkfSettings(), S.HOME)
    for t, fr, _ in S.frames(S.hover, 1.0, 2, S.MODERATE):
        ekf.step(t, fr)
    imu = fr.imu
    typed = SensorFrame(imu, BaroSample(1.0, 2.0, "high"), MagSample(("a", 0, 0)),
                        GpsSample("3D", 12, None, 8.5, 488.0, (0.0, 0.0, 0.0), 0.5, 0.7, 0.3))
    e = ekf.step(1.004, typed)
    assert e.rejected == E.REJECT_BARO | E.REJECT_MAG | E.REJECT_GPS and e.attitude_valid


def test_reset_returns_to_uninitialised():
    ekf = Ekf(EkfSettings(), S.HOME)
    for t, fr, _ in S.frames(S.hover, 12.0, 2, S.MODERATE):
        e = ekf.step(t, fr)
    assert e.converged
    ekf.reset()
    fr = next(S.frames(S.hover, 1.0, 2, S.MODERATE))[1]
    assert not ekf.step(12.004, fr).attitude_valid


def test_paper_state_is_the_estimate_in_nwu_with_euler_rates():
    yaw, pitch, roll = 0.7, -0.2, 0.1
    q = frames.euler_ned_to_quat(roll, pitch, yaw)
    base = E.uninitialised(1.0)
    est = base._replace(pos=(1.0, 2.0, -3.0), vel=(0.5, -0.25, 0.1), q=q, rates=(0.1, -0.2, 0.3))
    X = paper_state(est)
    assert (X.x, X.y, X.z) == (1.0, -2.0, 3.0) and (X.dx, X.dy, X.dz) == (0.5, 0.25, -0.1)
    assert X.phi == pytest.approx(roll) and X.theta == pytest.approx(-pitch) and X.psi == pytest.approx(-yaw)
    p, q_, r = frames.euler_rates_to_body_rates(X.phi, X.theta, X.dphi, X.dtheta, X.dpsi)
    assert (p, -q_, -r) == pytest.approx((0.1, -0.2, 0.3))  # back to FRD body rates


def test_ekf2_parameters_are_in_the_table_with_px4_defaults():
    by = table.BY_NAME
    px4 = {"EKF2_GYR_NOISE": 0.015, "EKF2_ACC_NOISE": 0.35, "EKF2_GYR_B_NOISE": 0.001,
           "EKF2_ACC_B_NOISE": 0.003, "EKF2_GPS_P_NOISE": 0.5, "EKF2_GPS_V_NOISE": 0.3,
           "EKF2_BARO_NOISE": 3.5, "EKF2_HEAD_NOISE": 0.3, "EKF2_GPS_P_GATE": 5.0,
           "EKF2_GPS_V_GATE": 5.0, "EKF2_BARO_GATE": 5.0, "EKF2_HDG_GATE": 2.6,
           "EKF2_GPS_DELAY": 110.0, "EKF2_NOAID_TOUT": 5000000, "EKF2_MAG_DECL": 3.2}
    for name, value in px4.items():
        assert by[name].default == value, name
    af = S_airframe()
    tuning = table.build(table.defaults(af), af)
    assert tuning.ekf == EkfSettings()
    assert EkfSettings().gps_delay == pytest.approx(0.11) and EkfSettings().noaid_tout == pytest.approx(5.0)
    assert EkfSettings().mag_decl == pytest.approx(math.radians(3.2))


def S_airframe():
    from sil_contract import airframe
    return airframe.load(None)
