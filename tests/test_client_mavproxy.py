"""MAVProxy (1.8.75 from PyPI, unmodified) in a non-interactive session against the stack.

Commands go to its stdin, its output is checked: it detects the vehicle, fetches every
parameter (the count it reports is our table's), reads and sets one, switches modes, arms,
takes off, returns. The flight itself is judged from the simulator's truth stream.

MAVProxy's ``mode NAME`` cannot switch a PX4 vehicle in 1.8.75 (it hands pymavlink's
(base, main, sub) tuple to a float field: "required argument is not a float", against PX4
SITL too), so modes are switched with ``long DO_SET_MODE 1 <main> <sub>`` and the names are
checked where MAVProxy shows them: its prompt and "Mode ..." lines, decoded from HEARTBEAT.
"""

from __future__ import annotations

import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from autopilot.params.table import PARAMS

MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
HANG_GUARD = 60.0  # wall seconds for any one expected line (a hang guard, not a budget)


class Session:
    def __init__(self, port: int, cwd: Path):
        self.p = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--no-state",
             "--default-modules=param,mode,arm,cmdlong,link,misc", "--cmd=set param_ftp 0"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd)
        self.lines: queue.Queue[str] = queue.Queue()
        self.log: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.put(line.rstrip())

    def wait_listening(self, port: int) -> None:
        """Until MAVProxy has bound its master port (so it hears the vehicle's first message)."""
        proc = psutil.Process(self.p.pid)
        sockets = getattr(proc, "net_connections", None) or proc.connections  # psutil < 6
        end = time.monotonic() + HANG_GUARD
        while not any(c.laddr and c.laddr.port == port for c in sockets(kind="udp")):
            assert self.p.poll() is None and time.monotonic() < end, "MAVProxy never opened its master port"
            time.sleep(0.05)

    def send(self, command: str) -> None:
        self.log.append(f">>> {command}")
        self.p.stdin.write(command + "\n")
        self.p.stdin.flush()

    def expect(self, pattern: str) -> re.Match:
        end = time.monotonic() + HANG_GUARD
        rx = re.compile(pattern)
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.log.append(line)
            m = rx.search(line)
            if m:
                return m
        raise AssertionError(f"MAVProxy never printed /{pattern}/; output:\n" + "\n".join(self.log[-40:]))

    def seen(self, pattern: str) -> None:
        """Wait for `pattern` unless an earlier expect already read past it."""
        if not any(re.search(pattern, line) for line in self.log):
            self.expect(pattern)

    def close(self) -> None:
        self.p.kill()
        self.p.wait()


@pytest.fixture
def stack(sil_stack_factory):
    # MAVProxy is the ground station, on the API link; the autopilot starts once it listens
    return sil_stack_factory(link=None, order=["simulator"])


def test_mavproxy_fetches_params_switches_modes_arms_and_takes_off(stack, tmp_path):
    truth = stack.truth(1)
    mp = Session(stack.api_port, tmp_path)
    try:
        mp.wait_listening(stack.api_port)
        stack.start(["autopilot"])  # MAVProxy sees the vehicle from its first message on
        mp.expect(r"Detected vehicle 1:1")
        n = int(mp.expect(r"Received (\d+) parameters").group(1))
        assert n == len(PARAMS)
        mp.send("param show MIS_TAKEOFF_ALT")
        mp.expect(r"MIS_TAKEOFF_ALT\s+2\.5")
        mp.send("param set COM_DISARM_PRFLT 120")
        for _ in range(20):  # "param show" prints MAVProxy's cache: poll until the echo landed
            mp.send("param show COM_DISARM_PRFLT")
            if float(mp.expect(r"COM_DISARM_PRFLT\s+(\S+)").group(1)) == 120.0:
                break
            time.sleep(0.1)
        else:
            raise AssertionError("PARAM_SET from MAVProxy never echoed: " + "\n".join(mp.log[-10:]))

        mp.send("long DO_SET_MODE 1 3 0")  # POSCTL needs manual control (PX4): none here
        mp.expect(r"DO_SET_MODE: TEMPORARILY_REJECTED")
        mp.send("long DO_SET_MODE 1 4 6")  # AUTO.LAND
        mp.expect(r"DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode AUTO.LAND")  # the vehicle's STATUSTEXT, shown as "AP: Mode AUTO.LAND"
        mp.send("takeoff 3")  # MAVProxy: p7 = 3 m relative (accepted while disarmed, like QGC)
        mp.expect(r"NAV_TAKEOFF: ACCEPTED")
        mp.expect(r"Mode TAKEOFF")
        # as a pilot waits for the vehicle to be ready: a slow start (a loaded machine, the
        # compiled kernels loading) leaves the simulator's first sample seconds behind
        mp.seen(r"State stream from the simulator is live")
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"ARMED")
        mp.expect(r"Takeoff complete")
        mp.expect(r"Mode LOITER")
        truth.wait_until(lambda s: abs(s.d + 3.0) < 0.2, 5.0, "hovering at 3 m (truth)")

        mp.send("long DO_SET_MODE 1 4 5")  # AUTO.RTL: climb to RTL_RETURN_ALT, home, land
        mp.expect(r"Mode (AUTO\.)?RTL")
        mp.expect(r"Disarmed: landed")
        truth.wait_until(lambda s: s.d > -0.05 and abs(s.n) < 0.5 and abs(s.e) < 0.5, 1.0,
                   "landed at home (truth)")
        assert all(p.poll() is None for p in stack.procs.values())
    finally:
        mp.close()
