"""Transport layer of the services (issue 5): keys, msgpack codec, typed messages, policy-lag
filtering and real Zenoh sessions on loopback."""

from __future__ import annotations

import hashlib
import pickle
import struct
import time
import zlib

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from common.config import ConfigError, TransportConfig, load_config
from common.transport import (
    ALLOWED_DTYPES,
    QUANTISATION_ERROR,
    REJECT_REASONS,
    BadDtype,
    BadShape,
    BadValue,
    CheckpointNotice,
    HashMismatch,
    KeyExprError,
    MalformedMessage,
    MessageError,
    MetricsQuery,
    OversizedMessage,
    PolicyLagFilter,
    Reason,
    RejectCounter,
    RunKeys,
    TrajectoryChunk,
    Weights,
    WrongSchema,
    WrongVersion,
    bytes_per_transition,
    category_chunk,
    dequantise_map,
    metrics_json,
    pack_graphs,
    parse_metrics,
    quantise_map,
    state_hash,
    validate_id,
)
from common.transport.codec import decode_message, encode_array, encode_message
from tests.polling import wait_until

LIMIT = 1 << 24
FAST = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def make_chunk(rng: np.random.Generator, t: int = 3, c: int = 4, hw: int = 8,
               actor: str = "a0", version: int = 5, seq: int = 0) -> TrajectoryChunk:
    graphs = []
    for _ in range(t):
        n = int(rng.integers(1, 5))
        e = int(rng.integers(0, 6))
        graphs.append((rng.random((n, 31), dtype=np.float32),
                       rng.integers(0, n, size=(2, e)),
                       rng.random((e, 8), dtype=np.float32)))
    nodes, node_off, edge_index, edges, edge_off = pack_graphs(graphs)
    return TrajectoryChunk(
        actor_id=actor, policy_version=version, env_steps=25 * t, seq=seq,
        maps=quantise_map(rng.random((t, c, hw, hw))),
        node_features=nodes, node_offsets=node_off, edge_index=edge_index,
        edge_features=edges, edge_offsets=edge_off,
        goal_category=rng.integers(0, 6, size=t), pose=rng.random((t, 4), dtype=np.float32),
        actions=rng.integers(0, 64, size=t), log_probs=-rng.random(t, dtype=np.float32),
        values=rng.random(t, dtype=np.float32), rewards=rng.random(t, dtype=np.float32),
        dones=rng.random(t) < 0.3, starts=rng.random(t) < 0.3,
        log_priors=-rng.random((t, 64), dtype=np.float32),
        node_labels=rng.integers(-1, 7, size=len(nodes)),
        hidden=rng.random(16, dtype=np.float32),
        critic_inputs=3.0 * rng.random((t, 3), dtype=np.float32), next_value=0.25)


def chunk_equal(a: TrajectoryChunk, b: TrajectoryChunk) -> None:
    for name in ("actor_id", "policy_version", "env_steps", "seq", "next_value"):
        assert getattr(a, name) == getattr(b, name), name
    for name, dtype in TrajectoryChunk.ARRAYS.items():
        x, y = getattr(a, name), getattr(b, name)
        assert y.dtype.name == dtype and x.shape == y.shape, name
        np.testing.assert_array_equal(x, y, err_msg=name)


def raw(payload: bytes) -> dict:
    return msgpack.unpackb(payload, raw=False)


def pack(obj: dict) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


# --------------------------------------------------------------------------------------------
# Keys
# --------------------------------------------------------------------------------------------


def test_keys_are_namespaced_by_run():
    k = RunKeys("run7")
    assert k.traj("a0") == "ssag/run7/traj/a0"
    assert k.traj_all == "ssag/run7/traj/*"
    assert k.weights == "ssag/run7/weights" and k.checkpoint == "ssag/run7/checkpoint"
    assert k.metrics_all == "ssag/run7/metrics/**"
    assert k.metrics_latest == "ssag/run7/metrics/latest"
    assert k.metrics_version(12) == "ssag/run7/metrics/v/12"
    assert k.metrics_category("potted plant") == "ssag/run7/metrics/category/potted_plant"
    assert k.alive("actor", "a3") == "ssag/run7/alive/actor/a3"
    assert k.alive_role("learner") == "ssag/run7/alive/learner/*"
    assert k.actor_of_traj("ssag/run7/traj/a3") == "a3"
    assert k.parse_alive("ssag/run7/alive/evaluator/e0") == ("evaluator", "e0")
    assert k.parse_metrics(k.metrics_latest) == MetricsQuery("latest")
    assert k.parse_metrics(k.metrics_version(4)) == MetricsQuery("version", version=4)
    assert k.parse_metrics(k.metrics_category("tv")) == MetricsQuery("category", category="tv")


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "a#b", "q?", " lead", 3, None])
def test_invalid_ids_are_rejected_with_a_clear_error(bad):
    with pytest.raises(KeyExprError, match="actor id"):
        validate_id(bad, "actor id")
    with pytest.raises(KeyExprError):
        RunKeys("r").traj(bad)
    with pytest.raises(KeyExprError):
        RunKeys(bad)


