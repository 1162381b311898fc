"""Typed messages of the SSAG services (issue 5) and their msgpack / JSON encodings.

* :class:`TrajectoryChunk` (actor → learner, ``ssag/<run>/traj/<actor>``): T consecutive global
  decisions (one per long-term-goal interval, §3.4) of one environment with what PPO (§4.2)
  needs: the policy inputs (uint8-quantised maps, the room graphs of §3.2 packed as
  concatenated arrays + offsets, goal category, pose), the chosen goal-grid cells, their
  log-probabilities, critic values, Eq. (10) rewards, episode ends and the GRU state at the
  chunk start, tagged with the policy version that acted.
* :class:`Weights` (learner → actors, ``ssag/<run>/weights``): a versioned state dict with a
  SHA-256 content hash checked on decode.
* :class:`CheckpointNotice` (learner → evaluator, ``ssag/<run>/checkpoint``).
* Metrics (evaluator → anyone, ``ssag/<run>/metrics/**``): JSON text, so generic Zenoh tools
  print them (:func:`metrics_json`, :func:`parse_metrics`).
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from common.categories import NUM_GOAL_CLASSES
from common.transport.codec import (
    ALLOWED_DTYPES,
    MAX_COUNTER,
    BadDtype,
    BadShape,
    BadValue,
    Body,
    HashMismatch,
    MalformedMessage,
    OversizedMessage,
    decode_array,
    decode_message,
    decode_zlib_array,
    encode_array,
    encode_message,
    encode_zlib_array,
)
from common.transport.keys import KeyExprError, validate_id

#: Node feature width v ∈ R^31 (§3.2.2) and edge feature width e_ij ∈ R^8 (§3.2.3); equal to
#: ``common.ssag.node_features.NODE_DIM`` / ``edge_features.EDGE_DIM`` (tested), written out
#: here so that the transport does not import the numba/OpenCV stages.
NODE_DIM = 31
EDGE_DIM = 8
#: Width of the policy's pose vector (``common.policy.observation.POSE_DIM``) and the number of
#: room types (``common.categories.NUM_ROOM_CLASSES``), written out for the same reason (tested).
POSE_DIM = 4
NUM_ROOM_LABELS = 7
#: Width and upper bound of the privileged critic inputs (``common.policy.observation.
#: CRITIC_DIM``; each feature lies in [0, CRITIC_DISTANCE_CAP / CRITIC_DISTANCE_SCALE] = [0, 3]).
CRITIC_DIM = 3
CRITIC_MAX = 3.0
JSON_ENCODING = "application/json"
MSGPACK_ENCODING = "application/msgpack"
#: Large enough for any message: for size accounting (:func:`bytes_per_transition`).
NO_LIMIT = 2**62
#: Value ranges a trajectory chunk must respect (ours: each far beyond what a real actor
#: sends, small enough that PPO's arithmetic in float32 cannot overflow on them):
#: |reward| per decision (Eq. 10 sums a few λ-scaled terms per env step),
MAX_ABS_REWARD = 1e4
#: |critic value|, |V(s_T)| and |features| of graph nodes / edges and the pose vector,
MAX_ABS_VALUE = 1e6
#: log-probabilities and PoE log-priors lie in [-MAX_NEG_LOG, 0] (masked blocks sit at
#: ``common.policy.actions.MASKED_LOGIT`` = -1e9, hence the margin),
MAX_NEG_LOG = 2e9
#: the GRU state is a tanh output: |h| <= 1 (plus float32 rounding),
MAX_ABS_HIDDEN = 1.0 + 1e-5
#: |weight| of any policy parameter or buffer (a finite float32 tensor far beyond training's).
MAX_ABS_WEIGHT = 1e8

Graph = tuple[np.ndarray, np.ndarray, np.ndarray]  # node features, edge index, edge features


def _check(cond: bool, error: type[Exception], text: str) -> None:
    if not cond:
        raise error(text)


def _check_array(name: str, a: object, dtype: str, shape: tuple[int | None, ...]) -> None:
    _check(isinstance(a, np.ndarray), MalformedMessage, f"{name}: expected a numpy array, got "
           f"{type(a).__name__}")
    assert isinstance(a, np.ndarray)
    _check(a.dtype.name == dtype, BadDtype, f"{name}: expected dtype {dtype}, got {a.dtype}")
    _check(a.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, a.shape,
                                                                            strict=False)),
           BadShape, f"{name}: expected shape {tuple('*' if s is None else s for s in shape)}, "
           f"got {a.shape}")


def _check_finite(name: str, a: np.ndarray, low: float = -np.inf, high: float = np.inf) -> None:
    """Every value of ``a`` finite and in ``[low, high]`` (:class:`BadValue` otherwise)."""
    ok = bool(np.isfinite(a).all()) and (not a.size or (a.min() >= low and a.max() <= high))
    _check(ok, BadValue, f"{name}: holds NaN, infinity or values outside [{low:g}, {high:g}]")


def _check_offsets(name: str, off: np.ndarray, steps: int, total: int) -> None:
    _check_array(name, off, "int64", (steps + 1,))
    _check(off[0] == 0 and off[-1] == total and bool(np.all(np.diff(off) >= 0)), BadShape,
           f"{name}: must rise from 0 to {total} (got {off[0]} .. {off[-1]}, "
           f"monotone: {bool(np.all(np.diff(off) >= 0))})")


def pack_graphs(graphs: Sequence[Graph]) -> tuple[np.ndarray, ...]:
    """Concatenate per-step room graphs ``(x (N_t, 31), edge_index (2, E_t), e (E_t, 8))`` into
    ``(node_features, node_offsets, edge_index, edge_features, edge_offsets)`` for a
    :class:`TrajectoryChunk`; edge indices stay local to their step's nodes."""
    xs = [np.asarray(g[0], dtype=np.float32).reshape(-1, NODE_DIM) for g in graphs]
    eis = [np.asarray(g[1], dtype=np.int64).reshape(2, -1) for g in graphs]
    efs = [np.asarray(g[2], dtype=np.float32).reshape(-1, EDGE_DIM) for g in graphs]
    node_off = np.concatenate([[0], np.cumsum([len(x) for x in xs])]).astype(np.int64)
    edge_off = np.concatenate([[0], np.cumsum([e.shape[1] for e in eis])]).astype(np.int64)
    return (np.concatenate(xs) if xs else np.zeros((0, NODE_DIM), np.float32), node_off,
            np.concatenate(eis, axis=1) if eis else np.zeros((2, 0), np.int64),
            np.concatenate(efs) if efs else np.zeros((0, EDGE_DIM), np.float32), edge_off)


