"""How the vehicle on its EKF reacts to a lost barometer or magnetometer, in-process (the
lab's loop: the simulator's World with its sensor models, the autopilot's FlightStack on
the EKF), judged from truth. docs/failsafes.md "The estimator's reactions".

A sensor is switched off as MAV_CMD_INJECT_FAILURE does it (the FaultCommand table the
simulator gets), 9 s into the scenario (after the takeoff and the settling); the flight goes
on without a failsafe, and the estimator says which source it fuses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.guidance.trajectories import scenario
from sil_contract import frames
from sil_contract.bus import wire
from sil_tools.lab.inprocess import fly
from simulator import worldconfig

T_FAIL = 9.0  # scenario time of the failure [s]
OFF = (wire.FAULT_OFF, 0.0)


def _flight(name: str, unit: str | None, seed: int = 4):
    """The flight, and (t, estimate, mode) after each step."""
    rows = []
    inj = () if unit is None else ((T_FAIL, wire.FaultCommand(1, **{unit: OFF})),)
    f = fly(scenario(name), worldconfig.load("moderate"), seed=seed, estimator="ekf", injections=inj,
            observe=lambda t, stack: rows.append((t, stack.navigation.est, stack.commander.mode)))
    return f, rows


def _after(f, t: float):
    return f.t >= t


def test_baro_lost_in_a_hover_holds_height_on_gps():
    f, rows = _flight("hover-hold", "baro")
    before = [e for t, e, _ in rows if 3.0 < t < T_FAIL]
    after = [e for t, e, _ in rows if t > T_FAIL + 1.0]
    assert all(e.baro_fused or not e.converged for e in before[-50:])
    assert after and not any(e.baro_fused for e in after)  # no baro: the height is the GPS's
    assert all(e.gps_fused and e.z_valid for e in after)
    assert len({m for t, _, m in rows if t > T_FAIL}) == 1  # no failsafe, no mode change
    m = _after(f, T_FAIL)
    ez = f.X[m, 4] - f.ref[m, 2]  # truth height against the reference
    assert np.sqrt(np.mean(ez ** 2)) < 0.15 and np.abs(ez).max() < 0.4
    assert not np.isnan(f.X).any()


@pytest.mark.parametrize("name", ["line", "hover-hold"])
def test_mag_lost_keeps_the_heading_bounded(name):
    """Moving (``line``): the heading comes from the GPS velocity; hovering: held (in the
    moderate world's wind the tilt and GPS keep it observable); either way no failsafe, the
    vehicle keeps its heading (truth) and the estimate follows it."""
    f, rows = _flight(name, "mag")
    after = [e for t, e, _ in rows if t > T_FAIL + 1.0]
    assert after and not any(e.mag_fused for e in after)
    assert all(e.attitude_valid for e in after)
    assert len({m for t, _, m in rows if t > T_FAIL}) == 1
    m = _after(f, T_FAIL)
    yaw = np.degrees(np.abs(np.arctan2(np.sin(f.X[m, 10]), np.cos(f.X[m, 10]))))  # the reference is 0
    assert yaw.max() < 10.0
    exy = np.hypot(f.X[m, 0] - f.ref[m, 0], f.X[m, 2] - f.ref[m, 1])
    assert np.sqrt(np.mean(exy ** 2)) < 0.4
    # the estimate's heading against truth (NED yaw of the estimate vs the paper's psi)
    errs = []
    for t, e, _ in rows:
        if t > T_FAIL:
            psi_est = -frames.quat_to_euler_ned(e.q)[2]
            psi_true = f.X[min(int(np.searchsorted(f.t, t - 1e-9)), len(f.t) - 1), 10]
            errs.append(abs(math.degrees(frames.wrap_pi(psi_est - psi_true))))
    assert max(errs) < 5.0, max(errs)



def test_processes_on_different_estimators_refuse_to_arm_and_say_why():
    """A simulator started with the other ``--estimator``: no sensors for the EKF, or no
    state for the truth path. Nothing flies on garbage: arming is refused with the reason."""
    from autopilot.guidance.commander import Commander
    from autopilot.control import registry
    from autopilot.flight import FlightStack
    from autopilot.guidance.types import Rejected
    from autopilot.navigation import Navigation
    from sil_contract import airframe
    from sil_contract.state import REST

    af = airframe.load()
    truth_sample = wire.StateSample.decode(wire.encode_state(0, 0.0, REST, (0.0,) * 4, True))
    no_state = wire.StateSample.decode(wire.encode_state(0, 0.0, REST, (0.0,) * 4, True, has_state=False))
    for estimator, sample, why in (("ekf", truth_sample, "it runs --estimator truth"),
                                   ("truth", no_state, "it runs --estimator ekf")):
        cmd = Commander()
        stack = FlightStack(cmd, registry.make("backstepping", af), navigation=Navigation(af, estimator))
        answer = stack.control(sample, 0.0)
        assert answer.w == (0.0,) * 4 and all(math.isfinite(x) for x in stack.estimate)
        with pytest.raises(Rejected, match=why):
            cmd.arm()


def test_ekf2_and_estimator_check_parameters_reach_the_running_chain():
    """EKF2_* and COM_POS_FS_* go into effect through the parameter service (table.apply's
    Tuning, the chain a listener), all or nothing, as every parameter does."""
    from autopilot.process import build_vehicle
    from autopilot.guidance.commander import Commander
    from autopilot.navigation import Navigation
    from sil_contract import airframe

    af = airframe.load()
    nav = Navigation(af, "ekf")
    vehicle = build_vehicle(1, [], Commander(), af, listeners=(nav.tuned,), estimator="ekf")
    values = dict(vehicle.params.store.values)
    values.update({"EKF2_NOAID_TOUT": 2000000, "EKF2_GPS_DELAY": 50.0, "COM_POS_FS_DELAY": 3})
    vehicle.params.configure(values)
    assert nav.ekf.settings.noaid_tout == pytest.approx(2.0) and nav.ekf.settings.gps_delay == pytest.approx(0.05)
    assert nav.checks.pos_fs_delay == 3.0