@pytest.mark.parametrize("key", ["ssag/other/traj/a0", "ssag/r/traj/a0/x", "ssag/r/traj/*",
                                 "ssag/r/traj/", "ssag/r/weights"])
def test_non_traj_keys_are_not_parsed_as_actors(key):
    with pytest.raises(KeyExprError):
        RunKeys("r").actor_of_traj(key)


@pytest.mark.parametrize("key", ["ssag/r/metrics/**", "ssag/r/metrics/v/x", "ssag/r/metrics/v",
                                 "ssag/r/metrics/v/-1", "ssag/r/metrics/nope"])
def test_non_concrete_metrics_keys_are_rejected(key):
    with pytest.raises(KeyExprError):
        RunKeys("r").parse_metrics(key)


def test_roles_and_versions_are_checked():
    with pytest.raises(KeyExprError, match="role"):
        RunKeys("r").alive("robot", "x")
    with pytest.raises(KeyExprError, match="version"):
        RunKeys("r").metrics_version(-1)
    assert category_chunk("chair") == "chair"


@given(st.text(min_size=0, max_size=12))
def test_any_text_is_a_valid_id_or_a_key_error(text):
    ok = bool(text) and not set(text) & set("/*$#?") and text == text.strip()
    if ok:
        keys = RunKeys("r")
        assert keys.actor_of_traj(keys.traj(text)) == text
    else:
        with pytest.raises(KeyExprError):
            validate_id(text)


# --------------------------------------------------------------------------------------------
# Codec: arrays and quantisation
# --------------------------------------------------------------------------------------------

ARRAYS = hnp.arrays(
    dtype=st.sampled_from(sorted(ALLOWED_DTYPES)).map(np.dtype)
    | st.sampled_from([">f4", ">i8", ">u2", ">f8"]).map(np.dtype),
    shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=5))


@FAST
@given(ARRAYS)
def test_arrays_round_trip_exactly(array):
    body = {"a": encode_array(array), "t": encode_array(array.T)}
    out = decode_message(encode_message("s", 1, body, LIMIT), "s", 1, LIMIT)
    from common.transport.codec import decode_array
    for name, ref in (("a", array), ("t", array.T)):
        got = decode_array(out[name])
        assert got.dtype.name == ref.dtype.name and got.shape == ref.shape
        assert got.dtype.isnative
        # bytes equality is exact for NaN payloads and signed zeros too
        assert got.tobytes() == np.ascontiguousarray(ref).astype(got.dtype).tobytes()


@pytest.mark.parametrize("dtype", ["complex64", "object", "datetime64[s]", "U3", "float128"])
def test_arrays_outside_the_allow_list_are_refused(dtype):
    try:
        a = np.zeros(3, dtype=dtype)
    except TypeError:
        pytest.skip(f"{dtype} not available")
    with pytest.raises(BadDtype):
        encode_array(a)


@FAST
@given(st.sampled_from([np.float64, np.float32, np.float16]).flatmap(
    lambda dt: hnp.arrays(dt, hnp.array_shapes(max_dims=3, max_side=6),
                          elements=st.floats(0.0, 1.0, width=np.finfo(dt).bits))))
def test_quantisation_error_is_at_most_half_a_step(x):
    q = quantise_map(x)
    assert q.dtype == np.uint8 and q.shape == x.shape
    err = np.abs(dequantise_map(q).astype(np.float64) - x.astype(np.float64))
    assert err.max(initial=0.0) <= QUANTISATION_ERROR + 1e-7


def test_quantisation_hand_values():
    x = np.array([0.0, 1.0, 1 / 255, 0.5, 0.001, 0.999, 3 / 510 - 1e-9])
    np.testing.assert_array_equal(quantise_map(x), [0, 255, 1, 128, 0, 255, 1])
    np.testing.assert_array_equal(quantise_map(x.astype(np.float32)), [0, 255, 1, 128, 0, 255, 1])
    codes = np.arange(256, dtype=np.uint8)
    np.testing.assert_array_equal(quantise_map(dequantise_map(codes)), codes)
    assert QUANTISATION_ERROR == pytest.approx(1 / 510)


@pytest.mark.parametrize("bad", [[-0.01], [1.01], [np.nan]])
def test_quantisation_rejects_values_outside_the_unit_interval(bad):
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        quantise_map(np.array(bad))
    with pytest.raises(ValueError, match="uint8"):
        dequantise_map(np.array([0.5]))


# --------------------------------------------------------------------------------------------
# Messages: round trips
# --------------------------------------------------------------------------------------------


def test_trajectory_chunk_round_trip_and_graph_slices():
    rng = np.random.default_rng(0)
    chunk = make_chunk(rng, t=4)
    payload = chunk.encode(LIMIT)
    back = TrajectoryChunk.decode(payload, LIMIT)
    chunk_equal(chunk, back)
    assert back.steps == 4
    assert bytes_per_transition(chunk) == len(payload) / 4
    assert bytes_per_transition(chunk, payload) == len(payload) / 4
    # the quantised maps dominate: C·H·W bytes per step plus a bounded overhead
    assert 4 * 8 * 8 <= bytes_per_transition(chunk) < 4 * 8 * 8 + 2000
    # graph(t) gives back each step's own graph with step-local edge indices
    graphs = []
    for t in range(4):
        graphs.append(chunk.graph(t))
        x, ei, e = graphs[-1]
        assert x.shape[1] == 31 and e.shape[1] == 8 and ei.shape == (2, len(e))
        assert ei.size == 0 or ei.max() < len(x)
    repacked = pack_graphs(graphs)
    for got, ref in zip(repacked, (chunk.node_features, chunk.node_offsets, chunk.edge_index,
                                   chunk.edge_features, chunk.edge_offsets), strict=True):
        np.testing.assert_array_equal(got, ref)


