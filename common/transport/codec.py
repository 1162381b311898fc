"""Wire format of the SSAG services: msgpack envelopes with a schema name and version.

A message is the msgpack map ``{"schema": str, "version": int, "body": map}``. Arrays inside
bodies are maps ``{"dtype": str, "shape": [int, ...], "data": bin}`` holding the C-order,
little-endian bytes of an array whose dtype is in :data:`ALLOWED_DTYPES`; ``len(data)`` must be
``prod(shape) · itemsize``. Nothing is ever unpickled: msgpack ext types are refused and every
value is type-checked before use.

Decoding never raises anything but :class:`MessageError`, whose subclass and ``reason`` say
what was wrong (:class:`Reason`): oversized, not msgpack or wrong types / missing fields
(malformed), another schema, another schema version, a dtype outside the allow-list or not the
field's, a shape that does not match the bytes or the field. Encoding raises the same errors
for messages that could not be decoded (an oversized message is refused before it is sent).

Maps are sent quantised to uint8 (:func:`quantise_map`): the issue's "maps quantised to uint8"
at a quarter of float32's bytes, and zlib-compressed (:func:`encode_zlib_array`): a map
``{"dtype": str, "shape": [int, ...], "zlib": bin}`` whose ``zlib`` bytes inflate to exactly
``prod(shape) · itemsize`` bytes. Decoding inflates at most that many bytes, and refuses
(:class:`OversizedMessage`) a shape whose raw size exceeds the message limit, so a small
message cannot make the receiver allocate more than the limit (a decompression bomb).
"""

from __future__ import annotations

import math
import zlib
from enum import StrEnum
from typing import Any

import msgpack
import numpy as np

#: dtype names accepted on the wire (numpy names; bytes are little-endian).
ALLOWED_DTYPES: frozenset[str] = frozenset({
    "bool", "uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64",
    "float16", "float32", "float64",
})
MAX_NDIM = 8
#: Largest length of one array dimension on the wire (ours): far above any real array, small
#: enough that numpy can hold it (``shape [0, 2**63]`` has 0 bytes but no numpy array).
MAX_DIM = 2**31 - 1
#: Largest counter (versions, sequence numbers, env steps) accepted on the wire: 2**53, the
#: largest integer a JSON reader (a float64) holds exactly (ours).
MAX_COUNTER = 2**53
ENVELOPE_KEYS = frozenset({"schema", "version", "body"})
ARRAY_KEYS = frozenset({"dtype", "shape", "data"})
ZLIB_ARRAY_KEYS = frozenset({"dtype", "shape", "zlib"})
#: Largest error of :func:`dequantise_map` (:func:`quantise_map` (x)) against x ∈ [0, 1]:
#: half a quantisation step, 1 / (2·255), plus float32 rounding (< 1e-7).
QUANTISATION_ERROR = 1.0 / 510.0


class Reason(StrEnum):
    """Why a message was rejected (the ``reason`` of :class:`MessageError`)."""

    MALFORMED = "malformed"
    OVERSIZED = "oversized"
    WRONG_SCHEMA = "wrong_schema"
    WRONG_VERSION = "wrong_version"
    BAD_DTYPE = "bad_dtype"
    BAD_SHAPE = "bad_shape"
    HASH_MISMATCH = "hash_mismatch"
    BAD_VALUE = "bad_value"
    UNSIGNED = "unsigned"  # a run secret is configured and the message carries no MAC
    BAD_SIGNATURE = "bad_signature"  # its MAC does not verify (common.transport.auth)


class MessageError(ValueError):
    """A message that cannot be encoded or decoded; ``reason`` is a :class:`Reason`."""

    reason: Reason = Reason.MALFORMED

    def __init__(self, detail: str) -> None:
        super().__init__(f"{self.reason.value}: {detail}")
        self.detail = detail


class MalformedMessage(MessageError):
    reason = Reason.MALFORMED


class OversizedMessage(MessageError):
    reason = Reason.OVERSIZED


class WrongSchema(MessageError):
    reason = Reason.WRONG_SCHEMA


class WrongVersion(MessageError):
    reason = Reason.WRONG_VERSION


class BadDtype(MessageError):
    reason = Reason.BAD_DTYPE


class BadShape(MessageError):
    reason = Reason.BAD_SHAPE


class HashMismatch(MessageError):
    reason = Reason.HASH_MISMATCH


