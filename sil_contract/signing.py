"""MAVLink 2 message signing for a link: key, policy, verification, replay protection.

Signature (MAVLink 2 spec): 13 bytes = link id, 48-bit timestamp (10 us units since
2015-01-01 UTC), first 48 bits of sha256(key + frame + link id + timestamp). Checked here,
not by pymavlink: pymavlink records a stream's timestamp *before* it checks the hash, so
one forged frame with a huge timestamp would lock a genuine sender out.

Policies, like PX4's ``MAV_SIGN_CFG`` (loopback plays the part of PX4's USB link):

- ``optional``: outgoing signed; signed input must verify, unsigned input is accepted;
- ``nonlocal``: unsigned input accepted only from loopback addresses (127.0.0.0/8);
- ``required``: unsigned input rejected, except RADIO_STATUS (as PX4 and ArduPilot).

The key never leaves the process: it is not logged (only a short fingerprint), the key
file is created 0600, and SETUP_SIGNING is consumed by the link, never forwarded.
"""

from __future__ import annotations

import hashlib
import ipaddress
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

POLICIES = ("optional", "nonlocal", "required")
EPOCH_2015 = 1420070400.0  # 2015-01-01T00:00:00Z [unix s]
NEW_STREAM_WINDOW = 6_000_000  # a new stream may start at most 1 min behind us [10 us]
RADIO_STATUS_ID = 109
SETUP_SIGNING_ID = 256
_IFLAG_SIGNED = 0x01


class KeyError_(ValueError):
    """A key file that cannot be used."""


def now_timestamp() -> int:
    """Signing timestamp for the wall clock now [10 us since 2015-01-01 UTC]."""
    return int((time.time() - EPOCH_2015) * 100_000)


def fingerprint(key: bytes) -> str:
    """Short public identifier of a key, safe to log."""
    return hashlib.sha256(b"sil-fingerprint" + key).hexdigest()[:8]


def load_key(path: str | Path) -> bytes:
    """A 32-byte key from a file: 32 raw bytes, or 64 hex digits (whitespace ignored)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise KeyError_(f"cannot read signing key file {str(p)!r}: {e.strerror}") from None
    if len(data) == 32:
        return data
    text = data.decode("ascii", errors="replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    raise KeyError_(f"signing key file {str(p)!r} must hold 32 raw bytes or 64 hex digits")


def write_key(path: str | Path, key: bytes) -> None:
    """Write ``key`` as hex, atomically (temp + fsync + rename), readable by owner only."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(dir=p.parent or ".", prefix=".sil-key-")
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(key.hex() + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@dataclass
class SigningKey:
    """The system's key, shared by its links (SETUP_SIGNING replaces it for all).

    ``key`` None means signing is off: everything is accepted, nothing is signed.
    """

    key: bytes | None = None
    policy: str = "nonlocal"
    path: Path | None = None  # where SETUP_SIGNING persists a new key

    def __post_init__(self) -> None:
        if self.key is not None and len(self.key) != 32:
            raise KeyError_("a signing key is 32 bytes")
        if self.policy not in POLICIES:
            raise KeyError_(f"signing policy must be one of {', '.join(POLICIES)}")

    def replace(self, key: bytes) -> None:
        """Install a key from SETUP_SIGNING; all zeros turns signing off (MAVLink spec)."""
        if not any(key):
            self.key = None
            return
        if self.path is not None:
            write_key(self.path, key)
        self.key = bytes(key)


@dataclass
class LinkSigning:
    """Verification state of one link: stream timestamps and counters."""

    shared: SigningKey
    link_id: int = 0
    streams: dict = field(default_factory=dict)  # (link id, sysid, compid) -> last timestamp
    timestamp: int = field(default_factory=now_timestamp)  # our clock for new streams
    accepted: int = 0  # signed frames that verified
    rejected_unsigned: int = 0
    rejected_signature: int = 0
    rejected_replay: int = 0

    @property
    def rejected(self) -> int:
        return self.rejected_unsigned + self.rejected_signature + self.rejected_replay

    def configure_outgoing(self, mav) -> None:
        """Make a pymavlink MAVLink object sign what it packs with the shared key (if any)."""
        mav.signing.secret_key = self.shared.key
        mav.signing.link_id = self.link_id
        mav.signing.sign_outgoing = self.shared.key is not None
        mav.signing.timestamp = max(mav.signing.timestamp, now_timestamp())

    def accept(self, msg, addr: tuple[str, int]) -> bool:
        """Is this received frame (a parsed pymavlink message) allowed in?"""
        if self.shared.key is None:
            return True
        buf = bytes(msg.get_msgbuf())
        signed = buf[:1] == b"\xfd" and buf[2] & _IFLAG_SIGNED and len(buf) > 13
        if not signed:
            if msg.get_msgId() == RADIO_STATUS_ID or self.shared.policy == "optional":
                return True
            if self.shared.policy == "nonlocal" and is_loopback(addr[0]):
                return True
            self.rejected_unsigned += 1
            return False
        link_id = buf[-13]
        ts = int.from_bytes(buf[-12:-6], "little")
        digest = hashlib.sha256(self.shared.key + buf[:-6]).digest()[:6]
        if digest != buf[-6:]:
            self.rejected_signature += 1
            return False
        stream = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self.streams.get(stream)
        self.timestamp = max(self.timestamp, now_timestamp())
        if (last is not None and ts <= last) or (last is None and ts + NEW_STREAM_WINDOW < self.timestamp):
            self.rejected_replay += 1
            return False
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        self.accepted += 1
        return True


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False