@FAST
@given(st.integers(1, 6), st.integers(1, 5), st.integers(1, 12), st.integers(0, 2**31))
def test_trajectory_chunk_round_trips_for_any_sizes(t, c, hw, seed):
    chunk = make_chunk(np.random.default_rng(seed), t=t, c=c, hw=hw, seq=seed)
    chunk_equal(chunk, TrajectoryChunk.decode(chunk.encode(LIMIT), LIMIT))


def test_graph_constants_match_the_stages():
    from common.categories import NUM_ROOM_CLASSES
    from common.policy.observation import (
        CRITIC_DIM,
        CRITIC_DISTANCE_CAP,
        CRITIC_DISTANCE_SCALE,
        POSE_DIM,
    )
    from common.ssag.edge_features import EDGE_DIM
    from common.ssag.node_features import NODE_DIM
    from common.transport import EDGE_DIM as T_EDGE
    from common.transport import NODE_DIM as T_NODE
    from common.transport.messages import NUM_ROOM_LABELS
    from common.transport.messages import POSE_DIM as T_POSE
    assert (T_NODE, T_EDGE) == (NODE_DIM, EDGE_DIM) == (31, 8)
    assert (T_POSE, NUM_ROOM_LABELS) == (POSE_DIM, NUM_ROOM_CLASSES) == (4, 7)
    from common.transport.messages import CRITIC_DIM as T_CRITIC
    from common.transport.messages import CRITIC_MAX
    assert T_CRITIC == CRITIC_DIM == 3
    assert CRITIC_MAX == CRITIC_DISTANCE_CAP / CRITIC_DISTANCE_SCALE


def test_weights_round_trip_and_hash():
    state = {"conv.weight": np.arange(24, dtype=np.float32).reshape(2, 3, 4),
             "gru.bias": np.array([1.5, -2.0], dtype=np.float64),
             "steps": np.array(7, dtype=np.int64)}
    w = Weights.from_state(3, state, created=123.5)
    back = Weights.decode(w.encode(LIMIT), LIMIT)
    assert (back.version, back.content_hash, back.created) == (3, w.content_hash, 123.5)
    assert set(back.state) == set(state)
    for k, v in state.items():
        np.testing.assert_array_equal(back.state[k], v)
        assert back.state[k].dtype == v.dtype


def test_state_hash_follows_its_documented_layout():
    a = np.array([1, 2], dtype=np.int16)
    h = hashlib.sha256()
    h.update(struct.pack("<Q", 1) + b"w" + struct.pack("<Q", 5) + b"int16")
    h.update(struct.pack("<QQ", 1, 2))
    h.update(b"\x01\x00\x02\x00")
    assert state_hash({"w": a}) == h.hexdigest()
    assert state_hash({"w": a.astype(">i2")}) == h.hexdigest()  # byte order is not content
    assert state_hash({"w": a.astype(np.int32)}) != h.hexdigest()
    assert state_hash({"w": a.reshape(2, 1)}) != h.hexdigest()


def test_tampered_weights_fail_the_hash_check():
    w = Weights.from_state(1, {"w": np.zeros(4, dtype=np.float32)})
    obj = raw(w.encode(LIMIT))
    obj["body"]["state"]["w"]["data"] = np.ones(4, dtype="<f4").tobytes()
    with pytest.raises(HashMismatch) as e:
        Weights.decode(pack(obj), LIMIT)
    assert e.value.reason is Reason.HASH_MISMATCH


def test_checkpoint_notice_round_trip():
    n = CheckpointNotice(9, "/runs/x/ckpt_9.pt", "ab" * 32, {"env_steps": 1000, "lr": 2.5e-5},
                         created=5.0)
    assert CheckpointNotice.decode(n.encode(LIMIT), LIMIT) == n
    with pytest.raises(MalformedMessage, match="content_hash"):
        CheckpointNotice(1, "p", "xyz")


def test_metrics_are_readable_json():
    m = {"version": np.int64(4), "sr": np.float32(0.5), "spl": float("nan"),
         "per_category": {"chair": [0.25, np.float64(1.0)]}, "curve": np.array([1, 2])}
    text = metrics_json(m)
    assert text.decode() == ('{"curve": [1, 2], "per_category": {"chair": [0.25, 1.0]}, '
                             '"spl": null, "sr": 0.5, "version": 4}')
    assert parse_metrics(text, LIMIT) == {"curve": [1, 2], "per_category": {"chair": [0.25, 1.0]},
                                          "spl": None, "sr": 0.5, "version": 4}
    with pytest.raises(ValueError, match="not JSON data"):
        metrics_json({"x": object()})


