"""The Zenoh bus contract: codecs round-trip, bad payloads are refused, sessions talk."""

from __future__ import annotations

import math
import os
import struct
import time

import pytest
import zenoh

from sil_contract.bus import keys, link, observers, wire
from sil_tools.procs import free_port
import socket


def test_state_sample_round_trips_bit_exact():
    s = wire.StateSample(seq=2**40 + 7, t=12.344, x=tuple(0.1 * i - 0.5 for i in range(12)),
                         w=(226.1, 227.2, 228.3, 229.4), landed=True,
                         battery=(11.9, 5.2, 130.5, 0.94))
    data = s.encode()
    assert wire.StateSample.decode(data) == s
    assert data[0] == 0x53 and data[1] == wire.StateSample.VERSION == 3


def test_actuator_command_round_trips_bit_exact():
    c = wire.ActuatorCommand(seq=99, t=0.396, w=(60.0, 300.5, 0.0, 330.0), armed=True)
    assert wire.ActuatorCommand.decode(c.encode()) == c
    offer = wire.ActuatorCommand(7, 0.028, (0.0,) * 4, quiet_until=0.128)  # a quiescence offer
    wake = wire.ActuatorCommand(7, 0.028, (0.0,) * 4, wake=True)
    assert wire.ActuatorCommand.decode(offer.encode()) == offer and offer.quiet_until == 0.128 and not offer.wake
    assert wire.ActuatorCommand.decode(wake.encode()).wake and c.quiet_until == 0.0 and not c.wake


@pytest.mark.parametrize("quiet", [math.nan, math.inf, -0.004])
def test_actuator_decoder_refuses_a_quiescence_offer_that_is_no_sim_time(quiet):
    raw = bytearray(wire.ActuatorCommand(1, 0.0, (0.0,) * 4).encode())
    struct.pack_into("<d", raw, wire._ACT.size - 8, quiet)
    with pytest.raises(wire.CodecError, match="quiet_until"):
        wire.ActuatorCommand.decode(bytes(raw))


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d[:-1], "bytes"),
    (lambda d: b"\x00" + d[1:], "magic"),
    (lambda d: d[:1] + b"\x09" + d[2:], "version"),
])
def test_decoders_refuse_foreign_payloads(mutate, match):
    s = wire.StateSample(1, 0.0, (0.0,) * 12, (0.0,) * 4).encode()
    with pytest.raises(wire.CodecError, match=match):
        wire.StateSample.decode(mutate(s))
    a = wire.ActuatorCommand(1, 0.0, (0.0,) * 4).encode()
    with pytest.raises(wire.CodecError, match=match):
        wire.ActuatorCommand.decode(mutate(a))


def test_actuator_decoder_refuses_non_finite_speeds():
    raw = bytearray(wire.ActuatorCommand(1, 0.0, (0.0,) * 4).encode())
    struct.pack_into("<d", raw, 20, math.nan)
    with pytest.raises(wire.CodecError, match="non-finite"):
        wire.ActuatorCommand.decode(bytes(raw))


def test_keys_follow_the_contract():
    assert keys.state(3) == "sil/3/state"
    assert keys.actuators(3) == "sil/3/actuators"
    assert keys.alive(3, keys.AUTOPILOT) == "sil/3/alive/autopilot"
    assert keys.faults(3) == "sil/3/faults"
    assert keys.every("truth") == "sil/*/truth" and keys.alive("*", keys.SIMULATOR) == "sil/*/alive/simulator"
    assert [keys.vehicle_of(k) for k in ("sil/12/truth", "sil/3/alive/simulator", "sil/x/truth",
                                         "bench/ping", "other/3/truth", "sil/3")] == [12, 3, None, None, None, None]


def _one_of_each():
    x, w = tuple(0.1 * i for i in range(12)), (1.0, 2.0, 3.0, 4.0)
    return (wire.StateSample(1, 0.5, x, w), wire.ActuatorCommand(1, 0.5, w), wire.ClockMessage(1, 0.5),
            wire.FaultCommand(1), observers.TruthSample(1, 0.5, x, w), observers.PilotStatus(1, 0.5),
            observers.MissionPath(((16, 1.0, 2.0, 3.0),)))


