"""The hot path (issue 10): one source, compiled or plain, the same floats; runs that do not
depend on speed or placement.

- every compiled kernel gives the plain-Python source's floats bit for bit, on seeded random
  and edge-case inputs (the whole plain path runs in a ``SIL_JIT=0`` process);
- a flight with every plant term on (noise, turbulence, rotor efficiency and a fault, centre
  of mass offset, motor lag, delays) is the same trajectory both ways;
- the two-process stack flies the same truth trajectory at --speed 0 and --speed 5, pinned
  to one CPU and not;
- the compiled code's cache is keyed by the hot source and survives a read-only home.
"""

from __future__ import annotations

import hashlib
import math
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sil_runtime import jit, placement
from tests import ROOT

PY = sys.executable
needs_numba = pytest.mark.skipif(not jit.ENABLED, reason=f"compiled path not available here ({jit.REASON})")


def _plain_env() -> dict:
    return {**os.environ, "SIL_JIT": "0"}


def _compiled_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("SIL_JIT", "NUMBA_DISABLE_JIT")}
    return env


def kernel_results(n: int = 300) -> list:
    """Every entry kernel on seeded random inputs, edge cases included (run both ways)."""
    from autopilot.control import backstepping as bs
    from autopilot.control.cascade import S_LEN, Limits, attitude_step, cascade_step, limits_vector
    from autopilot.control.decoupling import desired_attitude
    from autopilot.control.estimator import filter_step
    from autopilot.control.mixer import allocate
    from autopilot.control.reference import cmd_filter_step, heading_target, ref_model_step
    from sil_contract.airframe import load
    from sil_contract.frames import wrap_pi
    from simulator.battery import battery_period
    from simulator.imu import advance_period_imu, imu_measure, imu_step_truth
    from simulator.mag import body_field
    from simulator.plant import NEVER, advance_period, clamp_rotors, motor_step

    rnd = random.Random(7)
    P = load().vector
    P_com = P[:18] + (0.01, -0.004)
    K, L = bs.gains_vector(bs.Gains()), limits_vector(Limits())

    def f(a=-3.0, b=3.0):
        return rnd.uniform(a, b)

    def state(tilt: float = 1.4):
        return (f(-5, 5), f(-3, 3), f(-5, 5), f(-3, 3), f(-0.2, 5), f(-3, 3), f(-tilt, tilt), f(-8, 8),
                f(-tilt, tilt), f(-8, 8), f(-4, 4), f(-5, 5))

    out = []
    edge = [0.0, -0.0, math.pi, -math.pi, 1e-300, 1e300, math.nan, math.inf, -math.inf]
    for a in edge + [f(-20, 20) for _ in range(50)]:
        out.append(("wrap_pi", a, wrap_pi(a)))
    for _ in range(n):
        X = state()
        w = tuple(f(0, 340) for _ in range(4))
        cmd = tuple(f(-50, 400) for _ in range(4))
        wind = (f(-6, 6), f(-6, 6), f(-1, 1))
        k = tuple(rnd.choice((1.0, f(0.5, 1.0))) for _ in range(4))
        n_steps = rnd.choice((1, 4))
        landed = rnd.random() < 0.3
        args = (X, w, landed, cmd, rnd.randrange(0, 50), n_steps, 0.001, rnd.choice((1.0, 0.0328)),
                rnd.choice((P, P_com)), rnd.random() < 0.8, wind, k, (k[0], 0.0, k[2], k[3]),
                rnd.choice((NEVER, rnd.randrange(0, 60))), rnd.choice(((1.0,) * 4, (1.0, 0.0, 0.7, 1.0))),
                rnd.choice(((False,) * 4, (False, True, False, False))))
        out.append(("advance", advance_period(*args)))
        phase, vib = tuple(f(0, 6.3) for _ in range(4)), (f(0, 1), f(0, 0.01), 1.0 / 225.0 ** 2, f(5, 160))
        out.append(("advance_imu", advance_period_imu(*args, phase, vib)))
        out.append(("imu_step", imu_step_truth(X, state(), w, phase, vib, 0.001, 9.81)))
        out.append(("mag", body_field(X[6], X[8], X[10], (f(-1, 1), f(-1, 1), f(-1, 1)))))
        v3 = [tuple(f(-9, 9) for _ in range(3)) for _ in range(6)]
        out.append(("imu_measure", imu_measure(*v3[:4], tuple(f(0.9, 1.1) for _ in range(9)),
                                               tuple(f(0.9, 1.1) for _ in range(9)), v3[4], v3[5],
                                               tuple(f(-1, 1) for _ in range(18)), 0.004, 0.001)))
        out.append(("motor", motor_step(w, cmd, rnd.choice((1.0, 0.2)))))
        out.append(("clamp", clamp_rotors((f(-10, 400), math.nan, f(0, 400), -0.0), 330.0)))
        u = (f(0, 14), f(-0.5, 0.5), f(-0.5, 0.5), f(-0.1, 0.1))
        out.append(("allocate", tuple(allocate(*u, P))))
        out.append(("attitude", desired_attitude(f(-2, 2), f(-2, 2), f(-4, 4), f(0.1, 1.4))))
        s9 = tuple(f(-4, 4) for _ in range(9))
        out.append(("ref", ref_model_step(s9, (f(-9, 9), f(-9, 9), f(0, 9)), 0.004, 1.2, 2.0, f(0.3, 3),
                                          1.5, 1.0, 3.0, 3.0)))
        out.append(("cmd_filter", cmd_filter_step(f(-4, 4), f(-3, 3), f(-4, 4), 0.004, 3.0, 1.0,
                                                  rnd.choice((math.inf, 1.5)), rnd.random() < 0.5,
                                                  rnd.choice((0.0, f(-1, 1))))))
        out.append(("heading", heading_target(f(), f(), (f(), f(), f()), rnd.random() < 0.3, f(), f(), 0.5)))
        E = tuple(f(-3, 3) for _ in range(12))
        out.append(("filter", filter_step(E, X, w, 0.004, P, (10.0, 28.0, 400.0, 3.0))))
        S = tuple(f(-2, 2) for _ in range(S_LEN))
        ff = rnd.random() < 0.4
        out.append(("cascade", cascade_step(S, state(0.6), w, (f(-9, 9), f(-9, 9), f(0, 9)), rnd.random() < 0.5,
                                            f(-4, 4), 0.004, ff, (f(), f(), f()), (f(), f(), f()),
                                            (f(-1, 1), f(-1, 1), f(-1, 1)), f(0.5, 3),
                                            rnd.choice((0.0, f(-0.5, 0.5))), P, K, L, rnd.random() < 0.8)))
        thrust = rnd.random() < 0.5
        out.append(("attitude", attitude_step(S, state(0.6), w, (f(-0.5, 0.5), f(-0.5, 0.5), f(-4, 4)), 0.004,
                                              (f(-1, 1), f(-1, 1), f(-1, 1)), thrust, f(-0.2, 1.2),
                                              (f(0, 5), f(-1, 1), f(-1, 1)), P, K, L, rnd.random() < 0.8)))
        out.append(("battery", battery_period(f(0, 2500), 2200.0, w, 0.004, P[3], 3.0, 0.6, 0.3, 0.03)))
    return out