@pytest.mark.parametrize("payload", [b"[1, 2]", b"{bad", b"\xff\xfe", b'{"a": NaN}', 3])
def test_bad_metrics_text_is_a_message_error(payload):
    with pytest.raises(MalformedMessage):
        parse_metrics(payload, LIMIT)
    with pytest.raises(OversizedMessage):
        parse_metrics(b'{"a": 1}', 4)


# --------------------------------------------------------------------------------------------
# Messages: rejection of bad payloads
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_payload() -> bytes:
    return make_chunk(np.random.default_rng(1)).encode(LIMIT)


def mutate(payload: bytes, fn) -> bytes:
    obj = raw(payload)
    fn(obj)
    return pack(obj)


def _set(path, value):
    def fn(obj):
        node = obj
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = value
    return fn


def _delete(path):
    def fn(obj):
        node = obj
        for p in path[:-1]:
            node = node[p]
        del node[path[-1]]
    return fn


MUTATIONS = [
    (Reason.WRONG_SCHEMA, _set(["schema"], "ssag.weights")),
    (Reason.WRONG_VERSION, _set(["version"], 1)),  # the v1 chunk (no starts/log_priors)
    (Reason.WRONG_VERSION, _set(["version"], "2")),
    (Reason.MALFORMED, _delete(["body", "seq"])),
    (Reason.MALFORMED, _set(["body", "extra"], 1)),
    (Reason.MALFORMED, _set(["body", "policy_version"], "5")),
    (Reason.BAD_VALUE, _set(["body", "policy_version"], -1)),
    (Reason.BAD_VALUE, _set(["body", "env_steps"], 2**63)),  # accepted before issue 11
    (Reason.BAD_VALUE, _set(["body", "seq"], 2**64 - 1)),
    (Reason.MALFORMED, _set(["body", "policy_version"], True)),
    (Reason.MALFORMED, _set(["body", "actor_id"], "a/b")),
    (Reason.BAD_VALUE, _set(["body", "next_value"], float("inf"))),
    (Reason.MALFORMED, _set(["body"], [1, 2])),
    (Reason.MALFORMED, _delete(["body", "rewards", "shape"])),
    (Reason.MALFORMED, _set(["body", "rewards", "data"], "text")),
    (Reason.BAD_DTYPE, _set(["body", "rewards", "dtype"], "complex64")),
    (Reason.BAD_DTYPE, _set(["body", "rewards", "dtype"], "int32")),  # same size, wrong type
    (Reason.BAD_SHAPE, _set(["body", "rewards", "shape"], [4])),
    (Reason.BAD_SHAPE, _set(["body", "rewards", "shape"], [-3])),
    (Reason.BAD_SHAPE, _set(["body", "rewards", "shape"], [1] * 9)),
    (Reason.BAD_SHAPE, _set(["body", "rewards", "shape"], [3, 1])),  # bytes fit, ndim wrong
    (Reason.BAD_SHAPE, _set(["body", "node_offsets", "data"], b"\0" * 32)),
    # issue 11: a zero-size array with a huge dimension raised numpy's ValueError
    (Reason.BAD_SHAPE, _set(["body", "rewards", "shape"], [0, 2**63])),
    (Reason.BAD_SHAPE, _set(["body", "hidden", "shape"], [0, 2**31])),
    (Reason.BAD_SHAPE, _set(["body", "node_labels", "shape"], [0] + [2**31 - 1] * 7)),
    # issue 11: accepted values that crashed the learner's update
    (Reason.BAD_VALUE, _set(["body", "goal_category"], encode_array(np.array([0, 10**6, 1])))),
    (Reason.BAD_VALUE, _set(["body", "rewards"], encode_array(np.full(3, 3e38, np.float32)))),
    (Reason.BAD_VALUE, _set(["body", "hidden"], encode_array(np.full(6, 2.0, np.float32)))),
    (Reason.BAD_VALUE, _set(["body", "log_probs"], encode_array(np.ones(3, np.float32)))),
    (Reason.BAD_VALUE, _set(["body", "pose"], encode_array(np.full((3, 4), 1e7, np.float32)))),
    # issue 12: compressed maps (v4)
    (Reason.WRONG_VERSION, _set(["version"], 3)),  # the v3 chunk (maps uncompressed)
    (Reason.MALFORMED, _set(["body", "maps"], encode_array(np.zeros((3, 1, 2, 2), np.uint8)))),
    (Reason.MALFORMED, _set(["body", "maps", "zlib"], b"not zlib")),
    (Reason.BAD_SHAPE, _set(["body", "maps", "zlib"], zlib.compress(b"\0" * 5))),  # too few
    (Reason.BAD_SHAPE, _set(["body", "maps", "zlib"], zlib.compress(b"\0" * 10**6))),  # more
    (Reason.BAD_DTYPE, _set(["body", "maps", "dtype"], "float32")),
    (Reason.BAD_SHAPE, _set(["body", "maps", "shape"], [3, 1, 2])),
    # a bomb: a few KB that would inflate to 4 GiB, refused before inflating
    (Reason.OVERSIZED, lambda obj: obj["body"].update(maps={
        "dtype": "uint8", "shape": [4, 1024, 1024, 1024],
        "zlib": zlib.compress(b"\0" * 2**20, 9)})),
]


