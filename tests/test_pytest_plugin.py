"""The pytest plugin as a user meets it: a small project that depends only on the installed
plugin (no conftest.py), run by pytest in a subprocess (pytester): a passing mission test and
a failing one (its report), two stacks at once under pytest-xdist, an interrupted run, an
external vehicle (--sil-connect), and bad input (one clear error each, no stray process).

Each inner run starts real stacks at --speed 0; flights are kept short.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import uuid

import psutil
import pytest

from sil_runtime import placement
from sil_tools.testing import Stack
from sil_tools.testing.stack import shift_cpus, worker_index
from sil_tools.testing.ports import PortLease
from tests import ROOT

pytest_plugins = ["pytester"]

DOCS = ROOT / "docs" / "testing.md"
WALL = 240  # hang guard of one inner pytest run [wall s]


def docs_example() -> str:
    """The complete test of docs/testing.md, exactly as the docs show it."""
    text = DOCS.read_text()
    block = text.split("## A complete test", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    assert len(block.strip().splitlines()) < 20, "the docs promise an example under 20 lines"
    return block


@pytest.fixture
def tag(monkeypatch) -> str:
    """Marks every process the inner run starts (inherited environment), to find strays."""
    value = uuid.uuid4().hex
    monkeypatch.setenv("SIL_PLUGIN_TEST_TAG", value)
    return value


def tagged(tag: str) -> list[psutil.Process]:
    out = []
    for p in psutil.process_iter():
        try:
            if p.pid != os.getpid() and p.status() != psutil.STATUS_ZOMBIE and \
                    p.environ().get("SIL_PLUGIN_TEST_TAG") == tag:
                out.append(p)
        except (psutil.Error, OSError):
            continue
    return out


def assert_no_strays(tag: str) -> None:
    end = time.monotonic() + 15.0  # teardown may still be reaping
    while tagged(tag) and time.monotonic() < end:
        time.sleep(0.2)
    left = [(p.pid, " ".join(p.cmdline()[:4])) for p in tagged(tag)]
    assert not left, f"processes left behind: {left}"


def test_passing_and_failing_mission_tests_and_the_failure_report(pytester, tag):
    pytester.makepyfile(test_mission=docs_example(), test_fails="""
        import pytest

        @pytest.mark.sil(seed=7)
        def test_misses(sil_vehicle, sil_truth):
            sil_vehicle.takeoff()
            sil_truth.assert_near((5, 0, -2.5), 0.2)  # it hovers at (0, 0, -2.5): fails
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", timeout=WALL)
    out = result.stdout.str()
    result.assert_outcomes(passed=1, failed=1)
    report = out.split("sil: stack", 1)[1]
    assert "rerun: pytest 'test_fails.py::test_misses'" in report
    assert "seed 7" in report and "same stack by hand: sil up --speed 0 --seed 7" in report
    assert re.search(r"simulator \(running\): \S+ -m simulator .*--seed 7", report)
    assert re.search(r"autopilot \(running\): \S+ -m autopilot .*--data-dir", report)
    assert "state stream live" in report  # the processes' own last lines
    assert re.search(r"tlog: \S+\.tlog", report)
    assert re.search(r"vehicle 1 truth at sim t=[\d.]+ s: N -?0\.\d\d E -?0\.\d\d D -2\.\d\d m", report)
    assert re.search(r"vehicle 1: AUTO\.\w+, armed, N ", report)  # its own telemetry
    assert re.search(r"vehicle 1: [45]\.\d{3} m from \(5, 0, -2\.5\)", out)  # the assertion's own words
    assert_no_strays(tag)


