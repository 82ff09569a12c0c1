"""Missions: the MAVLink mission protocol (INT variant) upload, and QGroundControl .plan files."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from .errors import FlightError, StepTimeout
from .link import Vehicle
from .px4 import VEHICLE_COMPID, enum_name, mavlink


@dataclass
class MissionItem:
    """One MISSION_ITEM_INT: x/y are lat/lon degrees in global frames (scaled on send)."""

    command: int
    frame: int
    params: list  # param1..4
    x: float
    y: float
    z: float
    autocontinue: int = 1


def upload_mission(v: Vehicle, items: list, timeout: float = 1.5, retries: int = 5) -> None:
    """MISSION_COUNT, serve MISSION_REQUEST(_INT), wait for MISSION_ACK; resend on silence."""
    def count():
        v.conn.mav.mission_count_send(v.sysid, VEHICLE_COMPID, len(items), 0)
    count()
    silent = 0
    while True:
        try:
            m = v.wait_for("mission request or ack", lambda m: m.get_type() in (
                "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), timeout)
        except StepTimeout:
            silent += 1
            if silent > retries:
                raise FlightError("mission upload: vehicle stopped answering") from None
            count()  # the vehicle restarts the transfer on a new count
            continue
        silent = 0
        if m.get_type() == "MISSION_ACK":
            if m.type != mavlink.MAV_MISSION_ACCEPTED:
                reason = f" ({v.last_statustext})" if v.last_statustext else ""
                raise FlightError(f"mission upload refused: "
                                  f"{enum_name('MAV_MISSION_RESULT', m.type)}{reason}")
            return
        if not 0 <= m.seq < len(items):
            continue
        it = items[m.seq]
        glob = it.frame in (0, 3, 5, 6, 10, 11)
        x = int(round(it.x * 1e7)) if glob else int(round(it.x * 1e4))
        y = int(round(it.y * 1e7)) if glob else int(round(it.y * 1e4))
        v.conn.mav.mission_item_int_send(v.sysid, VEHICLE_COMPID, m.seq, it.frame, it.command,
                                         1 if m.seq == 0 else 0, it.autocontinue, *it.params,
                                         x, y, it.z, 0)


class PlanError(ValueError):
    """A .plan file this client cannot fly; the message says which item and why."""


def load_plan(path: str) -> list:
    """The mission items of a QGC .plan file, as MissionItem."""
    try:
        with open(path) as f:
            plan = json.load(f)
    except OSError as e:
        raise PlanError(f"cannot read {path}: {e.strerror}") from None
    except json.JSONDecodeError as e:
        raise PlanError(f"{path} is not JSON: {e}") from None
    if not isinstance(plan, dict) or plan.get("fileType") != "Plan":
        raise PlanError(f"{path} is not a QGroundControl plan (fileType must be \"Plan\")")
    raw = plan.get("mission", {}).get("items")
    if not isinstance(raw, list):
        raise PlanError(f"{path}: no mission.items list")
    items = []
    for i, it in enumerate(raw):
        kind = it.get("type") if isinstance(it, dict) else None
        if kind == "ComplexItem":
            raise PlanError(f"{path}: item {i} is a {it.get('complexItemType', 'complex')} item; "
                            "export it from QGC as simple items first")
        if kind != "SimpleItem":
            raise PlanError(f"{path}: item {i}: unknown type {kind!r}")
        try:
            params = [math.nan if p is None else float(p) for p in it["params"]]
            if len(params) != 7:
                raise ValueError("params must have 7 entries")
            items.append(MissionItem(int(it["command"]), int(it.get("frame", 3)), params[:4],
                                     params[4], params[5], params[6],
                                     1 if it.get("autoContinue", True) else 0))
        except (KeyError, TypeError, ValueError) as e:
            raise PlanError(f"{path}: item {i}: {e}") from None
    if not items:
        raise PlanError(f"{path}: the mission is empty")
    return items
