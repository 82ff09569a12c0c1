"""A lab flight through the real stack: simulator + autopilot processes, MAVLink, truth.

The lab is a ground station here (pymavlink, the API link): it streams the scenario's
reference as SET_POSITION_TARGET_LOCAL_NED (position only for steps; position + velocity +
acceleration for paths, type_mask 0x800), arms, switches to OFFBOARD, and records the
simulator's truth stream (LOCAL_POSITION_NED, ATTITUDE, ACTUATOR_OUTPUT_STATUS at the
control rate, sim-time stamps). The scenario clock starts when OFFBOARD is acknowledged.
One setpoint per batch of truth read (about one per truth sample, 250 Hz of sim time), for
the newest sample; the vehicle advances each along its own velocity until the next, so the
streaming latency costs ~v x latency (mm at speed 2 on an idle machine; a loaded machine
shows up here first: the calm-world paths are the ones to check).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sil_contract import airframe as airframe_mod
from sil_contract import frames, runconfig
from sil_tools import procs
from sil_tools.lab.inprocess import Flight
from autopilot.guidance.trajectories import Scenario

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
WALL_CAP = 600.0  # hang guard of one flight [wall s]
OFFBOARD = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)  # PX4 main mode 6


class LabError(RuntimeError):
    """A lab flight that could not be flown (the stack did not come up or answer)."""


def _nwu(v) -> tuple:
    return (v[0], -v[1], -v[2])


def fly_mavlink(scenario: Scenario, world: str = "calm", seed: int = 0,
                controller: str = "backstepping", speed: float = 1.0,
                log_dir: Path | None = None) -> Flight:
    ports = {"api": procs.free_port(), "gcs": procs.free_port(), "truth": procs.free_port(),
             "zenoh": procs.free_port(socket.SOCK_STREAM)}
    py = sys.executable
    rc = runconfig  # the children's command lines, written by the run configuration
    sim = [py, "-m", rc.MODULES[rc.SIM], *rc.argv(rc.SIM, {
        "speed": speed, "truth_port": ports["truth"], "zenoh_port": ports["zenoh"], "world": world,
        "seed": seed, "truth_rate": rc.CONTROL_RATE_HZ, "log_level": "WARNING"})]  # truth every period
    ap = [py, "-m", rc.MODULES[rc.AUTOPILOT], *rc.argv(rc.AUTOPILOT, {
        "api_port": ports["api"], "gcs_port": ports["gcs"], "gcs_bind_port": 0, "api_bind_port": 0,
        "zenoh_port": ports["zenoh"], "controller": controller, "log_level": "WARNING"})]
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="sil-lab-"))
    children = []
    link = truth = None
    try:
        for name, argv in (("simulator", sim), ("autopilot", ap)):
            out = open(log_dir / f"{name}.log", "wb")
            children.append(subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT))
        link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['api']}", source_system=255,
                                          source_component=190)
        truth = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports['truth']}", source_system=254,
                                           source_component=190)
        return _fly(scenario, link, truth, children)
    finally:
        for c in (link, truth):
            if c is not None:
                c.close()
        procs.stop_processes(children)


def _fly(scenario: Scenario, link, truth, children) -> Flight:
    af = airframe_mod.load()
    wall_end = time.monotonic() + WALL_CAP
    rows: dict[int, list] = {}  # truth time [ms] -> [pos NWU, vel NWU, att, w]
    state = {"t0": None, "acked": set(), "hb": False, "t": 0.0}

    def send_setpoint(t_sim: float) -> None:
        tau = t_sim - state["t0"] if state["t0"] is not None else 0.0
        ref = scenario.at(tau)
        n, e, d = ref.pos[0], -ref.pos[1], -ref.pos[2]
        # stamped with the vehicle's clock (the truth time it was computed for): the vehicle
        # advances it along its velocity from there, so transport delay adds no lag
        stamp = int(round(t_sim * 1000.0))
        if ref.vel is None:
            link.mav.set_position_target_local_ned_send(stamp, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x9F8,
                                                        n, e, d, 0, 0, 0, 0, 0, 0, 0.0, 0)
        else:
            v, a = ref.vel, ref.acc
            link.mav.set_position_target_local_ned_send(stamp, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x800,
                                                        n, e, d, v[0], -v[1], -v[2],
                                                        a[0], -a[1], -a[2], 0.0, 0)

    def pump() -> None:
        for m in iter(lambda: link.recv_match(blocking=False), None):
            k = m.get_type()
            if k == "HEARTBEAT" and m.get_srcComponent() == 1:
                state["hb"] = True
            elif k == "COMMAND_ACK" and m.result == M.MAV_RESULT_ACCEPTED:
                state["acked"].add(m.command)
        got = False
        for m in iter(lambda: truth.recv_match(blocking=False), None):
            got = True
            k = m.get_type()
            if k == "LOCAL_POSITION_NED":
                ms = m.time_boot_ms
                r = rows.setdefault(ms, [None, None, None, None])
                r[0], r[1] = _nwu((m.x, m.y, m.z)), _nwu((m.vx, m.vy, m.vz))
                state["t"] = ms / 1000.0
            elif k == "ATTITUDE":
                # paper angles, and body rates FRD -> FLU (turned into Euler-angle rates below)
                rows.setdefault(m.time_boot_ms, [None] * 4)[2] = (m.roll, -m.pitch, -m.yaw, m.rollspeed,
                                                                  -m.pitchspeed, -m.yawspeed)
            elif k == "ACTUATOR_OUTPUT_STATUS":
                rows.setdefault(int(round(m.time_usec / 1000)), [None] * 4)[3] = tuple(m.actuator[:4])
        if got:
            # one setpoint for the newest truth sample, after draining: a backlog (a busy
            # machine) must not turn into a burst of stale setpoints that lag the vehicle
            send_setpoint(state["t"])
        else:
            for p in children:
                if p.poll() is not None:
                    raise LabError(f"a stack process exited with code {p.returncode}")
            time.sleep(0.0005)

    def command(cmd: int, *params) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(20):
            link.mav.command_long_send(1, 1, cmd, attempt, *p)
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                pump()
                if cmd in state["acked"]:
                    return
        raise LabError(f"command {cmd} not accepted")

    while not (state["hb"] and rows):
        pump()
        if time.monotonic() > wall_end:
            raise LabError("the stack did not come up")
    command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(M.MAV_CMD_DO_SET_MODE, *OFFBOARD)
    state["t0"] = state["t"]
    t_stop = state["t0"] + scenario.t_end
    while state["t"] < t_stop:
        pump()
        if time.monotonic() > wall_end:
            raise LabError("flight did not finish (hang guard)")
    t0 = state["t0"]
    keys = sorted(k for k, r in rows.items() if None not in r and k / 1000.0 >= t0)
    t = np.array([k / 1000.0 - t0 for k in keys])
    X = np.zeros((len(keys), 12))
    for j, k in enumerate(keys):
        p, v, a, _ = rows[k]
        X[j, [0, 2, 4]] = p
        X[j, [1, 3, 5]] = v
        X[j, [6, 8, 10]] = a[:3]
        X[j, [7, 9, 11]] = frames.body_rates_to_euler_rates(a[0], a[1], *a[3:])
    w = np.array([rows[k][3] for k in keys])
    ref = np.array([scenario.at(ti).pos for ti in t])
    return Flight(t, X, w, ref, af.w_min, af.w_max)
