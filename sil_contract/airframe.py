"""Airframe: the paper's model parameters plus motor limits, as data (loaded from TOML).

The plant (``simulator``) and the controller's nominal model (``autopilot``) both read an
:class:`Airframe`; by default they read the same file, so the controller's model is exact.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

DEFAULT_AIRFRAME = "os4"

# Airframe.vector: the parameters as one tuple of floats, in this order (the compiled hot
# path reads P[M], P[B], ...; sil_runtime.jit). Derived values are computed once, in Python.
(M, L, B, D, IX, IY, IZ, JR, CDX, CDY, CDZ, CAX, CAY, CAZ, W_MIN, W_MAX, G,
 THRUST_MAX, COM_X, COM_Y) = range(20)
VECTOR_TYPE = "UniTuple(float64, 20)"  # its numba type, for the kernels' signatures


class AirframeError(ValueError):
    """An airframe file that cannot be read or describes an impossible vehicle."""


@dataclass(frozen=True)
class Airframe:
    """Quadrotor parameters (docs/model.md "Plant"), SI units throughout."""

    name: str
    m: float  # mass [kg]
    l: float  # arm length, rotor axis to centre of mass [m]
    b: float  # thrust coefficient: thrust = b w^2 [N s^2]
    d: float  # reaction-torque coefficient: torque = d w^2 [N m s^2]
    Ix: float  # roll inertia [kg m^2]
    Iy: float  # pitch inertia [kg m^2]
    Iz: float  # yaw inertia [kg m^2]
    Jr: float  # rotor inertia (gyroscopic effect, eq. 12) [kg m^2]
    Cdx: float  # translational drag, x (eq. 5) [N s/m]
    Cdy: float  # translational drag, y [N s/m]
    Cdz: float  # translational drag, z [N s/m]
    Cax: float  # aerodynamic friction torque, roll (eq. 11) [N m s^2]
    Cay: float  # aerodynamic friction torque, pitch [N m s^2]
    Caz: float  # aerodynamic friction torque, yaw [N m s^2]
    w_min: float  # slowest rotor speed while armed (idle) [rad/s]
    w_max: float  # fastest rotor speed [rad/s]
    g: float = 9.81  # gravity [m/s^2]
    # centre of mass offset from the rotors' centre, body x (front) / y (left) [m]; a plant
    # property (simulator/plant.py): the autopilot's nominal model keeps 0
    com_x: float = 0.0
    com_y: float = 0.0

    @property
    def w_hover(self) -> float:
        """Rotor speed that holds the vehicle level in hover [rad/s]."""
        return math.sqrt(self.m * self.g / (4.0 * self.b))

    @property
    def thrust_max(self) -> float:
        """Total thrust with every rotor at w_max [N]."""
        return 4.0 * self.b * self.w_max ** 2

    @property
    def thrust_min(self) -> float:
        """Total thrust with every rotor at w_min (armed idle) [N]."""
        return 4.0 * self.b * self.w_min ** 2

    @functools.cached_property
    def vector(self) -> tuple:
        """The parameters as floats in the order of the index constants (``P[M]`` = m, ...)."""
        return tuple(float(v) for v in (
            self.m, self.l, self.b, self.d, self.Ix, self.Iy, self.Iz, self.Jr, self.Cdx,
            self.Cdy, self.Cdz, self.Cax, self.Cay, self.Caz, self.w_min, self.w_max, self.g,
            self.thrust_max, self.com_x, self.com_y))

    def validate(self) -> "Airframe":
        """Raise :class:`AirframeError` unless this vehicle can fly; return self."""
        for f in dataclasses.fields(self):
            if f.name == "name":
                continue
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise AirframeError(f"airframe {self.name!r}: {f.name} must be a finite number, got {v!r}")
        for key in ("m", "l", "b", "d", "Ix", "Iy", "Iz", "g", "w_max"):
            if getattr(self, key) <= 0:
                raise AirframeError(f"airframe {self.name!r}: {key} must be > 0, got {getattr(self, key)}")
        for key in ("Jr", "Cdx", "Cdy", "Cdz", "Cax", "Cay", "Caz", "w_min"):
            if getattr(self, key) < 0:
                raise AirframeError(f"airframe {self.name!r}: {key} must be >= 0, got {getattr(self, key)}")
        if math.hypot(self.com_x, self.com_y) >= 0.5 * self.l:
            raise AirframeError(f"airframe {self.name!r}: centre of mass offset "
                                f"({self.com_x:g}, {self.com_y:g}) m must stay within l/2 = {0.5 * self.l:g} m")
        if self.w_max <= self.w_hover * 1.05:
            raise AirframeError(
                f"airframe {self.name!r}: w_max {self.w_max:g} rad/s cannot lift the vehicle "
                f"(hover needs {self.w_hover:.1f} rad/s, w_max must exceed it by 5 %)")
        if self.w_min >= self.w_hover:
            raise AirframeError(
                f"airframe {self.name!r}: w_min {self.w_min:g} rad/s is not below hover "
                f"({self.w_hover:.1f} rad/s): the vehicle could never descend")
        return self


def _field_names() -> set[str]:
    return {f.name for f in dataclasses.fields(Airframe)}


def from_mapping(data: dict, name: str = "custom") -> Airframe:
    """Build and validate an :class:`Airframe` from a TOML-like mapping."""
    known = _field_names()
    unknown = sorted(set(data) - known)
    if unknown:
        raise AirframeError(f"airframe {name!r}: unknown key(s) {', '.join(unknown)}")
    values = dict(data)
    values.setdefault("name", name)
    missing = sorted(k for k in known - set(values) if k not in ("g", "com_x", "com_y"))
    if missing:
        raise AirframeError(f"airframe {name!r}: missing key(s) {', '.join(missing)}")
    return Airframe(**values).validate()


def read_toml(path: str | Path | None, package: str, default: str, what: str,
              error: type[ValueError]) -> tuple[dict, str]:
    """A TOML file, or a shipped one by name from ``package``; returns (data, label).

    Shared by airframes and worlds: ``None`` or a bare name (no "/", no ".toml") is shipped.
    Every failure raises ``error`` with a one-line message.
    """
    if path is None or (isinstance(path, str) and "/" not in path and not path.endswith(".toml")):
        name = path or default
        res = resources.files(package) / f"{name}.toml"
        if not res.is_file():
            shipped = sorted(r.name[:-5] for r in resources.files(package).iterdir()
                             if r.name.endswith(".toml"))
            raise error(f"no shipped {what} named {name!r} ({', '.join(shipped)})")
        text, label = res.read_text(encoding="utf-8"), name
    else:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as e:
            raise error(f"cannot read {what} file {str(p)!r}: {e.strerror}") from None
        label = p.stem
    try:
        return tomllib.loads(text), label
    except tomllib.TOMLDecodeError as e:
        raise error(f"{what} file {label!r} is not valid TOML: {e}") from None


def load(path: str | Path | None = None) -> Airframe:
    """Load an airframe TOML file; ``None`` (or a shipped name like "os4") loads a default."""
    data, label = read_toml(path, "sil_contract.airframes", DEFAULT_AIRFRAME, "airframe", AirframeError)
    section = data.get("airframe", data)
    if not isinstance(section, dict):
        raise AirframeError(f"airframe file {label!r}: [airframe] must be a table")
    return from_mapping(section, name=str(section.get("name", label)))