#: zlib level of a chunk's maps unless the caller names one (``transport.zlib_level``)
DEFAULT_ZLIB_LEVEL = 1


@dataclass(frozen=True, eq=False)
class TrajectoryChunk:
    """T ≥ 1 consecutive global decisions of one actor environment (the PPO rollout, §4.2).

    ``env_steps`` counts the low-level env steps the T decisions took (for env steps/s);
    ``seq`` numbers one actor's chunks from 0. ``next_value`` is the critic's V(s_T) of the
    state after the last decision (GAE bootstrap; unused where ``dones[-1]``). Arrays:
    ``maps (T, C, H, W) uint8`` (:func:`~common.transport.codec.quantise_map`; sizes set by
    the policy network), graphs packed by :func:`pack_graphs`, ``goal_category (T,) int64``,
    ``pose (T, 4) float32`` = the policy's pose vector (x / extent, y / extent, sin yaw,
    cos yaw) of :class:`~common.policy.observation.PolicyObservation`, ``actions (T,) int64`` =
    chosen goal-grid block, ``log_probs``/``values``/``rewards (T,) float32``, ``dones (T,)
    bool`` (episode ended after the decision), ``starts (T,) bool`` (decision opens an episode:
    the GRU state is zeroed before it), ``log_priors (T, G²) float32`` = the PoE expert
    log-prior ``log w`` the action was drawn with (Eq. 11; finite, masked blocks at a large
    negative value), ``node_labels (N_total,) int64`` = true room type per graph node for the
    auxiliary loss (−1 unknown; privileged, from the training actor), ``hidden (H,) float32``
    = GRU state before the first decision, ``critic_inputs (T, 3) float32`` = the privileged
    critic inputs of each decision (``PolicyConfig.privileged_critic``; zeros without it)."""

    SCHEMA: ClassVar[str] = "ssag.traj"
    #: 4: ``maps`` zlib-compressed (:func:`~common.transport.codec.encode_zlib_array`);
    #: 5: ``critic_inputs``
    VERSION: ClassVar[int] = 5
    #: arrays sent compressed (mostly empty map planes compress well; the rest is small)
    COMPRESSED: ClassVar[frozenset[str]] = frozenset({"maps"})
    ARRAYS: ClassVar[dict[str, str]] = {
        "maps": "uint8", "node_features": "float32", "node_offsets": "int64",
        "edge_index": "int64", "edge_features": "float32", "edge_offsets": "int64",
        "goal_category": "int64", "pose": "float32", "actions": "int64", "log_probs": "float32",
        "values": "float32", "rewards": "float32", "dones": "bool", "starts": "bool",
        "log_priors": "float32", "node_labels": "int64", "hidden": "float32",
        "critic_inputs": "float32",
    }
    FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"actor_id", "policy_version", "env_steps", "seq", "next_value", "policy_incarnation",
         "actor_incarnation", *ARRAYS})

    actor_id: str
    policy_version: int
    env_steps: int
    seq: int
    maps: np.ndarray
    node_features: np.ndarray
    node_offsets: np.ndarray
    edge_index: np.ndarray
    edge_features: np.ndarray
    edge_offsets: np.ndarray
    goal_category: np.ndarray
    pose: np.ndarray
    actions: np.ndarray
    log_probs: np.ndarray
    values: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    starts: np.ndarray
    log_priors: np.ndarray
    node_labels: np.ndarray
    hidden: np.ndarray
    critic_inputs: np.ndarray
    next_value: float = 0.0
    policy_incarnation: int = 0
    actor_incarnation: int = 0

    def __post_init__(self) -> None:
        try:
            validate_id(self.actor_id, "actor_id")
        except KeyExprError as e:
            raise MalformedMessage(str(e)) from None
        for name in ("policy_version", "env_steps", "seq", "policy_incarnation",
                     "actor_incarnation"):
            v = getattr(self, name)
            _check(isinstance(v, int) and not isinstance(v, bool), MalformedMessage,
                   f"{name}: expected an int, got {v!r}")
            _check(0 <= v <= MAX_COUNTER, BadValue, f"{name}: {v} outside 0..{MAX_COUNTER}")
        _check(isinstance(self.next_value, int | float) and math.isfinite(self.next_value)
               and abs(self.next_value) <= MAX_ABS_VALUE, BadValue,
               f"next_value: expected a finite number within ±{MAX_ABS_VALUE:g}, "
               f"got {self.next_value!r}")
        _check_array("maps", self.maps, "uint8", (None, None, None, None))
        t = self.maps.shape[0]
        _check(t >= 1, BadShape, "maps: a chunk holds at least one step (T >= 1)")
        for name in ("goal_category", "actions", "log_probs", "values", "rewards", "dones",
                     "starts"):
            _check_array(name, getattr(self, name), self.ARRAYS[name], (t,))
        _check_array("pose", self.pose, "float32", (t, POSE_DIM))
        _check_array("log_priors", self.log_priors, "float32", (t, None))
        _check(self.log_priors.shape[1] >= 1, BadShape, "log_priors: at least one goal block")
        _check_array("node_labels", self.node_labels, "int64", (self.node_features.shape[0],))
        _check_array("hidden", self.hidden, "float32", (None,))
        _check_array("critic_inputs", self.critic_inputs, "float32", (t, CRITIC_DIM))
        _check_finite("critic_inputs", self.critic_inputs, 0.0, CRITIC_MAX)
        _check_array("node_features", self.node_features, "float32", (None, NODE_DIM))
        _check_array("edge_features", self.edge_features, "float32", (None, EDGE_DIM))
        _check_array("edge_index", self.edge_index, "int64", (2, self.edge_features.shape[0]))
        _check_offsets("node_offsets", self.node_offsets, t, self.node_features.shape[0])
        _check_offsets("edge_offsets", self.edge_offsets, t, self.edge_features.shape[0])
        for name in ("node_features", "edge_features", "pose", "values"):
            _check_finite(name, getattr(self, name), -MAX_ABS_VALUE, MAX_ABS_VALUE)
        _check_finite("rewards", self.rewards, -MAX_ABS_REWARD, MAX_ABS_REWARD)
        _check_finite("log_probs", self.log_probs, -MAX_NEG_LOG, 0.0)
        _check_finite("log_priors", self.log_priors, -MAX_NEG_LOG, 0.0)
        _check_finite("hidden", self.hidden, -MAX_ABS_HIDDEN, MAX_ABS_HIDDEN)
        step = np.repeat(np.arange(t), np.diff(self.edge_offsets))
        nodes = np.diff(self.node_offsets)[step]
        _check(bool(np.all((self.edge_index >= 0) & (self.edge_index < nodes))), BadShape,
               "edge_index: an edge refers to a node outside its step's graph")
        _check(bool(np.all((self.goal_category >= 0) & (self.goal_category < NUM_GOAL_CLASSES))),
               BadValue, f"goal_category must be a goal class 0..{NUM_GOAL_CLASSES - 1}")
        _check(bool(np.all((self.actions >= 0) & (self.actions < self.log_priors.shape[1]))),
               BadValue, f"actions must be in 0..{self.log_priors.shape[1] - 1} (the goal "
               "blocks of log_priors)")
        _check(bool(np.all((self.node_labels >= -1) & (self.node_labels < NUM_ROOM_LABELS))),
               BadValue, f"node_labels must be -1 (unknown) or a room type 0.."
               f"{NUM_ROOM_LABELS - 1}")

    @property
    def steps(self) -> int:
        """T, the number of global decisions in the chunk."""
        return int(self.maps.shape[0])

    def graph(self, t: int) -> Graph:
        """Room graph of step ``t``: ``(x (N_t, 31), edge_index (2, E_t), e (E_t, 8))``."""
        n0, n1 = self.node_offsets[t], self.node_offsets[t + 1]
        e0, e1 = self.edge_offsets[t], self.edge_offsets[t + 1]
        return self.node_features[n0:n1], self.edge_index[:, e0:e1], self.edge_features[e0:e1]

    def encode(self, max_bytes: int, zlib_level: int = DEFAULT_ZLIB_LEVEL) -> bytes:
        """The message; ``zlib_level`` (0..9) for the compressed arrays (``maps``)."""
        body: dict[str, Any] = {
            k: encode_zlib_array(getattr(self, k), k, zlib_level) if k in self.COMPRESSED
            else encode_array(getattr(self, k), k) for k in self.ARRAYS}
        body.update(actor_id=self.actor_id, policy_version=self.policy_version,
                    env_steps=self.env_steps, seq=self.seq, next_value=float(self.next_value),
                    policy_incarnation=self.policy_incarnation,
                    actor_incarnation=self.actor_incarnation)
        return encode_message(self.SCHEMA, self.VERSION, body, max_bytes)

    @classmethod
    def decode(cls, payload: object, max_bytes: int) -> TrajectoryChunk:
        b = Body(decode_message(payload, cls.SCHEMA, cls.VERSION, max_bytes), cls.SCHEMA,
                 cls.FIELDS)
        arrays = {k: decode_zlib_array(b.body[k], max_bytes, f"{cls.SCHEMA}.{k}", dtype)
                  if k in cls.COMPRESSED else b.get_array(k, dtype)
                  for k, dtype in cls.ARRAYS.items()}
        return cls(actor_id=b.get_str("actor_id"), policy_version=b.get_int("policy_version"),
                   env_steps=b.get_int("env_steps"), seq=b.get_int("seq"),
                   next_value=b.get_float("next_value"),
                   policy_incarnation=b.get_int("policy_incarnation"),
                   actor_incarnation=b.get_int("actor_incarnation"), **arrays)


