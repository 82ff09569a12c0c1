"""A real ``sil-sim --estimator ekf`` process on loopback (issue 20): its state samples carry
the sensor block at each sensor's rate and no state; answered by a minimal autopilot stand-in
(a Zenoh session that sends each sample's actuator answer, rotors stopped)."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys

import zenoh

from sil_contract import frames
from sil_contract.bus import keys, link, wire
from sil_tools.procs import free_port, stop_processes
from tests import ROOT

HOME = (46.5, 6.6, 372.0)  # not the default: the GPS reports around the --home given


def test_sil_sim_with_the_ekf_sends_sensor_blocks_at_their_rates():
    port = free_port(socket.SOCK_STREAM)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "gcs_scripts")])}
    sim = subprocess.Popen([sys.executable, "-m", "simulator", "--estimator", "ekf", "--world", "moderate",
                            "--seed", "3", "--zenoh-port", str(port), "--truth-port", str(free_port()),
                            "--speed", "0", "--duration", "2", "--home", ",".join(map(str, HOME))],
                           cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    samples = []
    try:
        with zenoh.open(link.session_config(connect=[f"tcp/127.0.0.1:{port}"])) as s:
            rx = link.LockstepReceiver(s, keys.state(1))
            pub = link.lockstep_publisher(s, keys.actuators(1))
            try:
                while len(samples) < 500:  # --duration 2: samples at 0 .. 1.996 s
                    payload = rx.recv(timeout=30.0)
                    assert payload is not None, "no state sample for 30 s"
                    smp = wire.StateSample.decode(payload)
                    if smp.held:
                        continue
                    if not samples or smp.seq != samples[-1].seq:  # a re-sent first sample counts once
                        samples.append(smp)
                    pub.put(wire.ActuatorCommand(smp.seq, smp.t, (0.0,) * 4).encode())
            finally:
                rx.close()
                pub.undeclare()
        sim.wait(timeout=60)
    finally:
        stop_processes([sim])
    out = sim.stdout.read()
    assert sim.returncode == 0, out
    assert "estimator ekf" in out
    assert [s.seq for s in samples] == list(range(len(samples))) and len(samples) == 500  # 2 s at 250 Hz
    assert all(s.sensors is not None and not s.has_state and all(math.isnan(x) for x in s.x) for s in samples)
    assert all(s.sensors.imu.dt == 0.004 and s.landed for s in samples)
    n = {k: sum(getattr(s.sensors, k) is not None for s in samples) for k in ("baro", "mag", "gps")}
    assert n == {"baro": 100, "mag": 200, "gps": 19}  # 50 Hz, 100 Hz, 10 Hz from 0.11 s on
    first_gps = next(s for s in samples if s.sensors.gps is not None)
    assert first_gps.t == 0.112  # a fix taken at 0 s, delivered after the 110 ms latency
    g = first_gps.sensors.gps
    assert g.fix == 3 and g.satellites == 10
    ned = frames.geodetic_to_ned(HOME, g.lat, g.lon, g.alt)
    assert math.hypot(ned[0], ned[1]) < 3.0 and abs(ned[2]) < 3.0  # near the given home, with its error
    baro = [s.sensors.baro.alt for s in samples if s.sensors.baro is not None]
    assert abs(sum(baro) / len(baro) - HOME[2]) < 0.5  # resting at the home altitude
    acc = [s.sensors.imu.accel[2] for s in samples]
    assert abs(sum(acc) / len(acc) + 9.81) < 0.05  # at rest: -g on z (FRD)