@pytest.mark.parametrize(("reason", "fn"), MUTATIONS)
def test_bad_chunks_are_rejected_with_their_reason(good_payload, reason, fn):
    with pytest.raises(MessageError) as e:
        TrajectoryChunk.decode(mutate(good_payload, fn), LIMIT)
    assert e.value.reason is reason, str(e.value)


def test_inconsistent_arrays_are_rejected():
    rng = np.random.default_rng(2)
    c = make_chunk(rng)
    obj = raw(c.encode(LIMIT))
    ei = np.array(c.edge_index)
    if ei.size == 0:
        pytest.skip("no edges drawn")
    ei[0, 0] = 99  # a node outside its step's graph
    obj["body"]["edge_index"] = encode_array(ei)
    with pytest.raises(BadShape, match="edge_index"):
        TrajectoryChunk.decode(pack(obj), LIMIT)
    obj = raw(c.encode(LIMIT))
    obj["body"]["rewards"]["data"] = np.array([0, np.nan, 1], dtype="<f4").tobytes()
    with pytest.raises(BadValue, match="NaN"):
        TrajectoryChunk.decode(pack(obj), LIMIT)
    obj = raw(c.encode(LIMIT))
    obj["body"]["dones"]["data"] = b"\x00\x02\x01"
    with pytest.raises(MalformedMessage, match="bool"):
        TrajectoryChunk.decode(pack(obj), LIMIT)


def test_local_construction_checks_dtypes_and_shapes():
    c = make_chunk(np.random.default_rng(3))
    fields = {k: getattr(c, k) for k in ("actor_id", "policy_version", "env_steps", "seq",
                                         *TrajectoryChunk.ARRAYS)}
    with pytest.raises(BadDtype, match="rewards"):
        TrajectoryChunk(**{**fields, "rewards": c.rewards.astype(np.float64)})
    with pytest.raises(BadShape, match="pose"):
        TrajectoryChunk(**{**fields, "pose": c.pose[:, :3].copy()})
    with pytest.raises(BadShape, match="node_labels"):
        TrajectoryChunk(**{**fields, "node_labels": c.node_labels[:-1].copy()})
    with pytest.raises(BadShape, match="log_priors"):
        TrajectoryChunk(**{**fields, "log_priors": c.log_priors[:-1].copy()})
    with pytest.raises(BadDtype, match="starts"):
        TrajectoryChunk(**{**fields, "starts": c.starts.astype(np.int64)})
    with pytest.raises(BadValue, match="node_labels"):
        TrajectoryChunk(**{**fields, "node_labels": np.full_like(c.node_labels, 7)})
    with pytest.raises(BadValue, match="goal blocks"):
        TrajectoryChunk(**{**fields, "actions": np.full_like(c.actions, 64)})
    with pytest.raises(BadShape, match="T >= 1"):
        TrajectoryChunk(**{**fields, "maps": c.maps[:0]})
    with pytest.raises(BadShape, match="critic_inputs"):
        TrajectoryChunk(**{**fields, "critic_inputs": c.critic_inputs[:, :2].copy()})
    with pytest.raises(BadValue, match="critic_inputs"):  # features lie in [0, 3]
        TrajectoryChunk(**{**fields, "critic_inputs": np.full_like(c.critic_inputs, 3.5)})
    with pytest.raises(BadValue, match="critic_inputs"):
        TrajectoryChunk(**{**fields, "critic_inputs": np.full_like(c.critic_inputs, -0.1)})


def test_oversized_messages_are_refused_both_ways(good_payload):
    chunk = make_chunk(np.random.default_rng(1))
    with pytest.raises(OversizedMessage):
        chunk.encode(len(good_payload) - 1)
    with pytest.raises(OversizedMessage):
        TrajectoryChunk.decode(good_payload, len(good_payload) - 1)
    assert TrajectoryChunk.decode(good_payload, len(good_payload)).seq == 0


def test_other_messages_and_pickles_are_not_chunks(good_payload):
    w = Weights.from_state(1, {"w": np.zeros(2, np.float32)}).encode(LIMIT)
    with pytest.raises(WrongSchema):
        TrajectoryChunk.decode(w, LIMIT)
    with pytest.raises(WrongSchema):
        Weights.decode(good_payload, LIMIT)
    with pytest.raises(MalformedMessage):
        TrajectoryChunk.decode(pickle.dumps({"schema": "ssag.traj"}), LIMIT)
    with pytest.raises(MalformedMessage, match="ext type"):
        TrajectoryChunk.decode(msgpack.packb(msgpack.ExtType(5, b"x")), LIMIT)
    with pytest.raises(MalformedMessage):
        TrajectoryChunk.decode("not bytes", LIMIT)
    with pytest.raises(WrongVersion):
        TrajectoryChunk.decode(encode_message("ssag.traj", 0, {}, LIMIT), LIMIT)


