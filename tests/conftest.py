"""Test-session setup shared by every test module (loaded before any of them)."""

import os
import tempfile

os.environ["MAVLINK20"] = "1"  # pymavlink picks its MAVLink version at import (signing needs 2)
# Processes started without --data-dir (e.g. through `sil up`) keep parameters, missions and
# tlogs under $XDG_STATE_HOME: a throwaway directory here, never the user's ~/.local/state.
os.environ["XDG_STATE_HOME"] = tempfile.mkdtemp(prefix="sil-test-state-")
