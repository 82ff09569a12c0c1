"""MAVLink FTP over real UDP with a pymavlink client (no simulator): the sandbox, every
opcode's reply, bursts paced across ticks, traversal refused."""

from __future__ import annotations

import os
import struct
import time

import pytest
from pymavlink import mavutil

from autopilot.guidance.commander import Commander
from autopilot.mavlink import ftp
from autopilot.process import build_vehicle
from sil_contract.mavudp import MavUdpLink
from sil_tools.procs import free_port

M = mavutil.mavlink


@pytest.fixture
def rig(tmp_path):
    root = tmp_path / "data"
    (root / "logs").mkdir(parents=True)
    (root / "params.json").write_text('{"values": {}}\n')
    (root / "logs" / "big.bin").write_bytes(bytes(range(256)) * 400)  # 102400 bytes
    (tmp_path / "secret.txt").write_text("outside")
    os.symlink(tmp_path / "secret.txt", root / "escape")
    port = free_port()
    link = MavUdpLink("api", ("127.0.0.1", port), ("127.0.0.1", 0), sysid=1, compid=1)
    v = build_vehicle(1, [link], Commander(), ftp_root=root)
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    v.statustext(None, "hello", 6)
    assert client.recv_match(type="STATUSTEXT", blocking=True, timeout=2.0) is not None
    yield v, client, root
    client.close()
    link.close()


class Client:
    def __init__(self, v, client):
        self.v, self.c, self.seq = v, client, 0

    def request(self, opcode, data=b"", session=0, offset=0, size=None, want=1, seq=None):
        self.seq = self.seq + 1 if seq is None else seq
        head = ftp.HEADER.pack(self.seq, session, opcode, len(data) if size is None else size, 0, 0, offset)
        self.c.mav.file_transfer_protocol_send(0, 1, 1, list((head + data).ljust(251, b"\0")))
        out, end = [], time.monotonic() + 3.0
        while len(out) < want and time.monotonic() < end:
            self.v.poll()
            self.v.ftp.tick()
            m = self.c.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=0.01)
            if m is not None:
                p = bytes(m.payload)
                seq, ses, op, sz, req, burst, off = ftp.HEADER.unpack_from(p)
                out.append(dict(seq=seq, session=ses, opcode=op, size=sz, req=req, burst=burst,
                                offset=off, data=p[12:12 + sz]))
        assert len(out) == want, out
        return out if want > 1 else out[0]


def test_list_open_read_crc_and_terminate(rig):
    v, c, root = rig
    cl = Client(v, c)
    r = cl.request(ftp.LIST, b"/")
    assert r["opcode"] == ftp.ACK and r["seq"] == cl.seq + 1 and r["req"] == ftp.LIST
    entries = r["data"].split(b"\0")[:-1]
    assert entries == [b"S", b"Dlogs", b"Fparams.json\t15"]  # the symlink out: skipped
    assert cl.request(ftp.LIST, b"/", offset=3)["data"][0] == ftp.ERR_EOF
    r = cl.request(ftp.LIST_WITH_TIME, b"/logs")
    name, size, mtime = r["data"].rstrip(b"\0").split(b"\t")
    assert (name, size) == (b"Fbig.bin", b"102400") and int(mtime) > 0
    r = cl.request(ftp.OPEN_RO, b"/params.json")
    assert r["opcode"] == ftp.ACK and struct.unpack("<I", r["data"])[0] == 15
    ses = r["session"]
    r = cl.request(ftp.READ, session=ses, offset=0, size=239)
    assert r["data"] == (root / "params.json").read_bytes()
    assert cl.request(ftp.READ, session=ses, offset=15, size=239)["data"][0] == ftp.ERR_EOF
    assert cl.request(ftp.READ, session=3, offset=0, size=239)["data"][0] == ftp.ERR_INVALID_SESSION
    crc = cl.request(ftp.CRC32, b"/params.json")
    import zlib
    assert struct.unpack("<I", crc["data"])[0] == zlib.crc32((root / "params.json").read_bytes())
    assert cl.request(ftp.TERMINATE, session=ses)["opcode"] == ftp.ACK
    assert cl.request(ftp.READ, session=ses, offset=0, size=239)["data"][0] == ftp.ERR_INVALID_SESSION
    # the same seq again is a retry: the same reply, not re-run
    a = cl.request(ftp.OPEN_RO, b"/params.json")
    b = cl.request(ftp.OPEN_RO, b"/params.json", seq=cl.seq)
    assert a == b