def bytes_per_transition(chunk: TrajectoryChunk, payload: bytes | None = None) -> float:
    """Encoded bytes of ``chunk`` per global decision (``len(payload) / T``); ``payload`` is
    the chunk's encoding if already made (else it is encoded without a size limit)."""
    size = len(payload) if payload is not None else len(chunk.encode(NO_LIMIT))
    return size / chunk.steps


# --------------------------------------------------------------------------------------------
# Weights
# --------------------------------------------------------------------------------------------


def state_hash(state: Mapping[str, np.ndarray]) -> str:
    """SHA-256 (hex) of a state dict: over names in sorted order, each name's UTF-8 bytes,
    dtype name and shape (length-prefixed) and its C-order little-endian bytes."""
    h = hashlib.sha256()
    for name in sorted(state):
        a = state[name]
        wire = np.asarray(a, dtype=a.dtype.newbyteorder("<"), order="C")
        raw = name.encode("utf-8")
        dt = a.dtype.name.encode("ascii")
        h.update(struct.pack("<Q", len(raw)) + raw + struct.pack("<Q", len(dt)) + dt)
        h.update(struct.pack(f"<Q{a.ndim}Q", a.ndim, *a.shape))
        h.update(memoryview(wire.reshape(-1)).cast("B") if wire.size else b"")
    return h.hexdigest()


