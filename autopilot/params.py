"""MAVLink parameters: the table, validation, bytewise encoding, atomic persistence.

Pure core (no sockets): :class:`ParamStore` holds the values of the table :data:`PARAMS`,
refuses what the table does not allow (type, range, NaN, read-only) without changing
anything, and saves accepted values to a JSON file atomically (write a temporary file in
the same directory, fsync, rename over the old one, fsync the directory: a crash at any
point leaves either the old file or the new one, never a torn one).
:func:`configure` turns the values into the controller's gains, limits and nominal model
and the commander's settings, all or nothing.

Names: PX4's where PX4 has the same quantity (clients read them: MAVLINK.md "Parameters"),
``BS_*`` for the paper's backstepping gains and filters, ``MDL_*`` for the controller's
nominal model. Units are SI except where PX4 uses degrees (its names, its units).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger("autopilot.params")

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamDef:
    name: str  # at most 16 characters (PARAM_VALUE.param_id)
    type: int  # REAL32 or INT32
    default: float
    lo: float = -math.inf  # inclusive range
    hi: float = math.inf
    doc: str = ""  # meaning and unit
    readonly: bool = False  # reported, never set over MAVLink


def _f(name, default, lo, hi, doc, readonly=False):
    return ParamDef(name, REAL32, float(default), lo, hi, doc, readonly)


def _i(name, default, lo, hi, doc, readonly=False):
    return ParamDef(name, INT32, int(default), lo, hi, doc, readonly)


_GAIN_DOC = "backstepping gain [1/s], paper eqs. 18-37"
PARAMS: tuple[ParamDef, ...] = (
    # the paper's twelve gains (autopilot.control.backstepping.Gains)
    *(_f(f"BS_{k.upper()}", v, 0.01, 200.0, _GAIN_DOC)
      for k, v in (("Cz1", 3.0), ("Cz2", 5.0), ("Cx1", 1.5), ("Cx2", 3.0), ("Cy1", 1.5),
                   ("Cy2", 3.0), ("Cphi1", 12.0), ("Cphi2", 20.0), ("Cth1", 12.0),
                   ("Cth2", 20.0), ("Cpsi1", 4.0), ("Cpsi2", 6.0))),
    # reference model, command filters, limits (autopilot.control.cascade.Limits)
    _f("BS_WN_XY", 1.2, 0.05, 20.0, "reference model natural frequency x/y [rad/s]"),
    _f("BS_WN_Z", 2.0, 0.05, 20.0, "reference model natural frequency z [rad/s]"),
    _f("BS_WN_ATT", 50.0, 1.0, 500.0, "command filter on phi_d, theta_d [rad/s]"),
    _f("BS_WN_YAW", 3.0, 0.1, 100.0, "command filter on psi_d [rad/s]"),
    _f("BS_THR_MIN", 0.1, 0.0, 0.9, "thrust floor as a fraction of m g"),
    _f("BS_TILT_FAC", 2.0, 1.0, 10.0, "cap of 1/(cos theta cos phi) in the altitude law"),
    _f("BS_YAW_HOLD_R", 0.5, 0.0, 100.0, "no face-the-target yaw closer than this [m]"),
    _f("MPC_TILTMAX_AIR", 35.0, 1.0, 80.0, "roll/pitch reference limit [deg]"),
    _f("MPC_XY_VEL_MAX", 2.0, 0.1, 20.0, "horizontal reference speed limit [m/s]"),
    _f("MPC_Z_VEL_MAX_UP", 1.5, 0.1, 10.0, "climb reference speed limit [m/s]"),
    _f("MPC_Z_VEL_MAX_DN", 1.0, 0.1, 10.0, "descent reference speed limit [m/s]"),
    _f("MPC_ACC_HOR_MAX", 3.0, 0.1, 20.0, "horizontal reference acceleration limit [m/s^2]"),
    _f("MPC_ACC_UP_MAX", 3.0, 0.1, 20.0, "vertical reference acceleration limit [m/s^2]"),
    _f("MPC_YAWRAUTO_MAX", 90.0, 1.0, 720.0, "yaw reference rate limit [deg/s]"),
    _f("MPC_XY_CRUISE", 2.0, 0.1, 20.0, "mission cruise speed, capped by MPC_XY_VEL_MAX [m/s]"),
    _f("MPC_LAND_SPEED", 0.7, 0.1, 5.0, "AUTO.LAND descent speed [m/s]"),
    # the controller's nominal model (sil_contract.airframe.Airframe; default = the simulator's)
    _f("MDL_MASS", 0.65, 0.01, 100.0, "nominal mass m [kg]"),
    _f("MDL_ARM_L", 0.23, 0.01, 10.0, "nominal arm length l [m]"),
    _f("MDL_B", 3.13e-5, 1e-9, 1.0, "nominal thrust coefficient b [N s^2]"),
    _f("MDL_D", 7.5e-7, 1e-12, 1.0, "nominal drag coefficient d [N m s^2]"),
    _f("MDL_IX", 7.5e-3, 1e-6, 100.0, "nominal roll inertia [kg m^2]"),
    _f("MDL_IY", 7.5e-3, 1e-6, 100.0, "nominal pitch inertia [kg m^2]"),
    _f("MDL_IZ", 1.3e-2, 1e-6, 100.0, "nominal yaw inertia [kg m^2]"),
    _f("MDL_JR", 6.0e-5, 0.0, 1.0, "nominal rotor inertia [kg m^2]"),
    _f("MDL_CDX", 0.25, 0.0, 100.0, "nominal translational drag x [N s/m]"),
    _f("MDL_CDY", 0.25, 0.0, 100.0, "nominal translational drag y [N s/m]"),
    _f("MDL_CDZ", 0.30, 0.0, 100.0, "nominal translational drag z [N s/m]"),
    _f("MDL_CAX", 1.0e-3, 0.0, 10.0, "nominal friction torque roll [N m s^2]"),
    _f("MDL_CAY", 1.0e-3, 0.0, 10.0, "nominal friction torque pitch [N m s^2]"),
    _f("MDL_CAZ", 1.5e-3, 0.0, 10.0, "nominal friction torque yaw [N m s^2]"),
    _f("MDL_W_MIN", 60.0, 0.0, 5000.0, "armed idle rotor speed [rad/s]"),
    _f("MDL_W_MAX", 330.0, 1.0, 5000.0, "fastest rotor speed [rad/s]"),
    # commander (autopilot.guidance.commander.Settings)
    _f("MIS_TAKEOFF_ALT", 2.5, 0.2, 100.0, "takeoff altitude above home [m]"),
    _f("RTL_RETURN_ALT", 5.0, 0.5, 500.0, "RTL return altitude above home [m] (PX4: 60)"),
    _f("NAV_ACC_RAD", 0.3, 0.05, 50.0, "waypoint acceptance radius [m]"),
    _f("COM_DISARM_LAND", 2.0, 0.0, 30.0, "disarm this long after landing [s]"),
    _f("COM_DISARM_PRFLT", 10.0, 0.0, 300.0, "disarm when armed without takeoff [s]"),
    _f("COM_OF_LOSS_T", 1.0, 0.1, 60.0, "offboard setpoint stream loss timeout [s]"),
    _i("COM_OBL_RC_ACT", 5, 0, 7, "offboard loss action: 0/5 hold, 3 RTL, 4 land "
                                   "(1, 2, 6, 7 act as hold)"),
    _f("SIL_OBL_LAND_T", 10.0, -1.0, 600.0, "after an offboard-loss hold, land after [s]; "
                                              "-1 = hold forever"),
    # battery monitor (BATTERY_STATUS, SYS_STATUS), PX4 names and meanings. BAT1_* describe
    # the pack for QGC; the simulated pack itself is `sil-sim --battery-mah` (3S LiPo)
    _i("BAT1_N_CELLS", 3, 1, 14, "battery cells in series (reported)"),
    _f("BAT1_V_CHARGED", 4.2, 3.0, 5.0, "cell voltage when full [V] (reported)"),
    _f("BAT1_V_EMPTY", 3.5, 2.5, 4.0, "cell voltage when empty [V] (reported)"),
    _f("BAT1_CAPACITY", 2200.0, 1.0, 100000.0, "battery capacity [mAh] (reported; the "
                                                "simulator's is --battery-mah)"),
    _i("BAT1_SOURCE", 0, 0, 2, "battery monitoring source (0 = power module)"),
    _f("BAT_LOW_THR", 0.15, 0.05, 0.5, "low battery warning threshold (fraction)"),
    _f("BAT_CRIT_THR", 0.07, 0.05, 0.5, "critical battery threshold (fraction)"),
    _f("BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "emergency battery threshold (fraction)"),
    _i("COM_LOW_BAT_ACT", 0, 0, 3, "low battery action (0 = warning only; only 0 is flown here)"),
    # what PX4-aware clients read (QGC setup checks, MAVSDK): reported, mostly inert here
    _i("SYS_AUTOSTART", 4001, 0, 9999999, "airframe id (4001 = generic quadcopter)", True),
    _i("CAL_GYRO0_ID", 1310988, 0, 2**31 - 1, "gyro calibration id (simulated, calibrated)", True),
    _i("CAL_ACC0_ID", 1310988, 0, 2**31 - 1, "accel calibration id (simulated, calibrated)", True),
    _i("CAL_MAG0_ID", 197388, 0, 2**31 - 1, "mag calibration id (simulated, calibrated)", True),
    _i("COM_RC_IN_MODE", 1, 0, 4, "RC input mode (1 = joystick/no RC)"),
    _i("COM_DL_LOSS_T", 10, 1, 300, "GCS heartbeat silence that counts as data link loss [s]"),
    _i("NAV_DLL_ACT", 0, 0, 3, "data link loss action: 0 none (default), 1 hold, 2 RTL, 3 land"),
    _i("GF_ACTION", 2, 0, 5, "geofence breach action: 0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land"),
    _f("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "geofence: max horizontal distance from home [m] (0 = off)"),
    _f("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "geofence: max height above home [m] (0 = off)"),
    _i("MAV_SYS_ID", 1, 1, 250, "MAVLink system id (set with --vehicle-id)", True),
)

BY_NAME: dict[str, ParamDef] = {p.name: p for p in PARAMS}
assert len(BY_NAME) == len(PARAMS) and all(len(p.name) <= 16 for p in PARAMS)


class ParamError(ValueError):
    """A value refused; the message is the STATUSTEXT sent to the ground."""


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
        self.defs = PARAMS
        self.index = {p.name: i for i, p in enumerate(PARAMS)}
        # defaults may come from the command line (MAV_SYS_ID) and the airframe (MDL_*)
        self.defaults: dict[str, float] = {p.name: p.default for p in PARAMS}
        self.defaults.update(defaults or {})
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


def atomic_write_json(path: Path, data) -> None:
    """Replace ``path`` by ``data`` as JSON so that a crash never leaves a torn file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stale in path.parent.glob(path.name + ".*.tmp"):  # left by a writer killed mid-write
        stale.unlink(missing_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, sort_keys=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # some filesystems refuse fsync on a directory: the rename is still atomic
        pass


# --- from values to the objects that fly --------------------------------------------------

_GAINS = ("Cz1", "Cz2", "Cx1", "Cx2", "Cy1", "Cy2", "Cphi1", "Cphi2", "Cth1", "Cth2", "Cpsi1", "Cpsi2")
_MODEL = {"m": "MDL_MASS", "l": "MDL_ARM_L", "b": "MDL_B", "d": "MDL_D", "Ix": "MDL_IX",
          "Iy": "MDL_IY", "Iz": "MDL_IZ", "Jr": "MDL_JR", "Cdx": "MDL_CDX", "Cdy": "MDL_CDY",
          "Cdz": "MDL_CDZ", "Cax": "MDL_CAX", "Cay": "MDL_CAY", "Caz": "MDL_CAZ",
          "w_min": "MDL_W_MIN", "w_max": "MDL_W_MAX"}


def model_defaults(airframe) -> dict:
    """MDL_* values equal to ``airframe`` (the nominal model starts as the loaded airframe)."""
    return {name: float(getattr(airframe, field)) for field, name in _MODEL.items()}


def build(values: dict, airframe, gains, limits, settings):
    """(gains, limits, airframe, settings) for ``values``; :class:`ParamError` if impossible."""
    from sil_contract.airframe import AirframeError

    v = values
    new_gains = dataclasses.replace(gains, **{k: v[f"BS_{k.upper()}"] for k in _GAINS})
    new_limits = dataclasses.replace(
        limits, max_tilt=math.radians(v["MPC_TILTMAX_AIR"]), min_thrust_ratio=v["BS_THR_MIN"],
        max_tilt_factor=v["BS_TILT_FAC"], wn_xy=v["BS_WN_XY"], wn_z=v["BS_WN_Z"],
        v_xy_max=v["MPC_XY_VEL_MAX"], v_up_max=v["MPC_Z_VEL_MAX_UP"],
        v_down_max=v["MPC_Z_VEL_MAX_DN"], a_xy_max=v["MPC_ACC_HOR_MAX"],
        a_z_max=v["MPC_ACC_UP_MAX"], wn_att_filter=v["BS_WN_ATT"], wn_yaw_filter=v["BS_WN_YAW"],
        yaw_rate_max=math.radians(v["MPC_YAWRAUTO_MAX"]), yaw_hold_radius=v["BS_YAW_HOLD_R"])
    try:
        new_af = dataclasses.replace(airframe, **{f: v[n] for f, n in _MODEL.items()}).validate()
    except AirframeError as e:
        raise ParamError(f"Params refused: {e}") from None
    new_settings = dataclasses.replace(
        settings, takeoff_alt=v["MIS_TAKEOFF_ALT"], land_speed=v["MPC_LAND_SPEED"],
        rtl_alt=v["RTL_RETURN_ALT"], acceptance_radius=v["NAV_ACC_RAD"],
        disarm_land_delay=v["COM_DISARM_LAND"], disarm_preflight=v["COM_DISARM_PRFLT"],
        offboard_loss_timeout=v["COM_OF_LOSS_T"], offboard_loss_action=int(v["COM_OBL_RC_ACT"]),
        offboard_loss_land_delay=v["SIL_OBL_LAND_T"],
        cruise_speed=v["MPC_XY_CRUISE"], xy_vel_max=v["MPC_XY_VEL_MAX"],
        fence_hor=v["GF_MAX_HOR_DIST"], fence_ver=v["GF_MAX_VER_DIST"], fence_action=int(v["GF_ACTION"]),
        dl_loss_timeout=float(v["COM_DL_LOSS_T"]), dl_loss_action=int(v["NAV_DLL_ACT"]))
    return new_gains, new_limits, new_af, new_settings


def configure(values: dict, commander, controller) -> None:
    """Apply ``values`` to the commander and the controller (all or nothing)."""
    gains, limits, af, settings = build(values, controller.airframe, controller.gains,
                                        controller.limits, commander.settings)
    controller.airframe = af
    controller.configure(gains=gains, limits=limits)
    commander.settings = settings


# --- the parameter protocol on the vehicle's links ---------------------------------------

class ParamService:
    """PARAM_REQUEST_LIST / _READ / PARAM_SET -> PARAM_VALUE, bytewise (PX4).

    ``apply(values)`` puts a complete value set into effect or raises :class:`ParamError`;
    a refused PARAM_SET is answered with the unchanged value and a STATUSTEXT.
    """

    def __init__(self, store: ParamStore, apply=None, statustext=None):
        self.store = store
        self.apply = apply or (lambda values: None)
        self.statustext = statustext or (lambda link, text, sev: None)

    def value_msg(self, mav, name: str):
        p = BY_NAME[name]
        return mav.param_value_encode(name.encode(), encode_value(p, self.store.get(name)), p.type,
                                      len(self.store), self.store.index[name])

    def handle(self, msg, link, addr) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for p in self.store.defs:
                link.send(self.value_msg(link.mav, p.name), to=addr)
        elif kind == "PARAM_REQUEST_READ":
            name = _param_id(msg.param_id)
            if msg.param_index >= 0:
                if msg.param_index >= len(self.store):
                    self.statustext(link, f"Param index {msg.param_index} unknown", 4)
                    return
                name = self.store.defs[msg.param_index].name
            if name not in BY_NAME:
                self.statustext(link, f"Param {name} unknown", 4)
                return
            link.send(self.value_msg(link.mav, name), to=addr)
        elif kind == "PARAM_SET":
            self._set(msg, link, addr)

    def _set(self, msg, link, addr) -> None:
        name = _param_id(msg.param_id)
        if name not in BY_NAME:
            self.statustext(link, f"Param {name} unknown: not set", 4)
            return
        try:
            value = decode_value(msg.param_type, msg.param_value)
            self.store.check(name, value, msg.param_type)
            self.store.set_many({name: value}, validate=self.apply)
            log.info("param %s = %s", name, self.store.get(name))
        except ParamError as e:
            self.statustext(link, str(e), 4)
        except OSError as e:  # applied, but could not be saved: say so (the value stays live)
            log.error("cannot save parameters: %s", e)
            self.statustext(link, f"Param {name} set, but not saved", 3)
        # echo on every link: QGC and MAVSDK both track values
        link.send(self.value_msg(link.mav, name), to=addr)


def _param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]