class BadValue(MessageError):
    """A well-formed field whose value is out of its range (non-finite, too large, an unknown
    category, weights that do not fit the network)."""

    reason = Reason.BAD_VALUE


# --------------------------------------------------------------------------------------------
# Envelope
# --------------------------------------------------------------------------------------------


def _refuse_ext(code: int, data: bytes) -> Any:
    raise MalformedMessage(f"msgpack ext type {code} is not allowed")


def encode_message(schema: str, version: int, body: dict[str, Any], max_bytes: int) -> bytes:
    """Pack ``body`` in the schema envelope; :class:`OversizedMessage` above ``max_bytes``."""
    try:
        out = msgpack.packb({"schema": schema, "version": version, "body": body},
                            use_bin_type=True, datetime=False)
    except (TypeError, ValueError, OverflowError) as e:
        raise MalformedMessage(f"{schema}: body cannot be packed: {e}") from None
    if len(out) > max_bytes:
        raise OversizedMessage(f"{schema} message of {len(out)} bytes exceeds the limit of "
                               f"{max_bytes} bytes")
    return out


def decode_message(payload: object, schema: str, version: int, max_bytes: int) -> dict[str, Any]:
    """Unpack an envelope and return its body after checking size, schema and version."""
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise MalformedMessage(f"payload must be bytes, got {type(payload).__name__}")
    size = memoryview(payload).nbytes
    if size > max_bytes:
        raise OversizedMessage(f"message of {size} bytes exceeds the limit of {max_bytes} bytes")
    try:
        obj = msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=True,
                              ext_hook=_refuse_ext, timestamp=0)
    except MessageError:
        raise
    except Exception as e:  # msgpack raises several unrelated types on garbage
        raise MalformedMessage(f"not a msgpack message ({type(e).__name__}: {e})") from None
    if not isinstance(obj, dict) or set(obj) != ENVELOPE_KEYS:
        keys = sorted(map(str, obj)) if isinstance(obj, dict) else type(obj).__name__
        raise MalformedMessage(f"not an envelope {{schema, version, body}}: got {keys}")
    if obj["schema"] != schema:
        raise WrongSchema(f"expected schema {schema!r}, got {obj['schema']!r}")
    got = obj["version"]
    if isinstance(got, bool) or not isinstance(got, int) or got != version:
        raise WrongVersion(f"{schema}: expected version {version}, got {got!r}")
    if not isinstance(obj["body"], dict):
        raise MalformedMessage(f"{schema}: body must be a map, got {type(obj['body']).__name__}")
    return obj["body"]


# --------------------------------------------------------------------------------------------
# Arrays
# --------------------------------------------------------------------------------------------


def encode_array(array: np.ndarray, name: str = "array") -> dict[str, Any]:
    """``{dtype, shape, data}`` of an array with an allowed dtype (little-endian, C order)."""
    if not isinstance(array, np.ndarray):
        raise MalformedMessage(f"{name}: expected a numpy array, got {type(array).__name__}")
    dtype_name = array.dtype.name
    if dtype_name not in ALLOWED_DTYPES:
        raise BadDtype(f"{name}: dtype {array.dtype} is not one of {sorted(ALLOWED_DTYPES)}")
    if array.ndim > MAX_NDIM:
        raise BadShape(f"{name}: {array.ndim} dimensions exceed {MAX_NDIM}")
    wire = np.asarray(array, dtype=array.dtype.newbyteorder("<"), order="C")
    data = memoryview(wire.reshape(-1)).cast("B") if wire.size else b""
    return {"dtype": dtype_name, "shape": list(wire.shape), "data": data}


def decode_array(obj: object, name: str = "array", dtype: str | None = None,
                 ndim: int | None = None) -> np.ndarray:
    """The array of an ``{dtype, shape, data}`` map (read-only, sharing the message's bytes).

    ``dtype`` / ``ndim``, when given, are what the field must have."""
    if not isinstance(obj, dict) or set(obj) != ARRAY_KEYS:
        raise MalformedMessage(f"{name}: expected an array map {{dtype, shape, data}}")
    dt, shape, data = obj["dtype"], obj["shape"], obj["data"]
    expected = _array_nbytes(dt, shape, name, dtype, ndim)
    if not isinstance(data, bytes):
        raise MalformedMessage(f"{name}: data must be bytes, got {type(data).__name__}")
    return _array_from(data, dt, shape, expected, name)


