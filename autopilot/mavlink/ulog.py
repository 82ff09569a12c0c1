"""ULog writer: the flight log format of PX4 (what QGC's Log Download names ``.ulg``, and Flight
Review, PlotJuggler and pyulog open).

The file (PX4's ``dev-guide/log/ulog_file_format``): a 16-byte header (``ULog`` 01 12 35, version
1, the start timestamp [us]), then messages of ``u16 size, u8 type, payload`` (little-endian,
packed): the definitions section (``B`` flag bits first, all zero; ``F`` one format per topic;
``I`` info; ``P`` every parameter's initial value) and the data section (``A`` subscribe a
topic, ``D`` a sample, ``L`` a logged string, ``P`` a parameter changed in flight, ``S`` a sync
marker every second). Timestamps are microseconds of **sim time**, the field ``timestamp``
first in every topic. A file cut mid-message (a crash) still reads up to the cut, so the log is
flushed at least once a second of wall time, as the tlog is.
"""

from __future__ import annotations

import struct
from pathlib import Path

from autopilot.mavlink.logfile import LogFile

MAGIC = b"ULog\x01\x12\x35"
SYNC = bytes([0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12])
_TYPES = {"uint64_t": "Q", "int64_t": "q", "uint32_t": "I", "int32_t": "i", "uint16_t": "H",
          "int16_t": "h", "uint8_t": "B", "int8_t": "b", "float": "f", "double": "d", "bool": "?",
          "char": "c"}


class Topic:
    """One logged topic: its name and fields ``(type, name)`` (``float[4]`` arrays allowed)."""

    def __init__(self, name: str, fields: list[tuple[str, str]], msg_id: int):
        self.name, self.fields, self.msg_id = name, fields, msg_id
        fmt = "<"
        for t, _ in fields:
            base, _, n = t.partition("[")
            fmt += (n.rstrip("]") if n else "") + _TYPES[base]
        self.struct = struct.Struct(fmt)
        assert fields[0] == ("uint64_t", "timestamp"), "ULog: timestamp comes first"

    @property
    def format(self) -> str:
        return self.name + ":" + "".join(f"{t} {n};" for t, n in self.fields)


def _msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _key_value(type_key: str, value: bytes) -> bytes:
    k = type_key.encode()
    return bytes([len(k)]) + k + value


def info(key: str, value) -> bytes:
    """An ``I`` message: str -> char[n], int -> uint32_t, float -> float."""
    if isinstance(value, str):
        v = value.encode()
        return _msg("I", _key_value(f"char[{len(v)}] {key}", v))
    if isinstance(value, int):
        return _msg("I", _key_value(f"uint32_t {key}", struct.pack("<I", value)))
    return _msg("I", _key_value(f"float {key}", struct.pack("<f", value)))


def parameter(name: str, value, integer: bool) -> bytes:
    if integer:
        return _msg("P", _key_value(f"int32_t {name}", struct.pack("<i", int(value))))
    return _msg("P", _key_value(f"float {name}", struct.pack("<f", float(value))))


class ULogWriter:
    """An open ULog file: definitions written at once, then samples and strings."""

    def __init__(self, path: str | Path, t0_us: int, topics: list[Topic], infos: dict,
                 params: list[tuple[str, float, bool]], flush_period: float = 1.0):
        self._file = LogFile(path, "wb", "ulog", flush_period)
        self.path = self._file.path
        self.topics = {t.name: t for t in topics}
        self._next_sync_us = t0_us
        head = MAGIC + b"\x01" + struct.pack("<Q", t0_us)
        head += _msg("B", bytes(8) + bytes(8) + bytes(24))  # no flags, nothing appended
        for t in topics:
            head += _msg("F", t.format.encode())
        for k, v in infos.items():
            head += info(k, v)
        for name, value, integer in params:
            head += parameter(name, value, integer)
        for t in topics:
            head += _msg("A", struct.pack("<BH", 0, t.msg_id) + t.name.encode())
        self._write(head)
        self._file.flush()

    @property
    def failed(self) -> bool:
        """A write failed (disk full): logging stopped, flying goes on."""
        return self._file.failed

    def _write(self, data: bytes) -> None:
        self._file.write(data)

    def data(self, topic: str, t_us: int, *values) -> None:
        """One sample of ``topic`` at ``t_us`` (the remaining fields in order)."""
        tp = self.topics[topic]
        if t_us >= self._next_sync_us:
            self._write(_msg("S", SYNC))
            self._next_sync_us = t_us + 1_000_000
        self._write(_msg("D", struct.pack("<H", tp.msg_id) + tp.struct.pack(t_us, *values)))

    def text(self, t_us: int, severity: int, message: str) -> None:
        """An ``L`` message: a STATUSTEXT (MAVLink severity 0..7 = ULog level '0'..'7')."""
        level = ord("0") + max(0, min(7, int(severity)))
        self._write(_msg("L", struct.pack("<BQ", level, t_us) + message.encode("utf-8", "replace")))

    def param_changed(self, name: str, value, integer: bool) -> None:
        self._write(parameter(name, value, integer))

    def flush(self) -> None:
        try:
            self._file.flush()
        except (OSError, ValueError):
            pass

    def close(self) -> None:
        self._file.close()
