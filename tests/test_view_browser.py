"""A real browser opens `sil view`'s web viewer while a stack flies, and the screenshot shows
a rendered 3D view: the trail's colour (pure green, nothing else on the page has it: not the
welcome page, not the "WebGL2 not available" error page, not a blank page) fills part of
the 3D view, and more of it a few seconds later (live).

Chromium under Xvfb renders with a software rasterizer on 2 cores: the first frame with
data took 8-50 s here, so the wait is generous but bounded (RENDER_TIMEOUT). Skipped only
where Chromium, Xvfb or ImageMagick is missing, and never under CI=true (.ci/run installs
them). ``SIL_VIEW_SCREENSHOT=FILE`` keeps the last screenshot (docs/view.md's was taken so,
with ``SIL_VIEW_SCREENSHOT_WAIT`` seconds more of flight before it).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import pytest

from tests import browser
from tests import ROOT

RENDER_TIMEOUT = 150.0  # wall seconds from opening the page to a rendered 3D view
LIVE_AFTER = 10.0  # wall seconds between the two screenshots that must differ
RENDERED = 0.0005  # fraction of the 3D view's pixels in the trail's colour (seen: 0.001-0.1)
IN_CI = os.environ.get("CI") == "true"


def _cannot_run(reason: str) -> None:
    if IN_CI:
        pytest.fail(f"{reason}; under CI=true this test must run (.ci/run installs it)")
    pytest.skip(reason)


def test_a_real_browser_renders_the_live_3d_view(sil_stack_factory, tmp_path):
    try:
        from sil_tools.view.log import trail_color
    except ImportError:
        _cannot_run("rerun-sdk is not installed (the [view] extra)")
    missing = browser.missing_tools()
    if missing:
        _cannot_run("not installed: " + ", ".join(missing))
    green = trail_color(1)
    extra_wait = float(os.environ.get("SIL_VIEW_SCREENSHOT_WAIT", "0"))
    stack = sil_stack_factory(link=None, truth=False, speed=1.0, log_level="WARNING",
                              sim_args=["--duration", str(120 + extra_wait)],
                              autopilot_args=["--lab-scenario", "helix", "--no-tlog"])
    view = None
    try:
        view = subprocess.Popen([sys.executable, "-m", "sil_tools", "view", "--zenoh-port", str(stack.zenoh_port),
                                 "--web-port", "0", "--wait", "30"], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=open(tmp_path / "view.log", "wb"), text=True)
        url = None
        while url is None:
            line = view.stdout.readline()
            assert line, f"sil view exited ({view.poll()}): {(tmp_path / 'view.log').read_text()}"
            if line.startswith("sil view: open "):
                url = line.split()[-1]
        assert url.startswith("http://127.0.0.1:")
        with browser.Browser(url, tmp_path) as b:
            t0 = time.monotonic()
            first = 0.0
            shot = None
            while time.monotonic() - t0 < RENDER_TIMEOUT:
                time.sleep(2.0)
                assert view.poll() is None, (tmp_path / "view.log").read_text()
                shot = b.screenshot(tmp_path / "first.png")
                first = browser.color_fraction(shot, green)
                if first > RENDERED:
                    break
            rendered_after = time.monotonic() - t0
            assert first > RENDERED, (f"no rendered 3D view within {RENDER_TIMEOUT:g} s (trail pixels "
                                      f"{first:.5f}); last screenshot {shot}")
            time.sleep(LIVE_AFTER + extra_wait)
            shot = b.screenshot(tmp_path / "later.png")
            later = browser.color_fraction(shot, green)
            assert later > first, f"the view did not move: trail pixels {first:.5f} -> {later:.5f}"
            print(f"rendered after {rendered_after:.0f} s; trail pixels {first:.4f} -> {later:.4f}")
        keep = os.environ.get("SIL_VIEW_SCREENSHOT")
        if keep:
            shutil.copyfile(shot, keep)
    finally:
        if view is not None and view.poll() is None:
            view.terminate()
            try:
                view.wait(timeout=15)
            except subprocess.TimeoutExpired:
                view.kill()
                view.wait()
        stack.stop()
