"""A MAVLink ground-station client in pymavlink and the standard library only.

The gcs_scripts fly with it, and so does the project's pytest plugin: one ground-side
client. It must fly PX4 SITL exactly as it flies this project's autopilot, so nothing here
imports the project: the vehicle is whatever answers on the MAVLink link, addressed the PX4
way (sysid N, compid 1, PX4 custom_mode encoding).

Modules, one concern each:

- ``px4``: PX4 conventions (the vehicle's component id, custom_mode names, enum names)
- ``errors``: FlightError, StepTimeout
- ``link``: the connection and its GCS duties (heartbeat, setpoint stream), bounded waits
  (on the wall clock or the vehicle's), discovery, commands with retransmission
- ``params``: the parameter protocol (PX4's bytewise INT32), get / set / fetch all
- ``missions``: the mission protocol (upload) and QGroundControl ``.plan`` import
- ``flight``: flight phases (wait_ready, arm, takeoff, modes, offboard legs, hover, missions,
  land, return to launch)
- ``arguments``: argparse types and the options the scripts share
- ``runner``: the scripts' runner and exit codes (0 success, 1 flight failed, 2 bad input)
"""

import os

# MAVLink 2 must be chosen before pymavlink loads its dialect module: every module of this
# package imports pymavlink after this line ran.
os.environ["MAVLINK20"] = "1"
