"""World configuration: which disturbances are on and how big (loaded from a world TOML).

Shipped worlds live in ``simulator/worlds/`` (``calm``: the paper's world; ``moderate``: the
lab's disturbance profile, each default with its source). CLI flags override single fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from sil_contract.airframe import read_toml
from simulator.faults import HEALTHY, RotorFault, check_efficiency
from simulator import sensorparams
from simulator.sensors import NO_BIAS, NoiseSigma, bias_vector
from simulator.sensorsuite import SensorConfig
from simulator.wind import W20, Gust

DEFAULT_WORLD = "calm"


class WorldError(ValueError):
    """A world file or flag that cannot be used."""


@dataclass(frozen=True)
class Start:
    """Where the plant starts when not resting at the origin: airborne if z > 0."""

    pos: tuple = (0.0, 0.0, 0.0)  # NWU [m]
    att: tuple = (0.0, 0.0, 0.0)  # paper (phi, theta, psi) [rad]

    @property
    def airborne(self) -> bool:
        return self.pos[2] > 0.0


@dataclass(frozen=True)
class WorldConfig:
    name: str = "calm"
    noise: NoiseSigma = field(default_factory=NoiseSigma)  # all zero = off
    wind_mean: tuple = (0.0, 0.0, 0.0)  # NWU [m/s]
    w20: float = 0.0  # Dryden intensity: wind speed at 20 ft [m/s]; 0 = no turbulence
    turbulence_altitude: float = 3.0  # altitude for the Dryden scale lengths [m]
    gust: Gust | None = None
    tau_m: float = 0.0  # motor time constant [s]; 0 = instantaneous
    sensor_bias: tuple = NO_BIAS  # constant error of each sample entry (paper eq. 15 order)
    actuator_ms: float = 0.0  # sample -> rotor command delay [ms] (whole physics steps)
    sensing_ms: float = 0.0  # age of the truth a sample carries [ms] (whole physics steps)
    rotor_efficiency: tuple = HEALTHY  # thrust/torque factor of each rotor (simulator/faults.py)
    fault: RotorFault | None = None  # a rotor failing during the flight
    start: Start | None = None  # None: resting on the ground at the origin
    sensors: SensorConfig = field(default_factory=SensorConfig)  # the sensor models (--estimator ekf)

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


def _vec_any(section: dict, key: str, where: str, unit: str, limit: float) -> tuple:
    v = section.get(key, [0.0, 0.0, 0.0])
    if (not isinstance(v, list) or len(v) != 3
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
                       and abs(a) <= limit for a in v)):
        raise WorldError(f"world {where}: {key} must be 3 numbers [{unit}] within +-{limit:g}, got {v!r}")
    return tuple(float(a) for a in v)


def _frd_to_paper(v: tuple) -> tuple:
    """(roll, pitch, yaw)-like triple in the FRD/NED sense -> the paper's (phi, theta, psi) sense."""
    return (v[0], -v[1], -v[2])


_SECTIONS = {"world": {"name"},
             "noise": {"enabled", "sigma_pos", "sigma_vel", "sigma_att", "sigma_rate",
                       "bias_pos_ned", "bias_vel_ned", "bias_att_deg", "bias_rate_deg_s"},
             "wind": {"mean_ned", "turbulence", "altitude"},
             "gust": {"enabled", "start", "duration", "amplitude_ned"}, "motors": {"tau_m"},
             "latency": {"actuator_ms", "sensing_ms"},
             "rotors": {"efficiency", "fault_rotor", "fault_time", "fault_loss"},
             "initial": {"pos_ned", "attitude_deg"}}
_SENSOR_SECTIONS = {name: f.type for name, f in SensorConfig.__dataclass_fields__.items()}  # imu, baro, gps, mag