def test_every_message_follows_the_one_wire_rule():
    """Each message starts with its own magic and its own version (docs/zenoh.md "Wire
    format"), the versions are the documented ones, and a decoder refuses any other version
    of its message: the same shape, the same refusal, for all seven."""
    messages = _one_of_each()
    assert {type(m).__name__: (chr(type(m).MAGIC), type(m).VERSION) for m in messages} == {
        "StateSample": ("S", 3), "ActuatorCommand": ("A", 3), "ClockMessage": ("C", 2), "FaultCommand": ("F", 2),
        "TruthSample": ("T", 1), "PilotStatus": ("P", 1), "MissionPath": ("M", 1)}
    for m in messages:
        cls, data = type(m), m.encode()
        assert isinstance(m, tuple) and data[:2] == bytes([cls.MAGIC, cls.VERSION])
        assert type(cls.decode(data)) is cls and cls.decode(data).encode() == data  # bit-exact (NaN != NaN)
        with pytest.raises(wire.CodecError, match=f"version {cls.VERSION + 1}, this build speaks {cls.VERSION}"):
            cls.decode(data[:1] + bytes([cls.VERSION + 1]) + data[2:])
        others = [o.encode() for o in messages if type(o) is not cls]
        for other in others:  # another message's payload is never read as this one
            with pytest.raises(wire.CodecError):
                cls.decode(other)


def test_two_real_sessions_exchange_and_receiver_times_out():
    port = free_port(socket.SOCK_STREAM)
    ep = f"tcp/127.0.0.1:{port}"
    with zenoh.open(link.session_config(listen=[ep])) as a, \
            zenoh.open(link.session_config(connect=[ep])) as b:
        pub = link.lockstep_publisher(a, "sil/9/state")
        rx = link.LockstepReceiver(b, "sil/9/state")
        try:
            assert link.wait_matching(pub, 5.0)
            sample = wire.StateSample(5, 0.02, (1.0,) * 12, (2.0,) * 4, battery=(12.0, 1.0, 0.0, 1.0))
            pub.put(sample.encode())
            assert wire.StateSample.decode(rx.recv(timeout=5.0)) == sample
            t0 = time.monotonic()
            assert rx.recv(timeout=0.1) is None  # nothing sent: woken by the watchdog
            assert time.monotonic() - t0 < 5.0  # hang guard only, not a latency claim
        finally:
            rx.close()
            pub.undeclare()


def test_wake_from_another_thread_while_the_receiver_closes():
    """A liveliness callback may wake the receiver while its owner closes it (a simulator
    whose autopilot stops with it): neither raises, and a wake after close does nothing."""
    import threading

    port = free_port(socket.SOCK_STREAM)
    with zenoh.open(link.session_config(listen=[f"tcp/127.0.0.1:{port}"])) as a:
        for _ in range(20):
            rx = link.LockstepReceiver(a, "sil/9/wake")
            errors, go = [], threading.Event()

            def hammer():
                go.set()
                try:
                    for _ in range(200):
                        rx.wake()
                except Exception as e:  # noqa: BLE001 - what the test looks for
                    errors.append(e)

            t = threading.Thread(target=hammer)
            t.start()
            go.wait()
            rx.close()
            t.join()
            assert errors == []
            rx.wake()  # closed: nothing


def test_a_process_runs_zenoh_on_one_runtime_unless_told_otherwise(monkeypatch):
    monkeypatch.setenv(link.RUNTIME_ENV, "")  # restored after the test
    monkeypatch.delenv(link.RUNTIME_ENV)
    link.session_config(listen=[], mode="router")
    assert link.RUNTIME_ENV not in os.environ  # a router keeps Zenoh's threads
    link.session_config(listen=[], connect=["tcp/127.0.0.1:7447"])
    assert os.environ[link.RUNTIME_ENV] == link.RUNTIME
    monkeypatch.setenv(link.RUNTIME_ENV, "(rx: (worker_threads: 2))")
    assert not link.single_runtime()  # an explicit ZENOH_RUNTIME wins
    assert os.environ[link.RUNTIME_ENV] == "(rx: (worker_threads: 2))"