def _array_nbytes(dt: object, shape: object, name: str, dtype: str | None,
                  ndim: int | None) -> int:
    """Bytes of an array of dtype ``dt`` and ``shape`` after checking both (and against the
    field's ``dtype`` / ``ndim`` when given)."""
    if not isinstance(dt, str) or dt not in ALLOWED_DTYPES:
        raise BadDtype(f"{name}: dtype {dt!r} is not one of {sorted(ALLOWED_DTYPES)}")
    if dtype is not None and dt != dtype:
        raise BadDtype(f"{name}: expected dtype {dtype}, got {dt}")
    if not isinstance(shape, list) or len(shape) > MAX_NDIM or not all(
            isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_DIM
            for s in shape):
        raise BadShape(f"{name}: shape must be a list of at most {MAX_NDIM} ints in "
                       f"0..{MAX_DIM}, got {shape!r}")
    if ndim is not None and len(shape) != ndim:
        raise BadShape(f"{name}: expected {ndim} dimensions, got shape {tuple(shape)}")
    return int(np.prod(shape, dtype=object)) * np.dtype(dt).itemsize


def _array_from(data: bytes, dt: str, shape: list[int], expected: int,
                name: str) -> np.ndarray:
    wire = np.dtype(dt).newbyteorder("<")
    if expected != len(data):
        raise BadShape(f"{name}: shape {tuple(shape)} of {dt} needs {expected} bytes, "
                       f"got {len(data)}")
    if dt == "bool" and data and np.frombuffer(data, np.uint8).max() > 1:
        raise MalformedMessage(f"{name}: bool array holds bytes other than 0 and 1")
    try:
        out = np.frombuffer(data, dtype=wire).reshape(shape)
    except (ValueError, OverflowError, MemoryError) as e:  # numpy's own size limits
        raise BadShape(f"{name}: shape {tuple(shape)} is not a numpy array ({e})") from None
    return out if wire.isnative else out.astype(wire.newbyteorder("="))


def encode_zlib_array(array: np.ndarray, name: str = "array", level: int = 1) -> dict[str, Any]:
    """``{dtype, shape, zlib}`` of an array (module docstring): its wire bytes compressed at
    zlib ``level`` (0 stores, 9 is smallest)."""
    plain = encode_array(array, name)
    if not 0 <= level <= 9:
        raise ValueError(f"{name}: zlib level must be 0..9, got {level}")
    return {"dtype": plain["dtype"], "shape": plain["shape"],
            "zlib": zlib.compress(plain["data"], level)}


def decode_zlib_array(obj: object, max_bytes: int, name: str = "array",
                      dtype: str | None = None, ndim: int | None = None) -> np.ndarray:
    """The array of a ``{dtype, shape, zlib}`` map; inflates at most the shape's bytes, which
    must not exceed ``max_bytes`` (:class:`OversizedMessage`: a decompression bomb is refused
    before anything is inflated). Bytes that inflate to more or fewer bytes than the shape
    needs are :class:`BadShape`; truncated or corrupt streams and trailing bytes are
    :class:`MalformedMessage`."""
    if not isinstance(obj, dict) or set(obj) != ZLIB_ARRAY_KEYS:
        raise MalformedMessage(f"{name}: expected a compressed array map {{dtype, shape, zlib}}")
    dt, shape, packed = obj["dtype"], obj["shape"], obj["zlib"]
    expected = _array_nbytes(dt, shape, name, dtype, ndim)
    if expected > max_bytes:
        raise OversizedMessage(f"{name}: shape {tuple(shape)} of {dt} inflates to {expected} "
                               f"bytes, above the limit of {max_bytes} bytes")
    if not isinstance(packed, bytes):
        raise MalformedMessage(f"{name}: zlib must be bytes, got {type(packed).__name__}")
    inflater = zlib.decompressobj()
    limit = expected + 1  # one byte beyond the shape's reveals a stream that inflates to more
    try:
        data = inflater.decompress(packed, limit)
        while not inflater.eof and inflater.unconsumed_tail and len(data) <= expected:
            data += inflater.decompress(inflater.unconsumed_tail, limit - len(data))
    except zlib.error as e:
        raise MalformedMessage(f"{name}: not a zlib stream ({e})") from None
    if len(data) > expected or (inflater.eof and len(data) < expected):
        raise BadShape(f"{name}: shape {tuple(shape)} of {dt} needs {expected} bytes, the zlib "
                       f"data inflates to {'more' if len(data) > expected else len(data)}")
    if not inflater.eof or inflater.unused_data:
        raise MalformedMessage(f"{name}: zlib data is truncated or has trailing bytes (not "
                               f"exactly one stream of {expected} bytes)")
    return _array_from(data, dt, shape, expected, name)


