"""Rerun's viewer as a child process: the web viewer on loopback, or the native viewer.

The ``rerun-sdk`` wheel ships the ``rerun`` binary (package ``rerun_cli``) with the web
viewer built in, so serving needs no network. Its Python helpers (``serve_web_viewer``,
``serve_grpc``) listen on every interface with no way to choose, so the view runs the
binary itself with ``--bind`` (127.0.0.1 unless told otherwise) and reads the ports it bound
from its log. The child dies with this process (PR_SET_PDEATHSIG), so a killed view leaves
no server holding its ports. ``CI=1`` in the child's environment turns the binary's own
usage analytics off.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import threading
import time
from dataclasses import dataclass
from urllib.parse import quote

from sil_contract.runconfig import CliError

START_TIMEOUT = 20.0  # wall seconds for the viewer to report its ports
NATIVE_SETTLE = 2.0  # wall seconds the native viewer must survive after that (its window opens)
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_GRPC = re.compile(r"Listening for gRPC connections on (\S+?):(\d+)")
_WEB = re.compile(r"Hosting a web-viewer at http://(\S+?):(\d+)")


def bundled_executable() -> str | None:
    """The ``rerun`` binary of the installed rerun-sdk wheel (not the Python wrapper script,
    which would leave the binary running when terminated)."""
    try:
        import rerun_cli
    except ImportError:
        return None
    exe = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
    return exe if os.access(exe, os.X_OK) else None


@dataclass
class Viewer:
    """A running viewer child: where to log (``grpc_url``) and, for the web viewer, the page
    to open (``web_url``)."""

    proc: subprocess.Popen
    grpc_url: str
    web_url: str | None
    log: list  # the child's last log lines

    def why(self) -> str:
        """The child's last error line (or last line) for a one-line report."""
        errors = [ln for ln in self.log if "rror" in ln or "panic" in ln] or self.log[-1:]
        return errors[-1][:300] if errors else "no output"

    def stop(self, grace: float = 3.0) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _die_with_parent() -> None:
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the view stops the child itself on exit


def _display_host(bind: str) -> str:
    """The host name to print in URLs for a bind address."""
    if bind in ("0.0.0.0", "::", ""):
        return socket.gethostname()
    return f"[{bind}]" if ":" in bind else bind


def start(exe: str, *, web: bool, bind: str = "127.0.0.1", web_port: int = 9090,
          grpc_port: int | None = None, timeout: float = START_TIMEOUT) -> Viewer:
    """Start the viewer; raises CliError (one line) if it does not come up."""
    argv = [exe, "--bind", bind, "--port", str(grpc_port) if grpc_port else "auto"]
    if web:
        argv += ["--serve-web", "--web-viewer-port", str(web_port)]
    env = dict(os.environ, CI="1", RUST_LOG_STYLE="never", NO_COLOR="1")
    try:
        proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, errors="replace",
                                preexec_fn=_die_with_parent)
    except OSError as e:
        raise CliError(f"cannot start the viewer {exe}: {e.strerror or e}") from None
    found: dict[str, tuple] = {}
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:  # drains the pipe for the child's whole life (a full pipe would stall it)
        for raw in proc.stderr:
            line = _ANSI.sub("", raw).strip()
            lines.append(line)
            del lines[:-20]
            for key, pattern in (("grpc", _GRPC), ("web", _WEB)):
                m = pattern.search(line)
                if m and key not in found:
                    found[key] = (m.group(1), int(m.group(2)))
            if "grpc" in found and ("web" in found or not web):
                ready.set()
        ready.set()

    threading.Thread(target=read, name="rerun-log", daemon=True).start()
    end = time.monotonic() + timeout
    while not ready.wait(0.05) and time.monotonic() < end:
        pass
    if not web:  # the native viewer reports its port before it opens a window, which may fail
        settle = time.monotonic() + NATIVE_SETTLE
        while proc.poll() is None and time.monotonic() < settle:
            time.sleep(0.05)
    if "grpc" not in found or (web and "web" not in found) or proc.poll() is not None:
        rc = proc.poll()
        viewer = Viewer(proc, "", None, lines)
        viewer.stop()
        why = viewer.why() if lines else f"no ports reported within {timeout:g} s"
        what = "web viewer" if web else "native viewer"
        status = "exited" if rc is not None else "did not come up"
        hint = " (--web-port 0 picks a free port)" if web and "already in use" in why else ""
        raise CliError(f"the Rerun {what} {status}: {why}{hint}")
    host = _display_host(bind)
    grpc_port = found["grpc"][1]
    local = {"0.0.0.0": "127.0.0.1", "::": "[::1]", "": "127.0.0.1"}.get(bind, host)
    grpc_local = f"rerun+http://{local}:{grpc_port}/proxy"  # where this process logs to
    web_url = None
    if web:
        page = f"rerun+http://{host}:{grpc_port}/proxy"
        web_url = f"http://{host}:{found['web'][1]}/?url={quote(page, safe='')}"
    return Viewer(proc, grpc_local, web_url, lines)
