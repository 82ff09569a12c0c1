"""World configuration: which disturbances are on and how big (loaded from a world TOML).

Shipped worlds live in ``simulator/worlds/`` (``calm``: the paper's world; ``moderate``: the
lab's disturbance profile, each default with its source). CLI flags override single fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from sil_contract.airframe import read_toml
from simulator.sensors import NoiseSigma
from simulator.wind import W20, Gust

DEFAULT_WORLD = "calm"


class WorldError(ValueError):
    """A world file or flag that cannot be used."""


@dataclass(frozen=True)
class WorldConfig:
    name: str = "calm"
    noise: NoiseSigma = field(default_factory=NoiseSigma)  # all zero = off
    wind_mean: tuple = (0.0, 0.0, 0.0)  # NWU [m/s]
    w20: float = 0.0  # Dryden intensity: wind speed at 20 ft [m/s]; 0 = no turbulence
    turbulence_altitude: float = 3.0  # altitude for the Dryden scale lengths [m]
    gust: Gust | None = None
    tau_m: float = 0.0  # motor time constant [s]; 0 = instantaneous

    def with_overrides(self, noise: bool | None = None, wind_ned: tuple | None = None,
                       turbulence: float | None = None, tau_m: float | None = None) -> "WorldConfig":
        c = self
        if noise is False:
            c = replace(c, noise=NoiseSigma())
        elif noise is True and not c.noise.enabled:
            c = replace(c, noise=load("moderate").noise)
        if wind_ned is not None:
            c = replace(c, wind_mean=ned_to_nwu(wind_ned))
        if turbulence is not None:
            c = replace(c, w20=turbulence)
        if tau_m is not None:
            c = replace(c, tau_m=tau_m)
        return c


def ned_to_nwu(v) -> tuple:
    return (float(v[0]), -float(v[1]), -float(v[2]))


def turbulence_w20(value) -> float:
    """A MIL-F-8785C intensity name or a W20 [m/s] -> W20 [m/s]."""
    if isinstance(value, str):
        if value.lower() in W20:
            return W20[value.lower()]
        try:
            value = float(value)
        except ValueError:
            raise WorldError(f"turbulence must be one of {', '.join(W20)} or a W20 in m/s, "
                             f"got {value!r}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 <= value < 100):
        raise WorldError(f"turbulence W20 must be 0..100 m/s, got {value!r}")
    return float(value)


def _num(section: dict, key: str, default: float, where: str, lo: float = 0.0) -> float:
    v = section.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < lo:
        raise WorldError(f"world {where}: {key} must be a finite number >= {lo:g}, got {v!r}")
    return float(v)


def _vec(section: dict, key: str, where: str) -> tuple:
    v = section.get(key, [0.0, 0.0, 0.0])
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
                       and abs(a) < 100 for a in v)):
        raise WorldError(f"world {where}: {key} must be 3 numbers [m/s] below 100, got {v!r}")
    return ned_to_nwu(v)


_SECTIONS = {"world": {"name"}, "noise": {"enabled", "sigma_pos", "sigma_vel", "sigma_att", "sigma_rate"},
             "wind": {"mean_ned", "turbulence", "altitude"},
             "gust": {"enabled", "start", "duration", "amplitude_ned"}, "motors": {"tau_m"}}


def from_mapping(data: dict, label: str = "custom") -> WorldConfig:
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise WorldError(f"world {label!r}: unknown section(s) {', '.join(unknown)}")
    for sec, keys in _SECTIONS.items():
        s = data.get(sec, {})
        if not isinstance(s, dict):
            raise WorldError(f"world {label!r}: [{sec}] must be a table")
        bad = sorted(set(s) - keys)
        if bad:
            raise WorldError(f"world {label!r}: unknown key(s) in [{sec}]: {', '.join(bad)}")
    n, w, g, m = (data.get(k, {}) for k in ("noise", "wind", "gust", "motors"))
    noise = NoiseSigma()
    if n.get("enabled", False):
        noise = NoiseSigma(*(_num(n, f"sigma_{k}", 0.0, label) for k in ("pos", "vel", "att", "rate")))
    gust = None
    if g.get("enabled", False):
        gust = Gust(_num(g, "start", 0.0, label), _num(g, "duration", 1.0, label),
                    _vec(g, "amplitude_ned", label))
    return WorldConfig(
        name=str(data.get("world", {}).get("name", label)), noise=noise,
        wind_mean=_vec(w, "mean_ned", label), w20=turbulence_w20(w.get("turbulence", "none")),
        turbulence_altitude=_num(w, "altitude", 3.0, label), gust=gust,
        tau_m=_num(m, "tau_m", 0.0, label))


def load(path: str | Path | None = None) -> WorldConfig:
    """A world TOML file, or a shipped name (``calm``, ``moderate``); None = calm."""
    data, label = read_toml(path, "simulator.worlds", DEFAULT_WORLD, "world", WorldError)
    return from_mapping(data, label)
