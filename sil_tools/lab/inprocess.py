"""The in-process lockstep loop: the same World and FlightStack code, no Zenoh, no processes.

One exchange per control period in the simulator's order (``simulator.process``): the world
measures (noise; with ``estimator="ekf"`` its sensor models' frame and no state), the sample
goes through the wire codec (floats round-trip bit-exactly, so this is what the autopilot
process decodes), the flight stack answers (on the EKF with ``"ekf"``), the world advances.
The two-process stack gives the same trajectory for the same seed
(tests/test_lab.py::test_in_process_loop_reproduces_the_two_process_stack).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.guidance.commander import Commander
from autopilot.control import registry
from autopilot.flight import FlightStack
from autopilot.navigation import Navigation
from sil_contract.bus import wire
from sil_contract.airframe import Airframe
from sil_contract.runconfig import CONTROL_RATE_HZ, PHYSICS_RATE_HZ
from autopilot.guidance.scripted import pilot
from autopilot.guidance.trajectories import T0, Scenario
from simulator.world import World
from simulator.worldconfig import WorldConfig


_LIMIT = 1e4  # |state entry| at which a flight counts as diverged
CONVERGE_MAX_S = 60.0  # sim time an estimator gets to allow arming before the flight fails


@dataclass
class Flight:
    """One flight, sampled every control period (judge from truth, never from the sample)."""

    t: np.ndarray  # sim time [s], shape (N,)
    X: np.ndarray  # true paper state, (N, 12)
    w: np.ndarray  # rotor speeds acting, (N, 4) [rad/s]
    ref: np.ndarray  # desired position NWU, (N, 3) [m]
    w_min: float  # motor limits, for the saturation measure [rad/s]
    w_max: float
    t0: float = T0  # sim time the scenario proper started [s]
    airborne_start: bool = False  # the world started the vehicle in the air
    epoch: float = 0.0  # world sim time at which the flight's (the scenario's) clock reads 0 [s]

    @property
    def pos(self) -> np.ndarray:
        return self.X[:, [0, 2, 4]]


def fly(scenario: Scenario, config: WorldConfig | None = None, seed: int = 0,
        controller: str = "backstepping", plant: Airframe | None = None,
        nominal: Airframe | None = None, t_end: float | None = None,
        control_rate: float = CONTROL_RATE_HZ, physics_rate: float = PHYSICS_RATE_HZ, limits=None,
        estimator: str = "truth", injections: tuple = (), observe=None) -> Flight:
    """Fly ``scenario`` in ``config``; the plant may differ from the controller's nominal model.

    ``limits`` (:class:`autopilot.control.cascade.Limits`) replaces the controller's defaults.
    ``estimator``: what the controller flies on, ``"truth"`` (the sample's state: the paper's
    reproduction path) or ``"ekf"`` (the autopilot's EKF on the world's sensor models).
    ``injections``: ``(t, FaultCommand)`` pairs handed to the world at the scenario's time ``t``
    (as MAV_CMD_INJECT_FAILURE's table reaches the simulator). On the EKF path the vehicle
    waits on the ground until its estimator converged and the pilot could arm; the flight's
    times are the scenario's (the world's minus that wait, 0 on the truth path). ``observe``:
    called ``observe(t, stack)`` after each control step of the scenario (``stack``: the
    :class:`~autopilot.flight.FlightStack`, e.g. its ``navigation.est``).
    """
    from sil_contract import airframe as airframe_mod
    nominal = nominal or airframe_mod.load()
    plant = plant or nominal
    world = World(plant, physics_rate=physics_rate, control_rate=control_rate,
                  config=config or WorldConfig(), seed=seed, estimator=estimator)
    ctl = registry.make(controller, nominal)
    if limits is not None:
        ctl.configure(limits=limits)
    script = pilot(scenario)
    stack = FlightStack(Commander(), ctl, script=script, navigation=Navigation(nominal, estimator))
    pending = sorted(injections, key=lambda i: i[0])
    end = scenario.t_end if t_end is None else t_end
    n = int(round(end * control_rate))
    rows_t, rows_X, rows_w, rows_ref = [], [], [], []  # lists while flying, arrays at the end
    at, sense, advance, control = scenario.at, world.sense, world.advance, stack.control
    encode, decode, below = wire.encode_state, wire.StateSample.decode, _LIMIT.__gt__
    ekf = estimator == "ekf"
    t0 = None  # the world's time the scenario started (the pilot armed): 0 on the truth path
    seq = k = 0  # exchanges, and periods of the scenario
    while True:
        t = world.t
        if t0 is not None:  # times are the scenario's: the world's minus the wait for the estimator
            rows_t.append(t - t0)
            rows_X.append(world.X)
            rows_w.append(world.w)
            rows_ref.append(at(t - t0).pos)
            if k == n:
                break
            while pending and pending[0][0] <= t - t0 + 1e-9:
                world.inject(pending.pop(0)[1])
        elif t > CONVERGE_MAX_S:
            raise RuntimeError(f"the estimator did not allow arming within {CONVERGE_MAX_S:g} s of sim "
                               f"time ({stack.navigation.arm_refusal})")
        X0, w0 = world.X, world.w
        if ekf:
            sample = encode(seq, t, X0, w0, world.landed, sensors=world.sensor_frame(), has_state=False)
        else:
            Xs, ws, landed = sense()
            sample = encode(seq, t, Xs, ws, landed)
        answer = control(decode(sample), 0.0)
        seq += 1
        if t0 is None and script.t_start is not None:  # armed at this sample: the scenario starts
            t0 = script.t_start
            rows_t.append(t - t0)
            rows_X.append(X0)
            rows_w.append(w0)
            rows_ref.append(at(t - t0).pos)
        advance(answer.w)
        if t0 is not None:
            k += 1
            if observe is not None:
                observe(t - t0, stack)
        if not all(map(below, map(abs, world.X))):  # diverged (or NaN): stop, the judge sees it
            rows_t.append(world.t - (t0 or 0.0))
            rows_X.append(world.X)
            rows_w.append(world.w)
            rows_ref.append(at(world.t - (t0 or 0.0)).pos)
            break
    t, X, w, ref = np.array(rows_t), np.array(rows_X, dtype=float), np.array(rows_w, dtype=float), \
        np.array(rows_ref, dtype=float)
    start = world.config.start
    return Flight(t, X, w, ref, nominal.w_min, nominal.w_max, scenario.t0,
                  start is not None and start.airborne, t0 or 0.0)
