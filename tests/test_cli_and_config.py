"""Command lines, airframe files and the compose file: bad input gets one line and exit 2."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time

import pytest

from sil_contract import airframe
from sil_tools.launcher import child_commands, up_options
from tests import ROOT
from sil_tools.procs import free_port

PY = sys.executable


def run(*argv, timeout=30):
    return subprocess.run([PY, *argv], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_default_airframe_is_os4_and_hovers_at_226_rad_s():
    af = airframe.load()
    assert af.name == "os4" and af.m == 0.65
    assert af.w_hover == pytest.approx(226.0, abs=1.0)
    assert af.thrust_max / (af.m * af.g) > 2.0


@pytest.mark.parametrize("text,match", [
    ("[airframe]\nm = -1.0\n", "missing"),
    ("this is = = not toml", "not valid TOML"),
])
def test_bad_airframe_files_are_refused(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(airframe.AirframeError, match=match):
        airframe.load(p)


def _os4_with(**changes) -> str:
    text = (ROOT / "sil_contract" / "airframes" / "os4.toml").read_text()
    lines = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        lines.append(f"{key} = {changes[key]}" if key in changes else line)
    return "\n".join(lines)


@pytest.mark.parametrize("changes,match", [
    ({"m": -0.65}, "m must be > 0"),
    ({"w_max": 200.0}, "cannot lift"),
    ({"w_min": 300.0}, "not below hover"),
    ({"Ix": '"big"'}, "finite number"),
])
def test_impossible_airframes_fail_fast_with_one_line_and_exit_2(tmp_path, changes, match):
    p = tmp_path / "af.toml"
    p.write_text(_os4_with(**changes))
    with pytest.raises(airframe.AirframeError, match=match):
        airframe.load(p)
    for module in ("simulator", "autopilot"):
        r = run("-m", module, "--airframe", str(p))
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and match in r.stderr


@pytest.mark.parametrize("argv", [
    ["-m", "simulator", "--speed", "-1"],
    ["-m", "simulator", "--no-such-flag"],
    ["-m", "autopilot", "--api-port", "70000"],
    ["-m", "autopilot", "--home", "1,2"],
    ["-m", "sil_tools", "up", "--speed", "fast"],
    ["-m", "simulator", "--physics-rate", "1000", "--control-rate", "300"],
])
def test_bad_flags_exit_2_without_traceback(argv):
    r = run(*argv)
    assert r.returncode == 2, r
    assert "Traceback" not in r.stderr and "error" in r.stderr


def test_every_command_has_help():
    for argv in (["-m", "simulator", "--help"], ["-m", "autopilot", "--help"], ["-m", "sil_tools", "up", "--help"],
                 [str(ROOT / "gcs_scripts" / "fly_waypoints.py"), "--help"],
                 [str(ROOT / "gcs_scripts" / "takeoff_land.py"), "--help"]):
        r = run(*argv)
        assert r.returncode == 0 and "usage" in r.stdout.lower(), argv


def test_launcher_passes_the_ports_to_the_right_process():
    args = up_options(["--gcs-port", "1", "--api-port", "2", "--truth-port", "3",
                                      "--zenoh-port", "4", "--speed", "0", "--seed", "7"])
    cmds = child_commands(args)
    sim, ap = " ".join(cmds["simulator"]), " ".join(cmds["autopilot"])
    assert "--truth-port 3" in sim and "--zenoh-port 4" in sim and "--speed 0.0" in sim and "--seed 7" in sim
    assert "--gcs-port 1" in ap and "--api-port 2" in ap and "--zenoh-port 4" in ap


def test_sil_up_starts_both_reports_a_crash_and_stops_cleanly():
    """`sil up` supervises: a child killed from outside is reported and sil exits non-zero."""
    ports = [str(free_port()) for _ in range(5)]
    argv = [PY, "-m", "sil_tools", "up", "--speed", "1", "--gcs-port", ports[0], "--api-port", ports[1],
            "--truth-port", ports[2], "--gcs-bind-port", "0", "--api-bind-port", "0",
            "--zenoh-port", str(free_port(__import__("socket").SOCK_STREAM))]
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        banner = p.stdout.readline()
        assert "SIL stack up" in banner
        children = _children(p.pid)
        end = time.monotonic() + 20
        while len(children) < 2 and time.monotonic() < end:
            time.sleep(0.2)
            children = _children(p.pid)
        assert len(children) == 2
        subprocess.run(["kill", "-9", str(children[0])], check=True)
        rc = p.wait(timeout=20)
        err = p.stderr.read()
        assert rc == 1 and "exited unexpectedly" in err
        assert not any(_alive(c) for c in children)  # the other one was stopped too
    finally:
        if p.poll() is None:
            p.kill()


def test_sil_up_stops_both_on_sigterm():
    argv = [PY, "-m", "sil_tools", "up", "--speed", "1", "--gcs-port", str(free_port()),
            "--api-port", str(free_port()), "--truth-port", str(free_port()),
            "--gcs-bind-port", "0", "--api-bind-port", "0",
            "--zenoh-port", str(free_port(__import__("socket").SOCK_STREAM))]
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "SIL stack up" in p.stdout.readline()
        end = time.monotonic() + 20
        while len(_children(p.pid)) < 2 and time.monotonic() < end:
            time.sleep(0.2)
        children = _children(p.pid)
        time.sleep(1.0)
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=20) == 0
        assert not any(_alive(c) for c in children)
    finally:
        if p.poll() is None:
            p.kill()


def _children(pid: int) -> list[int]:
    r = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(x) for x in r.stdout.split()]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


