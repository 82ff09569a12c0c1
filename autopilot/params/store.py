"""Parameter values: validation, bytewise encoding, atomic persistence (pure, no sockets).

:class:`ParamStore` holds the values of the table (:mod:`autopilot.params.table`), refuses
what the table does not allow (type, range, NaN, read-only) without changing anything, and
saves accepted values to a JSON file atomically (:func:`autopilot.persist.atomic_write_json`:
a crash at any point leaves either the old file or the new one, never a torn one). Only
values that differ from their defaults are saved.
"""

from __future__ import annotations

import json
import logging
import math
import struct
from pathlib import Path

from autopilot.params.spec import INT32, ParamDef
from autopilot.params.table import BY_NAME, PARAMS, ParamError
from autopilot.params.table import defaults as table_defaults
from autopilot.persist import atomic_write_json
from sil_contract import airframe

log = logging.getLogger("autopilot.params")


# --- bytewise encoding (PX4: an int32 travels in the float's four bytes) -----------------

def encode_value(p: ParamDef, value: float) -> float:
    """The PARAM_VALUE.param_value float for ``value``."""
    if p.type == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_value(param_type: int, wire: float) -> float | int:
    """A PARAM_SET.param_value as the number it means for ``param_type``."""
    if param_type == INT32:
        return struct.unpack("<i", struct.pack("<f", wire))[0]
    return float(wire)


class ParamStore:
    """Current values of :data:`PARAMS`, optionally persisted to ``path`` (JSON)."""

    def __init__(self, path: str | Path | None = None, defaults: dict | None = None):
        """``defaults``: :func:`autopilot.params.table.defaults` of the airframe flown (the
        MDL_* defaults are the airframe's); None = the shipped airframe's, sysid 1."""
        self.defs: tuple[ParamDef, ...] = PARAMS
        self.index = {p.name: i for i, p in enumerate(PARAMS)}
        self.defaults: dict[str, float] = dict(defaults if defaults is not None
                                               else table_defaults(airframe.load()))
        self.values: dict[str, float] = dict(self.defaults)
        self.path = Path(path) if path else None
        self.load_warnings: list[str] = []
        if self.path and self.path.exists():
            self._load()

    def __len__(self) -> int:
        return len(self.defs)

    def get(self, name: str) -> float:
        return self.values[name]

    def check(self, name: str, value, param_type: int | None = None) -> float | int:
        """The value to store for a set of ``name`` to ``value``, or :class:`ParamError`."""
        p = BY_NAME.get(name)
        if p is None:
            raise ParamError(f"Param {name}: unknown")
        if p.readonly:
            raise ParamError(f"Param {name}: read-only")
        if param_type is not None and param_type != p.type:
            want = "INT32" if p.type == INT32 else "REAL32"
            raise ParamError(f"Param {name}: wrong type {param_type}, is {want}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParamError(f"Param {name}: {value!r} is not a finite number")
        if p.type == INT32:
            if value != int(value):
                raise ParamError(f"Param {name}: {value!r} is not an integer")
            value = int(value)
        else:
            value = float(value)
        if not p.lo <= value <= p.hi:
            raise ParamError(f"{name} {value:g} out of range {p.lo:g}..{p.hi:g}")  # one STATUSTEXT
        if p.values is not None and value not in p.values:
            raise ParamError(f"{name} {value:g} not one of {', '.join(f'{v:g}' for v in p.values)}")
        return value

    def set_many(self, changes: dict, validate=None) -> None:
        """Set several values at once, all or nothing; ``validate(values)`` may refuse."""
        new = dict(self.values)
        for name, value in changes.items():
            new[name] = self.check(name, value)
        if validate is not None:
            validate(new)  # raises ParamError: nothing changed
        self.values = new
        self.save()

    def save(self) -> None:
        if self.path is None:
            return
        changed = {p.name: self.values[p.name] for p in self.defs
                   if not p.readonly and self.values[p.name] != self.defaults[p.name]}
        atomic_write_json(self.path, {"format": "sil-quad params 1", "values": changed})

    def _load(self) -> None:
        try:
            data = json.loads(self.path.read_text())
            values = data["values"]
            if not isinstance(values, dict):
                raise ValueError("'values' is not an object")
        except (OSError, ValueError, KeyError, TypeError) as e:
            self.load_warnings.append(f"parameter file {self.path} unreadable ({e}): defaults used")
            return
        for name, value in values.items():
            try:
                self.values[name] = self.check(name, value)
            except ParamError as e:
                self.load_warnings.append(f"parameter file {self.path}: {e}: ignored")
