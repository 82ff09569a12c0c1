"""``sil bench``'s hot-path measurements, in a process of their own so that ``SIL_JIT``
chooses the path at import (the bench runs it twice: compiled and plain Python).

    python -m sil_tools.bench_hot [--quick] [--work]

Prints one JSON line: which path ran, the import time of the hot modules, the cost of one
control period of the plant, one state-filter step, one controller step, the wire codecs,
and the in-process loop's real-time factor (``sil lab``'s loop: world, codec round trip,
flight stack) for a helix in the calm and in the moderate world. ``--work``: only the
compiled work of one period (plant period, state filter, controller step, and the EKF
path's sensor models and estimator step), the part of ``sil bench``'s floor that is not
the exchange.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _per_call_us(fn, n: int) -> float:
    """Median of 5 batches of n calls [us per call]."""
    out = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        out.append((time.perf_counter() - t0) / n * 1e6)
    return sorted(out)[2]


def estimator_costs(af, X, w, n: int) -> dict:
    """The EKF path's work per control period: the simulator's plant period with its sensor
    models (the moderate world; beside ``plant_period_moderate_us`` without them) and the
    autopilot's EKF step, timed over frames recorded on the ground after its alignment
    (the GPS, baro and mag fusions at their own rates)."""
    from autopilot.estimation import Ekf, EkfSettings
    from simulator import worldconfig
    from simulator.world import World

    cfg = worldconfig.load("moderate")
    world = World(af, config=cfg, seed=1, estimator="ekf")
    world.X, world.w, world.landed = X, w, False

    def period():
        world.advance(w)
        world.sensor_frame()
    out = {"plant_period_sensors_us": _per_call_us(period, n)}
    rec = World(af, config=cfg, seed=2, estimator="ekf")  # on the ground, motors stopped
    stopped = (0.0,) * 4
    frames = []
    for _ in range(2500 + 5 * n):  # 10 s to align and converge, then five timed batches
        rec.advance(stopped)
        frames.append((rec.t, rec.sensor_frame()))
    ekf = Ekf(EkfSettings(), rec.home)
    for t, f in frames[:2500]:
        ekf.step(t, f)
    runs = []
    for k in range(5):
        batch = frames[2500 + k * n:2500 + (k + 1) * n]
        t0 = time.perf_counter()
        for t, f in batch:
            ekf.step(t, f)
        runs.append((time.perf_counter() - t0) / n * 1e6)
    out["ekf_step_us"] = sorted(runs)[2]
    return out


def measure(quick: bool, work_only: bool = False) -> dict:
    t0 = time.perf_counter()
    from sil_runtime import jit
    from autopilot.control.cascade import BacksteppingCascade as Cascade  # compiled kernels load here
    from autopilot.control.estimator import StateFilter
    from simulator.world import World
    import_s = time.perf_counter() - t0

    from autopilot.guidance.trajectories import scenario
    from sil_contract.bus import wire
    from sil_contract.airframe import load
    from sil_contract.runconfig import CONTROL_PERIOD_S
    from sil_contract.state import State
    from sil_tools.lab.inprocess import fly
    from simulator import worldconfig

    af = load()
    out: dict = {"hot_path": jit.describe(), "import_s": import_s}
    n = 300 if quick else 3000
    X = State.of((0.1, 0.2, 0.3, 0.1, 2.0, 0.1, 0.05, 0.1, -0.04, 0.2, 0.3, 0.1))
    w = (226.0, 227.0, 225.0, 226.0)

    world = World(af)
    world.X, world.w, world.landed = X, w, False
    out["plant_period_us"] = _per_call_us(lambda: world.advance(w, (0.0, 0.0, 0.0)), n)
    moderate = World(af, config=worldconfig.load("moderate"), seed=1)
    moderate.X, moderate.w, moderate.landed = X, w, False
    out["plant_period_moderate_us"] = _per_call_us(lambda: moderate.advance(w), n)
    est = StateFilter(af)
    est.update(X, w, CONTROL_PERIOD_S)
    out["state_filter_us"] = _per_call_us(lambda: est.update(X, w, CONTROL_PERIOD_S), n)
    ctl = Cascade(af)
    ctl.reset(X)
    out["controller_step_us"] = _per_call_us(lambda: ctl.update(X, w, (1.0, 2.0, 3.0), None, CONTROL_PERIOD_S), n)
    out.update(estimator_costs(af, X, w, n))
    if work_only:
        return out
    sample = wire.StateSample(7, 1.0, X, w, False)
    data = sample.encode()
    act = wire.ActuatorCommand(7, 1.0, w, True)
    adata = act.encode()
    out["codec_us"] = {
        "state_encode": _per_call_us(lambda: wire.StateSample(7, 1.0, X, w, False).encode(), n),
        "state_decode": _per_call_us(lambda: wire.StateSample.decode(data), n),
        "actuator_encode": _per_call_us(lambda: wire.ActuatorCommand(7, 1.0, w, True).encode(), n),
        "actuator_decode": _per_call_us(lambda: wire.ActuatorCommand.decode(adata), n),
    }
    t_end = 12.0 if quick else 28.0
    for world_name in ("calm", "moderate"):
        cfg = worldconfig.load(world_name)
        fly(scenario("helix"), cfg, 1, t_end=0.5)  # warm-up (caches, first calls)
        t0 = time.perf_counter()
        f = fly(scenario("helix"), cfg, 1, t_end=t_end)
        wall = time.perf_counter() - t0
        out[f"in_process_helix_{world_name}_rtf"] = float(f.t[-1]) / wall
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sil_tools.bench_hot")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--work", action="store_true", help="only the compiled work of one period")
    a = p.parse_args(argv)
    print(json.dumps(measure(a.quick, a.work)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
