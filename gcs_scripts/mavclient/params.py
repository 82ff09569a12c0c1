"""The MAVLink parameter protocol, PX4 style: INT32 values travel bytewise in the float."""

from __future__ import annotations

import math
import struct
from typing import Optional

from .errors import FlightError, StepTimeout
from .link import Vehicle
from .px4 import VEHICLE_COMPID, mavlink

PARAM_INT32 = mavlink.MAV_PARAM_TYPE_INT32
PARAM_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def param_name(msg) -> str:
    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
    return pid.split("\x00", 1)[0]


def param_decode(msg):
    """The value of a PARAM_VALUE: int for INT32 (bytewise), float otherwise."""
    if msg.param_type == PARAM_INT32:
        return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
    return float(msg.param_value)


def param_encode(value, param_type: int) -> float:
    if param_type == PARAM_INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def fetch_all_params(v: Vehicle, timeout: float = 10.0) -> dict:
    """PARAM_REQUEST_LIST; gaps re-requested by index (QGC's way). name -> PARAM_VALUE."""
    v.conn.mav.param_request_list_send(v.sysid, VEHICLE_COMPID)
    by_index, count = {}, None
    end = v.now() + timeout
    quiet_until = v.now() + 1.0
    while v.now() < end:
        m = v.pump(0.1)
        if m is not None and m.get_type() == "PARAM_VALUE":
            count = m.param_count
            by_index[m.param_index] = m
            quiet_until = v.now() + 1.0
        if count is not None and len(by_index) >= count:
            return {param_name(m): m for m in by_index.values()}
        if v.now() > quiet_until:  # stalled: ask for what is missing
            for i in range(count or 0):
                if i not in by_index:
                    v.conn.mav.param_request_read_send(v.sysid, VEHICLE_COMPID, b"", i)
            if count is None:
                v.conn.mav.param_request_list_send(v.sysid, VEHICLE_COMPID)
            quiet_until = v.now() + 1.0
    raise FlightError(f"parameter list incomplete: {len(by_index)} of {count} after {timeout:.0f} s")


def read_param(v: Vehicle, name: str, timeout: float = 1.0, retries: int = 3):
    for _ in range(retries):
        v.conn.mav.param_request_read_send(v.sysid, VEHICLE_COMPID, name.encode(), -1)
        try:
            return v.wait_for(f"parameter {name}", lambda m: m.get_type() == "PARAM_VALUE"
                              and param_name(m) == name, timeout)
        except StepTimeout:
            continue
    raise FlightError(f"parameter {name}: no answer (unknown to the vehicle?)")


def set_param(v: Vehicle, name: str, value, timeout: float = 1.0, retries: int = 3):
    """PARAM_SET with the vehicle's own type; the echo must carry the new value."""
    current = read_param(v, name)
    ptype = current.param_type
    if ptype == PARAM_INT32 and float(value) != int(float(value)):
        raise FlightError(f"parameter {name} is an integer, {value!r} is not")
    want = int(float(value)) if ptype == PARAM_INT32 else float(value)
    echo = None
    for _ in range(retries):
        v.conn.mav.param_set_send(v.sysid, VEHICLE_COMPID, name.encode(),
                                  param_encode(want, ptype), ptype)
        try:
            echo = v.wait_for(f"PARAM_VALUE echo of {name}", lambda m: m.get_type() == "PARAM_VALUE"
                              and param_name(m) == name, timeout)
        except StepTimeout:
            continue
        break
    if echo is None:
        raise FlightError(f"parameter {name}: no echo after {retries} PARAM_SETs")
    got = param_decode(echo)
    if (got != want) if ptype == PARAM_INT32 else abs(got - want) > 1e-6 * max(1.0, abs(want)):
        reason = f" ({v.last_statustext})" if v.last_statustext else ""
        raise FlightError(f"parameter {name}: refused, still {got}{reason}")
    return got


def read_float_param(v: Vehicle, name: str, timeout: float = 1.0) -> Optional[float]:
    """PARAM_REQUEST_READ a REAL32 parameter; None if it does not come in time."""
    v.conn.mav.param_request_read_send(v.sysid, VEHICLE_COMPID, name.encode(), -1)

    def is_param(m):
        if m.get_type() != "PARAM_VALUE":
            return False
        pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
        return pid.rstrip("\x00") == name

    try:
        msg = v.wait_for(f"parameter {name}", is_param, timeout)
    except StepTimeout:
        return None
    if msg.param_type != mavlink.MAV_PARAM_TYPE_REAL32 or not math.isfinite(msg.param_value):
        return None
    return float(msg.param_value)
