"""Testing missions against the SIL stack: the pytest plugin and what it is built from.

``plugin`` (the pytest11 entry point ``sil``: fixtures, marker, options, failure reports),
``stack`` (processes on leased ports, their logs), ``vehicle`` (a ground station on the
gcs_scripts' client, mavclient, waiting in sim time), ``truth`` (the simulator's ground truth
as a series, with assertions), ``waits`` (sim-time budgets and their wall-clock safety
nets), ``ports`` (port leases that parallel workers never share). docs/testing.md.
"""

from sil_tools.testing.stack import AttachedStack, SilUsageError, Stack, StackConfig
from sil_tools.testing.truth import TruthSample, TruthSeries, TruthSkipped
from sil_tools.testing.vehicle import Vehicle
from sil_tools.testing.waits import FlightFailed, SilHang, SilTimeout, Timing

__all__ = ["AttachedStack", "FlightFailed", "SilHang", "SilTimeout", "SilUsageError", "Stack",
           "StackConfig", "Timing", "TruthSample", "TruthSeries", "TruthSkipped", "Vehicle"]
