"""``sil warm``: compile the hot path once and cache it (sil_runtime.jit).

Flies a fraction of a second of the in-process loop with every controller in a world with
every disturbance on, so every compiled kernel the processes use is compiled with the types
they use it with, and written to the cache. ``make install`` and the docker image run it;
``sil up`` runs it when the cache is cold. Without numba (or with ``SIL_JIT=0``) it does
nothing.
"""

from __future__ import annotations

import time

from sil_runtime import jit


def warm() -> float:
    """Compile and cache every kernel; returns the wall seconds it took."""
    t0 = time.monotonic()
    if not jit.ENABLED:
        return 0.0
    from autopilot.control import registry
    from autopilot.guidance.trajectories import scenario
    from sil_tools.lab.inprocess import fly
    from simulator import worldconfig

    for name in registry.NAMES:
        for world in ("calm", "moderate"):
            fly(scenario("helix"), worldconfig.load(world), 0, name, t_end=0.3)
            fly(scenario("line"), worldconfig.load(world), 0, name, t_end=0.3)
    jit.mark_warm()
    return time.monotonic() - t0


def register(sub) -> None:
    p = sub.add_parser("warm", help="compile the hot path (numba) once and cache it",
                       description=__doc__)
    p.set_defaults(run=main)


def main(args) -> int:
    if not jit.ENABLED:
        print(f"sil warm: nothing to compile: {jit.summary()}")
        return 0
    s = warm()
    print(f"sil warm: {jit.summary()}; ready in {s:.1f} s")
    return 0
