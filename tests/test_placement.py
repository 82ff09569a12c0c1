"""CPU placement (issue 10): `sil up` pins each pair, Zenoh threads included, to one CPU by
default, race-free (each process sets its own mask before Zenoh starts), round-robin over
the CPUs it may use, within cgroup limits; `--pin none` opts out."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from sil_runtime import placement
from sil_tools.launcher import child_commands, up_options
from sil_tools.procs import stop_processes
from tests import ROOT
from sil_tools.procs import free_port

linux_only = pytest.mark.skipif(not placement.SUPPORTED, reason="CPU affinity is Linux-only")


def test_cpu_lists_parse_and_print_like_linux():
    assert placement.parse_cpus("0") == {0}
    assert placement.parse_cpus("0-3,5") == {0, 1, 2, 3, 5}
    assert placement.format_cpus({0, 1, 2, 3, 5, 7, 8}) == "0-3,5,7-8"
    for bad in ("", "a", "3-1", "-1", "0,,x"):
        with pytest.raises(placement.PlacementError):
            placement.parse_cpus(bad)


def test_pairs_go_round_robin_over_the_allowed_cpus():
    same = placement.plan(5, "same", [2, 5, 7])
    assert [a for a, _ in same] == [{2}, {5}, {7}, {2}, {5}] and all(a == b for a, b in same)
    split = placement.plan(2, "split", [0, 1, 2])
    assert split == [({0}, {1}), ({2}, {0})]
    assert placement.plan(3, "none", [0, 1]) == [(None, None)] * 3
    if placement.SUPPORTED:
        assert placement.plan(1, "same", [4]) == [({4}, {4})]  # one CPU allowed: both on it


def test_a_cgroup_cpu_quota_limits_the_cpus_used(tmp_path, monkeypatch):
    (tmp_path / "cpu.max").write_text("150000 100000\n")  # docker --cpus 1.5 (cgroup v2)
    assert placement.cpu_quota(tmp_path) == pytest.approx(1.5)
    (tmp_path / "cpu.max").write_text("max 100000\n")
    assert placement.cpu_quota(tmp_path) is None
    v1 = tmp_path / "cpu"
    v1.mkdir()
    (v1 / "cpu.cfs_quota_us").write_text("100000\n")  # cgroup v1: one CPU's worth
    (v1 / "cpu.cfs_period_us").write_text("100000\n")
    assert placement.cpu_quota(tmp_path) == pytest.approx(1.0)
    if placement.SUPPORTED:
        monkeypatch.setattr(placement, "cpu_quota", lambda: 1.5)
        monkeypatch.setattr(placement.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
        assert placement.allowed_cpus() == [0, 1]


def test_sil_up_pins_by_default_and_opts_out():
    cmds = child_commands(up_options(["--vehicles", "3"]))
    if placement.SUPPORTED:
        allowed = placement.allowed_cpus()
        for k in range(3):
            want = str(allowed[k % len(allowed)])
            for role in ("simulator", "autopilot"):
                argv = cmds[f"{role}-{k + 1}"]
                assert argv[argv.index("--cpus") + 1] == want
    none = child_commands(up_options(["--pin", "none"]))
    assert all("--cpus" not in argv for argv in none.values())


def _threads_cpus(pid: int, timeout: float = 30.0) -> dict:
    """Allowed CPUs of every thread, once Zenoh's threads are up (more than the main thread)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        th = placement.thread_cpus(pid)
        if len(th) >= 4:
            time.sleep(0.5)  # let the rest start
            return placement.thread_cpus(pid)
        time.sleep(0.1)
    raise AssertionError("no Zenoh threads")


@linux_only
def test_every_thread_of_both_processes_runs_on_the_pairs_cpu(tmp_path):
    """`sil up` (default --pin same): the simulator's and the autopilot's threads, the
    Zenoh runtime's included, are all confined to the pair's CPU."""
    cpu = placement.allowed_cpus()[-1]
    ports = [free_port() for _ in range(3)]
    up = subprocess.Popen([sys.executable, "-m", "sil_tools", "up", "--gcs-port", str(ports[0]),
                           "--api-port", str(ports[1]), "--truth-port", str(ports[2]),
                           "--zenoh-port", str(free_port(socket.SOCK_STREAM)), "--gcs-bind-port", "0",
                           "--api-bind-port", "0", "--log-level", "WARNING"], cwd=ROOT,
                          stdout=subprocess.DEVNULL, env={**os.environ, "XDG_STATE_HOME": str(tmp_path)},
                          preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))  # as `taskset -c CPU sil up`
    try:
        kids = []
        end = time.monotonic() + 30
        while len(kids) < 2 and time.monotonic() < end:
            kids = [int(p) for p in os.listdir("/proc") if p.isdigit() and _ppid(int(p)) == up.pid]
            time.sleep(0.1)
        assert len(kids) == 2
        for pid in kids:
            cpus = _threads_cpus(pid)
            assert len(cpus) >= 4 and set(cpus.values()) == {frozenset({cpu})}, cpus
    finally:
        stop_processes([up])


@linux_only
def test_threads_started_before_the_pin_are_pinned_too():
    """sil-sim and sil-autopilot load their modules before they apply --cpus (a library may
    start a thread then: numpy's OpenBLAS does); apply pins every thread the process has."""
    cpu = placement.allowed_cpus()[-1]
    code = ("import threading, os, numpy; from sil_runtime import placement; "
            "e = threading.Event(); t = threading.Thread(target=e.wait); t.start(); "
            f"placement.apply(frozenset({{{cpu}}})); "
            "print(len(os.listdir('/proc/self/task')), sorted(set(map(placement.format_cpus, "
            "placement.thread_cpus(os.getpid()).values())))); e.set()")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    threads, masks = r.stdout.split(" ", 1)
    assert int(threads) >= 2 and masks.strip() == f"['{cpu}']", r.stdout


def _ppid(pid: int) -> int:
    try:
        return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


@linux_only
def test_a_cpu_the_process_may_not_use_is_one_line_exit_2():
    bad = str(max(os.cpu_count() or 1, 64) + 7)
    for mod in ("simulator", "autopilot"):
        r = subprocess.run([sys.executable, "-m", mod, "--cpus", bad], cwd=ROOT, capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not available" in r.stderr, r.stderr
    r = subprocess.run([sys.executable, "-m", "simulator", "--cpus", "x"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "CPU list" in r.stderr
