"""gcs_scripts/upload_plan.py, params.py and monitor.py as a user runs them, against the stack.

Outcomes are judged from the simulator's truth stream and the scripts' exit codes.
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from sil_tools.testing.gcs import WALL_CAP
from tests import ROOT

SCRIPTS = ROOT / "gcs_scripts"


@pytest.fixture
def stack(sil_stack_factory):
    return sil_stack_factory(link=None)  # the scripts are the ground stations


def script(stack, name, *args, timeout=WALL_CAP):
    cmd = [sys.executable, str(SCRIPTS / name), "--connect", f"udpin:127.0.0.1:{stack.api_port}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_params_script_gets_sets_dumps_and_loads(stack, tmp_path):
    r = script(stack, "params.py", "get", "MIS_TAKEOFF_ALT", "COM_RC_IN_MODE")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "MIS_TAKEOFF_ALT = 2.5" in r.stdout and "COM_RC_IN_MODE = 1" in r.stdout
    r = script(stack, "params.py", "set", "MIS_TAKEOFF_ALT", "3.5")
    assert r.returncode == 0 and "MIS_TAKEOFF_ALT = 3.5" in r.stdout, r.stdout + r.stderr
    r = script(stack, "params.py", "set", "MIS_TAKEOFF_ALT", "999")  # out of range: refused
    assert r.returncode == 1 and "refused" in r.stderr and "out of range" in r.stderr, r.stderr
    dump = tmp_path / "v.params"
    r = script(stack, "params.py", "dump", str(dump))
    assert r.returncode == 0, r.stderr
    rows = [ln.split("\t") for ln in dump.read_text().splitlines() if not ln.startswith("#")]
    assert {row[2]: row[3] for row in rows}["MIS_TAKEOFF_ALT"] == "3.5"
    (tmp_path / "in.params").write_text("# mine\n1\t1\tMIS_TAKEOFF_ALT\t4.0\t9\n1\t1\tCOM_OBL_RC_ACT\t4\t6\n")
    r = script(stack, "params.py", "load", str(tmp_path / "in.params"))
    assert r.returncode == 0 and "loaded 2 of 2" in r.stdout, r.stdout + r.stderr
    r = script(stack, "params.py", "get", "MIS_TAKEOFF_ALT", "COM_OBL_RC_ACT")
    assert "MIS_TAKEOFF_ALT = 4" in r.stdout and "COM_OBL_RC_ACT = 4" in r.stdout
    assert script(stack, "params.py", "set", "MIS_TAKEOFF_ALT", "abc").returncode == 2


def test_upload_plan_flies_a_qgc_plan_while_monitor_reports(stack, tmp_path):
    truth = stack.truth(1)
    mon = subprocess.Popen([sys.executable, str(SCRIPTS / "monitor.py"), "--connect",
                            f"udpin:127.0.0.1:{stack.gcs_port}", "--period", "0.2", "--lines", "400"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = None
    try:
        since = truth.t
        run = subprocess.Popen([sys.executable, str(SCRIPTS / "upload_plan.py"), "--connect",
                                f"udpin:127.0.0.1:{stack.api_port}", str(SCRIPTS / "examples" / "square.plan")],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        out = run.communicate(timeout=WALL_CAP)[0]
        assert run.returncode == 0, out
        assert "uploaded 7 items" in out and "landed and disarmed" in out and "reached item 7/7" in out, out
        visited = {i for s in truth.between(since)  # every truth sample of the flight
                   for i, wp in enumerate(((5.0, 0.0), (5.0, 5.0), (0.0, 5.0)))
                   if math.hypot(s.n - wp[0], s.e - wp[1]) < 0.5 and abs(s.d + 3) < 0.3}
        assert visited == {0, 1, 2}, visited
        last = truth.latest
        assert last.d > -0.05 and math.hypot(last.n, last.e) < 0.5  # landed at home
    finally:
        if run is not None and run.poll() is None:
            run.kill()
        mon.kill()
        mon_out = mon.communicate()[0]
    status = [ln for ln in mon_out.splitlines() if " | " in ln]
    assert any("AUTO.MISSION" in ln and "ARMED" in ln and "wp " in ln and " V " in ln for ln in status), mon_out[-2000:]


def test_upload_plan_refuses_a_bad_file_with_exit_2(stack, tmp_path):
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem", "complexItemType": "survey"}]}}')
    r = script(stack, "upload_plan.py", str(bad))
    assert r.returncode == 2 and "survey" in r.stderr
