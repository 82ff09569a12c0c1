"""A tunable declared once: a dataclass field that is also a MAVLink parameter.

    @dataclass(frozen=True)
    class Gains:
        Cz1: float = param("BS_CZ1", 3.0, 0.01, 200.0, "1/s", "altitude: position-error gain C1")

The field's default *is* the parameter's default (converted to the field's unit by
``to_field``, e.g. degrees to radians), so a default is written in one place; the MAVLink
table (:mod:`autopilot.params.table`) and the table in ``docs/mavlink.md`` are generated
from these declarations, and :func:`values_to` turns parameter values back into the
dataclass (the typed configure step). Imports nothing of the autopilot: every layer can
declare its own tunables.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamDef:
    """One MAVLink parameter: what PARAM_VALUE carries and what a PARAM_SET may change."""

    name: str  # at most 16 characters (PARAM_VALUE.param_id)
    type: int  # REAL32 or INT32
    default: float | None  # in the parameter's unit; None = taken from the airframe (MDL_*)
    lo: float = -math.inf  # inclusive range, parameter unit
    hi: float = math.inf
    unit: str = ""  # e.g. "m/s", "deg"; "" = dimensionless
    doc: str = ""  # meaning
    readonly: bool = False  # reported, never set over MAVLink
    to_field: Callable[[float], Any] | None = None  # parameter value -> field value (None: as is)
    field: str | None = None  # the dataclass field it sets (filled in by :func:`declared`)
    values: tuple | None = None  # the only values allowed (an INT32 enum with gaps), None = any in range

    def field_value(self, value: float) -> Any:
        if self.to_field is not None:
            return self.to_field(value)
        return int(value) if self.type == INT32 else float(value)


def param(name: str, default: float, lo: float, hi: float, unit: str, doc: str, *,
          integer: bool = False, to_field: Callable[[float], Any] | None = None,
          readonly: bool = False, values: tuple | None = None):
    """A dataclass field declared as the MAVLink parameter ``name`` (see the module doc).
    ``values``: the allowed values of an enum whose numbering has gaps (PX4's
    ``COM_LOW_BAT_ACT`` has 0, 2, 3); ``lo``/``hi`` still bound it."""
    spec = ParamDef(name, INT32 if integer else REAL32, int(default) if integer else float(default),
                    lo, hi, unit, doc, readonly, to_field, values=tuple(values) if values else None)
    return dataclasses.field(default=spec.field_value(spec.default), metadata={"param": spec})


def declared(cls) -> tuple[ParamDef, ...]:
    """The parameters ``cls``'s fields declare, in field order, each bound to its field."""
    return tuple(dataclasses.replace(f.metadata["param"], field=f.name)
                 for f in dataclasses.fields(cls) if "param" in f.metadata)


def values_to(obj, values: dict):
    """``obj`` (a dataclass instance) with every declared field set from ``values`` by name."""
    return dataclasses.replace(obj, **{p.field: p.field_value(values[p.name]) for p in declared(type(obj))})
