"""The value types of the run options: each one parses a command-line word and formats a value
back into the same word, so a configuration round-trips through a command line unchanged.

A bad word raises :class:`ValueError` with a message fit for a one-line error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

from sil_runtime import placement


class OptionError(Exception):
    """A bad run option or value, found without starting a process: one line for the user."""


class CliError(Exception):
    """A user error of a command (bad combination of options): printed as one line, exit code 2."""


@dataclass(frozen=True)
class Value:
    """One option type: ``parse(text) -> value`` (raises ValueError) and ``format(value) -> text``."""

    name: str  # what argparse calls the type in its messages
    parse: Callable[[str], Any]
    format: Callable[[Any], str] = str


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"must be a finite number >= 0, got {text!r}")
    return v


def _positive(text: str) -> float:
    v = _number(text)
    if v <= 0:
        raise ValueError(f"must be > 0, got {text!r}")
    return v


def whole(lo: int, hi: int, what: str = "value") -> Value:
    """A whole number ``lo..hi``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise ValueError(f"{what} must be a whole number, got {text!r}") from None
        if not lo <= v <= hi:
            raise ValueError(f"{what} must be {lo}..{hi}, got {v}")
        return v
    return Value(what.replace(" ", "_"), parse)


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"not a whole number: {text!r}") from None


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"expected LAT,LON,ALT (degrees, degrees, m AMSL), got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 10000):
        raise ValueError(f"home out of range: {text!r}")
    return lat, lon, alt


def _wind_ned(text: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(a) for a in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(abs(a) < 100 for a in v):
        raise ValueError(f"expected N,E,D air velocity in m/s (each below 100), got {text!r}")
    return v


def _cpus(text: str) -> frozenset[int]:
    try:
        return placement.parse_cpus(text)
    except placement.PlacementError as e:
        raise ValueError(str(e)) from None


def _float(v) -> str:
    """The shortest word that parses back to exactly ``v`` (1.0 -> "1", 0.25 -> "0.25")."""
    text = repr(float(v))
    return text[:-2] if text.endswith(".0") else text


def _csv(v) -> str:
    return ",".join(_float(x) for x in v)


TEXT = Value("text", str)
FLOAT = Value("non_negative_float", _number, _float)  # finite, >= 0
POSITIVE = Value("positive_float", _positive, _float)  # finite, > 0
INT = Value("int", _integer)
PORT = whole(0, 65535, "port")
VEHICLE_ID = whole(1, 254, "vehicle id (MAVLink sysid)")
HOME = Value("home", _home, _csv)  # LAT,LON,ALT
WIND = Value("wind", _wind_ned, _csv)  # N,E,D
CPUS = Value("cpu_list", _cpus, lambda v: placement.format_cpus(v))
