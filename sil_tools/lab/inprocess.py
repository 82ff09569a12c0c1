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
from sil_contract.bus import wire
from sil_contract.airframe import Airframe
from sil_contract.runconfig import CONTROL_RATE_HZ, PHYSICS_RATE_HZ
from autopilot.guidance.scripted import pilot
from autopilot.guidance.trajectories import T0, Scenario
from simulator.world import World
from simulator.worldconfig import WorldConfig


_LIMIT = 1e4  # |state entry| at which a flight counts as diverged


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
        control_rate: float = CONTROL_RATE_HZ, physics_rate: float = PHYSICS_RATE_HZ, limits=None) -> Flight:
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
    rows_t, rows_X, rows_w, rows_ref = [], [], [], []  # lists while flying, arrays at the end
    at, sense, advance, control = scenario.at, world.sense, world.advance, stack.control
    encode, decode, below = wire.encode_state, wire.StateSample.decode, _LIMIT.__gt__
    for seq in range(n + 1):
        t = world.t
        rows_t.append(t)
        rows_X.append(world.X)
        rows_w.append(world.w)
        rows_ref.append(at(t).pos)
        if seq == n:
            break
        Xs, ws, landed = sense()
        answer = control(decode(encode(seq, t, Xs, ws, landed)), 0.0)
        advance(answer.w)
        if not all(map(below, map(abs, world.X))):  # diverged (or NaN): stop, the judge sees it
            rows_t.append(world.t)
            rows_X.append(world.X)
            rows_w.append(world.w)
            rows_ref.append(at(world.t).pos)
            break
    t, X, w, ref = np.array(rows_t), np.array(rows_X, dtype=float), np.array(rows_w, dtype=float), \
        np.array(rows_ref, dtype=float)
    start = world.config.start
    return Flight(t, X, w, ref, nominal.w_min, nominal.w_max, scenario.t0,
                  start is not None and start.airborne)
