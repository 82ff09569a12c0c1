#!/usr/bin/env python3
"""Upload a QGroundControl .plan file and fly it: what QGC's Plan view and "Start Mission" do.

Reads QGC's JSON plan format (fileType "Plan"; mission.items of type "SimpleItem" with
command, frame, params[7] — null means NaN — and autoContinue). Complex items (surveys,
corridor scans) are QGC-side generators and are refused with a clear message; fence and
rally points are ignored (PX4-style vehicles take them separately). Then, over MAVLink
(pymavlink only, so it flies PX4 SITL too):

  1. upload with MISSION_COUNT / MISSION_REQUEST_INT / MISSION_ITEM_INT / MISSION_ACK
  2. MAV_CMD_DO_SET_MODE AUTO.MISSION, then arm (arming in AUTO.MISSION starts it, as in QGC)
  3. report MISSION_CURRENT / MISSION_ITEM_REACHED until the mission completes
     (mission_state COMPLETE, or disarmed after a final landing)

example:
  python gcs_scripts/upload_plan.py --connect udpin:0.0.0.0:14540 mission.plan
  python gcs_scripts/upload_plan.py --upload-only mission.plan
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

try:
    from . import _mav
except ImportError:
    import _mav

M = _mav.mavlink
MISSION_STATE_COMPLETE = 5
NAV_LAND, NAV_RTL = 21, 20


class PlanError(ValueError):
    pass


def load_plan(path: str) -> list:
    """The mission items of a QGC .plan file, as _mav.MissionItem."""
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
            items.append(_mav.MissionItem(int(it["command"]), int(it.get("frame", 3)), params[:4],
                                          params[4], params[5], params[6],
                                          1 if it.get("autoContinue", True) else 0))
        except (KeyError, TypeError, ValueError) as e:
            raise PlanError(f"{path}: item {i}: {e}") from None
    if not items:
        raise PlanError(f"{path}: the mission is empty")
    return items


def build_parser() -> argparse.ArgumentParser:
    parser = _mav.Parser(prog="upload_plan.py", description=__doc__,
                                     epilog=_mav.COMMON_EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    _mav.add_common_arguments(parser)
    parser.add_argument("plan", help="QGroundControl .plan file")
    parser.add_argument("--upload-only", action="store_true",
                        help="upload and stop (do not arm or fly)")
    return parser


def fly(v: _mav.Vehicle, items: list) -> None:
    last = items[-1].command
    _mav.set_mode(v, 4, 4, "AUTO.MISSION")
    _mav.arm(v)
    v.progress.line("mission started")
    state = {"seq": -1}

    def done(m):
        kind = m.get_type()
        if kind == "MISSION_CURRENT":
            if m.seq != state["seq"]:
                state["seq"] = m.seq
                v.progress.line(f"current item {m.seq + 1}/{m.total}")
            if getattr(m, "mission_state", 0) == MISSION_STATE_COMPLETE and last not in (NAV_LAND, NAV_RTL):
                return True
        elif kind == "MISSION_ITEM_REACHED":
            v.progress.line(f"reached item {m.seq + 1}/{len(items)}")
        elif kind == "HEARTBEAT" and not m.base_mode & _mav.SAFETY_ARMED:
            if last in (NAV_LAND, NAV_RTL):
                return True
            raise _mav.FlightError(f"vehicle disarmed during the mission (mode {v.mode_name})")
        return False

    v.wait_for("mission completion", done, v.deadline - time.monotonic())
    v.progress.line("mission complete" + (", landed and disarmed" if not v.armed else ", holding"))


def main(argv=None) -> int:
    parser = build_parser()

    def validate(args):
        try:
            args.items = load_plan(args.plan)
        except PlanError as e:
            parser.error(str(e))
    parser.validate = validate

    def flight(v, args):
        v.discover(args.timeout)
        _mav.wait_ready(v, need_home=False)
        _mav.upload_mission(v, args.items)
        v.progress.line(f"uploaded {len(args.items)} items")
        if not args.upload_only:
            fly(v, args.items)
    return _mav.run(parser, flight, argv)


if __name__ == "__main__":
    sys.exit(main())