def test_truncated_payloads_are_malformed(good_payload):
    for n in (0, 1, 2, 10, len(good_payload) // 2, len(good_payload) - 1):
        with pytest.raises(MalformedMessage):
            TrajectoryChunk.decode(good_payload[:n], LIMIT)
    with pytest.raises(MalformedMessage):  # trailing garbage
        TrajectoryChunk.decode(good_payload + b"\x00", LIMIT)


DECODERS = [TrajectoryChunk.decode, Weights.decode, CheckpointNotice.decode, parse_metrics]


@FAST
@given(st.binary(max_size=300), st.sampled_from(DECODERS))
def test_random_bytes_raise_only_message_errors(data, decode):
    try:
        decode(data, 1 << 16)
    except MessageError:
        pass


MSGPACK_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=16),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.text(max_size=6) | st.sampled_from(["schema", "version", "body", "dtype", "shape",
                                                "data", "state", "counters"]), inner,
        max_size=5), max_leaves=20)


@FAST
@given(MSGPACK_VALUES, st.sampled_from(["ssag.traj", "ssag.weights", "ssag.checkpoint"]),
       st.sampled_from(DECODERS[:3]))
def test_random_msgpack_structures_raise_only_message_errors(body, schema, decode):
    for payload in (pack(body), pack({"schema": schema, "version": 1, "body": body})):
        try:
            decode(payload, 1 << 16)
        except MessageError:
            pass


@FAST
@given(st.data())
def test_flipped_bytes_in_a_chunk_raise_only_message_errors(good_payload, data):
    buf = bytearray(good_payload)
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(buf) - 1))
        buf[i] = data.draw(st.integers(0, 255))
    try:
        TrajectoryChunk.decode(bytes(buf), LIMIT)
    except MessageError:
        pass


# --------------------------------------------------------------------------------------------
# Staleness and counting
# --------------------------------------------------------------------------------------------


def test_policy_lag_filter_keeps_recent_chunks_and_counts_the_rest():
    f = PolicyLagFilter(max_lag=2)
    kept = [v for v in range(0, 9) if f.accept(v, learner_version=5)]
    assert kept == [3, 4, 5]
    assert f.accepted == 3
    assert f.counter["stale"] == 3 and f.counter["future"] == 3
    assert f.counter.total == 6
    assert PolicyLagFilter(0).accept(4, 4) and not PolicyLagFilter(0).accept(3, 4)


def test_admit_decodes_filters_and_counts_every_reason(good_payload):
    counter = RejectCounter()
    f = PolicyLagFilter(1, counter)
    rng = np.random.default_rng(4)
    assert f.admit(make_chunk(rng, version=5).encode(LIMIT), 5, LIMIT).policy_version == 5
    assert f.admit(make_chunk(rng, version=4).encode(LIMIT), 5, LIMIT) is not None
    assert f.admit(make_chunk(rng, version=3).encode(LIMIT), 5, LIMIT) is None
    assert f.admit(b"\xc1garbage", 5, LIMIT) is None
    assert f.admit(good_payload, 5, 100) is None
    assert f.admit(Weights.from_state(5, {}).encode(LIMIT), 5, LIMIT) is None
    assert f.admit(mutate(good_payload, _set(["version"], 9)), 5, LIMIT) is None
    assert f.admit(mutate(good_payload, _set(["body", "rewards", "shape"], [2])), 5, LIMIT) \
        is None
    counts = counter.as_dict()
    assert set(counts) == set(REJECT_REASONS)
    assert counts == {**dict.fromkeys(REJECT_REASONS, 0), "stale": 1, "malformed": 1,
                      "oversized": 1, "wrong_schema": 1, "wrong_version": 1, "bad_shape": 1}
    assert f.accepted == 2


def test_reject_counter_restores_and_refuses_unknown_reasons():
    c = RejectCounter()
    c.restore({"stale": 4, "malformed": 2})
    c.add(Reason.OVERSIZED)
    assert c["stale"] == 4 and c[Reason.OVERSIZED] == 1 and c.total == 7
    with pytest.raises(ValueError, match="unknown reject reason"):
        c.add("lost")
    with pytest.raises(ValueError):
        c.restore({"stale": -1})
    with pytest.raises(ValueError, match="max_lag"):
        PolicyLagFilter(-1)


# --------------------------------------------------------------------------------------------
# Config
# --------------------------------------------------------------------------------------------


def test_transport_config_defaults_and_errors_name_the_field():
    t = load_config().transport
    assert t.listen == ("tcp/127.0.0.1:0",) and not t.multicast_scouting and t.mode == "peer"
    for override, field in [('transport.run_id="a/b"', "transport.run_id"),
                            ("transport.max_policy_lag=-1", "transport.max_policy_lag"),
                            ('transport.mode="client"', "connect endpoint"),
                            ('transport.connect=["nohost"]', "connect"),
                            ('transport.mode="bridge"', "transport.mode")]:
        with pytest.raises(ConfigError, match=field):
            load_config(overrides=[override])


# --------------------------------------------------------------------------------------------
# Real Zenoh sessions on loopback
# --------------------------------------------------------------------------------------------


def test_zenoh_config_is_loopback_without_multicast():
    from common.transport.session import zenoh_config
    conf = zenoh_config(TransportConfig(connect=("tcp/127.0.0.1:7447",)))
    assert conf.get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    assert conf.get_json("connect/endpoints") == '["tcp/127.0.0.1:7447"]'
    assert conf.get_json("scouting/multicast/enabled") == "false"
    assert conf.get_json("mode") == '"peer"'


