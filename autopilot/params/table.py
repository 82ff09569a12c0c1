"""The parameter table: every tunable's declaration, collected, and the typed configure step.

The declarations live with the code they tune (``param(...)`` field metadata,
:mod:`autopilot.params.spec`): the backstepping gains (:class:`Gains`), the cascade's
reference model and limits (:class:`Limits`), the commander (:class:`Settings`), the
failsafes (:class:`FailsafeSettings`) and the estimator (:class:`EkfSettings`). This module
adds what belongs to no dataclass: the controller's nominal model ``MDL_*`` (defaults: the loaded airframe) and the PX4 names that
clients read but nothing here flies (:class:`Reported`). :func:`build` turns a value set into
a :class:`Tuning` (all or nothing) and :func:`apply` puts it into effect.

Names: PX4's where PX4 has the same quantity (clients read them: docs/mavlink.md
"Parameters clients read"), ``BS_*`` for the paper's backstepping gains and filters,
``MDL_*`` for the nominal model, ``SIL_*`` for what PX4 lacks. Units are SI except where
PX4 uses degrees (its names, its units). ``python -m autopilot.params.table`` prints the
table of ``docs/mavlink.md``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass

from autopilot.control.backstepping import Gains
from autopilot.control.cascade import Limits
from autopilot.control.px4 import Px4Gains, with_thr_max
from autopilot.estimation.settings import EkfSettings
from autopilot.guidance.settings import Settings, hover_thrust
from autopilot.guidance.failsafe_params import FailsafeSettings
from autopilot.guidance.injection import InjectionSettings
from autopilot.guidance.manual import ManualSettings
from autopilot.guidance.rotor_failure import RotorFailureSettings
from autopilot.mavlink.logs import LogSettings
from autopilot.params.spec import INT32, REAL32, ParamDef, declared, param, values_to
from sil_contract.airframe import Airframe, AirframeError

# the controller's nominal model: Airframe field -> parameter (default: the airframe's value)
MODEL = (
    ParamDef("MDL_MASS", REAL32, None, 0.01, 100.0, "kg", "nominal mass m", field="m"),
    ParamDef("MDL_ARM_L", REAL32, None, 0.01, 10.0, "m", "nominal arm length l", field="l"),
    ParamDef("MDL_B", REAL32, None, 1e-9, 1.0, "N s^2", "nominal thrust coefficient b", field="b"),
    ParamDef("MDL_D", REAL32, None, 1e-12, 1.0, "N m s^2", "nominal drag coefficient d", field="d"),
    ParamDef("MDL_IX", REAL32, None, 1e-6, 100.0, "kg m^2", "nominal roll inertia", field="Ix"),
    ParamDef("MDL_IY", REAL32, None, 1e-6, 100.0, "kg m^2", "nominal pitch inertia", field="Iy"),
    ParamDef("MDL_IZ", REAL32, None, 1e-6, 100.0, "kg m^2", "nominal yaw inertia", field="Iz"),
    ParamDef("MDL_JR", REAL32, None, 0.0, 1.0, "kg m^2", "nominal rotor inertia", field="Jr"),
    ParamDef("MDL_CDX", REAL32, None, 0.0, 100.0, "N s/m", "nominal translational drag x", field="Cdx"),
    ParamDef("MDL_CDY", REAL32, None, 0.0, 100.0, "N s/m", "nominal translational drag y", field="Cdy"),
    ParamDef("MDL_CDZ", REAL32, None, 0.0, 100.0, "N s/m", "nominal translational drag z", field="Cdz"),
    ParamDef("MDL_CAX", REAL32, None, 0.0, 10.0, "N m s^2", "nominal friction torque roll", field="Cax"),
    ParamDef("MDL_CAY", REAL32, None, 0.0, 10.0, "N m s^2", "nominal friction torque pitch", field="Cay"),
    ParamDef("MDL_CAZ", REAL32, None, 0.0, 10.0, "N m s^2", "nominal friction torque yaw", field="Caz"),
    ParamDef("MDL_W_MIN", REAL32, None, 0.0, 5000.0, "rad/s", "armed idle rotor speed", field="w_min"),
    ParamDef("MDL_W_MAX", REAL32, None, 1.0, 5000.0, "rad/s", "fastest rotor speed", field="w_max"),
)


@dataclass(frozen=True)
class Reported:
    """PX4 names QGC's setup checks and MAVSDK read (docs/mavlink.md "Parameters clients
    read"); reported, nothing here flies them. BAT1_* describe the pack for QGC; the
    simulated pack itself is ``sil-sim --battery-mah`` (3S LiPo)."""

    autostart: int = param("SYS_AUTOSTART", 4001, 0, 9999999, "", "airframe id (4001 = generic "
                           "quadcopter)", integer=True, readonly=True)
    gyro_id: int = param("CAL_GYRO0_ID", 1310988, 0, 2**31 - 1, "", "gyro calibration id "
                         "(simulated, calibrated)", integer=True, readonly=True)
    accel_id: int = param("CAL_ACC0_ID", 1310988, 0, 2**31 - 1, "", "accel calibration id "
                          "(simulated, calibrated)", integer=True, readonly=True)
    mag_id: int = param("CAL_MAG0_ID", 197388, 0, 2**31 - 1, "", "mag calibration id "
                        "(simulated, calibrated)", integer=True, readonly=True)
    rc_in_mode: int = param("COM_RC_IN_MODE", 1, 0, 4, "", "RC input mode (1 = joystick/no RC)",
                            integer=True)
    cells: int = param("BAT1_N_CELLS", 3, 1, 14, "", "battery cells in series (reported)", integer=True)
    v_charged: float = param("BAT1_V_CHARGED", 4.2, 3.0, 5.0, "V", "cell voltage when full (reported)")
    v_empty: float = param("BAT1_V_EMPTY", 3.5, 2.5, 4.0, "V", "cell voltage when empty (reported)")
    capacity: float = param("BAT1_CAPACITY", 2200.0, 1.0, 100000.0, "mAh", "battery capacity "
                            "(reported; the simulator's is --battery-mah)")
    source: int = param("BAT1_SOURCE", 0, 0, 2, "", "battery monitoring source (0 = power module)",
                        integer=True)
    sysid: int = param("MAV_SYS_ID", 1, 1, 250, "", "MAVLink system id (set with --vehicle-id)",
                       integer=True, readonly=True)


# derived from the nominal model, reported for scripts (attitude offboard needs the hover thrust)
DERIVED = (
    ParamDef("MPC_THR_HOVER", REAL32, None, 0.0, 1.0, "", "hover thrust of the nominal model "
             "(m g / full thrust): SET_ATTITUDE_TARGET's thrust that hovers", readonly=True),
)

PARAMS: tuple[ParamDef, ...] = (
    *declared(Gains), *declared(Limits), *declared(Px4Gains), *MODEL, *DERIVED, *declared(Settings),
    *declared(FailsafeSettings), *declared(ManualSettings), *declared(InjectionSettings),
    *declared(RotorFailureSettings),
    *declared(LogSettings),
    *declared(EkfSettings),
    *declared(Reported),
)
BY_NAME: dict[str, ParamDef] = {p.name: p for p in PARAMS}
assert len(BY_NAME) == len(PARAMS) and all(len(p.name) <= 16 for p in PARAMS), "parameter names"


def defaults(airframe: Airframe, sysid: int = 1) -> dict[str, float]:
    """Every parameter's default for this airframe and system id."""
    out = {p.name: p.default for p in PARAMS if p.default is not None}
    out.update({p.name: float(getattr(airframe, p.field)) for p in MODEL})
    out["MAV_SYS_ID"] = sysid
    out["MPC_THR_HOVER"] = round(hover_thrust(airframe), 4)
    return out


