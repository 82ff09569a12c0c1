"""The flight controllers, by name: the one list every command and tool offers.

Adding a controller: write its module (a class with :class:`~autopilot.control.interface.
Controller`'s attributes and methods) and add it here; ``--controller NAME``, the lab and
the benchmark pick it up from :data:`CONTROLLERS`.
"""

from __future__ import annotations

from autopilot.control.cascade import BacksteppingCascade
from autopilot.control.interface import Controller
from autopilot.control.pid import PidCascade
from sil_contract.airframe import Airframe

CONTROLLERS: dict[str, type] = {c.name: c for c in (BacksteppingCascade, PidCascade)}
NAMES: tuple[str, ...] = tuple(CONTROLLERS)
DEFAULT = BacksteppingCascade.name


def make(name: str, airframe: Airframe) -> Controller:
    """A new controller ``name`` flying with the nominal model ``airframe``."""
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r} (one of {', '.join(NAMES)})") from None
    return cls(airframe)