def test_lockstep_link_is_low_latency_unless_a_config_file_decides(tmp_path):
    cfg = link.session_config(listen=[], connect=["tcp/127.0.0.1:7447"])
    assert cfg.get_json("transport/unicast/lowlatency") == "true"
    assert cfg.get_json("transport/unicast/qos/enabled") == "false"  # lowlatency requires QoS off
    own = tmp_path / "qos.json5"
    own.write_text("{ transport: { unicast: { qos: { enabled: true } } } }")
    cfg = link.session_config(listen=[], connect=["tcp/127.0.0.1:7447"], base_file=str(own))
    assert cfg.get_json("transport/unicast/lowlatency") == "false"  # the file's QoS wins, whole
    assert cfg.get_json("transport/unicast/qos/enabled") == "true"


def test_a_paced_sample_says_so_and_decodes_as_tuples():
    s = wire.StateSample(3, 0.012, (0.5,) * 12, (1, 2, 3, 4), battery=(12.0, 1.0, 5.0, 0.9), paced=True)
    d = wire.StateSample.decode(s.encode())
    assert d.paced and not d.landed and d == s and d.w == (1.0, 2.0, 3.0, 4.0)
    assert wire.encode_state(*s) == s.encode()
    assert not wire.StateSample.decode(wire.StateSample(3, 0.0, (0.0,) * 12, (0.0,) * 4).encode()).paced


def test_receiver_times_out_on_time_without_a_periodic_tick():
    """The watchdog sleeps to the wait's deadline: a 0.3 s timeout ends after ~0.3 s, not at
    the next tick of an idle period (0.5 s here)."""
    port = free_port(socket.SOCK_STREAM)
    with zenoh.open(link.session_config(listen=[f"tcp/127.0.0.1:{port}"])) as a:
        rx = link.LockstepReceiver(a, "sil/9/none", tick=5.0)
        try:
            for timeout in (0.3, 0.2):
                t0 = time.monotonic()
                assert rx.recv(timeout) is None
                assert timeout - 0.01 <= time.monotonic() - t0 < timeout + 2.0  # late only if starved
        finally:
            rx.close()


def test_loopback_config_listens_only_where_told():
    cfg = link.session_config(listen=[], connect=["tcp/127.0.0.1:7447"])
    assert '"listen"' not in cfg.get_json("listen/endpoints")
    assert cfg.get_json("listen/endpoints") == "[]"
    assert cfg.get_json("scouting/multicast/enabled") == "false"


def test_zenoh_config_file_passes_authentication_through(tmp_path):
    """--zenoh-config: user/password authentication (cross-host deployments) reaches Zenoh."""
    (tmp_path / "users.txt").write_text("sim:simpass\nap:appass\n")
    def cfg(name, user, pw, dictionary=True):
        extra = f', dictionary_file: "{tmp_path / "users.txt"}"' if dictionary else ""
        (tmp_path / name).write_text(
            f'{{ transport: {{ auth: {{ usrpwd: {{ user: "{user}", password: "{pw}"{extra} }} }} }} }}')
        return str(tmp_path / name)

    ep = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    sim_cfg = link.session_config(listen=[ep], base_file=cfg("sim.json5", "sim", "simpass"))
    results = {}
    for name, path in (("right", cfg("ap.json5", "ap", "appass")),
                       ("wrong", cfg("bad.json5", "ap", "nope", dictionary=False)), ("none", None)):
        with zenoh.open(sim_cfg) as a, zenoh.open(link.session_config(connect=[ep], base_file=path)) as b:
            pub = a.declare_publisher("sil/1/state")
            sub = b.declare_subscriber("sil/1/state", zenoh.handlers.FifoChannel(4))
            results[name] = link.wait_matching(pub, 3.0)
            sub.undeclare()
            pub.undeclare()
    assert results == {"right": True, "wrong": False, "none": False}


def test_zenoh_config_file_wins_over_defaults_and_flags_win_over_the_file(tmp_path):
    path = tmp_path / "z.json5"
    path.write_text("""{ // a deployment's own settings
      listen: { endpoints: ["tcp/127.0.0.1:17001"] },
      scouting: { multicast: { enabled: true } },
      transport: { link: { tx: { lease: 4000 } } },
    }""")
    cfg = link.session_config(listen=["tcp/127.0.0.1:7447"], mode="router", base_file=str(path),
                              explicit=frozenset({"mode"}))
    assert cfg.get_json("listen/endpoints") == '["tcp/127.0.0.1:17001"]'  # the file's, not the default
    assert cfg.get_json("transport/link/tx/lease") == "4000" and cfg.get_json("scouting/multicast/enabled") == "true"
    assert cfg.get_json("mode") == '"router"' and cfg.get_json("connect/timeout_ms") == "1000"  # not in the file
    flagged = link.session_config(listen=["tcp/127.0.0.1:17002"], mode="router", base_file=str(path),
                                  explicit=frozenset({"mode", "listen"}))
    assert flagged.get_json("listen/endpoints") == '["tcp/127.0.0.1:17002"]'  # --listen wins


