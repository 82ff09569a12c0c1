"""Test-session setup shared by every test module (loaded before any of them)."""

import os
import tempfile

os.environ["MAVLINK20"] = "1"  # pymavlink picks its MAVLink version at import (signing needs 2)
# Processes started without --data-dir (e.g. through `sil up`) keep parameters, missions and
# tlogs under $XDG_STATE_HOME: a throwaway directory here, never the user's ~/.local/state.
os.environ["XDG_STATE_HOME"] = tempfile.mkdtemp(prefix="sil-test-state-")

# The compiled hot path (sil_runtime.jit): compile it once here if its cache is cold, rather
# than in every simulator and autopilot process the tests start at the same time.
from sil_runtime import jit  # noqa: E402

if jit.ENABLED and not jit.is_warm():
    from sil_tools.warm import warm  # noqa: E402

    warm()
