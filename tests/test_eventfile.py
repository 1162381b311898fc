"""TensorBoard scalar event files (common/eventfile.py) against the format's own facts."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.eventfile import ScalarEventWriter, crc32c, masked_crc32c, read_scalars


def test_crc32c_check_values():
    # the standard CRC-32C check value and RFC 3720 (iSCSI) B.4 test vectors
    assert crc32c(b"123456789") == 0xE3069283
    assert crc32c(bytes(32)) == 0x8A9136AA
    assert crc32c(b"\xff" * 32) == 0x62A8AB43
    assert crc32c(bytes(range(32))) == 0x46DD794E
    assert masked_crc32c(b"") == ((0 >> 15 | 0 << 17) + 0xA282EAD8) & 0xFFFFFFFF


def test_first_record_is_the_file_version_and_bad_bytes_are_named(tmp_path):
    w = ScalarEventWriter(tmp_path)
    assert w.add_scalars(7, {"a": 1.0, "nan": float("nan"), "none": None, "flag": True}) == 1
    w.close()
    data = w.path.read_bytes()
    (length,) = struct.unpack("<Q", data[:8])
    assert b"brain.Event:2" in data[12:12 + length]
    assert read_scalars(w.path) == [(7, "a", 1.0)]
    bad = tmp_path / "bad"
    bad.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    with pytest.raises(ValueError, match="bad payload CRC"):
        read_scalars(bad)
    bad.write_bytes(data[:-3])
    with pytest.raises(ValueError, match=f"{bad}.*truncated"):
        read_scalars(bad)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2**40), st.text(min_size=1, max_size=20),
                          st.floats(allow_nan=False, allow_infinity=False, width=32)),
                min_size=1, max_size=8))
def test_scalars_round_trip(tmp_path_factory, rows):
    w = ScalarEventWriter(tmp_path_factory.mktemp("tb"))
    for step, tag, v in rows:
        w.add_scalars(step, {tag: v})
    w.close()
    assert read_scalars(w.path) == [(s, t, v) for s, t, v in rows]