def _router_endpoint(argv) -> str:
    import subprocess
    import sys

    from tests import ROOT
    p = subprocess.Popen([sys.executable, "-m", "sil_tools", "router", *argv], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = p.stdout.readline()
        assert "listening on" in line, line
        ep = line.split("listening on ", 1)[1].split(";")[0]
        host, port = ep.removeprefix("tcp/").rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=5):  # really listening there
            pass
        return ep
    finally:
        p.terminate()
        p.wait(timeout=10)


def test_sil_router_listens_where_its_config_file_says_unless_told_otherwise(tmp_path):
    port, other = free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    path = tmp_path / "router.json5"
    path.write_text(f'{{ listen: {{ endpoints: ["tcp/127.0.0.1:{port}"] }} }}')
    assert _router_endpoint(["--zenoh-config", str(path)]) == f"tcp/127.0.0.1:{port}"
    assert _router_endpoint(["--zenoh-config", str(path), "--listen", f"tcp/127.0.0.1:{other}"]) \
        == f"tcp/127.0.0.1:{other}"


def test_fault_command_round_trips_and_refuses_foreign_payloads():
    f = wire.FaultCommand(7, ((wire.FAULT_OFF, 0.0), (wire.FAULT_OK, 1.0), (wire.FAULT_WRONG, 0.5),
                              (wire.FAULT_STUCK, 1.0)), (wire.FAULT_WRONG, 5.0), (wire.FAULT_STUCK, 0.0),
                          (wire.FAULT_GARBAGE, 0.3), (wire.FAULT_OFF, 0.0), 1.0, wire.FAULT_OFF,
                          (wire.FAULT_INTERMITTENT, 0.25))
    data = f.encode()
    assert wire.FaultCommand.decode(data) == f and data[0] == 0x46 and data[1] == wire.FaultCommand.VERSION == 2
    assert f.same_table(wire.FaultCommand(99, f.motors, f.gps, f.gyro, f.mag, f.baro, f.garbage, f.battery,
                                          f.accel))
    assert not f.same_table(f._replace(accel=(wire.FAULT_OK, 0.0)))
    unknown = bytearray(data)
    unknown[wire._FAULTS.size - 9] = 8  # the accelerometer's mode: no FAILURE_TYPE 8
    with pytest.raises(wire.CodecError, match="unknown sensor failure type"):
        wire.FaultCommand.decode(bytes(unknown))
    assert wire.FaultCommand(0).healthy and not f.healthy
    for bad, match in ((data[:-1], "bytes"), (data[:1] + b"\x09" + data[2:], "version"),
                       (b"\x00" + data[1:], "magic")):
        with pytest.raises(wire.CodecError, match=match):
            wire.FaultCommand.decode(bad)
    nan = bytearray(data)
    nan[13:21] = struct.pack("<d", math.nan)  # motor 1 value
    with pytest.raises(wire.CodecError, match="non-finite"):
        wire.FaultCommand.decode(bytes(nan))


def test_state_sample_carries_the_position_invalid_flag():
    s = wire.StateSample(1, 0.5, (0.0,) * 12, (0.0,) * 4, pos_valid=False)
    d = wire.StateSample.decode(s.encode())
    assert not d.pos_valid and d.landed is False
    assert wire.StateSample.decode(wire.StateSample(1, 0.5, (0.0,) * 12, (0.0,) * 4).encode()).pos_valid


# --- observer messages (sil view) -------------------------------------------------------

def _status():
    return observers.PilotStatus(seq=123456, t=4.92, flags=observers.STATUS_FLAG_ARMED | observers.STATUS_FLAG_FLYING,
                                 custom_mode=6 << 16, mission_current=2, mission_count=5,
                                 target=(1.0, -2.0, 2.5), ref_pos=(0.9, -1.9, 2.45), ref_vel=(0.5, 0.0, 0.1),
                                 att_ref=(0.01, -0.02, 1.5), estimate=tuple(0.01 * i for i in range(12)),
                                 u=(6.4, 0.001, -0.002, 0.0), w_cmd=(230.0, 231.0, 232.0, 233.0),
                                 battery=(12.1, 4.0, 55.0, 0.97))


