"""Every Zenoh key name of the bus, in one place (docs/zenoh.md has the table).

``<id>`` is the vehicle id, 1-based, equal to its MAVLink sysid. Lockstep keys:

- ``sil/<id>/state``      simulator -> autopilot, one ``StateSample`` per control period
- ``sil/<id>/actuators``  autopilot -> simulator, one ``ActuatorCommand`` per sample
- ``sil/<id>/faults``     autopilot -> simulator, the ``FaultCommand`` table
- ``sil/<id>/clock/grant``, ``sil/<id>/clock/held``  the gated clock (``--gated``)
- ``sil/<id>/alive/simulator``, ``sil/<id>/alive/autopilot``  liveliness tokens

Observer keys (never on the lockstep path): ``sil/<id>/truth``, ``sil/<id>/status``,
``sil/<id>/mission``.
"""

from __future__ import annotations

ROOT = "sil"
SIMULATOR, AUTOPILOT = "simulator", "autopilot"  # the liveliness roles
OBSERVED = ("truth", "status", "mission")  # the observer keys' last chunk


def state(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/state"


def actuators(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/actuators"


def faults(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/faults"


def clock_grant(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/clock/grant"


def clock_held(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/clock/held"


def alive(vehicle_id: int, role: str) -> str:
    return f"{ROOT}/{vehicle_id}/alive/{role}"


def truth(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/truth"


def status(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/status"


def mission(vehicle_id: int) -> str:
    return f"{ROOT}/{vehicle_id}/mission"


def every(suffix: str) -> str:
    """The key expression of ``suffix`` for every vehicle: ``every("truth")`` is ``sil/*/truth``."""
    return f"{ROOT}/*/{suffix}"


def vehicle_of(key: str) -> int | None:
    """The vehicle id in a key of this bus (``sil/3/truth`` -> 3), or ``None`` for another key."""
    part = str(key).split("/")
    if len(part) < 3 or part[0] != ROOT or not part[1].isdigit():
        return None
    return int(part[1])


# the raw round-trip benchmark's pair (sil bench: two processes that echo, no vehicle)
BENCH_PING, BENCH_PONG = "bench/ping", "bench/pong"
