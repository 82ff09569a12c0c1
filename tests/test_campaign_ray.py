"""Campaigns on a real Ray cluster on this machine (issue 13): one ``ray start --head`` on
127.0.0.1 for the module (2 CPUs), stopped by its session id (never ``ray stop``, which
kills every Ray process of the host). The same 20-run campaign gives identical rows locally
and on Ray; a Ray worker killed mid-campaign costs only its run, which Ray flies again; the
command line joins the cluster by address. Skipped without the ``ray`` package."""

from __future__ import annotations

import csv
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from sil_tools.lab.campaign import engines
from sil_tools.procs import free_port
from tests.test_campaign import SMOKE, reference, stable  # noqa: F401  (fixture)

# before Ray's import (it reads them then): stay on 127.0.0.1 (else Ray swaps a loopback node
# address for the host's routable one and the driver retries that forever), no usage stats,
# and a token file of this test session instead of ~/.ray/auth_token
TMP = Path(tempfile.mkdtemp(prefix="sil-ray-"))  # short: Ray's socket paths must fit 107 bytes
(TMP / "token").write_text(secrets.token_hex(32))
os.environ.update(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_USAGE_STATS_ENABLED="0",
                  RAY_AUTH_TOKEN_PATH=str(TMP / "token"))
ray = pytest.importorskip("ray", reason="Ray is an optional extra: pip install -e '.[ray]'")


def session_pids(sid: int) -> list[int]:
    """Live processes of session ``sid`` (Ray workers leave the head's process group, not its session)."""
    out = []
    for d in Path("/proc").glob("[0-9]*"):
        try:
            st = (d / "stat").read_text()
        except OSError:
            continue
        f = st[st.rfind(")") + 2:].split()
        if int(f[3]) == sid and f[0] != "Z":
            out.append(int(d.name))
    return out


def stop_session(sid: int, grace: float = 3.0) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in session_pids(sid):
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + grace
        while session_pids(sid) and time.monotonic() < end:
            time.sleep(0.1)
        if not session_pids(sid):
            return


@pytest.fixture(scope="module")
def cluster():
    tmp = TMP
    port = free_port(socket.SOCK_STREAM)
    ray_bin = shutil.which("ray", path=str(Path(sys.executable).parent)) or "ray"
    log = open(tmp / "head.log", "wb")
    head = subprocess.Popen([ray_bin, "start", "--head", "--block", "--node-ip-address", "127.0.0.1",
                             "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
                             "--disable-usage-stats", "--temp-dir", str(tmp / "r")],
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)  # waits for the head
        yield address, head.pid
    finally:
        ray.shutdown()
        stop_session(head.pid)
        head.wait(10)
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)


def ray_workers(sid: int, title: str = "ray::_ray_fly") -> list[int]:
    out = []
    for pid in session_pids(sid):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if cmd.startswith(title.encode()):
            out.append(pid)
    return out


def test_same_campaign_same_rows_on_ray(cluster, reference):  # noqa: F811
    got = {}
    info = engines.run_ray(SMOKE, list(range(SMOKE.runs)), cluster[0], 2,
                           lambda r: got.__setitem__(r["index"], r))
    assert info["cpus"] == 2
    assert {i: stable(r) for i, r in got.items()} == reference


def test_ray_worker_killed_mid_campaign_costs_only_its_run(cluster, reference):  # noqa: F811
    got, killed = {}, []

    def on_row(r):
        got[r["index"]] = r
        if len(got) == 3 and not killed:
            busy = ray_workers(cluster[1])
            assert busy, "no Ray worker flying a run"
            os.kill(busy[0], signal.SIGKILL)
            killed.append(busy[0])

    engines.run_ray(SMOKE, list(range(SMOKE.runs)), cluster[0], 2, on_row)
    assert killed and sorted(got) == list(range(20))
    assert not any(r["error"] for r in got.values())  # the killed run was flown again
    assert {i: stable(r) for i, r in got.items()} == reference


def test_command_line_joins_the_cluster_by_address(cluster, reference, tmp_path):  # noqa: F811
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "sil_tools", "lab", "campaign", "smoke", "--out", str(out),
                        "--ray", cluster[0]], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "20/20 runs" in r.stderr
    with open(out / "runs.csv", newline="") as fh:
        rows = {int(x["index"]): stable(x) for x in csv.DictReader(fh)}
    assert rows == reference
