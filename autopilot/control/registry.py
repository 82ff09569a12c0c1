"""The flight controllers, by name: the one list every command and tool offers.

Adding a controller: write its module (a class with :class:`~autopilot.control.interface.
Controller`'s attributes and methods) and add it to :data:`CONTROLLERS` here (name ->
module and class); ``--controller NAME``, the lab and the benchmark pick it up.

A controller's module is imported when one is made, not when this list is read: the
command-line tools offer the names without loading (and compiling) every controller's laws.
"""

from __future__ import annotations

import importlib

from autopilot.control.interface import Controller
from sil_contract.airframe import Airframe

CONTROLLERS: dict[str, tuple[str, str]] = {  # name (the class's ``name``) -> (module, class)
    "backstepping": ("autopilot.control.cascade", "BacksteppingCascade"),
    "backstepping-paper": ("autopilot.control.cascade", "PaperCascade"),
    "pid": ("autopilot.control.pid", "PidCascade"),
    "px4": ("autopilot.control.px4", "Px4Baseline"),
}
NAMES: tuple[str, ...] = tuple(CONTROLLERS)
DEFAULT = "backstepping"


def controller_class(name: str) -> type:
    """The class of controller ``name``; ValueError with the list for an unknown name."""
    try:
        module, cls = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r} (one of {', '.join(NAMES)})") from None
    return getattr(importlib.import_module(module), cls)


def make(name: str, airframe: Airframe) -> Controller:
    """A new controller ``name`` flying with the nominal model ``airframe``."""
    return controller_class(name)(airframe)