def test_two_stacks_fly_at_once_under_xdist(pytester, tag, tmp_path):
    meet = tmp_path / "meet"
    meet.mkdir()
    pytester.makepyfile(test_pair=f"""
        import json, os, time
        import pytest

        MEET = {str(meet)!r}

        @pytest.mark.parametrize("me", ["a", "b"])
        def test_flies(sil_stack, sil_vehicle, sil_truth, me):
            sil_vehicle.takeoff()
            sil_truth.wait_near((0, 0, -2.5), 0.2)
            with open(os.path.join(MEET, me), "w") as f:
                cmd = sil_stack.commands["simulator"]
                cpus = cmd[cmd.index("--cpus") + 1] if "--cpus" in cmd else None
                json.dump({{"api": sil_stack.api_port, "pid": os.getpid(), "cpus": cpus}}, f)
            other = os.path.join(MEET, "b" if me == "a" else "a")
            end = time.monotonic() + 120
            while not os.path.exists(other):  # both airborne at the same time, or this fails
                assert time.monotonic() < end, "the other stack never flew alongside"
                sil_stack.pump(0.05)
            sil_vehicle.land()
            sil_truth.assert_landed()
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-n", "2", timeout=WALL)
    result.assert_outcomes(passed=2)
    a, b = (json.loads((meet / n).read_text()) for n in ("a", "b"))
    assert a["pid"] != b["pid"] and a["api"] != b["api"]  # two workers, two stacks, own ports
    if placement.SUPPORTED and len(placement.allowed_cpus()) >= 2:  # and each pair on its own CPU
        assert a["cpus"] is not None and b["cpus"] is not None and a["cpus"] != b["cpus"], (a, b)
    assert_no_strays(tag)


def test_an_interrupted_run_leaves_no_process_behind(pytester, tag, tmp_path):
    pids = tmp_path / "pids.json"
    pytester.makepyfile(test_long=f"""
        import json

        def test_hovers_for_ever(sil_stack, sil_vehicle):
            sil_vehicle.takeoff()
            with open({str(pids)!r}, "w") as f:
                json.dump([p.pid for p in sil_stack.procs.values()], f)
            sil_vehicle.hover(10000)
    """)
    run = subprocess.Popen([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q"], cwd=pytester.path,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + WALL
        while not pids.exists() or not pids.read_text():
            assert run.poll() is None and time.monotonic() < end, run.communicate()[0]
            time.sleep(0.1)
        children = json.loads(pids.read_text())
        assert all(psutil.pid_exists(p) for p in children)
        run.send_signal(signal.SIGINT)  # Ctrl-C
        out = run.communicate(timeout=WALL)[0]  # the hang guard of an inner run: a loaded machine tears down slowly
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 2 and "KeyboardInterrupt" in out, out  # pytest: interrupted
    gone = [p for p in children if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
    assert not gone, f"still running after Ctrl-C: {gone}"
    assert_no_strays(tag)


def test_the_same_file_runs_against_an_external_vehicle(pytester, tag, tmp_path):
    """--sil-connect: nothing started, the vehicle's telemetry drives the waits, truth
    assertions are skipped with a warning saying why."""
    outside = Stack(log_dir=tmp_path / "outside", truth=False).start()  # "PX4 SITL"
    try:
        pytester.makepyfile(test_mission=docs_example())
        result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-W", "default",
                                               "--sil-connect", f"udpin:127.0.0.1:{outside.api_port}",
                                               timeout=WALL)
    finally:
        codes = outside.stop()
    out = result.stdout.str()
    result.assert_outcomes(passed=1)
    assert "attached to udpin:127.0.0.1:" in out
    assert "TruthSkipped" in out and "no ground truth from an external vehicle" in out, out
    assert codes == {"simulator": 0, "autopilot": 0}


def inner_reports(path) -> dict[str, tuple[str, str]]:
    """An inner run's junit report: test name -> (outcome, its message)."""
    import xml.etree.ElementTree as ET

    out = {}
    for case in ET.parse(path).getroot().iter("testcase"):
        kind = next((c for c in case if c.tag in ("error", "failure", "skipped")), None)
        out[case.get("name")] = ("passed", "") if kind is None else (kind.tag, kind.get("message", ""))
    return out


def report_of(out: str, name: str) -> str:
    """The part of an inner run's report about test ``name`` (its ERROR/FAILURES block)."""
    blocks = re.split(r"^_{3,} (?:ERROR at \w+ of )?(\w+) _{3,}$", out, flags=re.M)
    found = [text for head, text in zip(blocks[1::2], blocks[2::2]) if head == name]
    assert found, f"{name}: not in the report"
    return "".join(found).split("=========", 1)[0]


def test_bad_input_one_clear_error_each_and_nothing_left_running(pytester, tag):
    """Bad marker arguments and values, bad factory keywords, a fixed port in use: each test
    fails in setup (or its factory call) with its own one line, nothing is started. One inner
    run holds them all (each test judged by its own junit entry); a bad --sil-connect URL
    stops pytest before it collects."""
    with PortLease(1) as lease, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", lease.base))
        pytester.makepyfile(test_typo="""
            import pytest

            @pytest.mark.sil(sped=2)  # an unknown marker argument
            def test_typo(sil_vehicle):
                pass
        """, test_busy=f"""
            import pytest

            @pytest.mark.sil(api_port={lease.base})  # a fixed port that is in use
            def test_busy(sil_vehicle):
                pass
        """, test_factory="""
            def test_link(sil_stack_factory):
                sil_stack_factory(link="radio")

            def test_preload_without_a_ground_station(sil_stack_factory):
                sil_stack_factory(link=None, params={"MIS_TAKEOFF_ALT": 4})
        """, test_values="""
            import pytest

            @pytest.mark.sil(world="no-such-world")  # values checked by sil up's own parser
            def test_world(sil_stack):
                pass

            @pytest.mark.sil(controller="lqr")
            def test_controller(sil_stack):
                pass
        """)
        result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--junitxml=inner.xml", timeout=WALL)
    result.assert_outcomes(errors=4, failed=2)
    out = result.stdout.str()
    got = inner_reports(pytester.path / "inner.xml")
    assert got["test_typo"][0] == "error" and \
        "@pytest.mark.sil: unknown argument 'sped' (known: world, seed" in got["test_typo"][1]
    assert got["test_busy"][0] == "error" and \
        f"api port {lease.base} is in use by another process" in got["test_busy"][1]
    assert got["test_link"][0] == "failure" and \
        "sil_stack_factory: link='radio': 'api', 'gcs' or None" in got["test_link"][1]
    assert got["test_preload_without_a_ground_station"][0] == "failure" and \
        "sil_stack_factory(link=None): params and mission are preloaded by the plugin's ground station" \
        in got["test_preload_without_a_ground_station"][1]
    assert got["test_world"][0] == "error" and "no-such-world" in got["test_world"][1]
    assert got["test_controller"][0] == "error" and \
        "argument --controller: invalid choice: 'lqr'" in got["test_controller"][1]
    for name in ("test_typo", "test_busy", "test_link", "test_preload_without_a_ground_station",
                 "test_world", "test_controller"):
        assert "\n" not in got[name][1].strip(), (name, got[name][1])  # one line each
    assert "Traceback" not in out and "another exception" not in out
    for name in ("test_typo", "test_link", "test_preload_without_a_ground_station"):
        assert not re.search(r"-+ sil: stack -+", report_of(out, name)), name  # no stack was made
    assert_no_strays(tag)

    # a bad --sil-connect URL: pytest stops before collecting, one ERROR line, exit code 4
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--sil-connect", "nonsense", timeout=WALL)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    errors = [ln for ln in result.stderr.str().splitlines() if ln.startswith("ERROR")]
    assert errors == ["ERROR: --sil-connect 'nonsense': not a MAVLink connection URL (udpin:HOST:PORT, "
                      "udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial device /dev/ttyX[,BAUD])"]


def test_port_leases_never_overlap_within_or_across_processes():
    leases = [PortLease(7) for _ in range(5)]
    try:
        spans = sorted((lz.base, lz.base + lz.count) for lz in leases)
        assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:]))
        code = ("from sil_tools.testing.ports import PortLease; import sys; "
                "l = PortLease(7); print(l.base)")
        other = int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                   check=True).stdout)
        assert all(not (b <= other < e) for b, e in spans)
    finally:
        for lz in leases:
            lz.release()