# --------------------------------------------------------------------------------------------
# Body fields
# --------------------------------------------------------------------------------------------


class Body:
    """Typed access to a decoded body; every error is a :class:`MalformedMessage`."""

    def __init__(self, body: dict[str, Any], schema: str, fields: frozenset[str]) -> None:
        if set(body) != fields:
            missing, extra = sorted(fields - set(body)), sorted(map(str, set(body) - fields))
            raise MalformedMessage(f"{schema}: missing fields {missing}, unknown fields {extra}")
        self.body, self.schema = body, schema

    def get_int(self, name: str, minimum: int = 0, maximum: int = MAX_COUNTER) -> int:
        """An int field in ``minimum..maximum`` (:class:`BadValue` outside)."""
        v = self.body[name]
        if isinstance(v, bool) or not isinstance(v, int):
            raise MalformedMessage(f"{self.schema}.{name}: expected int, got {type(v).__name__}")
        if not minimum <= v <= maximum:
            raise BadValue(f"{self.schema}.{name}: {v} outside {minimum}..{maximum}")
        return v

    def get_float(self, name: str, bound: float = math.inf) -> float:
        """A finite number field with ``|value| <= bound`` (:class:`BadValue` otherwise)."""
        v = self.body[name]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise MalformedMessage(f"{self.schema}.{name}: expected number, "
                                   f"got {type(v).__name__}")
        try:
            f = float(v)
        except OverflowError:  # an int beyond float range
            raise BadValue(f"{self.schema}.{name}: {v} is out of float range") from None
        if not math.isfinite(f) or abs(f) > bound:
            raise BadValue(f"{self.schema}.{name}: {v} is not finite or exceeds {bound:g}")
        return f

    def get_str(self, name: str) -> str:
        v = self.body[name]
        if not isinstance(v, str):
            raise MalformedMessage(f"{self.schema}.{name}: expected str, got {type(v).__name__}")
        return v

    def get_map(self, name: str) -> dict[str, Any]:
        v = self.body[name]
        if not isinstance(v, dict):
            raise MalformedMessage(f"{self.schema}.{name}: expected map, got {type(v).__name__}")
        return v

    def get_array(self, name: str, dtype: str | None = None, ndim: int | None = None) -> np.ndarray:
        return decode_array(self.body[name], f"{self.schema}.{name}", dtype, ndim)


# --------------------------------------------------------------------------------------------
# Map quantisation
# --------------------------------------------------------------------------------------------


def quantise_map(values: np.ndarray) -> np.ndarray:
    """uint8 code ``q = round(255 · x)`` of map values ``x ∈ [0, 1]`` (occupancy, explored and
    semantic confidences of the §3.1 map). :func:`dequantise_map` gives ``q / 255`` back within
    :data:`QUANTISATION_ERROR` = 1/510 (+ < 1e-7 of float32 rounding). Computed in float32
    for float32/float16 input (≈ 5x faster than float64), else in float64. Values outside
    [0, 1] or NaN are a ValueError."""
    x = np.asarray(values)
    if x.dtype == np.uint8:
        raise ValueError("quantise_map: values are already uint8 (quantised?)")
    if x.size and not (x.min() >= 0 and x.max() <= 1):  # NaN fails both
        raise ValueError(f"quantise_map: values must lie in [0, 1], got min {x.min()}, "
                         f"max {x.max()} (NaN anywhere makes both NaN)")
    work = np.float32 if x.dtype in (np.float32, np.float16) else np.float64
    scaled = np.multiply(x, work(255.0), dtype=work)
    np.rint(scaled, out=scaled)
    return scaled.astype(np.uint8)


def dequantise_map(codes: np.ndarray) -> np.ndarray:
    """float32 ``q / 255`` of :func:`quantise_map` codes."""
    q = np.asarray(codes)
    if q.dtype != np.uint8:
        raise ValueError(f"dequantise_map: expected uint8 codes, got {q.dtype}")
    return q.astype(np.float32) / np.float32(255.0)
