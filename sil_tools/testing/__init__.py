"""Testing missions against the SIL stack: the pytest plugin and what it is built from.

``plugin`` (the pytest11 entry point ``sil``: fixtures, marker, options, failure reports),
``stack`` (processes on leased ports, their logs), ``vehicle`` (a ground station on the
gcs_scripts' client, mavclient, waiting in sim time), ``gcs`` (a raw pymavlink ground station
for protocol-level tests), ``truth`` (the simulator's ground truth as a series, with
assertions), ``waits`` (sim-time budgets and their wall-clock safety nets), ``ports`` (port
leases that parallel workers never share). docs/testing.md.
"""

import importlib
import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink loads (the stacks speak MAVLink 2)

_HOMES = {"AttachedStack": "stack", "SilUsageError": "stack", "Stack": "stack", "StackConfig": "stack",
          "TruthSample": "truth", "TruthSeries": "truth", "TruthSkipped": "truth", "Vehicle": "vehicle",
          "FlightFailed": "waits", "Gcs": "gcs", "SilHang": "waits", "SilTimeout": "waits", "Timing": "waits"}
__all__ = sorted(_HOMES)


def __getattr__(name: str):
    # the public names load on first use, so the pytest plugin (a submodule) stays light at
    # pytest's start-up; every name lives in the submodule _HOMES gives
    if name in _HOMES:
        return getattr(importlib.import_module(f"sil_tools.testing.{_HOMES[name]}"), name)
    raise AttributeError(f"module 'sil_tools.testing' has no attribute {name!r}")
