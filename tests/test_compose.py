"""docker/docker-compose.yml without a Docker engine: validated by Debian's docker-compose,
kept equal to `sil compose`, and each service's exact command line run here, on loopback,
with the router replaced by `sil router` (the one thing an engine would have to provide)."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sil_tools import compose
from sil_tools.procs import free_port, stop_processes
from tests import ROOT
from sil_tools.testing.gcs import WALL_CAP

COMPOSE = ROOT / "docker" / "docker-compose.yml"
BIN = Path(sys.executable).parent


def test_committed_compose_file_is_the_generators_output():
    assert COMPOSE.read_text() == compose.render(1), "regenerate: sil compose -o docker/docker-compose.yml"


def _services(n: int) -> set[str]:
    return {"zenoh", "mission"} | {f"{kind}-{i}" for kind in ("simulator", "autopilot") for i in range(1, n + 1)}


def test_compose_files_are_well_formed_without_docker_compose():
    """What can be checked without Debian's docker-compose: the YAML, its anchors, and that
    every reference (depends_on, profiles, ports, commands) is one compose understands."""
    for n in (1, 3):
        doc = yaml.safe_load(compose.render(n))
        services = doc["services"]
        assert set(services) == _services(n)
        for name, svc in services.items():
            assert "image" in svc, name  # the x-sil anchor merged (build + image), or zenoh's image
            assert isinstance(svc["command"], list) and all(isinstance(a, str) for a in svc["command"]), name
            for dep in svc.get("depends_on", []):
                assert dep in services, (name, dep)
            for port in svc.get("ports", []):
                host, _, rest = port.partition(":")
                container, _, proto = rest.partition("/")
                assert host.isdigit() and container.isdigit() and proto in ("tcp", "udp"), (name, port)
        assert services["mission"]["profiles"] == ["mission"]
        assert services["zenoh"]["image"] == compose.ZENOH_IMAGE


def test_each_pair_shares_a_host_cpu_and_one_vehicle_shares_it_with_the_router():
    one = yaml.safe_load(compose.render(1))["services"]
    assert one["zenoh"]["cpuset"] == one["simulator-1"]["cpuset"] == one["autopilot-1"]["cpuset"] \
        == "${SIL_CPUSET_1:-0}"
    three = yaml.safe_load(compose.render(3, host_cpus=2))["services"]
    assert [three[f"simulator-{i}"]["cpuset"] for i in (1, 2, 3)] == \
        ["${SIL_CPUSET_1:-0}", "${SIL_CPUSET_2:-1}", "${SIL_CPUSET_3:-0}"]
    assert all(three[f"autopilot-{i}"]["cpuset"] == three[f"simulator-{i}"]["cpuset"] for i in (1, 2, 3))
    assert "cpuset" not in three["zenoh"]  # it serves every pair
    unpinned = yaml.safe_load(compose.render(2, pin="none"))["services"]
    assert not any("cpuset" in svc for svc in unpinned.values())


def test_router_config_is_low_latency_like_the_processes():
    import zenoh

    cfg = zenoh.Config.from_file(str(ROOT / "docker" / "zenoh-router.json5"))
    assert cfg.get_json("transport/unicast/lowlatency") == "true"
    assert cfg.get_json("transport/unicast/qos/enabled") == "false"


def test_compose_files_validate_with_docker_compose():
    if not shutil.which("docker-compose"):
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail("Debian's docker-compose is needed under CI (.ci/run installs it)")
        pytest.skip("docker-compose not installed: checked the YAML without it only "
                    "(test_compose_files_are_well_formed_without_docker_compose); "
                    "`apt-get install docker-compose` runs this check too")
    for n in (1, 3):
        r = subprocess.run(["docker-compose", "-f", "-", "--profile", "mission", "config", "--services"],
                           input=compose.render(n), capture_output=True, text=True, cwd=COMPOSE.parent, timeout=60)
        assert r.returncode == 0, r.stderr
        assert set(r.stdout.split()) == _services(n)
    assert compose.ZENOH_IMAGE in COMPOSE.read_text()


def _interpolate(arg: str, env: dict) -> str:
    arg = re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: env.get(m.group(1), m.group(2)), arg)
    return arg.replace("$$", "$")


def _localize(cmd: list[str], env: dict, hosts: dict, ports: dict) -> list[str]:
    """Compose argv -> the same argv on loopback: service names to 127.0.0.1, ports remapped."""
    out = []
    for a in cmd:
        a = _interpolate(a, env)
        for name, addr in hosts.items():
            a = re.sub(rf"(?<![\w.-]){re.escape(name)}(?=:|$|\s)", addr, a)  # hosts, not flags
        a = re.sub(r"\b(\d{4,5})\b", lambda m: str(ports.get(int(m.group(1)), m.group(1))), a)
        out.append(a)
    if out[0] in ("sil-sim", "sil-autopilot"):
        out[0] = str(BIN / out[0])
    return [x.replace("python gcs_scripts", f"{sys.executable} gcs_scripts") for x in out]


def test_each_service_command_runs_and_the_mission_job_flies(tmp_path):
    services = yaml.safe_load(COMPOSE.read_text())["services"]
    zport = free_port(socket.SOCK_STREAM)
    ports = {7447: zport, 14550: free_port(), 14540: free_port(), 14560: free_port(),
             18570: free_port(), 14580: free_port()}
    hosts = {"host.docker.internal": "127.0.0.1", "autopilot-1": "127.0.0.1", "zenoh": "127.0.0.1"}
    env = {**os.environ, "SIL_SPEED": "0", "SIL_MISSION_TIMEOUT": str(int(WALL_CAP))}
    assert services["zenoh"]["image"] == compose.ZENOH_IMAGE
    # the router with the compose router's own config (low-latency transport, lease): --listen wins
    procs = [subprocess.Popen([sys.executable, "-m", "sil_tools", "router", "--listen", f"tcp/127.0.0.1:{zport}",
                               "--zenoh-config", str(ROOT / "docker" / "zenoh-router.json5")],
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for name in ("simulator-1", "autopilot-1"):
            argv = _localize(services[name]["command"], env, hosts, ports)
            procs.append(subprocess.Popen(argv, cwd=ROOT, env=env, stdout=open(tmp_path / f"{name}.log", "wb"),
                                          stderr=subprocess.STDOUT))
        mission = _localize(services["mission"]["command"], env, hosts, ports)
        assert services["mission"]["working_dir"] == "/opt/sil"  # the image's copy of the repo
        r = subprocess.run(mission, cwd=ROOT, env=env, capture_output=True, text=True, timeout=WALL_CAP + 30)
        assert r.returncode == 0, (r.stdout, r.stderr, (tmp_path / "autopilot-1.log").read_text())
        assert "waypoint 4/4 reached" in r.stdout
    finally:
        stop_processes(procs, grace=15.0)


def test_mission_job_exits_non_zero_when_the_flight_fails():
    services = yaml.safe_load(COMPOSE.read_text())["services"]
    env = {**os.environ, "SIL_MISSION_TIMEOUT": "3"}  # nobody answers on these ports
    mission = _localize(services["mission"]["command"], env, {"autopilot-1": "127.0.0.1"}, {14580: free_port()})
    r = subprocess.run(mission, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
