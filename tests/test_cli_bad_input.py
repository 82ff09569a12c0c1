"""Every command answers bad input -- unknown flag, malformed TOML/JSON, impossible
airframe, unreadable or unwritable file -- with one line on stderr and exit code 2, at once.

(The full sweep, 65 cases over sil, sil lab, sil-sim, sil-autopilot and gcs_scripts, was run
by hand; these are one or two of each kind per command, run in parallel.)
"""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from tests import ROOT

PY = sys.executable


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("badinput")
    (d / "bad.toml").write_text("this is = = not toml\n")
    src = (ROOT / "sil_contract" / "airframes" / "os4.toml").read_text()
    assert "m = 0.65" in src
    (d / "neg.toml").write_text(src.replace("m = 0.65", "m = -0.65"))
    (d / "bad.json").write_text("{ not json")
    (d / "adir").mkdir()
    (d / "notakey").write_text("x")
    return d


CASES = [
    ["-m", "sil_tools", "--no-such-flag"],
    ["-m", "sil_tools", "up", "--no-such-flag"],
    ["-m", "sil_tools", "lab", "step", "--no-such-flag"],
    ["-m", "sil_tools", "keygen"],
    ["-m", "simulator", "--no-such-flag"],
    ["-m", "autopilot", "--no-such-flag"],
    ["gcs_scripts/fly_waypoints.py", "--no-such-flag"],
    ["gcs_scripts/params.py"],
    ["gcs_scripts/monitor.py", "--no-such-flag"],
    ["gcs_scripts/takeoff_land.py", "--no-such-flag"],
    ["-m", "sil_tools", "up", "--airframe", "{d}/bad.toml"],
    ["-m", "simulator", "--world", "{d}/bad.toml"],
    ["-m", "autopilot", "--airframe", "{d}/neg.toml"],
    ["-m", "simulator", "--airframe", "{d}/adir"],
    ["-m", "autopilot", "--zenoh-config", "{d}/bad.json"],
    ["-m", "simulator", "--zenoh-config", "{d}/missing.json"],
    ["-m", "autopilot", "--signing-key", "{d}/notakey"],
    ["-m", "autopilot", "--param-file", "{d}/adir"],
    ["-m", "autopilot", "--mission-file", "{d}/adir"],
    ["-m", "simulator", "--stats-file", "{d}/adir"],
    ["gcs_scripts/upload_plan.py", "{d}/bad.json"],
    ["gcs_scripts/fly_waypoints.py", "--file", "{d}/missing.json"],
]


def test_bad_input_gets_one_line_and_exit_2(files):
    def run(argv):
        argv = [a.format(d=files) for a in argv]
        try:
            r = subprocess.run([PY, *argv], cwd=ROOT, capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:
            return argv, None, "accepted it and kept running"
        return argv, r.returncode, r.stderr

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(run, CASES))
    bad = []
    for argv, rc, err in results:
        lines = err.strip().splitlines()
        if rc != 2 or "Traceback" in err or len(lines) != 1 or "error" not in lines[0]:
            bad.append((" ".join(argv), rc, err[-300:]))
    assert not bad, bad