def _sensor_config(data: dict, label: str) -> SensorConfig:
    """The [imu], [baro], [gps] and [mag] sections (docs/sensors.md)."""
    from dataclasses import fields
    out = {}
    for f in fields(SensorConfig):
        s = data.get(f.name, {})
        if not isinstance(s, dict):
            raise WorldError(f"world {label!r}: [{f.name}] must be a table")
        try:
            out[f.name] = sensorparams.parse(type(f.default_factory()), s, f"world {label!r}: [{f.name}]")
        except ValueError as e:
            raise WorldError(str(e)) from None
    return SensorConfig(**out)


def from_mapping(data: dict, label: str = "custom") -> WorldConfig:
    unknown = sorted(set(data) - set(_SECTIONS) - set(_SENSOR_SECTIONS))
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
    lat, rot, ini = (data.get(k, {}) for k in ("latency", "rotors", "initial"))
    noise = NoiseSigma()
    if n.get("enabled", False):
        noise = NoiseSigma(*(_num(n, f"sigma_{k}", 0.0, label) for k in ("pos", "vel", "att", "rate")))
    # biases apply whether or not the noise is enabled
    bias = bias_vector(
        pos=ned_to_nwu(_vec_any(n, "bias_pos_ned", label, "m", 10.0)),
        vel=ned_to_nwu(_vec_any(n, "bias_vel_ned", label, "m/s", 10.0)),
        att=tuple(map(math.radians, _frd_to_paper(_vec_any(n, "bias_att_deg", label, "deg", 45.0)))),
        rate=tuple(map(math.radians, _frd_to_paper(_vec_any(n, "bias_rate_deg_s", label, "deg/s", 90.0)))))
    gust = None
    if g.get("enabled", False):
        gust = Gust(_num(g, "start", 0.0, label), _num(g, "duration", 1.0, label),
                    _vec(g, "amplitude_ned", label))
    eff = rot.get("efficiency", list(HEALTHY))
    try:
        eff = check_efficiency(tuple(eff) if isinstance(eff, list) else (eff,))
    except ValueError as e:
        raise WorldError(f"world {label!r}: [rotors] {e}") from None
    fault = None
    fr = rot.get("fault_rotor", 0)
    if isinstance(fr, bool) or fr not in (0, 1, 2, 3, 4):
        raise WorldError(f"world {label!r}: [rotors] fault_rotor must be 0 (none) or 1..4, got {fr!r}")
    if fr:
        loss = _num(rot, "fault_loss", 1.0, label)
        if loss > 1.0:
            raise WorldError(f"world {label!r}: [rotors] fault_loss must be 0..1, got {loss!r}")
        fault = RotorFault(int(fr), _num(rot, "fault_time", 0.0, label), loss)
    start = None
    if ini:
        pos = ned_to_nwu(_vec_any(ini, "pos_ned", label, "m", 1000.0))
        att = _vec_any(ini, "attitude_deg", label, "deg", 180.0)
        if abs(att[0]) >= 90.0 or abs(att[1]) >= 90.0:
            raise WorldError(f"world {label!r}: [initial] roll and pitch must be within +-90 deg, got {list(att)!r}")
        start = Start(pos, tuple(map(math.radians, _frd_to_paper(att))))
    return WorldConfig(
        name=str(data.get("world", {}).get("name", label)), noise=noise,
        wind_mean=_vec(w, "mean_ned", label), w20=turbulence_w20(w.get("turbulence", "none")),
        turbulence_altitude=_num(w, "altitude", 3.0, label), gust=gust,
        tau_m=_num(m, "tau_m", 0.0, label), sensor_bias=bias,
        actuator_ms=_num(lat, "actuator_ms", 0.0, label), sensing_ms=_num(lat, "sensing_ms", 0.0, label),
        rotor_efficiency=eff, fault=fault, start=start, sensors=_sensor_config(data, label))


def load_mapping(path: str | Path | None = None) -> tuple[dict, str]:
    """The raw TOML mapping of a world file or shipped name, and its label."""
    return read_toml(path, "simulator.worlds", DEFAULT_WORLD, "world", WorldError)


def load(path: str | Path | None = None) -> WorldConfig:
    """A world TOML file, or a shipped name (``calm``, ``moderate``); None = calm."""
    data, label = load_mapping(path)
    return from_mapping(data, label)
