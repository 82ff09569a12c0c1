"""MAVLink 2 signing end to end: real autopilot and simulator processes, pymavlink clients."""

from __future__ import annotations

import math
import os
import stat
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from sil_contract import signing
from sil_tools.testing import Gcs
from tests import ROOT

M = mavutil.mavlink


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "signing.key"
    r = subprocess.run([sys.executable, "-m", "sil_tools", "keygen", str(path)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return path


def test_keygen_writes_an_owner_only_key_and_refuses_to_overwrite(key_file):
    assert stat.S_IMODE(os.stat(key_file).st_mode) == 0o600
    assert len(signing.load_key(key_file)) == 32
    r = subprocess.run([sys.executable, "-m", "sil_tools", "keygen", str(key_file)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "exists" in r.stderr


@pytest.fixture
def signed_stack(sil_stack_factory, key_file):
    s = sil_stack_factory(link=None, truth=False,
                          autopilot_args=["--signing-key", str(key_file), "--signing-policy", "required"])
    return s, signing.load_key(key_file)


def test_signed_client_flies_unsigned_cannot_and_replays_are_refused(signed_stack):
    stack, key = signed_stack
    good = Gcs(stack)
    good.link.setup_signing(key, sign_outgoing=True)
    # the unsigned client listens where the GCS link sends, the same vehicle
    bad = mavutil.mavlink_connection(f"udpin:127.0.0.1:{stack.gcs_port}", source_system=250)
    try:
        good.wait(lambda: good.hb is not None and good.pos is not None
                  and good.hb.system_status != M.MAV_STATE_CRITICAL, what="vehicle up")
        assert good.hb.get_signed()  # outgoing traffic is signed (and verified by pymavlink)
        assert bad.wait_heartbeat(timeout=10) is not None  # unsigned clients still hear it

        # unsigned: arm, mode change, takeoff and setpoints are all dropped at the link
        for _ in range(5):
            bad.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            bad.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0)
            bad.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0xDF8, 5, 5, -5,
                                                       0, 0, 0, 0, 0, 0, 0, 0)
            good.pump()
        start = good.truth_ms
        good.wait(lambda: good.truth_ms - start > 2000, what="2 s of sim time")
        assert bad.recv_match(type="COMMAND_ACK", blocking=False) is None
        assert not good.armed and good.hb.custom_mode == (4 << 16 | 3 << 24)  # still disarmed, LOITER

        # signed: arm (capture the frame for a replay later), take off
        arm = good.link.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        arm_frame = arm.pack(good.link.mav)
        good.link.write(arm_frame)
        good.wait(lambda: good.armed, what="armed by the signed client")
        assert good.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
        good.wait(lambda: not good.armed, what="disarmed")
        good.link.write(arm_frame)  # replay: an older timestamp on a known stream
        start = good.truth_ms
        good.wait(lambda: good.truth_ms - start > 2000, what="2 s of sim time after the replay")
        assert not good.armed

        assert good.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert good.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == M.MAV_RESULT_ACCEPTED
        good.wait(lambda: abs(good.pos.z + 2.5) < 0.15, sim_budget=10.0, what="signed takeoff (truth)")
        good.wait(lambda: any("Signing rejected" in t for t in good.texts), what="rejections reported")
    finally:
        good.close()
        bad.close()
    log = stack.log("autopilot")
    assert key.hex() not in log and "signing on (required" in log


def test_bad_key_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.key"
    bad.write_text("not a key")
    r = subprocess.run([sys.executable, "-m", "autopilot", "--signing-key", str(bad)], cwd=ROOT,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "64 hex digits" in r.stderr


def test_link_signing_rules_unit():
    """Verification order: hash before timestamp, so a forged frame cannot poison a stream."""
    from sil_contract.mavudp import mavlink

    key = bytes(range(32))
    shared = signing.SigningKey(key, "required")
    ls = signing.LinkSigning(shared)
    tx = mavlink.MAVLink(None, srcSystem=200, srcComponent=1)
    tx.signing.secret_key, tx.signing.sign_outgoing = key, True
    tx.signing.timestamp = signing.now_timestamp()
    rx = mavlink.MAVLink(None)

    def frame(sign_key=key, ts=None):
        tx.signing.secret_key = sign_key
        if ts is not None:
            tx.signing.timestamp = ts
        data = tx.heartbeat_encode(6, 8, 0, 0, 0).pack(tx)
        return rx.parse_buffer(data)[0]

    addr = ("127.0.0.1", 1)
    assert ls.accept(frame(), addr)
    forged = frame(sign_key=bytes(32), ts=signing.now_timestamp() + 10**9)  # huge timestamp, wrong key
    assert not ls.accept(forged, addr) and ls.rejected_signature == 1
    assert ls.accept(frame(ts=signing.now_timestamp()), addr)  # the genuine stream still works
    old = frame(ts=signing.now_timestamp() - 10**8)
    assert not ls.accept(old, addr) and ls.rejected_replay == 1
    unsigned = mavlink.MAVLink(None, srcSystem=201)
    m = rx.parse_buffer(unsigned.heartbeat_encode(6, 8, 0, 0, 0).pack(unsigned))[0]
    assert not ls.accept(m, addr) and ls.rejected_unsigned == 1
    radio = rx.parse_buffer(unsigned.radio_status_encode(1, 1, 1, 1, 1, 0, 0).pack(unsigned))[0]
    assert ls.accept(radio, addr)  # RADIO_STATUS is exempt, as in PX4/ArduPilot
    shared.policy = "nonlocal"
    assert ls.accept(m, addr) and not ls.accept(m, ("10.1.2.3", 1))
    time.sleep(0)
