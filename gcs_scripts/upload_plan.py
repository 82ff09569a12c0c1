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
import sys

try:  # `python gcs_scripts/upload_plan.py` (this folder on sys.path), or the package installed
    from mavclient import arguments, flight, missions, runner
except ImportError:  # `python -m gcs_scripts.upload_plan` without it installed
    from .mavclient import arguments, flight, missions, runner

def build_parser() -> argparse.ArgumentParser:
    parser = arguments.Parser(prog="upload_plan.py", description=__doc__,
                              epilog=arguments.COMMON_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    arguments.add_common_arguments(parser)
    parser.add_argument("plan", help="QGroundControl .plan file")
    parser.add_argument("--upload-only", action="store_true",
                        help="upload and stop (do not arm or fly)")
    return parser


def main(argv=None) -> int:
    parser = build_parser()

    def validate(args):
        try:
            args.items = missions.load_plan(args.plan)
        except missions.PlanError as e:
            parser.error(str(e))
    parser.validate = validate

    def upload_and_fly(v, args):
        v.discover(args.timeout)
        flight.wait_ready(v, need_home=False, armable=not args.upload_only)
        missions.upload_mission(v, args.items)
        v.progress.line(f"uploaded {len(args.items)} items")
        if not args.upload_only:
            flight.fly_mission(v, args.items)
    return runner.run(parser, upload_and_fly, argv)


if __name__ == "__main__":
    sys.exit(main())
