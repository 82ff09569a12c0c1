"""A MAVLink 2 endpoint over UDP, as PX4 SITL links are: bind a local port, send to a
configured target, and also answer whoever talks to us.

Non-blocking and single-threaded on purpose: the owner polls :meth:`receive` once per
control step, so MAVLink input is handled on the loop's thread, in sim time, and a flood on
the socket costs at most ``max_datagrams`` reads per poll (the rest waits in the kernel).
"""

from __future__ import annotations

import logging
import os
import socket

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from sil_contract.signing import SETUP_SIGNING_ID, LinkSigning, SigningKey, fingerprint, is_loopback  # noqa: E402

log = logging.getLogger(__name__)

Address = tuple[str, int]
_MAX_BATCH = 1200  # bytes queued before a datagram leaves anyway (below any loopback/LAN MTU)


class MavUdpLink:
    """One MAVLink 2 link on one UDP socket."""

    def __init__(self, name: str, target: Address, bind: Address, sysid: int, compid: int,
                 max_peers: int = 8, signing: SigningKey | None = None, link_id: int = 0):
        self.name = name  # for log lines: "gcs", "api", "truth"
        # resolve once: sendto() with a host name would look it up on every packet
        target = (socket.gethostbyname(target[0]), target[1])
        self.target = target  # where we send unasked (a ground station listens there)
        self.peers: list[Address] = [target]  # every address we send to, target first
        self._max_peers = max_peers
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True  # bad bytes become MAVLink_bad_data, never exceptions
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self.sysid = sysid
        # MAVLink 2 signing (sil_contract.signing); off unless the shared key holds a key
        self.signing = LinkSigning(signing or SigningKey(), link_id=link_id)
        self.signing.configure_outgoing(self.mav)
        self.rx_count = 0  # datagrams received
        self.rx_bad = 0  # messages that failed to parse (CRC, length, unknown id)
        self.tx_errors = 0  # sends the kernel refused (nobody listening is normal for UDP)
        self.tlog = None  # object with write(packet: bytes): every packet sent and received
        self._out: list[bytes] = []  # packed frames waiting for flush()
        self._out_len = 0

    @property
    def local_address(self) -> Address:
        return self.sock.getsockname()

    def _pack(self, msg) -> bytes:
        """``msg`` as a frame of this link: its sequence number (one per frame sent, as
        pymavlink's own send() counts), its signature; logged to the tlog."""
        mav = self.mav
        if mav.signing.secret_key is not self.signing.shared.key:  # SETUP_SIGNING on a link
            self.signing.configure_outgoing(mav)
        data = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        if self.tlog is not None:
            self.tlog.write(data)
        return data

    def send(self, msg, to: Address | None = None) -> None:
        """Pack ``msg`` (a pymavlink message) and send it to ``to`` or to every peer."""
        data = self._pack(msg)
        for addr in ([to] if to else self.peers):
            try:
                self.sock.sendto(data, addr)
            except OSError:  # ECONNREFUSED from a previous send, ENOBUFS under load
                self.tx_errors += 1

    def queue(self, msg) -> None:
        """Pack ``msg`` for every peer, to go out with the next :meth:`flush`: the messages
        of one control period leave in one datagram (as ArduPilot's UDP links do; every
        MAVLink parser reads several frames from one datagram)."""
        data = self._pack(msg)
        self._out.append(data)
        self._out_len += len(data)
        if self._out_len > _MAX_BATCH:
            self.flush()

    def flush(self) -> None:
        """Send what :meth:`queue` collected, one datagram per peer."""
        if not self._out:
            return
        data = b"".join(self._out) if len(self._out) > 1 else self._out[0]
        self._out.clear()
        self._out_len = 0
        for addr in self.peers:
            try:
                self.sock.sendto(data, addr)
            except OSError:
                self.tx_errors += 1

    def receive(self, max_datagrams: int = 64) -> list[tuple[object, Address]]:
        """Every message that arrived since the last call (bounded), with its sender."""
        out = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable reported on a UDP socket
                continue
            self.rx_count += 1
            self._remember(addr)
            try:
                msgs = self._rx.parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed input even when robust
                self.rx_bad += 1
                self._rx = mavlink.MAVLink(None)
                self._rx.robust_parsing = True
                continue
            rx = self._rx
            if rx.buf_len():  # a frame never spans UDP datagrams: a truncated one is dropped
                self.rx_bad += 1  # here, or its header would swallow the next datagrams
                rx.buf, rx.buf_index = bytearray(), 0
                rx.expected_length = mavlink.HEADER_LEN_V1 + 2
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.rx_bad += 1
                elif not self.signing.accept(m, addr):
                    continue  # counted by the signing state
                elif m.get_msgId() == SETUP_SIGNING_ID:
                    self._setup_signing(m, addr)
                else:
                    if self.tlog is not None:
                        self.tlog.write(bytes(m.get_msgbuf()))
                    out.append((m, addr))
        return out

    def _setup_signing(self, m, addr: Address) -> None:
        """SETUP_SIGNING: accepted only from loopback (the trusted link) for our sysid;
        consumed here, never handed on, never echoed."""
        if m.target_system not in (0, self.sysid) or not is_loopback(addr[0]):
            log.warning("%s link: SETUP_SIGNING from %s:%d refused (not a trusted link)", self.name, *addr)
            return
        try:
            self.signing.shared.replace(bytes(m.secret_key))
        except OSError as e:
            log.error("%s link: cannot store the new signing key: %s", self.name, e)
            return
        self.signing.configure_outgoing(self.mav)
        self.signing.streams.clear()
        state = "on" if self.signing.shared.key else "off"
        log.info("%s link: signing %s by SETUP_SIGNING (key %s)", self.name, state,
                 fingerprint(self.signing.shared.key) if self.signing.shared.key else "-")

    def _remember(self, addr: Address) -> None:
        if addr in self.peers:
            return
        if len(self.peers) >= self._max_peers:
            self.peers.pop(1)  # forget the oldest non-target peer
        self.peers.append(addr)
        log.info("%s link: talking to %s:%d", self.name, *addr)

    def close(self) -> None:
        self.sock.close()