def state_spec(state: Mapping[str, Any]) -> dict[str, tuple[str, tuple[int, ...]]]:
    """name → (dtype name, shape) of a state dict of numpy arrays or torch tensors (what
    :meth:`Weights.check_fits` compares received weights with)."""
    out = {}
    for name, a in state.items():
        dtype = getattr(a, "dtype", None)
        dt = str(dtype).removeprefix("torch.") if dtype is not None else ""
        out[name] = (np.dtype(dt).name if dt != "bool" else "bool", tuple(int(d) for d in
                                                                          a.shape))
    return out


def _check_incarnation(value: object) -> None:
    _check(isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= MAX_COUNTER,
           BadValue, f"incarnation: expected an int in 0..{MAX_COUNTER}, got {value!r}")


def _check_hash_text(name: str, text: object) -> str:
    _check(isinstance(text, str) and len(text) == 64 and all(c in "0123456789abcdef"
                                                             for c in text),
           MalformedMessage, f"{name}: expected 64 lowercase hex digits, got {text!r}")
    assert isinstance(text, str)
    return text


@dataclass(frozen=True, eq=False)
class Weights:
    """Policy weights of one version; ``content_hash`` = :func:`state_hash` of ``state``.
    Build with :meth:`from_state`; decoding checks the hash (:class:`HashMismatch`)."""

    SCHEMA: ClassVar[str] = "ssag.weights"
    VERSION: ClassVar[int] = 2
    FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"version", "incarnation", "content_hash", "state", "created"})

    version: int
    content_hash: str
    state: dict[str, np.ndarray]
    created: float
    incarnation: int = 0

    @property
    def key(self) -> tuple[int, int]:
        """``(incarnation, version)``: the order in which weights supersede each other (a
        restarted learner's incarnation is higher; never the sender's clock)."""
        return (self.incarnation, self.version)

    @classmethod
    def from_state(cls, version: int, state: Mapping[str, np.ndarray],
                   created: float | None = None, incarnation: int = 0) -> Weights:
        """Weights of ``state`` (name → array; torch users pass ``t.cpu().numpy()``)."""
        st = dict(state)
        for name, a in st.items():
            _check(isinstance(name, str) and bool(name), MalformedMessage,
                   f"state names must be non-empty strings, got {name!r}")
            _check(isinstance(a, np.ndarray), MalformedMessage,
                   f"state[{name!r}]: expected a numpy array, got {type(a).__name__}")
            _check(a.dtype.name in ALLOWED_DTYPES, BadDtype,
                   f"state[{name!r}]: dtype {a.dtype} is not one of {sorted(ALLOWED_DTYPES)}")
        return cls(version, state_hash(st), st, time.time() if created is None else created,
                   incarnation)

    def __post_init__(self) -> None:
        _check(isinstance(self.version, int) and not isinstance(self.version, bool)
               and 0 <= self.version <= MAX_COUNTER, BadValue, f"version: expected an int in "
               f"0..{MAX_COUNTER}, got {self.version!r}")
        _check_incarnation(self.incarnation)
        _check_hash_text("content_hash", self.content_hash)
        for name, a in self.state.items():
            if a.dtype.kind == "f":
                _check_finite(f"state[{name!r}]", a, -MAX_ABS_WEIGHT, MAX_ABS_WEIGHT)

    def check_fits(self, spec: Mapping[str, tuple[str, tuple[int, ...]]]) -> None:
        """:class:`BadValue` unless ``state`` has exactly the names of ``spec`` (name →
        (dtype name, shape), :func:`state_spec` of the receiving network), each with its
        dtype and shape."""
        names = set(self.state)
        missing, extra = sorted(set(spec) - names), sorted(names - set(spec))
        _check(not missing and not extra, BadValue, f"weights v{self.version}: missing "
               f"{missing[:3]}{'…' if len(missing) > 3 else ''}, unknown "
               f"{extra[:3]}{'…' if len(extra) > 3 else ''} tensors")
        for name, (dtype, shape) in spec.items():
            a = self.state[name]
            _check(a.dtype.name == dtype and tuple(a.shape) == tuple(shape), BadValue,
                   f"weights v{self.version}: {name} is {a.dtype.name}{list(a.shape)}, the "
                   f"network has {dtype}{list(shape)}")

    def encode(self, max_bytes: int) -> bytes:
        body = {"version": self.version, "incarnation": self.incarnation,
                "content_hash": self.content_hash, "created": float(self.created),
                "state": {k: encode_array(v, f"state[{k!r}]") for k, v in self.state.items()}}
        return encode_message(self.SCHEMA, self.VERSION, body, max_bytes)

    @classmethod
    def decode(cls, payload: object, max_bytes: int) -> Weights:
        b = Body(decode_message(payload, cls.SCHEMA, cls.VERSION, max_bytes), cls.SCHEMA,
                 cls.FIELDS)
        raw_state = b.get_map("state")
        _check(all(isinstance(k, str) and k for k in raw_state), MalformedMessage,
               "weights: state names must be non-empty strings")
        state = {k: decode_array(v, f"state[{k!r}]") for k, v in raw_state.items()}
        out = cls(b.get_int("version"), b.get_str("content_hash"), state, b.get_float("created"),
                  b.get_int("incarnation"))
        got = state_hash(state)
        if got != out.content_hash:
            raise HashMismatch(f"weights v{out.version}: content hash {out.content_hash[:12]}… "
                               f"but the state hashes to {got[:12]}…")
        return out


