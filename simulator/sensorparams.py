"""The sensor models' parameters: declared once, as dataclass fields with range and unit.

``spec(default, lo, hi, unit, doc)`` declares a field of a sensor's parameter dataclass
(:class:`simulator.imu.ImuParams`, ...); :func:`parse` reads a world file's section into it
(a number, or a list of 3 for a tuple default), refusing unknown keys and values out of
range with a :class:`ValueError` that names them. The campaign can disperse any of them
by its key in the world file (``[imu] gyro_noise_density``, ...).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, field, fields


def spec(default, lo: float, hi: float, unit: str, doc: str):
    return field(default=default, metadata={"lo": lo, "hi": hi, "unit": unit, "doc": doc})


def keys(cls) -> set:
    return {f.name for f in fields(cls)}


def _ok(v, lo: float, hi: float) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            and lo <= v <= hi)


def parse(cls, section: dict, where: str):
    """``cls`` from a TOML table; raises ValueError for an unknown key or a bad value."""
    bad = sorted(set(section) - keys(cls))
    if bad:
        raise ValueError(f"{where}: unknown key(s) {', '.join(bad)}")
    out = {}
    for f in fields(cls):
        if f.name not in section:
            continue
        v, m = section[f.name], f.metadata
        d = f.default if f.default is not MISSING else None
        if isinstance(d, tuple):
            if not (isinstance(v, list) and len(v) == len(d) and all(_ok(a, m["lo"], m["hi"]) for a in v)):
                raise ValueError(f"{where}: {f.name} must be {len(d)} numbers in {m['lo']:g}..{m['hi']:g} "
                                 f"[{m['unit']}], got {v!r}")
            out[f.name] = tuple(float(a) for a in v)
        elif isinstance(d, int) and not isinstance(d, bool) and not isinstance(d, float):
            if not (isinstance(v, int) and not isinstance(v, bool) and m["lo"] <= v <= m["hi"]):
                raise ValueError(f"{where}: {f.name} must be a whole number in {m['lo']:g}..{m['hi']:g}, "
                                 f"got {v!r}")
            out[f.name] = int(v)
        else:
            if not _ok(v, m["lo"], m["hi"]):
                raise ValueError(f"{where}: {f.name} must be a number in {m['lo']:g}..{m['hi']:g} "
                                 f"[{m['unit']}], got {v!r}")
            out[f.name] = float(v)
    return cls(**out)


def table(cls) -> list[tuple]:
    """(key, default, unit, doc) of every parameter: docs/sensors.md's tables."""
    return [(f.name, f.default, f.metadata["unit"], f.metadata["doc"]) for f in fields(cls)]
