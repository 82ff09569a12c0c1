"""MAVLink FTP (FILE_TRANSFER_PROTOCOL): read-only file access inside a sandbox directory.

What MAVSDK's ``ftp`` plugin, QGC's FTPManager and MAVProxy's ``ftp`` module speak, as PX4's
``mavlink_ftp.cpp`` serves it. The payload (251 bytes): ``seq`` u16, ``session`` u8, ``opcode``
u8, ``size`` u8, ``req_opcode`` u8, ``burst_complete`` u8, pad, ``offset`` u32, ``data[239]``.
A reply carries the request's ``seq + 1``, its session, ACK (128) or NAK (129) and the
request's opcode in ``req_opcode``; a NAK's data[0] is the error (and data[1] an errno for
FailErrno). A request repeated with the same ``seq`` (a client's retry) gets the same reply.

The sandbox is the vehicle's data directory (``params.json``, ``mission.json``, ``fence.json``,
``rally.json``, ``logs/``), **read-only**: list (opcode 3, and 16 with modification times),
open for reading (4, answered with the file size), read (5), burst read (15: the file streamed
in packets of 239 bytes, ~35 kB per burst, ``burst_complete`` on a burst's last packet and an
in-sequence NAK EOF after the file's last byte), CRC32 (14), terminate (1), reset sessions
(2). Everything that writes (create, write, remove, mkdir, rmdir, open for writing,
truncate, rename) is NAK FileProtected. Paths are resolved (symlinks too) and must stay
inside the sandbox: ``..`` escapes are NAK FileProtected; a missing file FileNotFound, as are
the ``@PARAM/param.pck``-style virtual files (so MAVProxy's parameter download falls back to
PARAM_REQUEST_LIST at once). Up to four sessions; a client's new open closes its previous
session (MAVSDK always uses session 0 and re-sends opens on a timeout); a session idle for
10 s (wall) is closed. Unknown opcodes: NAK UnknownCommand.

Bursts are paced: :meth:`FtpServer.tick` (once per control step) sends at most
:data:`BURST_PACKETS_PER_TICK` packets, so a download never stalls a control step.
"""

from __future__ import annotations

import logging
import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("autopilot.mavlink.ftp")

HEADER = struct.Struct("<HBBBBBxI")  # seq, session, opcode, size, req_opcode, burst_complete, offset
DATA_MAX = 239
(NONE, TERMINATE, RESET, LIST, OPEN_RO, READ, CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO,
 TRUNCATE, RENAME, CRC32, BURST_READ, LIST_WITH_TIME) = range(17)
ACK, NAK = 128, 129
ERR_FAIL, ERR_FAIL_ERRNO, ERR_INVALID_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS = 1, 2, 3, 4, 5
ERR_EOF, ERR_UNKNOWN, ERR_EXISTS, ERR_PROTECTED, ERR_NOT_FOUND = 6, 7, 8, 9, 10
WRITES = {CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME}
MAX_SESSIONS = 4
SESSION_IDLE = 10.0  # wall seconds
BURST_BYTES = 150 * DATA_MAX  # one burst (~35 kB, as PX4)
BURST_PACKETS_PER_TICK = 16
BURST_PACKETS_PER_SECOND = 4000.0  # wall-clock pace (a client's socket buffer at --speed 0)


class FtpError(Exception):
    def __init__(self, code: int, errno_: int = 0):
        super().__init__(code)
        self.code, self.errno = code, errno_


@dataclass
class Request:
    seq: int
    session: int
    opcode: int
    size: int
    offset: int
    data: bytes

    @staticmethod
    def parse(payload: bytes) -> "Request":
        payload = bytes(payload).ljust(251, b"\0")
        seq, session, opcode, size, _req, _burst, offset = HEADER.unpack_from(payload)
        return Request(seq, session, opcode, size, offset, payload[12:12 + DATA_MAX])


def reply(req: Request, ok: bool, data: bytes = b"", offset: int = 0, seq: int | None = None,
          burst_complete: int = 0, opcode: int | None = None) -> bytes:
    """The 251-byte payload answering ``req``."""
    head = HEADER.pack((req.seq + 1 if seq is None else seq) & 0xFFFF, req.session, ACK if ok else NAK,
                       len(data), req.opcode if opcode is None else opcode, burst_complete, offset)
    return (head + data).ljust(251, b"\0")


def nak(req: Request, e: FtpError) -> bytes:
    data = bytes([e.code, e.errno]) if e.code == ERR_FAIL_ERRNO else bytes([e.code])
    return reply(req, False, data)