# --------------------------------------------------------------------------------------------
# Checkpoint notices
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CheckpointNotice:
    """A checkpoint written by the learner: policy ``version``, file ``path``, SHA-256
    ``content_hash`` of the file, training ``counters`` (env steps, updates, drops, ...)."""

    SCHEMA: ClassVar[str] = "ssag.checkpoint"
    VERSION: ClassVar[int] = 2
    FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"version", "incarnation", "path", "content_hash", "counters", "created"})

    version: int
    path: str
    content_hash: str
    counters: dict[str, int | float] = field(default_factory=dict)
    created: float = field(default_factory=time.time)
    incarnation: int = 0

    def __post_init__(self) -> None:
        _check(isinstance(self.version, int) and not isinstance(self.version, bool)
               and 0 <= self.version <= MAX_COUNTER, BadValue, f"version: expected an int "
               f"in 0..{MAX_COUNTER}, got {self.version!r}")
        _check_incarnation(self.incarnation)
        _check(isinstance(self.path, str) and bool(self.path), MalformedMessage,
               f"path: expected a non-empty string, got {self.path!r}")
        _check_hash_text("content_hash", self.content_hash)
        _check(isinstance(self.counters, dict), MalformedMessage, "counters must be a map")
        for k, v in self.counters.items():
            _check(isinstance(k, str) and isinstance(v, int | float) and not isinstance(v, bool),
                   MalformedMessage, f"counters[{k!r}]: expected a number, got {v!r}")
            _check(abs(v) <= MAX_COUNTER and math.isfinite(v), BadValue,
                   f"counters[{k!r}]: {v!r} is not finite or exceeds {MAX_COUNTER}")

    def encode(self, max_bytes: int) -> bytes:
        body = {"version": self.version, "incarnation": self.incarnation, "path": self.path,
                "content_hash": self.content_hash, "counters": dict(self.counters),
                "created": float(self.created)}
        return encode_message(self.SCHEMA, self.VERSION, body, max_bytes)

    @classmethod
    def decode(cls, payload: object, max_bytes: int) -> CheckpointNotice:
        b = Body(decode_message(payload, cls.SCHEMA, cls.VERSION, max_bytes), cls.SCHEMA,
                 cls.FIELDS)
        return cls(b.get_int("version"), b.get_str("path"), b.get_str("content_hash"),
                   b.get_map("counters"), b.get_float("created"), b.get_int("incarnation"))


