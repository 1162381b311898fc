"""TensorBoard scalar event files, written without TensorBoard (the cleanrl / SB3 / Sample
Factory convention: ``tensorboard --logdir runs/`` shows a live run).

An event file is a TFRecord stream: per record ``uint64 length``, ``uint32 masked_crc32c(length
bytes)``, the payload, ``uint32 masked_crc32c(payload)``, little-endian; the CRC is CRC-32C
(Castagnoli), masked as ``((crc >> 15 | crc << 17) + 0xa282ead8) mod 2³²``. Each payload is a
``tensorflow.Event`` protobuf: ``wall_time`` (field 1, double), ``step`` (2, int64),
``file_version`` (3, string; the first event says ``brain.Event:2``) or ``summary`` (5) holding
``Summary.Value`` entries of ``tag`` (1, string) and ``simple_value`` (2, float). Only those
fields are written, so the encoder is a few lines; :func:`read_scalars` reads them back
(checking every CRC) for tests and for tools without TensorBoard.

Why not ``torch.utils.tensorboard``: it needs the ``tensorboard`` package (with grpcio and
protobuf) in every learner's environment only to write a few scalars per update; viewing the
files needs TensorBoard on the viewing machine only.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import time
from collections.abc import Mapping
from pathlib import Path

__all__ = ["ScalarEventWriter", "crc32c", "masked_crc32c", "read_scalars"]


def _table() -> list[int]:
    poly = 0x82F63B78  # CRC-32C, reflected
    out = []
    for n in range(256):
        c = n
        for _ in range(8):
            c = (c >> 1) ^ poly if c & 1 else c >> 1
        out.append(c)
    return out


_TABLE = _table()


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli) of ``data``; ``crc32c(b"123456789") == 0xE3069283``."""
    c = 0xFFFFFFFF
    for b in data:
        c = _TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def masked_crc32c(data: bytes) -> int:
    """TFRecord's masked CRC of ``data`` (module docstring)."""
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(n: int) -> bytes:
    n &= (1 << 64) - 1  # int64 as protobuf writes it (two's complement)
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _field(number: int, wire: int) -> bytes:
    return _varint(number << 3 | wire)


def _bytes(number: int, payload: bytes) -> bytes:
    return _field(number, 2) + _varint(len(payload)) + payload


def _event(wall_time: float, step: int, body: bytes) -> bytes:
    return _field(1, 1) + struct.pack("<d", wall_time) + _field(2, 0) + _varint(step) + body


def _scalar_value(tag: str, value: float) -> bytes:
    return _bytes(1, _bytes(1, tag.encode()) + _field(2, 5) + struct.pack("<f", value))


def _record(payload: bytes) -> bytes:
    head = struct.pack("<Q", len(payload))
    return (head + struct.pack("<I", masked_crc32c(head)) + payload
            + struct.pack("<I", masked_crc32c(payload)))


class ScalarEventWriter:
    """Appends scalar summaries to one event file in ``logdir`` (created), flushed after every
    :meth:`add_scalars` so a live ``tensorboard`` sees each update."""

    def __init__(self, logdir: str | os.PathLike[str]) -> None:
        self.dir = Path(logdir)
        self.dir.mkdir(parents=True, exist_ok=True)
        now = time.time()
        name = f"events.out.tfevents.{int(now)}.{socket.gethostname()}.{os.getpid()}"
        self.path = self.dir / name
        self._f = open(self.path, "ab")
        self._f.write(_record(_event(now, 0, _bytes(3, b"brain.Event:2"))))
        self._f.flush()

    def add_scalars(self, step: int, values: Mapping[str, float | int | bool | None],
                    wall_time: float | None = None) -> int:
        """One event at ``step`` with every finite number of ``values`` (others skipped);
        returns how many were written."""
        body = b""
        n = 0
        for tag, v in values.items():
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                continue
            body += _scalar_value(str(tag), float(v))
            n += 1
        if n:
            t = time.time() if wall_time is None else float(wall_time)
            self._f.write(_record(_event(t, int(step), _bytes(5, body))))
            self._f.flush()
        return n

    def close(self) -> None:
        self._f.close()


def _read_varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = n = 0
    while True:
        b = buf[i]
        i += 1
        n |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return n, i


def _fields(buf: bytes):
    i = 0
    while i < len(buf):
        key, i = _read_varint(buf, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _read_varint(buf, i)
        elif wire == 1:
            v, i = buf[i:i + 8], i + 8
        elif wire == 5:
            v, i = buf[i:i + 4], i + 4
        elif wire == 2:
            n, i = _read_varint(buf, i)
            v, i = buf[i:i + n], i + n
        else:
            raise ValueError(f"event file: unsupported protobuf wire type {wire}")
        yield number, v


def read_scalars(path: str | os.PathLike[str]) -> list[tuple[int, str, float]]:
    """``(step, tag, value)`` of every scalar in the event file ``path``; a bad CRC or a
    truncated record raises ValueError naming the file and the offset."""
    data = Path(path).read_bytes()
    out: list[tuple[int, str, float]] = []
    i = 0
    while i < len(data):
        if i + 12 > len(data):
            raise ValueError(f"{path}: truncated record header at byte {i}")
        head = data[i:i + 8]
        (length,) = struct.unpack("<Q", head)
        if struct.unpack("<I", data[i + 8:i + 12])[0] != masked_crc32c(head):
            raise ValueError(f"{path}: bad length CRC at byte {i}")
        payload = data[i + 12:i + 12 + length]
        end = i + 12 + length + 4
        if end > len(data):
            raise ValueError(f"{path}: truncated record at byte {i}")
        if struct.unpack("<I", data[end - 4:end])[0] != masked_crc32c(payload):
            raise ValueError(f"{path}: bad payload CRC at byte {i}")
        step = 0
        for number, v in _fields(payload):
            if number == 2:
                step = v
            elif number == 5:
                for _, value in _fields(v):
                    tag, x = "", math.nan
                    for k, w in _fields(value):
                        if k == 1:
                            tag = w.decode()
                        elif k == 2:
                            x = struct.unpack("<f", w)[0]
                    out.append((step, tag, x))
        i = end
    return out
