"""Loaded before any test module: pymavlink picks its MAVLink version at import time."""

import os

os.environ["MAVLINK20"] = "1"  # MAVLink 2 from the first packet (signing needs it)