class ParamError(ValueError):
    """A value refused; the message is the STATUSTEXT sent to the ground."""


@dataclass(frozen=True)
class Tuning:
    """Everything the parameters set, typed: what :func:`apply` puts into effect."""

    gains: Gains
    limits: Limits
    model: Airframe  # the controller's nominal model
    commander: Settings
    failsafe: FailsafeSettings
    manual: ManualSettings
    logs: LogSettings
    injection: InjectionSettings
    rotor_failure: RotorFailureSettings  # the rotor-loss failsafe's (a ParamService listener)
    px4: Px4Gains  # the PX4-style baseline's gains (MPC_THR_MAX shared with the manual modes)
    ekf: EkfSettings  # the estimator's (EKF2_*): the vehicle hands them to its Ekf


def build(values: dict, airframe: Airframe) -> Tuning:
    """The :class:`Tuning` for ``values``; :class:`ParamError` if the set is impossible
    (e.g. a nominal model that cannot hover). ``airframe``: the loaded one (name, g)."""
    try:
        model = dataclasses.replace(airframe, **{p.field: values[p.name] for p in MODEL}).validate()
    except AirframeError as e:
        raise ParamError(f"Params refused: {e}") from None
    return Tuning(values_to(Gains(), values), values_to(Limits(), values), model,
                  values_to(Settings(), values), values_to(FailsafeSettings(), values),
                  values_to(ManualSettings(), values), values_to(LogSettings(), values),
                  values_to(InjectionSettings(), values), values_to(RotorFailureSettings(), values),
                  with_thr_max(values_to(Px4Gains(), values), values["MPC_THR_MAX"]),
                  values_to(EkfSettings(), values))


def apply(tuning: Tuning, commander, controller=None) -> None:
    """Put ``tuning`` into effect: the commander's settings and failsafes, the controller's
    gains, limits and nominal model (at its next step; filter states carry over). A controller
    with gains of its own names their :class:`Tuning` field in ``tuning_gains`` (the PX4-style
    baseline: ``px4``); the others get the backstepping gains."""
    commander.configure(tuning.commander, tuning.failsafe, tuning.manual, tuning.injection,
                        climb_limits=(tuning.limits.v_up_max, tuning.limits.v_down_max),
                        hover_thrust=hover_thrust(tuning.model))
    if controller is not None:
        gains = getattr(tuning, getattr(controller, "tuning_gains", "gains"))
        controller.configure(gains=gains, limits=tuning.limits, model=tuning.model)


# --- docs/mavlink.md --------------------------------------------------------------------

def _num(v: float) -> str:
    return f"{v:g}" if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def markdown() -> str:
    """The parameter table of docs/mavlink.md (generated; a test keeps the doc current)."""
    from sil_contract import airframe as airframe_mod

    shipped = defaults(airframe_mod.load())
    rows = ["| name | type | default | range | unit | meaning |", "|---|---|---|---|---|---|"]
    for p in PARAMS:
        kind = "INT32" if p.type == INT32 else "FLOAT"
        default = f"airframe ({_num(shipped[p.name])})" if p.default is None else _num(p.default)
        meaning = p.doc + (" (read-only)" if p.readonly else "")
        span = ", ".join(_num(v) for v in p.values) if p.values else f"{_num(p.lo)} .. {_num(p.hi)}"
        rows.append(f"| `{p.name}` | {kind} | {default} | {span} | "
                    f"{p.unit or '-'} | {meaning} |")
    return "\n".join(rows)


if __name__ == "__main__":
    sys.stdout.write(markdown() + "\n")