def _wait(cond, timeout: float) -> bool:
    return wait_until(cond, timeout, step=0.01)


PROBE = b"\x93probe"


def _next_real(inbox, timeout: float = 20.0):
    """The next sample of ``inbox`` that is not a :data:`PROBE` (None after ``timeout``)."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        got = inbox.get(timeout=left)
        if got is not None and got.payload != PROBE:
            return got
    return None


@pytest.mark.timeout(90)
def test_two_sessions_exchange_chunks_metrics_and_liveliness():
    from common.transport.session import open_session
    keys = RunKeys("t-zenoh")
    cfg = TransportConfig(run_id="t-zenoh", query_timeout_s=5.0)
    rng = np.random.default_rng(5)
    chunk = make_chunk(rng, t=2, c=19, hw=120)  # > 3 KiB: the shared-memory path
    weights = Weights.from_state(7, {"w": rng.random((512, 600), dtype=np.float32)})
    with open_session(cfg) as learner:
        locators = learner.locators()
        assert locators and all(loc.startswith("tcp/127.0.0.1:") and not loc.endswith(":0")
                                for loc in locators)
        with open_session(cfg.model_copy(update={"connect": tuple(locators)})) as actor:
            assert _wait(lambda: learner.zid in actor.peers(), 10)
            trajs = learner.inbox(keys.traj_all)
            got_weights = actor.inbox(keys.weights)

            def answer(key: str, params: str):
                q = keys.parse_metrics(key) if "*" not in key else MetricsQuery("latest")
                yield keys.metrics_latest, metrics_json({"query": q.kind, "sr": 0.5}), \
                    "application/json"

            learner.queryable(keys.metrics_all, answer)
            token = actor.liveliness_token(keys.alive("actor", "a0"))

            traj_pub = actor.publisher(keys.traj("a0"))
            assert traj_pub.wait_matched(10)
            # probes until one arrives: a put right after matching may be lost (put_until)
            assert traj_pub.put_until(PROBE, lambda: trajs.get(timeout=0) is not None, 20)
            payload = chunk.encode(cfg.max_message_bytes)
            traj_pub.put(payload)
            sample = _next_real(trajs)
            assert sample is not None and sample.key == keys.traj("a0")
            assert keys.actor_of_traj(sample.key) == "a0"
            assert sample.encoding == "application/msgpack"
            chunk_equal(chunk, TrajectoryChunk.decode(sample.payload, cfg.max_message_bytes))
            # garbage and oversized payloads arrive too, and are counted, not raised
            lag = PolicyLagFilter(cfg.max_policy_lag)
            traj_pub.put(b"\x93garbage")
            traj_pub.put(payload)
            got = [_next_real(trajs) for _ in range(2)]
            assert all(g is not None for g in got)
            assert lag.admit(got[0].payload, 5, cfg.max_message_bytes) is None
            assert lag.admit(got[1].payload, 5, len(payload) - 1) is None
            assert lag.admit(got[1].payload, 5 + cfg.max_policy_lag + 1, LIMIT) is None
            assert lag.admit(got[1].payload, 5, LIMIT) is not None
            assert (lag.counter["malformed"], lag.counter["oversized"], lag.counter["stale"],
                    lag.accepted) == (1, 1, 1, 1)

            own = learner.inbox(keys.weights)  # remote_only: its own puts are ignored
            own_any = learner.inbox(keys.weights, remote_only=False)
            w_pub = learner.publisher(keys.weights)
            assert w_pub.wait_matched(10)
            assert w_pub.put_until(PROBE, lambda: got_weights.get(timeout=0) is not None, 20)
            w_pub.put(weights.encode(cfg.max_message_bytes))  # ~1.2 MiB, must not be lost
            w_sample = _next_real(got_weights)
            assert w_sample is not None
            back = Weights.decode(w_sample.payload, cfg.max_message_bytes)
            assert back.content_hash == weights.content_hash
            assert _next_real(own_any) is not None
            assert own.get(timeout=0.3) is None

            # the queryable was declared after the matched subscriber: it may still be on its
            # way to the actor's session, so ask until it answers (up to 10 s)
            answers: list = []
            assert _wait(lambda: answers.append(actor.get(keys.metrics_latest, 1.0)) or
                         answers[-1] != ([], []), 10)
            replies, errors = answers[-1]
            assert errors == [] and len(replies) == 1
            assert replies[0].encoding == "application/json"
            assert parse_metrics(replies[0].payload, LIMIT) == {"query": "latest", "sr": 0.5}

            assert learner.alive(keys.alive_all) == [keys.alive("actor", "a0")]
            events: list[tuple[str, bool]] = []
            learner.watch_liveliness(keys.alive_role("actor"), lambda k, a: events.append((k, a)))
            assert _wait(lambda: (keys.alive("actor", "a0"), True) in events, 10)
            token.close()
            assert _wait(lambda: (keys.alive("actor", "a0"), False) in events, 10)
            assert learner.alive(keys.alive_all, timeout=1.0) == []
        assert actor._session is None


@pytest.mark.timeout(30)
def test_queryable_errors_become_error_replies_and_sessions_close():
    from common.transport.session import open_session
    cfg = TransportConfig(run_id="t-err", query_timeout_s=5.0)
    keys = RunKeys("t-err")

    def broken(key: str, params: str):
        raise RuntimeError("no metrics yet")

    with open_session(cfg) as s:
        s.queryable(keys.metrics_all, broken)
        replies, errors = s.get(keys.metrics_latest)  # same session: allowed_origin ANY
        assert replies == [] and len(errors) == 1 and "no metrics yet" in errors[0]
        box = s.inbox(keys.checkpoint, maxlen=2, remote_only=False)
        pub = s.publisher(keys.checkpoint)
        for v in range(4):
            pub.put(CheckpointNotice(v, f"/c/{v}", "0" * 64).encode(LIMIT))
        assert _wait(lambda: box.overflowed == 2, 10)
        assert [CheckpointNotice.decode(r.payload, LIMIT).version for r in box.drain()] == [2, 3]
    with pytest.raises(RuntimeError, match="closed"):
        s.session  # noqa: B018
    s.close()  # idempotent


@pytest.mark.timeout(30)
def test_expected_query_misses_log_no_error_but_unexpected_failures_do(caplog):
    """A handler's LookupError ("not evaluated") or KeyExprError (a key it does not serve) is
    an error reply logged at DEBUG without a traceback; a RuntimeError (a bug) is an error
    reply too, but logged at ERROR with its traceback."""
    import logging

    from common.transport.session import open_session
    cfg = TransportConfig(run_id="t-miss", query_timeout_s=5.0)
    keys = RunKeys("t-miss")

    def handler(key: str, params: str):
        q = keys.parse_metrics(key)  # "metrics/bogus" -> KeyExprError
        if q.kind == "version":
            raise LookupError(f"version {q.version} has not been evaluated")
        if q.kind == "category":
            raise RuntimeError("handler bug")
        yield key, b"{}", "application/json"

    caplog.set_level(logging.DEBUG, logger="common.transport.session")
    with open_session(cfg) as s:
        s.queryable(keys.metrics_all, handler)
        replies, errors = s.get(keys.metrics_version(9))
        assert replies == [] and errors == ["LookupError: version 9 has not been evaluated"]
        replies, errors = s.get(f"{keys.prefix}/metrics/bogus")
        assert replies == [] and len(errors) == 1 and errors[0].startswith("KeyExprError: ")
        replies, errors = s.get(keys.metrics_latest)
        assert errors == [] and [r.key for r in replies] == [keys.metrics_latest]
        misses = [r for r in caplog.records if r.name == "common.transport.session"]
        assert [r.levelno for r in misses] == [logging.DEBUG, logging.DEBUG]
        assert all(r.exc_info is None for r in misses)
        assert "version 9 has not been evaluated" in misses[0].getMessage()
        caplog.clear()
        replies, errors = s.get(keys.metrics_category("bed"))
        assert replies == [] and errors == ["RuntimeError: handler bug"]
        failures = [r for r in caplog.records if r.levelno >= logging.ERROR]
        assert len(failures) == 1 and failures[0].exc_info is not None
        assert failures[0].exc_info[0] is RuntimeError


@pytest.mark.timeout(30)
def test_sessions_that_cannot_open_raise_transport_errors():
    from common.transport.session import TransportError, open_session
    with open_session(TransportConfig()) as first:
        taken = first.locators()
        with pytest.raises(TransportError, match="listen"):
            open_session(TransportConfig(listen=tuple(taken)))
    with pytest.raises(TransportError, match="client"):
        open_session(TransportConfig(mode="client", listen=(), connect=("tcp/127.0.0.1:1",)))


@settings(max_examples=40, deadline=None)
@given(hnp.arrays(np.uint8, hnp.array_shapes(min_dims=1, max_dims=4, min_side=0, max_side=9)),
       st.integers(0, 9))
def test_zlib_arrays_round_trip_exactly(a, level):
    from common.transport.codec import decode_zlib_array, encode_zlib_array

    obj = encode_zlib_array(a, "maps", level)
    back = decode_zlib_array(msgpack.unpackb(msgpack.packb(obj)), a.nbytes, "maps", "uint8",
                             a.ndim)
    assert back.dtype == a.dtype and back.shape == a.shape
    np.testing.assert_array_equal(back, a)
    with pytest.raises(OversizedMessage):  # the raw size is bounded by the message limit
        decode_zlib_array(obj, a.nbytes - 1, "maps") if a.nbytes else \
            decode_zlib_array({**obj, "shape": [2]}, 1, "maps")


def test_zlib_stream_with_trailing_bytes_is_refused():
    from common.transport.codec import decode_zlib_array, encode_zlib_array

    obj = encode_zlib_array(np.arange(12, dtype=np.uint8), "maps")
    with pytest.raises(MalformedMessage, match="trailing"):
        decode_zlib_array({**obj, "zlib": obj["zlib"] + b"junk"}, LIMIT, "maps")
    with pytest.raises(MalformedMessage):
        decode_zlib_array({**obj, "zlib": obj["zlib"][:-3]}, LIMIT, "maps")
