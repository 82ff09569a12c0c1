"""A real browser for the view's tests: Chromium in a window of a virtual X display (Xvfb).

Rerun's web viewer needs WebGL2. Headless Chromium offers it no GL adapter (the page stays
blank: measured), so the page opens in a real window on Xvfb, with GL through ANGLE on Mesa's
software rasterizer (llvmpipe), and screenshots come from ImageMagick's ``import -window
root``. The page is kept offline: the host resolver answers nothing but 127.0.0.1 (the
viewer page also reaches for web fonts, a version manifest, GitHub's release API and its
analytics endpoint; it renders without them).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

TOOLS = {"chromium": "chromium (Debian package chromium)", "Xvfb": "Xvfb (Debian package xvfb)",
         "import": "ImageMagick's import (Debian package imagemagick)"}
SCREEN = (1600, 900)

CHROMIUM_FLAGS = [
    "--no-sandbox", "--test-type", "--no-first-run", "--no-default-browser-check",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-default-apps", "--disable-extensions", "--disable-quic",
    "--disable-features=Translate,MediaRouter,OptimizationHints",
    "--disable-domain-reliability", "--disable-client-side-phishing-detection",
    "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
    "--use-gl=angle", "--use-angle=gl", "--ignore-gpu-blocklist",  # WebGL2 on Mesa llvmpipe
    "--window-position=0,0", f"--window-size={SCREEN[0]},{SCREEN[1]}",
]


def missing_tools() -> list[str]:
    return [what for exe, what in TOOLS.items() if shutil.which(exe) is None]


class Browser:
    """Xvfb on a free display number, Chromium showing ``url`` in an app window."""

    def __init__(self, url: str, log_dir: Path):
        self.url, self.log_dir = url, Path(log_dir)
        self.profile = tempfile.mkdtemp(prefix="sil-chromium-")
        self.xvfb = self.chromium = None
        self.display = None

    def __enter__(self) -> "Browser":
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def _start(self) -> None:
        r, w = os.pipe()
        try:
            self.xvfb = subprocess.Popen(
                ["Xvfb", "-displayfd", str(w), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
                 "-nolisten", "tcp"], pass_fds=(w,), stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=open(self.log_dir / "xvfb.log", "wb"),
                start_new_session=True)
            os.close(w)
            w = -1
            number = b""
            end = time.monotonic() + 20.0
            while not number.endswith(b"\n") and time.monotonic() < end:
                chunk = os.read(r, 16)
                if not chunk:
                    break
                number += chunk
        finally:
            os.close(r)
            if w >= 0:
                os.close(w)
        if not number.strip().isdigit():
            raise RuntimeError(f"Xvfb did not report a display (rc {self.xvfb.poll()})")
        self.display = f":{number.strip().decode()}"
        env = dict(os.environ, DISPLAY=self.display)
        self.chromium = subprocess.Popen(
            ["chromium", *CHROMIUM_FLAGS, f"--user-data-dir={self.profile}", f"--app={self.url}"],
            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=open(self.log_dir / "chromium.log", "wb"), start_new_session=True)

    def screenshot(self, path: Path) -> Path:
        subprocess.run(["import", "-window", "root", str(path)], env=dict(os.environ, DISPLAY=self.display),
                       check=True, timeout=30, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return path

    def close(self) -> None:
        for p in (self.chromium, self.xvfb):  # whole process groups: Chromium's helpers too
            if p is not None and p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for p in (self.chromium, self.xvfb):
            if p is None:
                continue
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __exit__(self, *exc) -> None:
        self.close()


def color_fraction(png: Path, rgb: tuple, region=(0.0, 0.05, 0.6, 0.97), tol: int = 70) -> float:
    """Fraction of pixels in ``region`` (x0, y0, x1, y1 as fractions of the screen) close to
    ``rgb`` (each channel within ``tol``)."""
    from PIL import Image

    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = a.shape
    x0, y0, x1, y1 = (int(region[0] * w), int(region[1] * h), int(region[2] * w), int(region[3] * h))
    a = a[y0:y1, x0:x1]
    close = np.all(np.abs(a - np.array(rgb)) <= tol, axis=-1)
    return float(close.mean())
