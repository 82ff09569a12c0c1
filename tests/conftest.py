"""Test-session setup shared by every test module (loaded before any of them)."""

import os
import tempfile

import pytest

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
# ... and every process of the session uses that cache, also where a test moves HOME: pytester
# (tests/test_pytest_plugin.py) sets HOME to its own directory, and the stacks of its inner
# runs would otherwise each compile every kernel from nothing (seconds per process).
if jit.ENABLED and jit.CACHE_DIR is not None:
    os.environ.setdefault("SIL_JIT_CACHE", str(jit.CACHE_DIR.parent))


# Parallel runs (`make test` runs pytest-xdist, `-n 2 --dist loadgroup`; docs/testing.md):
# the tests of a module that share a module-scoped fixture (a stack, a Ray cluster, a
# campaign flown once) run on one worker, so that fixture starts once, as in a serial run;
# every other test goes to whichever worker is free.
SHARED_SCOPES = ("module", "class", "package")


def shared_fixtures(item) -> list[str]:
    """The fixtures of ``item``'s closure that live longer than one test (session scope aside:
    pytest's own, e.g. tmp_path_factory, hold nothing a worker could not make again)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return []
    return sorted(name for name, defs in info.name2fixturedefs.items()
                  if defs and defs[-1].scope in SHARED_SCOPES)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if shared_fixtures(item) and not any(item.iter_markers("xdist_group")):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))
