"""Test-session setup shared by every test module."""

import os
import tempfile

# Processes started without --data-dir (e.g. through `sil up`) keep parameters, missions and
# tlogs under $XDG_STATE_HOME: a throwaway directory here, never the user's ~/.local/state.
os.environ["XDG_STATE_HOME"] = tempfile.mkdtemp(prefix="sil-test-state-")