def test_parallel_workers_place_their_pairs_on_different_cpus(monkeypatch):
    """Worker k's stacks start k CPUs along the allowed ones (sil up puts pair i on CPU i, so
    one-vehicle stacks of every worker would share the first); a serial run is unchanged."""
    for env, k in (("gw0", 0), ("gw3", 3), ("", 0), ("master", 0)):
        monkeypatch.setenv("PYTEST_XDIST_WORKER", env)
        assert worker_index() == k
    monkeypatch.delenv("PYTEST_XDIST_WORKER")
    assert worker_index() == 0
    commands = {"simulator-1": ["--x", "1", "--cpus", "0"], "autopilot-1": ["--cpus", "0"],
                "simulator-2": ["--cpus", "2"], "autopilot-2": ["--cpus", "5"], "router": ["--y"]}
    shift_cpus(commands, 1, [0, 2, 5])
    assert commands == {"simulator-1": ["--x", "1", "--cpus", "2"], "autopilot-1": ["--cpus", "2"],
                        "simulator-2": ["--cpus", "5"], "autopilot-2": ["--cpus", "0"], "router": ["--y"]}
    shift_cpus(commands, 3, [0, 2, 5])  # a whole turn: where they were
    assert commands["simulator-1"] == ["--x", "1", "--cpus", "2"]
    one = {"simulator": ["--cpus", "0"]}
    shift_cpus(one, 1, [0])  # one CPU: nowhere else to go
    shift_cpus(one, 0, [0, 1])  # worker 0, or no xdist: as sil up places it
    assert one == {"simulator": ["--cpus", "0"]}