@dataclass
class Session:
    path: Path
    size: int
    owner: tuple  # (sysid, compid)
    wall: float  # last use


@dataclass
class Burst:
    req: Request
    session: Session
    link: object
    addr: tuple
    target: tuple
    offset: int
    end: int
    seq: int = 0
    done: bool = False


@dataclass
class FtpServer:
    """The FTP server of one vehicle; ``root`` None answers every request with a NAK."""

    root: Path | None = None
    sessions: dict = field(default_factory=dict)  # id -> Session
    bursts: list = field(default_factory=list)
    _last: dict = field(default_factory=dict)  # sender -> (request seq, reply payload)
    _tokens: float = float(BURST_PACKETS_PER_TICK)
    _wall: float | None = None

    def __post_init__(self) -> None:
        if self.root is not None:
            self.root = Path(self.root).resolve()

    # --- one request ----------------------------------------------------------------------

    def handle(self, msg, link, addr, wall: float | None = None) -> None:
        """A FILE_TRANSFER_PROTOCOL for us: answer it (or start a burst)."""
        wall = time.monotonic() if wall is None else wall
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        req = Request.parse(msg.payload)
        cached = self._last.get(sender)
        if cached is not None and cached[0] == req.seq and req.opcode != BURST_READ:
            self._send(link, addr, sender, cached[1])
            return
        if req.opcode == BURST_READ and any(b.target == sender and b.req.seq == req.seq for b in self.bursts):
            return  # a retry of the burst under way: restarting it would resend data the client has
        self.bursts = [b for b in self.bursts if b.target != sender]  # a new request ends a burst
        self._expire(wall)
        try:
            out = self._execute(req, sender, link, addr, wall)
        except FtpError as e:
            out = nak(req, e)
        except OSError as e:
            log.warning("ftp: %s", e)
            out = nak(req, FtpError(ERR_FAIL_ERRNO, e.errno or 0))
        if out is not None:
            self._last[sender] = (req.seq, out)
            self._send(link, addr, sender, out)

    def _send(self, link, addr, target: tuple, payload: bytes) -> None:
        link.send(link.mav.file_transfer_protocol_encode(0, target[0], target[1], list(payload)), to=addr)

    def _expire(self, wall: float) -> None:
        for sid in [s for s, ses in self.sessions.items() if wall - ses.wall > SESSION_IDLE]:
            del self.sessions[sid]

    def _execute(self, req: Request, sender: tuple, link, addr, wall: float) -> bytes | None:
        op = req.opcode
        if op == NONE:
            return None
        if self.root is None:  # no sandbox: nothing to serve
            raise FtpError(ERR_NOT_FOUND if op in (OPEN_RO, LIST, LIST_WITH_TIME, CRC32) else ERR_UNKNOWN)
        if op == TERMINATE:
            self.sessions.pop(req.session, None)
            return reply(req, True)
        if op == RESET:
            self.sessions.clear()
            self.bursts.clear()
            return reply(req, True)
        if op in WRITES:
            raise FtpError(ERR_PROTECTED)
        if op in (LIST, LIST_WITH_TIME):
            return reply(req, True, self._list(self._path(req), req.offset, op == LIST_WITH_TIME))
        if op == OPEN_RO:
            return self._open(req, sender, wall)
        if op == CRC32:
            path = self._file(req)
            crc = 0
            with open(path, "rb") as f:
                for chunk in iter(lambda: f.read(65536), b""):
                    crc = zlib.crc32(chunk, crc)
            return reply(req, True, struct.pack("<I", crc & 0xFFFFFFFF))
        if op in (READ, BURST_READ):
            ses = self.sessions.get(req.session)
            if ses is None:
                raise FtpError(ERR_INVALID_SESSION)
            ses.wall = wall
            if req.offset >= ses.size:
                raise FtpError(ERR_EOF)
            if op == READ:
                with open(ses.path, "rb") as f:
                    f.seek(req.offset)
                    data = f.read(min(req.size or DATA_MAX, DATA_MAX))
                return reply(req, True, data, req.offset)
            self.bursts.append(Burst(req, ses, link, addr, sender, req.offset,
                                     min(ses.size, req.offset + BURST_BYTES), req.seq + 1))
            return None
        raise FtpError(ERR_UNKNOWN)

    # --- paths ----------------------------------------------------------------------------

    def _path(self, req: Request) -> Path:
        """The request's path inside the sandbox (FtpError otherwise)."""
        raw = req.data[:req.size].split(b"\0", 1)[0]
        if req.size > DATA_MAX:
            raise FtpError(ERR_INVALID_SIZE)
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise FtpError(ERR_NOT_FOUND) from None
        if text.startswith("@"):  # PX4's virtual files (@PARAM/param.pck, @MAV_LOG, ...)
            raise FtpError(ERR_NOT_FOUND)
        path = Path(os.path.realpath(self.root / text.lstrip("/")))
        if path != self.root and self.root not in path.parents:
            raise FtpError(ERR_PROTECTED)  # '..' or a symlink out of the sandbox
        if not path.exists():
            raise FtpError(ERR_NOT_FOUND)
        return path

    def _file(self, req: Request) -> Path:
        path = self._path(req)
        if not path.is_file():
            raise FtpError(ERR_NOT_FOUND)
        return path

    def _list(self, path: Path, offset: int, with_time: bool) -> bytes:
        if not path.is_dir():
            raise FtpError(ERR_NOT_FOUND)
        entries = sorted(os.scandir(path), key=lambda e: e.name)
        if offset >= len(entries):
            raise FtpError(ERR_EOF)
        out = b""
        for e in entries[offset:]:
            try:
                real = Path(os.path.realpath(e.path))
                inside = real == self.root or self.root in real.parents
                if e.name.endswith(".tmp") or not inside:
                    item = b"S"
                elif e.is_dir():
                    item = b"D" + e.name.encode()
                else:
                    st = e.stat()
                    item = b"F" + e.name.encode() + b"\t" + str(st.st_size).encode()
                    if with_time:
                        item += b"\t" + str(int(st.st_mtime)).encode()
            except OSError:
                item = b"S"
            item += b"\0"
            if len(out) + len(item) > DATA_MAX:
                break
            out += item
        return out

    def _open(self, req: Request, sender: tuple, wall: float) -> bytes:
        path = self._file(req)
        for sid in [s for s, ses in self.sessions.items() if ses.owner == sender]:
            del self.sessions[sid]  # this client's previous session (a re-sent open)
        free = [s for s in range(MAX_SESSIONS) if s not in self.sessions]
        if not free:
            raise FtpError(ERR_NO_SESSIONS)
        sid = free[0]
        size = path.stat().st_size
        self.sessions[sid] = Session(path, size, sender, wall)
        req.session = sid  # the reply names the session opened
        return reply(req, True, struct.pack("<I", size))

    # --- bursts ---------------------------------------------------------------------------

    def tick(self, wall: float | None = None) -> None:
        """Send the next packets of the running bursts: at most :data:`BURST_PACKETS_PER_TICK`
        per call and :data:`BURST_PACKETS_PER_SECOND` of wall time."""
        wall = time.monotonic() if wall is None else wall
        if self._wall is not None:
            self._tokens = min(float(BURST_PACKETS_PER_TICK),
                               self._tokens + (wall - self._wall) * BURST_PACKETS_PER_SECOND)
        self._wall = wall
        budget = int(self._tokens)
        if not self.bursts or budget <= 0:
            return
        self._tokens -= budget
        for b in list(self.bursts):
            while budget > 0 and not b.done:
                budget -= 1
                self._burst_packet(b)
            if b.done:
                self.bursts.remove(b)
            if budget <= 0:
                break

    def _burst_packet(self, b: Burst) -> None:
        if b.offset >= b.session.size:  # the file's end: an in-sequence EOF NAK (QGC needs it)
            self._send(b.link, b.addr, b.target, reply(b.req, False, bytes([ERR_EOF]), b.offset,
                                                        seq=b.seq, burst_complete=1))
            b.done = True
            return
        try:
            with open(b.session.path, "rb") as f:
                f.seek(b.offset)
                data = f.read(min(DATA_MAX, b.end - b.offset))
        except OSError as e:
            self._send(b.link, b.addr, b.target, reply(b.req, False, bytes([ERR_FAIL_ERRNO, e.errno or 0]),
                                                        seq=b.seq))
            b.done = True
            return
        if not data:  # the file shrank under us
            b.session.size = b.offset
            return
        last = b.offset + len(data) >= b.end
        self._send(b.link, b.addr, b.target, reply(b.req, True, data, b.offset, seq=b.seq,
                                                    burst_complete=1 if last and b.end < b.session.size else 0))
        b.seq += 1
        b.offset += len(data)
        if last and b.end < b.session.size:
            b.done = True  # the client asks for the next burst
