"""`sil view`: a real flight recorded through Zenoh to .rrd and read back with Rerun's own
API, tlog replay, the viewer child processes, `sil up --view`, the lab's .rrd, bad input.

The content is checked against the simulator's exact truth (``--record``): the positions a
view logs are the truth's, as Rerun stores them (float32).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from sil_tools.procs import free_port
from tests import ROOT

PY = sys.executable
HANG = 120.0  # wall-clock hang guard [s]; what is asserted is in sim time

try:
    import rerun  # noqa: F401
    HAVE_RERUN = True
except ImportError:
    HAVE_RERUN = False

needs_rerun = pytest.mark.skipif(
    not HAVE_RERUN and os.environ.get("CI") != "true",
    reason="rerun-sdk is not installed (the [view] extra; `make test` installs it)")


def read_rrd(path: Path) -> dict[str, list]:
    """Entity path -> [(times [ns] or None for static, record batch)] (Rerun's own reader)."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    store = RrdReader(str(path)).stream().collect()
    for ch in store.stream():
        rb = ch.to_record_batch()
        t = None if ch.is_static else rb.column("sim_time").cast(pa.int64()).to_numpy()
        out.setdefault(ch.entity_path, []).append((t, rb))
    return out


def column(rrd: dict, entity: str, name: str, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Times [ns] and values (rows of ``width``) of one component, sorted by time."""
    import pyarrow as pa

    ts, vs = [], []
    for t, rb in rrd.get(entity, []):
        if t is None:
            continue
        v = rb.column(name)
        while pa.types.is_list(v.type) or pa.types.is_fixed_size_list(v.type):
            v = v.flatten()
        ts.append(t)
        vs.append(np.asarray(v.to_numpy(zero_copy_only=False)).reshape(len(t), width))
    t, v = np.concatenate(ts), np.concatenate(vs)
    o = np.argsort(t, kind="stable")
    return t[o], v[o]


def rows(rrd: dict, entity: str, name: str) -> list[tuple[int, list]]:
    """(time [ns], the row's values as Python lists) of one component, in time order."""
    out = [(int(t[i]), v) for t, rb in rrd.get(entity, []) if t is not None
           for i, v in enumerate(rb.column(name).to_pylist())]
    return sorted(out, key=lambda r: r[0])


def states(rrd: dict, entity: str) -> list[str]:
    return [s for _, rb in rrd.get(entity, []) for row in rb.column("StateChange:state").to_pylist()
            for s in row]


@pytest.fixture(scope="module")
def flight(sil_module_stack_factory, tmp_path_factory):
    """10 s of the lab's square mission at --speed 0 (takeoff, then AUTO.MISSION from 8 s)
    watched by `sil view --save`; the autopilot writes a tlog.

    The view subscribes before the autopilot starts, while the simulator's clock is paused
    (it waits for an autopilot), so it sees the flight from its start.
    """
    if not HAVE_RERUN and os.environ.get("CI") != "true":
        pytest.skip("rerun-sdk is not installed (the [view] extra)")
    d = tmp_path_factory.mktemp("view")
    rrd, csv, tlog = d / "flight.rrd", d / "truth.csv", d / "flight.tlog"
    stack = sil_module_stack_factory(link=None, truth=False, order=["simulator"], speed=0.0, log_level="WARNING",
                                     sim_args=["--record", str(csv), "--duration", "10"],
                                     autopilot_args=["--lab-scenario", "square", "--tlog", str(tlog)])
    view = subprocess.Popen([PY, "-m", "sil_tools", "view", "--zenoh-port", str(stack.zenoh_port),
                             "--save", str(rrd), "--duration", "9.9", "--wait", "20"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        end = time.monotonic() + HANG
        while time.monotonic() < end:
            line = view.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "showing vehicle" in line:
                break
        assert lines and "showing vehicle(s) 1" in lines[-1], (lines, view.stderr.read())
        time.sleep(0.5)  # the subscriptions reach the simulator
        stack.start(order=["autopilot"])
        out, err = view.communicate(timeout=HANG)
        assert view.returncode == 0, err
        stack.procs["simulator"].wait(timeout=HANG)
    finally:
        if view.poll() is None:
            view.kill()
        stack.stop()
    truth = np.loadtxt(csv, delimiter=",")
    return {"rrd": rrd, "tlog": tlog, "truth": truth, "stderr": err, "dir": d}


def truth_at(truth: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    """Rows of the truth record at exactly these sim times."""
    index = {v: i for i, v in enumerate(np.round(truth[:, 0] * 1e9).astype(np.int64))}
    return truth[[index[int(t)] for t in t_ns]]


@needs_rerun
def test_a_live_flight_recorded_to_rrd_is_the_truth(flight):
    rrd = read_rrd(flight["rrd"])
    entities = set(rrd)
    for v in ("/world/v1/body", "/world/v1/body/rotors", "/world/v1/trail", "/world/v1/reference",
              "/world/v1/target", "/plot/v1/pos/vehicle", "/plot/v1/pos/reference", "/plot/v1/err/pos",
              "/plot/v1/err/att", "/plot/v1/att/vehicle", "/plot/v1/rates", "/plot/v1/rotors",
              "/plot/v1/thrust", "/plot/v1/battery", "/status/v1/mode", "/status/v1/armed",
              "/status/v1/summary", "/world"):
        assert v in entities, (v, sorted(entities))
    t, pos = column(rrd, "/world/v1/body", "Transform3D:translation", 3)
    # on sim time, from the start of the flight to its end, at the observe rate (50 Hz)
    assert t[0] <= 1_000_000_000 and t[-1] >= 9_900_000_000, (t[0], t[-1])
    assert np.all(np.diff(t) > 0) and len(t) >= 0.5 * 50 * 9.9, len(t)
    truth = truth_at(flight["truth"], t)
    ned = np.stack([truth[:, 1], -truth[:, 3], -truth[:, 5]], axis=1)  # NWU -> NED
    assert np.array_equal(pos, ned.astype(np.float32))  # Rerun keeps positions as float32
    assert pos[:, 2].min() < -2.0  # it flew (NED: up is negative)
    tw, w = column(rrd, "/plot/v1/rotors", "Scalars:scalars", 4)
    assert np.array_equal(tw, t) and np.array_equal(w, truth[:, 13:17])  # scalars stay float64
    # the autopilot's side: tracking errors, mode and arming, the mission's waypoints
    te, err = column(rrd, "/plot/v1/err/pos", "Scalars:scalars", 3)
    assert len(te) > 100 and np.abs(err).max() < 0.2  # against the reference model's output: small
    assert states(rrd, "/status/v1/mode")[-2:] == ["OFFBOARD", "AUTO.MISSION"]
    assert "ARMED" in states(rrd, "/status/v1/armed")
    t_wp, wps = rows(rrd, "/world/v1/mission/wp", "Points3D:positions")[-1]
    assert 7.9e9 <= t_wp <= 8.5e9  # uploaded at 8 s
    assert np.allclose(wps, [(4, 0, -2), (4, -4, -2), (0, -4, -2), (0, 0, -2)])  # NED, 2 m up
    strips = 0
    for tt, rb in rrd["/world/v1/trail"]:
        if tt is not None:
            strips += rb.num_rows
    assert strips >= len(t) / 25  # the trail: line strips of at most 25 points
    assert "sil view: vehicle 1: " in flight["stderr"] and " dropped" in flight["stderr"]


@needs_rerun
def test_the_autopilots_tlog_replays_into_the_same_views(flight, tmp_path):
    out = tmp_path / "replay.rrd"
    r = subprocess.run([PY, "-m", "sil_tools", "view", "--tlog", str(flight["tlog"]), "--save", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=HANG)
    assert r.returncode == 0, r.stderr
    assert "poses replayed" in r.stdout
    rrd = read_rrd(out)
    t, pos = column(rrd, "/world/v1/body", "Transform3D:translation", 3)
    assert np.all(np.diff(t) > 0)  # each message once, though the tlog holds it per link
    assert t[-1] >= 9_800_000_000 and len(t) >= 0.8 * 30 * 9.9  # LOCAL_POSITION_NED at 30 Hz
    truth = flight["truth"]
    live = t <= truth[-1, 0] * 1e9  # after the simulator stopped the vehicle's clock runs on wall time
    t, pos = t[live], pos[live]
    index = {int(round(v * 1000)): i for i, v in enumerate(truth[:, 0])}
    at = truth[[index[int(x // 1_000_000)] for x in t]]
    ned = np.stack([at[:, 1], -at[:, 3], -at[:, 5]], axis=1)
    assert np.abs(pos - ned).max() < 1e-3  # the autopilot's estimate, calm world: the truth
    assert "OFFBOARD" in states(rrd, "/status/v1/mode")
    assert "/world/v1/target" in rrd and "/plot/v1/err/pos" in rrd


@needs_rerun
def test_several_vehicles_in_one_view(sil_stack_factory, tmp_path):
    """Two pairs on consecutive Zenoh ports, as `sil up --vehicles 2` starts them. At --speed 1:
    the view's session reaches the second simulator's peer later than the first's, and at
    --speed 0 the 3 s flight can be over (0.3 s of wall time) before it does on a loaded
    machine; paced, a late subscription costs the first samples, not the flight."""
    stack = sil_stack_factory(link=None, truth=False, order=["simulator-1", "simulator-2"], speed=1.0,
                              vehicles=2, log_level="WARNING", sim_args=["--duration", "3"],
                              autopilot_args=["--lab-scenario", "helix", "--no-tlog"])
    out = tmp_path / "two.rrd"
    view = None
    try:
        view = subprocess.Popen([PY, "-m", "sil_tools", "view", "--zenoh-port", str(stack.zenoh_port),
                                 "--vehicles", "2", "--save", str(out), "--duration", "2.9", "--wait", "20"],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines = [view.stdout.readline() for _ in range(2)]
        assert "showing vehicle(s) 1, 2" in lines[-1], (lines, view.stderr.read() if view.poll() is not None else "")
        time.sleep(0.5)
        stack.start(order=["autopilot-1", "autopilot-2"])
        _, err = view.communicate(timeout=HANG)
        assert view.returncode == 0, err
    finally:
        if view is not None and view.poll() is None:
            view.kill()
        stack.stop()
    rrd = read_rrd(out)
    for v in (1, 2):
        t, pos = column(rrd, f"/world/v{v}/body", "Transform3D:translation", 3)
        assert t[-1] >= 2_900_000_000 and len(t) > 50, v
        assert f"sil view: vehicle {v}: " in err
    assert "/status/v2/mode" in rrd and "/plot/v2/err/pos" in rrd


class _Tlog:
    """A synthetic tlog: 8-byte big-endian µs stamp + packet, as the autopilot writes."""

    def __init__(self, path: Path, sysid: int = 1):
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink.dialects.v20 import common as mavlink

        self.M = mavlink
        self.f = open(path, "wb")
        self.us = 1_700_000_000_000_000
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=1)

    def write(self, b: bytes) -> None:
        self.us += 1000
        self.f.write(struct.pack(">Q", self.us) + b)

    def close(self) -> None:
        self.f.close()


@needs_rerun
def test_tlog_replay_dedupes_links_and_places_the_mission(tmp_path):
    path = tmp_path / "synthetic.tlog"
    tl = _Tlog(path)
    M, mav = tl.M, tl.mav
    home = (47.397742, 8.545594, 488.0)
    gcs = M.MAVLink(tl, srcSystem=255, srcComponent=190)
    gcs.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                       (4 << 16) | (4 << 24), M.MAV_STATE_STANDBY)
    mav.home_position_send(int(home[0] * 1e7), int(home[1] * 1e7), int(home[2] * 1000), 0, 0, 0,
                           [1, 0, 0, 0], 0, 0, 0)
    gcs.mission_count_send(1, 1, 2, 0)
    gcs.mission_item_int_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                              0, 0, 0, math.nan, int((home[0] + 5 / 111_319.49) * 1e7), int(home[1] * 1e7), 3.0, 0)
    gcs.mission_item_int_send(1, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                              0, 0, 0, math.nan, int(home[0] * 1e7), int(home[1] * 1e7), 3.0, 0)
    for k in range(50):
        for _link in range(2):  # the autopilot's tlog: every message once per link
            mav.attitude_send(k * 20, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
            mav.local_position_ned_send(k * 20, 0.1 * k, 0.0, -1.0, 0.0, 0.0, 0.0)
        if k % 10 == 0:
            mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                               M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED,
                               (4 << 16) | (4 << 24), M.MAV_STATE_ACTIVE)
            mav.position_target_local_ned_send(k * 20, M.MAV_FRAME_LOCAL_NED, 0, 5.0, 0.0, -3.0,
                                               0, 0, 0, 0, 0, 0, 0, 0)
    tl.close()
    out = tmp_path / "synthetic.rrd"
    r = subprocess.run([PY, "-m", "sil_tools", "view", "--tlog", str(path), "--save", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=HANG)
    assert r.returncode == 0, r.stderr
    rrd = read_rrd(out)
    t, pos = column(rrd, "/world/v1/body", "Transform3D:translation", 3)
    assert len(t) == 50 and t[-1] == 49 * 20 * 1_000_000  # deduplicated, on time_boot_ms
    assert np.allclose(pos[:, 0], 0.1 * np.arange(50), atol=1e-6)
    wps = rows(rrd, "/world/v1/mission/wp", "Points3D:positions")[-1][1]
    assert np.allclose(wps, [(5.0, 0.0, -3.0), (0.0, 0.0, -3.0)], atol=0.02)
    assert states(rrd, "/status/v1/mode") == ["AUTO.MISSION"]
    assert states(rrd, "/status/v1/armed") == ["DISARMED", "ARMED"]
    _, err = column(rrd, "/plot/v1/err/pos", "Scalars:scalars", 3)
    assert np.allclose(err[0], (0.0 - 5.0, 0.0, -1.0 + 3.0), atol=1e-6)  # position - setpoint


@needs_rerun
def test_flight_log_draws_the_autopilots_mission(tmp_path):
    import rerun as rr

    from sil_contract.bus import observers
    from sil_tools.view import log

    path = tmp_path / "mission.rrd"
    rec = log.new_recording()
    rec.set_sinks(rr.FileSink(str(path)))
    fl = log.FlightLog(rec, 3)
    fl.mission_path(1_000, observers.MissionPath(((22, math.nan, math.nan, 2.5), (16, 5.0, -2.0, 3.0),
                                            (178, math.nan, math.nan, math.nan), (21, 0.0, 0.0, math.nan))))
    rec.flush()
    rec.disconnect()
    rrd = read_rrd(path)
    (t, wps), = rows(rrd, "/world/v3/mission/wp", "Points3D:positions")
    assert t == 1_000 and np.allclose(wps, [(5.0, 2.0, -3.0), (0.0, 0.0, 0.0)])
    labels = [x for _, rb in rrd["/world/v3/mission/wp"] for row in rb.column("Points3D:labels").to_pylist()
              for x in row]
    assert labels == ["1", "3"]  # the items' own numbers


FAKE_VIEWER = """#!{py}
import os, sys, time
open({out!r}, "w").write(repr((sys.argv[1:], os.environ.get("CI"))))
sys.stderr.write("\\x1b[32m INFO\\x1b[0m re_grpc_server: Listening for gRPC connections on 127.0.0.1:45678. Connect\\n")
if "--serve-web" in sys.argv:
    sys.stderr.write("INFO re_sdk::web_viewer: Hosting a web-viewer at http://127.0.0.1:45999 - connect at\\n")
if {fail!r}:
    sys.stderr.write("Error: Adapter does not support drawing to texture format R32Float\\n")
    sys.exit(1)
sys.stderr.flush()
time.sleep(60)
"""


def _fake(tmp_path, fail=False) -> tuple[Path, Path]:
    exe, out = tmp_path / ("fail" if fail else "viewer"), tmp_path / "argv.txt"
    exe.write_text(FAKE_VIEWER.format(py=PY, out=str(out), fail=fail))
    exe.chmod(0o755)
    return exe, out


def test_the_viewer_child_gets_loopback_and_reports_its_ports(tmp_path):
    from sil_contract.runconfig import CliError
    from sil_tools.view import serve

    exe, out = _fake(tmp_path)
    v = serve.start(str(exe), web=False)  # --spawn: the native viewer and its gRPC server
    try:
        assert v.grpc_url == "rerun+http://127.0.0.1:45678/proxy" and v.web_url is None
        assert eval(out.read_text()) == (["--bind", "127.0.0.1", "--port", "auto"], "1")  # CI=1: no analytics
    finally:
        v.stop()
    assert v.proc.poll() is not None
    v = serve.start(str(exe), web=True, web_port=0)
    try:
        args = eval(out.read_text())[0]
        assert args[:4] == ["--bind", "127.0.0.1", "--port", "auto"] and "--serve-web" in args
        assert v.web_url == "http://127.0.0.1:45999/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A45678%2Fproxy"
    finally:
        v.stop()
    bad, _ = _fake(tmp_path, fail=True)
    with pytest.raises(CliError, match="native viewer exited: Error: Adapter does not support"):
        serve.start(str(bad), web=False, timeout=20)


@needs_rerun
def test_the_web_viewer_is_served_from_the_package_on_loopback_only():
    import psutil

    from sil_tools.view import serve

    v = serve.start(serve.bundled_executable(), web=True, web_port=0)
    try:
        listening = [c.laddr for c in psutil.Process(v.proc.pid).net_connections("inet")
                     if c.status == psutil.CONN_LISTEN]
        assert len(listening) == 2 and {a.ip for a in listening} == {"127.0.0.1"}, listening
        page = urllib.request.urlopen(v.web_url.split("?")[0], timeout=30).read().decode()
        assert "<html" in page.lower() and "rerun" in page.lower()
    finally:
        v.stop()


@needs_rerun
def test_sil_up_view_serves_and_its_exit_does_not_stop_the_stack(tmp_path):
    argv = [PY, "-m", "sil_tools", "up", "--view", "--view-port", "0", "--speed", "1",
            "--gcs-port", str(free_port()), "--api-port", str(free_port()), "--truth-port", str(free_port()),
            "--gcs-bind-port", "0", "--api-bind-port", "0",
            "--zenoh-port", str(free_port(socket.SOCK_STREAM)), "--log-level", "WARNING"]
    err = open(tmp_path / "stderr.log", "w+")
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=err, text=True)
    try:
        url = None
        end = time.monotonic() + HANG
        while url is None and time.monotonic() < end:
            line = p.stdout.readline()
            assert line, f"sil up exited: {p.poll()}"
            if line.startswith("sil view: open http://127.0.0.1:"):
                url = line.split()[-1]
        assert url is not None
        assert urllib.request.urlopen(url.split("?")[0], timeout=30).status == 200
        view = [c for c in _children(p.pid) if "view" in _cmdline(c)]
        assert len(view) == 1
        os.kill(view[0], signal.SIGKILL)
        end = time.monotonic() + HANG
        while "the stack keeps running" not in open(tmp_path / "stderr.log").read() and time.monotonic() < end:
            time.sleep(0.2)
        time.sleep(0.5)
        assert p.poll() is None and len(_children(p.pid)) == 2  # simulator and autopilot go on
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=30) == 0
    finally:
        if p.poll() is None:  # a failure: sil up stops its children on SIGTERM
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def _children(pid: int) -> list[int]:
    r = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(x) for x in r.stdout.split()]


def _cmdline(pid: int) -> str:
    try:
        return open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@needs_rerun
def test_the_lab_writes_rrd_next_to_its_figures(tmp_path):
    r = subprocess.run([PY, "-m", "sil_tools", "lab", "helix", "--in-process", "--world", "calm",
                        "--controller", "backstepping", "--rrd", "--out", str(tmp_path)],
                       cwd=ROOT, capture_output=True, text=True, timeout=HANG)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "helix_calm.png").exists()
    rrd = read_rrd(tmp_path / "helix_calm_backstepping.rrd")
    t, pos = column(rrd, "/world/v1/body", "Transform3D:translation", 3)
    assert t[0] == 0 and len(t) > 250 * 20 and pos[:, 2].min() < -4.0  # 250 Hz, the climbing helix
    _, err = column(rrd, "/plot/v1/err/pos", "Scalars:scalars", 3)
    assert np.abs(err[t > 9e9]).max() < 0.05


NO_RERUN = "import sys; sys.modules['rerun'] = None; from sil_tools.command import main; sys.exit(main({argv!r}))"


def test_bad_input_gets_one_line_and_exit_2(tmp_path):
    (tmp_path / "garbage.tlog").write_text("not a telemetry log\n" * 50)
    plane = _Tlog(tmp_path / "plane.tlog")
    plane.mav.heartbeat_send(plane.M.MAV_TYPE_FIXED_WING, plane.M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
    plane.close()
    d = str(tmp_path)
    no_display = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    cases = [  # (argv, expected text, needs rerun)
        (["-c", NO_RERUN.format(argv=["view"])], "needs the [view] extra", False),
        (["-c", NO_RERUN.format(argv=["up", "--view"])], "needs the [view] extra", False),
        (["-c", NO_RERUN.format(argv=["lab", "helix", "--rrd"])], "needs the [view] extra", False),
        (["-m", "sil_tools", "view", "--zenoh-port", str(free_port(socket.SOCK_STREAM)), "--wait", "0.5"],
         "no SIL stack at tcp/127.0.0.1", True),
        (["-m", "sil_tools", "view", "--tlog", f"{d}/plane.tlog", "--save", f"{d}/x.rrd"],
         "is a tlog of a FIXED_WING (ARDUPILOTMEGA) vehicle, not this PX4-compatible quadrotor", True),
        (["-m", "sil_tools", "view", "--tlog", f"{d}/garbage.tlog", "--save", f"{d}/x.rrd"],
         "not a tlog of a vehicle", True),
        (["-m", "sil_tools", "view", "--tlog", f"{d}/missing.tlog"], "cannot read", True),
        (["-m", "sil_tools", "view", "--tlog", f"{d}/plane.tlog", "--save", f"{d}/no/such/dir/x.rrd"],
         "does not exist", True),
        (["-m", "sil_tools", "view", "--save", d], "is a directory", True),
        (["-m", "sil_tools", "view", "--spawn"], "--spawn needs a display", True),
        (["-m", "sil_tools", "view", "--vehicles", "0"], "vehicles must be 1..254", False),
    ]

    def run(case):
        argv, _, _ = case
        r = subprocess.run([PY, *argv], cwd=ROOT, capture_output=True, text=True, timeout=60,
                           env=no_display)
        return r.returncode, r.stderr

    todo = [c for c in cases if HAVE_RERUN or not c[2]]
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(run, todo))
    for (argv, text, _), (rc, err) in zip(todo, results):
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and text in lines[0] and "Traceback" not in err, (argv, rc, err)
