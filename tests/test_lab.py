"""The flight-quality lab (issue 3): scenarios, metrics, the in-process loop's equivalence
with the two-process stack, determinism, the PID baseline, noise handling.

Flights here are short and in sim time; the tolerances are the measured values (docs/
results.md) with margin, and each says why.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink import mavutil

from autopilot.control.estimator import StateFilter
from autopilot.control import registry
from sil_contract import airframe
from sil_contract.state import State
from sil_tools.lab import metrics
from sil_tools.lab.inprocess import fly
from autopilot.guidance.trajectories import HOVER, T0, scenario
from simulator import worldconfig
from tests import ROOT
from tests.test_vehicle_mavlink import rig  # noqa: F401  (fixture)

AF = airframe.load()
CALM = worldconfig.load("calm")
MODERATE = worldconfig.load("moderate")


def test_in_process_loop_reproduces_the_two_process_stack(sil_stack_factory, tmp_path):
    # moderate world: noise and turbulence draw from the seeded streams in both runs
    rec = tmp_path / "truth.csv"
    stack = sil_stack_factory(link=None, truth=False,
                              sim_args=["--world", "moderate", "--seed", "5", "--duration", "10",
                                        "--record", str(rec), "--truth-rate", "0"],
                              autopilot_args=["--lab-scenario", "helix"])
    try:
        stack.procs["simulator"].wait(timeout=120)  # hang guard; --duration ends it in sim time
    finally:
        stack.stop()
    two = np.loadtxt(rec, delimiter=",")
    one = fly(scenario("helix"), MODERATE, 5, "backstepping", t_end=10.0)
    assert len(two) == 2500  # every control period of 10 s at 250 Hz
    assert np.array_equal(two[:, 0], one.t[:2500])
    # the bound; in practice the two runs are bit-identical
    assert np.abs(two[:, 1:13] - one.X[:2500]).max() <= 1e-9
    assert one.X[-1, 4] > 2.0  # it really flew


def test_same_seed_same_trajectory_other_seed_another():
    a = fly(scenario("line"), MODERATE, 3, t_end=10.0)
    b = fly(scenario("line"), MODERATE, 3, t_end=10.0)
    c = fly(scenario("line"), MODERATE, 4, t_end=10.0)
    assert np.array_equal(a.X, b.X)
    assert not np.array_equal(a.X, c.X)


@pytest.mark.parametrize("name", ["helix", "line"])
def test_paths_without_disturbances_track_to_centimetres(name):
    m = metrics.tracking(fly(scenario(name), CALM, 1))
    # measured 0.002 m RMS / 0.005 m max; the target is RMS < 0.05 m
    assert m["rms"] < 0.01 and m["max"] < 0.02 and not m["crashed"]


def test_helix_in_the_moderate_profile_meets_the_targets():
    m = metrics.tracking(fly(scenario("helix"), MODERATE, 1))
    # measured 0.037 m RMS / 0.073 m max; the targets are RMS < 0.15 m, max < 0.35 m
    assert m["rms"] < 0.10 and m["max"] < 0.25


def test_pid_baseline_flies_the_helix():
    m = metrics.tracking(fly(scenario("helix"), CALM, 1, "pid"))
    # measured 0.044 m: no drag model, the velocity integrator lags the turning drag force
    assert m["rms"] < 0.08 and not m["crashed"]


@pytest.mark.parametrize("axis", [0, 2])
def test_step_has_no_overshoot_and_settles(axis):
    f = fly(scenario("step-" + "xyz"[axis]), CALM, 1)
    r = metrics.step_response(f, axis)
    # measured: x settles in 4.9 s (paper: 5 s), z in 2.9 s, overshoot 0 %
    assert r["overshoot_pct"] < 2.0
    assert r["settling_s"] <= (5.0 if axis < 2 else 3.5)


def test_min_time_bound_is_the_bang_bang_time():
    # no drag: accelerate and brake at a for d -> t = 2 sqrt(d / a)
    assert metrics._bang_bang(1.0, 2.0, 2.0, 0.0) == pytest.approx(2.0 * math.sqrt(0.5), rel=1e-9)
    # asymmetric: t = sqrt(2 d (a1 + a2) / (a1 a2))
    assert metrics._bang_bang(1.0, 3.0, 1.0, 0.0) == pytest.approx(math.sqrt(2 * 4 / 3), rel=1e-9)
    # symmetric limits: drag costs more while accelerating than it gives back while braking
    assert metrics._bang_bang(1.0, 2.0, 2.0, 0.5) > metrics._bang_bang(1.0, 2.0, 2.0, 0.0)
    a_up = AF.thrust_max / AF.m - AF.g
    a_brake = AF.g - AF.thrust_min / AF.m
    z = metrics.min_step_time(AF, 2)
    # OS4 z: 11.2 m/s^2 up, 9.1 m/s^2 braking; its small drag shifts the time by < 1 %
    assert z == pytest.approx(math.sqrt(2 * (a_up + a_brake) / (a_up * a_brake)), rel=0.01)
    assert z > 0.4  # so the paper's 0.4 s z response is out of reach for a 1 m step


def test_state_filter_cuts_the_noise_reaching_the_laws():
    rng = np.random.default_rng(0)
    f = StateFilter(AF)
    hover = (AF.w_hover,) * 4
    truth = (0.0, 0.0, 0.0, 0.0, 2.0, 0.0) + (0.0,) * 6
    est = []
    for k in range(2500):
        noisy = State.of(np.array(truth) + rng.standard_normal(12) * MODERATE.noise.per_state())
        est.append(f.update(noisy, hover, 0.004))
    est = np.array(est[500:])
    assert est[:, 1].std() < 0.3 * MODERATE.noise.vel  # velocity noise cut >3x
    assert est[:, 0].std() < 0.3 * MODERATE.noise.pos  # position noise cut >3x
    assert abs(est[:, 4].mean() - 2.0) < 0.005  # and no bias


def test_controllers_hold_up_under_the_default_noise():
    # hover in moderate noise but still air: attitude stays calm, motors do not saturate
    for ctl in registry.NAMES:
        f = fly(scenario("step-x"), worldconfig.WorldConfig(noise=MODERATE.noise), 2, ctl, t_end=T0)
        m = f.t > 5.0
        assert np.degrees(np.abs(f.X[m][:, [6, 8]])).max() < 3.0, ctl
        assert metrics.saturated_time(f, m) < 0.1, ctl
        assert np.abs(f.pos[m] - np.array(HOVER)).max() < 0.1, ctl


def test_trajectory_setpoint_is_advanced_along_its_velocity():
    """Between two streamed setpoints the commander advances pos along vel and acc."""
    from autopilot.guidance.commander import Commander
    from autopilot.guidance.modes import Mode

    c = Commander()
    c.on_state(9.0, (0.0,) * 12, True)
    c.arm()  # on the ground, then airborne
    c.on_state(10.0, (0.0,) * 4 + (2.0,) + (0.0,) * 7, False)
    c.offboard_setpoint((1.0, 0.0, 2.0), None, 0.0, (1.0, 0.0, 0.0), (0.0, 2.0, 0.0))
    c.set_mode(Mode.OFFBOARD, wall=0.0)
    c.on_state(10.1, (0.0,) * 4 + (2.0,) + (0.0,) * 7, False)
    g = c.update(0.004, wall=0.0)
    assert g.pos == pytest.approx((1.1, 0.01, 2.0)) and g.vel == pytest.approx((1.0, 0.2, 0.0))


def test_vehicle_accepts_position_velocity_acceleration_setpoints(rig):  # noqa: F811
    v, client = rig
    client.mav.set_position_target_local_ned_send(0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0x800,
                                                  1.0, 2.0, -3.0, 0.5, 0.25, -0.1, 0.0, 1.0, 0.0, 0.0, 0)
    end = time.monotonic() + 2.0
    while v.cmd.setpoint is None and time.monotonic() < end:
        v.poll()
    sp = v.cmd.setpoint
    assert sp.pos == pytest.approx((1.0, -2.0, 3.0))  # NED -> NWU
    assert sp.vel == pytest.approx((0.5, -0.25, 0.1)) and sp.acc == pytest.approx((0.0, -1.0, 0.0))


def test_lab_step_through_the_real_stack_matches_in_process():
    from sil_tools.lab.mavflight import fly_mavlink
    # the step's setpoint leaves when the lab has read the truth up to T0: at full speed the
    # stack outruns a Python ground station reading 750 truth messages per sim second, and
    # the step would start late by however far it fell behind; 2x (`sil lab`'s default for the
    # real stack) keeps it in step under two test workers, where 5x once started it 0.3 s late
    f = fly_mavlink(scenario("step-z"), "calm", 1, "backstepping", speed=2.0)
    r = metrics.step_response(f, 2)
    ref = metrics.step_response(fly(scenario("step-z"), CALM, 1), 2)
    # the MAVLink run's clock starts at the OFFBOARD ack (a few samples of jitter)
    assert r["overshoot_pct"] < 2.0 and abs(r["settling_s"] - ref["settling_s"]) < 0.1


@pytest.mark.parametrize("argv", [["sil_tools", "lab", "robustness", "--runs", "0"],
                                  ["autopilot", "--controller", "lqr"],
                                  ["autopilot", "--lab-scenario", "loop"]])
def test_bad_lab_and_controller_input_is_one_line_exit_2(argv):
    mod, *rest = argv
    r = subprocess.run([sys.executable, "-m", mod, *rest], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "error:" in r.stderr.strip().splitlines()[-1]


def test_lab_figures_are_pngs(tmp_path):
    from sil_tools.lab import figures
    f = fly(scenario("line"), CALM, 1, t_end=T0 + 2.0)
    p = figures.path_figure({"backstepping": f}, "line", tmp_path / "line.png")
    s = figures.step_figure({"backstepping": {0: f}}, "steps", tmp_path / "steps.png")
    for path in (p, s):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sil_up_passes_world_and_controller_to_the_processes():
    from sil_tools.launcher import child_commands, up_options
    args = up_options(["--world", "moderate", "--controller", "pid"])
    cmds = child_commands(args)
    i = cmds["simulator"].index("--world")
    assert cmds["simulator"][i + 1] == "moderate"
    i = cmds["autopilot"].index("--controller")
    assert cmds["autopilot"][i + 1] == "pid"
