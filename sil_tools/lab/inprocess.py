"""The in-process lockstep loop: the same World and FlightStack code, no Zenoh, no processes.

One exchange per control period in the simulator's order (``simulator.__main__``): the world
measures (noise), the sample goes through the wire codec (floats round-trip bit-exactly, so
this is what the autopilot process decodes), the flight stack answers, the world advances.
The two-process stack gives the same trajectory for the same seed
(tests/test_lab.py::test_in_process_loop_reproduces_the_two_process_stack).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.guidance.commander import Commander
from autopilot.control import registry
from autopilot.flight import FlightStack
from sil_contract import bus
from sil_contract.airframe import Airframe
from autopilot.guidance.scripted import pilot
from autopilot.guidance.trajectories import T0, Scenario
from simulator.world import World
from simulator.worldconfig import WorldConfig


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

    @property
    def pos(self) -> np.ndarray:
        return self.X[:, [0, 2, 4]]


def fly(scenario: Scenario, config: WorldConfig | None = None, seed: int = 0,
        controller: str = "backstepping", plant: Airframe | None = None,
        nominal: Airframe | None = None, t_end: float | None = None,
        control_rate: float = 250.0, physics_rate: float = 1000.0, limits=None) -> Flight:
    """Fly ``scenario`` in ``config``; the plant may differ from the controller's nominal model.

    ``limits`` (:class:`autopilot.control.cascade.Limits`) replaces the controller's defaults.
    """
    from sil_contract import airframe as airframe_mod
    nominal = nominal or airframe_mod.load()
    plant = plant or nominal
    world = World(plant, physics_rate=physics_rate, control_rate=control_rate,
                  config=config or WorldConfig(), seed=seed)
    ctl = registry.make(controller, nominal)
    if limits is not None:
        ctl.configure(limits=limits)
    stack = FlightStack(Commander(), ctl, script=pilot(scenario))
    end = scenario.t_end if t_end is None else t_end
    n = int(round(end * control_rate))
    t = np.empty(n + 1)
    X = np.empty((n + 1, 12))
    w = np.empty((n + 1, 4))
    ref = np.empty((n + 1, 3))
    for seq in range(n + 1):
        t[seq], X[seq], w[seq] = world.t, world.X, world.w
        ref[seq] = scenario.at(world.t).pos
        if seq == n:
            break
        Xs, ws, landed = world.sense()
        sample = bus.StateSample(seq, world.t, Xs, ws, landed)
        answer = stack.control(bus.StateSample.decode(sample.encode()), 0.0)
        world.advance(answer.w)
        if not all(abs(v) < 1e4 for v in world.X):  # diverged: stop, the judge sees it
            t, X, w, ref = t[:seq + 2], X[:seq + 2], w[:seq + 2], ref[:seq + 2]
            t[-1], X[-1], w[-1], ref[-1] = world.t, world.X, world.w, scenario.at(world.t).pos
            break
    start = world.config.start
    return Flight(t, X, w, ref, nominal.w_min, nominal.w_max, scenario.t0,
                  start is not None and start.airborne)