# --------------------------------------------------------------------------------------------
# Metrics (JSON)
# --------------------------------------------------------------------------------------------


def _jsonable(obj: Any, where: str) -> Any:
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise ValueError(f"metrics{where}: key {k!r} is not a string")
            out[k] = _jsonable(v, f"{where}.{k}")
        return out
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist(), where)
    if isinstance(obj, list | tuple):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    raise ValueError(f"metrics{where}: {type(obj).__name__} is not JSON data")


def metrics_json(metrics: Mapping[str, Any]) -> bytes:
    """UTF-8 JSON text (encoding ``application/json``) of a metrics dict; numpy values become
    numbers/lists and non-finite floats ``null`` (JSON has no NaN)."""
    return json.dumps(_jsonable(metrics, ""), sort_keys=True, allow_nan=False,
                      ensure_ascii=False).encode("utf-8")


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def parse_metrics(payload: object, max_bytes: int) -> dict[str, Any]:
    """The metrics dict of :func:`metrics_json` text; :class:`MessageError` on anything else."""
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise MalformedMessage(f"payload must be bytes, got {type(payload).__name__}")
    raw = bytes(payload)
    if len(raw) > max_bytes:
        raise OversizedMessage(f"metrics of {len(raw)} bytes exceed the limit of {max_bytes}")
    try:
        obj = json.loads(raw.decode("utf-8"), parse_constant=_refuse_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise MalformedMessage(f"metrics are not JSON text ({type(e).__name__})") from None
    if not isinstance(obj, dict):
        raise MalformedMessage(f"metrics must be a JSON object, got {type(obj).__name__}")
    return obj
