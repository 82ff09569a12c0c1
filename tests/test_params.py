"""Parameters: the table, refusals that change nothing, bytewise encoding, atomic files."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from autopilot.control.backstepping import Gains
from autopilot.control.cascade import BacksteppingCascade, Limits
from autopilot.guidance.commander import Commander
from autopilot.guidance.settings import Settings
from autopilot.guidance.failsafe import FailsafeSettings
from autopilot.params import spec, table
from autopilot.params import store as P
from autopilot.params.table import BY_NAME, PARAMS, ParamError
from sil_contract import airframe

ROOT = Path(__file__).resolve().parent.parent


def test_table_has_every_gain_limit_model_constant_and_px4_name():
    names = set(BY_NAME)
    for g in ("CZ1", "CZ2", "CX1", "CX2", "CY1", "CY2", "CPHI1", "CPHI2", "CTH1", "CTH2", "CPSI1", "CPSI2"):
        assert f"BS_{g}" in names
    # what QGC, MAVSDK and PX4-aware tools read (docs/mavlink.md "Parameters clients read")
    for n in ("MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "RTL_RETURN_ALT", "MPC_XY_CRUISE",
              "MPC_TILTMAX_AIR", "SYS_AUTOSTART", "CAL_GYRO0_ID", "CAL_ACC0_ID", "CAL_MAG0_ID",
              "COM_RC_IN_MODE", "BAT1_N_CELLS", "NAV_DLL_ACT", "MDL_MASS", "MAV_SYS_ID",
              "COM_LOW_BAT_ACT", "BAT_LOW_THR", "BAT_CRIT_THR", "BAT_EMERGEN_THR", "GF_ACTION",
              "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "COM_DL_LOSS_T", "MPC_XY_VEL_MAX",
              "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_LAND_SPEED", "COM_DISARM_LAND", "NAV_ACC_RAD"):
        assert n in names
    assert all(len(n) <= 16 for n in names)
    assert BY_NAME["MIS_TAKEOFF_ALT"].type == spec.REAL32 and BY_NAME["COM_RC_IN_MODE"].type == spec.INT32


def test_int_params_travel_bytewise_in_the_float():
    p = BY_NAME["SYS_AUTOSTART"]
    wire = P.encode_value(p, 4001)
    assert P.decode_value(spec.INT32, wire) == 4001
    assert wire != 4001.0  # the bits, not the number


@pytest.mark.parametrize("name,value,ptype,why", [
    ("MIS_TAKEOFF_ALT", math.nan, spec.REAL32, "finite"),
    ("MIS_TAKEOFF_ALT", 1e9, spec.REAL32, "range"),
    ("MIS_TAKEOFF_ALT", 5, spec.INT32, "type"),
    ("COM_OBL_RC_ACT", 2.5, spec.INT32, "integer"),
    ("SYS_AUTOSTART", 1, spec.INT32, "read-only"),
    ("NO_SUCH_PARAM", 1.0, spec.REAL32, "unknown"),
    ("COM_LOW_BAT_ACT", 1, spec.INT32, "not one of 0, 2, 3"),  # PX4 1.14+ has no 1
    ("NAV_DLL_ACT", 4, spec.INT32, "not one of"),
    ("BAT_LOW_THR", 0.1, spec.REAL32, "range"),  # PX4's minimum is 0.12
])
def test_bad_values_are_refused_and_change_nothing(tmp_path, name, value, ptype, why):
    store = P.ParamStore(tmp_path / "p.json")
    before = dict(store.values)
    with pytest.raises(ParamError, match=why):
        store.check(name, value, ptype)
    assert store.values == before and not (tmp_path / "p.json").exists()


def test_accepted_values_persist_atomically_and_load_at_next_start(tmp_path):
    path = tmp_path / "params.json"
    store = P.ParamStore(path)
    store.set_many({"MIS_TAKEOFF_ALT": 4.0, "BS_CZ1": 2.5})
    assert json.loads(path.read_text())["values"] == {"BS_CZ1": 2.5, "MIS_TAKEOFF_ALT": 4.0}
    assert [f for f in os.listdir(tmp_path) if f.endswith(".tmp")] == []  # no leftovers
    again = P.ParamStore(path)
    assert again.get("MIS_TAKEOFF_ALT") == 4.0 and again.get("BS_CZ1") == 2.5


def test_a_torn_or_hostile_file_falls_back_to_defaults_with_a_warning(tmp_path):
    path = tmp_path / "params.json"
    path.write_text('{"values": {"MIS_TAKEOFF_ALT": ')
    assert P.ParamStore(path).get("MIS_TAKEOFF_ALT") == 2.5
    path.write_text(json.dumps({"values": {"MIS_TAKEOFF_ALT": -4, "BS_CZ2": 6.0}}))
    store = P.ParamStore(path)
    assert store.get("MIS_TAKEOFF_ALT") == 2.5 and store.get("BS_CZ2") == 6.0
    assert any("MIS_TAKEOFF_ALT" in w for w in store.load_warnings)


def test_configure_changes_gains_limits_model_and_settings_live_or_not_at_all():
    af = airframe.load(None)
    cmd, ctl = Commander(), BacksteppingCascade(af)
    values = dict(table.defaults(af), BS_CZ1=1.0, MPC_TILTMAX_AIR=20.0, MDL_MASS=0.7, MIS_TAKEOFF_ALT=3.0,
                  GF_ACTION=3)
    table.apply(table.build(values, af), cmd, ctl)
    assert ctl.gains.Cz1 == 1.0 and ctl.limits.max_tilt == pytest.approx(math.radians(20))
    assert ctl.airframe.m == 0.7 and cmd.settings.takeoff_alt == 3.0
    assert cmd.failsafes.settings.fence_action.name == "RTL"
    # w_max too small to lift the vehicle: refused, nothing changed
    with pytest.raises(ParamError):
        table.apply(table.build(dict(values, MDL_W_MAX=100.0, BS_CZ1=9.0), af), cmd, ctl)
    assert ctl.gains.Cz1 == 1.0 and ctl.airframe.w_max == af.w_max


def test_each_default_is_written_once_and_builds_the_dataclass_defaults():
    """The table's defaults, applied, are exactly the default-constructed dataclasses (the
    unit conversions of MPC_TILTMAX_AIR and MPC_YAWRAUTO_MAX included)."""
    af = airframe.load(None)
    tuning = table.build(table.defaults(af), af)
    assert tuning.gains == Gains() and tuning.limits == Limits() and tuning.model == af
    assert tuning.commander == Settings() and tuning.failsafe == FailsafeSettings()
    assert Limits().max_tilt == pytest.approx(math.radians(BY_NAME["MPC_TILTMAX_AIR"].default))
    for p in PARAMS:
        if p.default is not None:
            assert p.lo <= p.default <= p.hi, p.name


def test_the_horizontal_speed_cap_has_one_writer():
    """MPC_XY_VEL_MAX sets the commander's cap, which reaches the controller every step; the
    controller's limits have no speed of their own to drift from it."""
    p = BY_NAME["MPC_XY_VEL_MAX"]
    assert p.field == "xy_vel_max" and p in spec.declared(Settings)
    assert not hasattr(Limits(), "v_xy_max")


def test_the_parameter_table_in_docs_is_the_generated_one():
    doc = (ROOT / "docs" / "mavlink.md").read_text()
    assert table.markdown() in doc, "regenerate it: python -m autopilot.params.table"