@pytest.mark.parametrize("opcode,path,err", [
    (ftp.OPEN_RO, b"/missing.txt", ftp.ERR_NOT_FOUND),
    (ftp.OPEN_RO, b"@PARAM/param.pck?withdefaults=1", ftp.ERR_NOT_FOUND),  # MAVProxy falls back
    (ftp.OPEN_RO, b"/../secret.txt", ftp.ERR_PROTECTED),
    (ftp.OPEN_RO, b"/logs/../../secret.txt", ftp.ERR_PROTECTED),
    (ftp.OPEN_RO, b"/escape", ftp.ERR_PROTECTED),  # a symlink out of the sandbox
    (ftp.LIST, b"/..", ftp.ERR_PROTECTED),
    (ftp.OPEN_RO, b"/logs", ftp.ERR_NOT_FOUND),  # a directory is not a file
    (ftp.CREATE, b"/new.txt", ftp.ERR_PROTECTED),
    (ftp.REMOVE, b"/params.json", ftp.ERR_PROTECTED),
    (ftp.RENAME, b"/params.json\0/x", ftp.ERR_PROTECTED),
    (ftp.MKDIR, b"/d", ftp.ERR_PROTECTED),
    (99, b"", ftp.ERR_UNKNOWN),
])
def test_bad_requests_get_their_nak(rig, opcode, path, err):
    v, c, root = rig
    r = Client(v, c).request(opcode, path)
    assert (r["opcode"], r["req"], r["data"][0]) == (ftp.NAK, opcode, err)
    assert (root / "params.json").exists() and not (root / "new.txt").exists()


def test_burst_read_streams_the_file_in_sequence_paced_and_ends_with_eof(rig):
    v, c, root = rig
    cl = Client(v, c)
    ses = cl.request(ftp.OPEN_RO, b"/logs/big.bin")["session"]
    data, offset = b"", 0
    while True:
        n = min(ftp.BURST_BYTES, 102400 - offset)
        packets = -(-n // 239) + (1 if offset + n >= 102400 else 0)
        got = cl.request(ftp.BURST_READ, session=ses, offset=offset, size=239, want=packets)
        assert [p["seq"] for p in got] == list(range(cl.seq + 1, cl.seq + 1 + packets))
        for p in got:
            if p["opcode"] == ftp.ACK:
                assert p["offset"] == len(data)  # in order, no gap
                data += p["data"]
        offset = len(data)
        if got[-1]["opcode"] == ftp.NAK:
            assert got[-1]["data"][0] == ftp.ERR_EOF
            break
        assert got[-1]["burst"] == 1
    assert data == (root / "logs" / "big.bin").read_bytes()


def test_a_vehicle_without_a_sandbox_naks_everything(tmp_path):
    port = free_port()
    link = MavUdpLink("api", ("127.0.0.1", port), ("127.0.0.1", 0), sysid=1, compid=1)
    v = build_vehicle(1, [link], Commander())
    c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        v.statustext(None, "hello", 6)
        assert c.recv_match(type="STATUSTEXT", blocking=True, timeout=2.0) is not None
        r = Client(v, c).request(ftp.OPEN_RO, b"/params.json")
        assert (r["opcode"], r["data"][0]) == (ftp.NAK, ftp.ERR_NOT_FOUND)
    finally:
        c.close()
        link.close()