def test_observer_messages_round_trip_bit_exact():
    truth = observers.TruthSample(seq=77, t=0.308, x=tuple(0.3 * i - 1 for i in range(12)),
                                  w=(225.0, 226.0, 227.0, 228.0), landed=True, battery=(12.4, 0.5, 1.0, 1.0))
    assert observers.TruthSample.decode(truth.encode()) == truth
    st = _status()
    assert observers.PilotStatus.decode(st.encode()) == st
    assert st.has(observers.STATUS_FLAG_FLYING) and not st.has(observers.STATUS_FLAG_SATURATED)
    nothing = observers.PilotStatus(seq=1, t=0.0)  # NaN: not available
    back = observers.PilotStatus.decode(nothing.encode())
    assert back.seq == 1 and all(math.isnan(v) for v in back.ref_pos + back.u)
    path = observers.MissionPath(((16, 5.0, 0.0, 3.0), (178, math.nan, math.nan, math.nan), (21, 0.0, 0.0, 0.0)))
    back = observers.MissionPath.decode(path.encode())
    assert back.items[0] == path.items[0] and back.items[2] == path.items[2]
    assert back.items[1][0] == 178 and all(math.isnan(v) for v in back.items[1][1:])
    assert observers.MissionPath.decode(observers.MissionPath().encode()) == observers.MissionPath()
    # fixed layouts, each with its own magic and version (all 1 so far)
    assert len(truth.encode()) == 180 and len(st.encode()) == 316
    assert [m.encode()[:2] for m in (truth, st, path)] == [bytes([c, 1]) for c in b"TPM"]
    assert [type(m).MAGIC for m in (truth, st, path)] == list(b"TPM")


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d[:-1], "bytes"),
    (lambda d: b"\x00" + d[1:], "magic"),
    (lambda d: d[:1] + b"\x09" + d[2:], "version"),
    (lambda d: d[:1], "bytes"),
])
def test_observer_decoders_refuse_foreign_payloads(mutate, match):
    truth = observers.TruthSample(1, 0.0, (0.0,) * 12, (0.0,) * 4).encode()
    status = _status().encode()
    path = observers.MissionPath(((16, 1.0, 2.0, 3.0),)).encode()
    for codec, data in ((observers.TruthSample, truth), (observers.PilotStatus, status), (observers.MissionPath, path)):
        with pytest.raises(wire.CodecError, match=match):
            codec.decode(mutate(data))
    # a lockstep state sample on an observer key (same size as a truth sample): refused
    with pytest.raises(wire.CodecError, match="magic"):
        observers.TruthSample.decode(wire.StateSample(1, 0.0, (0.0,) * 12, (0.0,) * 4).encode())


def test_observer_keys_and_publisher_never_block():
    assert (keys.truth(2), keys.status(2), keys.mission(2)) == \
        ("sil/2/truth", "sil/2/status", "sil/2/mission")
    port = free_port(socket.SOCK_STREAM)
    ep = f"tcp/127.0.0.1:{port}"
    with zenoh.open(link.session_config(listen=[ep])) as a, \
            zenoh.open(link.session_config(connect=[ep])) as b:
        pub = link.observer_publisher(a, keys.truth(9))
        assert pub.congestion_control == zenoh.CongestionControl.DROP
        assert pub.priority == zenoh.Priority.DATA
        sub = b.declare_subscriber("sil/*/truth", zenoh.handlers.RingChannel(8))
        try:
            assert link.wait_matching(pub, 5.0)
            sample = observers.TruthSample(5, 0.02, (1.0,) * 12, (2.0,) * 4, battery=(12.0, 1.0, 0.0, 1.0))
            for _ in range(200):  # more than the ring holds: the oldest go, nothing waits
                pub.put(sample.encode())
            end = time.monotonic() + 5.0
            got = None
            while got is None and time.monotonic() < end:
                got = sub.try_recv()
                time.sleep(0.01)
            assert got is not None and observers.TruthSample.decode(got.payload.to_bytes()) == sample
        finally:
            sub.undeclare()
            pub.undeclare()