def _digest(value) -> str:
    return hashlib.sha256(repr(value).encode()).hexdigest()


def _in_subprocess(env: dict, code: str) -> str:
    r = subprocess.run([PY, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()[-1]


@needs_numba
def test_every_kernel_gives_the_plain_sources_floats():
    code = "import tests.test_hot_path as t, sil_runtime.jit as j; print(j.ENABLED, t._digest(t.kernel_results()))"
    plain = _in_subprocess(_plain_env(), code)
    compiled = _in_subprocess(_compiled_env(), code)
    assert plain.startswith("False ") and compiled.startswith("True ")
    assert plain.split()[1] == compiled.split()[1]  # repr of every float: sign of zero, inf, nan


FLIGHTS = """
import dataclasses, hashlib
from sil_tools.lab.inprocess import fly
from autopilot.guidance.trajectories import scenario
from simulator import worldconfig
from simulator.faults import RotorFault
from sil_contract import airframe
from sil_runtime import jit
mod = worldconfig.load("moderate")
plant = dataclasses.replace(airframe.load(), com_x=0.008, com_y=-0.004)
worlds = [dataclasses.replace(mod, rotor_efficiency=(0.92, 1.0, 0.97, 1.0), fault=RotorFault(3, 9.0, 0.25), tau_m=0.03),
          dataclasses.replace(mod, actuator_ms=5.0, sensing_ms=2.0, sensor_bias=(0.02,) + (0.0,) * 11)]
h = hashlib.sha256()
for w in worlds:
    for ctl in ("backstepping", "pid"):
        f = fly(scenario("helix"), w, 11, ctl, plant=plant, t_end=11.0)
        h.update(f.X.tobytes() + f.w.tobytes())
print(jit.ENABLED, h.hexdigest())
"""


@needs_numba
def test_compiled_and_plain_paths_fly_identical_trajectories():
    """Every plant term on, both controllers: the trajectories are equal to the last bit."""
    plain = _in_subprocess(_plain_env(), FLIGHTS)
    compiled = _in_subprocess(_compiled_env(), FLIGHTS)
    assert plain.startswith("False ") and compiled.startswith("True ")
    assert plain.split()[1] == compiled.split()[1]


SENSOR_FRAMES = """
import dataclasses, hashlib, math
from sil_contract import airframe
from simulator import worldconfig
from simulator.world import World
from sil_runtime import jit
af, mod = airframe.load(), worldconfig.load("moderate")
h = hashlib.sha256()
for cfg in (mod, dataclasses.replace(mod, actuator_ms=3.0, sensing_ms=2.0)):
    w = World(af, config=cfg, seed=5, estimator="ekf")
    for k in range(400):
        h.update(repr(w.sensor_frame()).encode())
        w.advance((af.w_hover * (1.06 + 0.02 * math.sin(k / 7.0)), af.w_hover * 1.05, af.w_hover * 1.06, af.w_hover))
print(jit.ENABLED, h.hexdigest())
"""


@needs_numba
def test_sensor_frames_are_the_same_compiled_and_plain():
    """The IMU's kernels (the period's and the delay path's per-step one) and every sensor
    model downstream of them give the same samples both ways."""
    plain = _in_subprocess(_plain_env(), SENSOR_FRAMES)
    compiled = _in_subprocess(_compiled_env(), SENSOR_FRAMES)
    assert plain.startswith("False ") and compiled.startswith("True ")
    assert plain.split()[1] == compiled.split()[1]


def _truth_digest(start, tmp_path: Path, name: str, speed: float, cpus: str | None) -> str:
    rec = tmp_path / f"{name}.csv"
    pin = ["--cpus", cpus] if cpus else []
    stack = start(link=None, truth=False, speed=speed,
                  sim_args=["--world", "moderate", "--seed", "9", "--duration", "4", "--record", str(rec),
                            "--truth-rate", "0", *pin],
                  autopilot_args=["--lab-scenario", "helix", "--no-tlog", *pin])
    try:
        stack.procs["simulator"].wait(timeout=120)  # hang guard; --duration ends it in sim time
    finally:
        stack.stop()
    rows = np.loadtxt(rec, delimiter=",")
    assert len(rows) == 1000 and rows[-1, 5] > 1.0  # every period of 4 s, and it flew
    return hashlib.sha256(rows.tobytes()).hexdigest()


def test_truth_trajectory_does_not_depend_on_speed_or_placement(sil_stack_factory, tmp_path):
    """The same seed and scripted flight: one trajectory at --speed 0 and 5, pinned or not."""
    cpu = placement.format_cpus({placement.allowed_cpus()[0]}) if placement.SUPPORTED else None
    runs = {("0", None): None, ("5", None): None}
    if cpu:
        runs.update({("0", cpu): None, ("5", cpu): None})
    for (speed, cpus) in runs:
        runs[(speed, cpus)] = _truth_digest(sil_stack_factory, tmp_path, f"s{speed}-{cpus}", float(speed), cpus)
    assert len(set(runs.values())) == 1, runs


def test_cache_key_follows_every_hot_module(tmp_path):
    """An edit to any module with compiled code gives another cache directory (numba keys its
    own index on the calling file only: a callee's edit would otherwise run stale code)."""
    names = {p.relative_to(ROOT).as_posix() for p in jit.hot_files()}
    for must in ("simulator/plant.py", "autopilot/control/cascade.py", "autopilot/control/mixer.py",
                 "autopilot/control/reference.py", "autopilot/control/estimator.py", "sil_contract/frames.py",
                 "sil_runtime/jit.py"):
        assert must in names
    for d in jit._HOT_DIRS:
        (tmp_path / d).mkdir(parents=True)
        for p in (ROOT / d).glob("*.py"):
            (tmp_path / d / p.name).write_bytes(p.read_bytes())
    key = jit.source_key("0.0", tmp_path)
    assert key == jit.source_key("0.0", tmp_path) and key != jit.source_key("0.1", tmp_path)
    mixer = tmp_path / "autopilot/control/mixer.py"
    mixer.write_text(mixer.read_text() + "\n# an edit\n")
    assert jit.source_key("0.0", tmp_path) != key


@needs_numba
def test_cache_falls_back_when_home_is_read_only(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        env = {**_compiled_env(), "SIL_JIT_CACHE": str(ro / "cache"), "TMPDIR": str(tmp_path / "tmp")}
        (tmp_path / "tmp").mkdir()
        out = _in_subprocess(env, "from sil_runtime import jit; from sil_contract import frames; print(jit.CACHE_DIR)")
        if os.geteuid() == 0:  # root writes anywhere: the first choice is kept
            assert out.startswith(str(ro))
        else:
            assert out.startswith(str(tmp_path / "tmp"))
    finally:
        ro.chmod(0o700)


def test_plain_path_needs_no_numba():
    code = "from sil_runtime import jit; import sil_tools.warm as w; print(jit.summary(), w.warm())"
    out = _in_subprocess(_plain_env(), code)
    assert out.startswith("hot path: plain Python (SIL_JIT=0)") and out.endswith(" 0.0")


def test_lockstep_spins_only_unpaced():
    """A paced simulator never spins for its answer and tells the autopilot so."""
    from sil_contract.bus import wire
    from simulator.lockstep import Lockstep
    from simulator.world import World
    from sil_contract.airframe import load

    class Rx:
        spin = 300e-6

        def recv(self, timeout):
            return None

    class Pub:
        def __init__(self):
            self.sent = []

        def put(self, data):
            self.sent.append(data)

    class Truth:
        def update(self, *a):
            pass

        def heartbeat(self):
            pass

    class Stop:
        def __init__(self, n):
            self.n = n

        def __bool__(self):
            self.n -= 1
            return self.n < 0

    for speed, spin, paced in ((1.0, 0.0, True), (0.0, 300e-6, False)):
        rx, pub = Rx(), Pub()
        clock = Lockstep(World(load()), Truth(), pub, rx, vehicle_id=1, speed=speed, peer_timeout=0.01)
        clock.run(Stop(3))
        assert rx.spin == spin
        assert wire.StateSample.decode(pub.sent[0]).paced is paced


def test_pacing_runs_a_quantum_ahead_then_sleeps_until_on_time(monkeypatch):
    from simulator import lockstep as ls
    from simulator.world import World
    from sil_contract.airframe import load

    now = [100.0]
    sleeps = []
    monkeypatch.setattr(ls.time, "monotonic", lambda: now[0])
    monkeypatch.setattr(ls.time, "sleep", lambda s: (sleeps.append(s), now.__setitem__(0, now[0] + s)))
    clock = ls.Lockstep(World(load()), None, None, None, vehicle_id=1, speed=1.0, peer_timeout=1.0,
                        pace_quantum=0.02)
    clock.state = ls.State.LOCKSTEP
    for _ in range(12):  # 12 periods of 4 ms, computed in no wall time
        clock.world.step_count += clock.world.substeps
        clock._pace()
    # ahead by 4, 8, ..., 20 ms: no sleep; at 24 ms ahead: sleep until on time, and again 24 ms later
    assert sleeps == pytest.approx([0.024, 0.024])
