"""Issue 11: property-based fuzzing of every decoder and message handler with random and
mutated valid messages: nothing may come out but a counted rejection (or an accepted message).

The suite runs ``SSAG_FUZZ_EXAMPLES`` examples per test (default 200, ~15 s); for the
long run by hand: ``SSAG_FUZZ_EXAMPLES=10000 python -m pytest tests/test_fuzz.py -q``."""

from __future__ import annotations

import os
from dataclasses import replace

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.transport.codec import MessageError
from common.transport.messages import CheckpointNotice, TrajectoryChunk, Weights, parse_metrics
from services.learner.learner import LearnerCore
from tests.test_services import house_envs, synthetic_chunk, tiny

LIMIT = 1 << 24
EXAMPLES = int(os.environ.get("SSAG_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 200,
                suppress_health_check=list(HealthCheck))

SCALARS = (st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1)
           | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8)
           | st.binary(max_size=24))
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
    st.text(max_size=6), inner, max_size=4), max_leaves=12)
DTYPES = st.sampled_from(["bool", "uint8", "int8", "int16", "int32", "int64", "uint64",
                          "float16", "float32", "float64", "complex64", "object", "<f4"])
SHAPES = st.lists(st.integers(0, 5) | st.sampled_from([2**31, 2**63, -1, 2**64 - 1]),
                  max_size=9)


def _paths(node, prefix=()):
    """Every path (tuple of keys / indices) into a decoded msgpack tree."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _at(node, path):
    for k in path:
        node = node[k]
    return node


def _is_array(node) -> bool:
    return isinstance(node, dict) and set(node) == {"dtype", "shape", "data"}


def _array_like(data: st.DataObject, old: dict) -> dict:
    """A mutated ``{dtype, shape, data}``: random dtype/shape, or data of the right length
    holding random (often in-range) values."""
    kind = data.draw(st.sampled_from(["dtype", "shape", "bytes", "values", "values",
                                      "values", "truncate"]))
    new = dict(old)
    if kind == "dtype":
        new["dtype"] = data.draw(DTYPES)
    elif kind == "shape":
        new["shape"] = data.draw(SHAPES)
    elif kind == "bytes":
        new["data"] = data.draw(st.binary(min_size=len(old["data"]),
                                          max_size=len(old["data"])))
    elif (kind == "values" and old["dtype"] in ("float32", "int64") and old["data"]
          and len(old["data"]) % np.dtype(old["dtype"]).itemsize == 0):
        a = np.frombuffer(old["data"], old["dtype"]).copy()
        i = data.draw(st.integers(0, a.size - 1))
        a[i] = data.draw(st.sampled_from([0, 1, -1, 5, 6, 35, 36, -2, 2**40, 1e5, 1e7, -1e10,
                                          1.0000001, 3e38, float("nan"), float("-inf")])
                         if old["dtype"] == "float32" else
                         st.sampled_from([0, 1, -1, -2, 5, 6, 7, 35, 36, 10**6, -(2**62)]))
        new["data"] = a.tobytes()
    else:
        new["data"] = old["data"][:data.draw(st.integers(0, max(0, len(old["data"]) - 1)))]
    return new


def mutate(data: st.DataObject, payload: bytes) -> bytes:
    """A valid message with one to three mutations: a value replaced (by a random msgpack
    value or, for arrays, a near-miss array), a key deleted or added, or bytes flipped."""
    kind = data.draw(st.sampled_from(["array", "array", "array", "tree", "tree", "flip",
                                      "cut"]))
    if kind == "flip":
        buf = bytearray(payload)
        for _ in range(data.draw(st.integers(1, 4))):
            buf[data.draw(st.integers(0, len(buf) - 1))] = data.draw(st.integers(0, 255))
        return bytes(buf)
    if kind == "cut":
        return payload[:data.draw(st.integers(0, len(payload)))]
    obj = msgpack.unpackb(payload, raw=False)
    arrays = [p for p in _paths(obj) if p and _is_array(_at(obj, p))]
    if kind == "array" and arrays:  # a near-miss array: structure kept, shape/dtype/values not
        for _ in range(data.draw(st.integers(1, 2))):
            path = data.draw(st.sampled_from(arrays))
            _at(obj, path[:-1])[path[-1]] = _array_like(data, _at(obj, path))
        return msgpack.packb(obj, use_bin_type=True)
    for _ in range(data.draw(st.integers(1, 3))):
        paths = list(_paths(obj))
        path = data.draw(st.sampled_from(paths))
        if not path:
            continue
        parent = obj
        for k in path[:-1]:
            parent = parent[k]
        old = parent[path[-1]]
        action = data.draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if isinstance(old, dict) and set(old) == {"dtype", "shape", "data"} and \
                action == "replace":
            parent[path[-1]] = _array_like(data, old)
        elif action == "replace":
            parent[path[-1]] = data.draw(VALUES)
        elif action == "delete" and isinstance(parent, dict):
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[data.draw(st.text(max_size=6))] = data.draw(VALUES)
    return msgpack.packb(obj, use_bin_type=True)


def _only_message_errors(decode, payload: bytes) -> None:
    try:
        decode(payload, LIMIT)
    except MessageError:
        pass


# --------------------------------------------------------------------------------------------
# Decoders
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    """One valid message of each kind, and the tiny learner / actor that handle them."""
    tmp = tmp_path_factory.mktemp("fuzz")
    cfg = tiny(tmp)
    core = LearnerCore(cfg, tmp / "run")
    weights = core.weights()
    return {"cfg": cfg, "tmp": tmp,
            "chunk": synthetic_chunk(cfg, 0).encode(LIMIT),
            "weights": weights.encode(LIMIT),
            "notice": CheckpointNotice(3, str(tmp / "missing.pt"), "ab" * 32,
                                       {"updates": 3}).encode(LIMIT),
            "metrics": b'{"version": 3, "SR": 0.5, "per_goal": {"bed": {"n": 2}}}'}


@FUZZ
@given(data=st.data(), kind=st.sampled_from(["chunk", "weights", "notice"]))
def test_mutated_messages_decode_or_raise_message_errors(valid, data, kind):
    decode = {"chunk": TrajectoryChunk.decode, "weights": Weights.decode,
              "notice": CheckpointNotice.decode}[kind]
    _only_message_errors(decode, mutate(data, valid[kind]))


@FUZZ
@given(payload=st.binary(max_size=400) | VALUES.map(lambda v: msgpack.packb(v)),
       decode=st.sampled_from([TrajectoryChunk.decode, Weights.decode,
                               CheckpointNotice.decode, parse_metrics]))
def test_random_payloads_decode_or_raise_message_errors(payload, decode):
    _only_message_errors(decode, payload)


@FUZZ
@given(data=st.data())
def test_mutated_metrics_json_parse_or_raise_message_errors(valid, data):
    text = bytearray(valid["metrics"])
    for _ in range(data.draw(st.integers(1, 4))):
        text[data.draw(st.integers(0, len(text) - 1))] = data.draw(st.integers(0, 255))
    _only_message_errors(parse_metrics, bytes(text))


# --------------------------------------------------------------------------------------------
# Handlers: every payload is accepted or counted once, and the handler goes on
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def learner(valid):
    return LearnerCore(valid["cfg"], valid["tmp"] / "learner")


#: In-range extremes of the chunk's float fields (messages.py limits): accepted on the wire,
#: so PPO itself must survive them or reject the batch.
EXTREMES = {"rewards": [1e4, -1e4], "values": [1e6, -1e6], "log_probs": [-2e9, 0.0],
            "log_priors": [-2e9, 0.0], "hidden": [1.0, -1.0], "pose": [1e6, -1e6],
            "node_features": [1e6, -1e6], "edge_features": [1e6, -1e6]}


def extreme_chunk(data: st.DataObject, cfg, version: int, seq: int, inc: int) -> bytes:
    """A valid chunk (stream ``inc``) whose chosen float fields hold in-range extremes."""
    chunk = replace(synthetic_chunk(cfg, version, seq=seq, seed=seq % 97),
                    actor_incarnation=inc)
    fields = {}
    for name in data.draw(st.lists(st.sampled_from(sorted(EXTREMES)), min_size=1,
                                   max_size=3, unique=True)):
        a = np.array(getattr(chunk, name))
        flat = a.reshape(-1)
        if flat.size:
            idx = data.draw(st.lists(st.integers(0, flat.size - 1), min_size=1, max_size=4))
            flat[idx] = data.draw(st.sampled_from(EXTREMES[name]))
        fields[name] = a
    return replace(chunk, **fields).encode(LIMIT)


@FUZZ
@given(data=st.data())
def test_learner_offer_and_update_count_every_payload(valid, learner, data):
    """LearnerCore.offer on a mutated chunk: accepted or counted exactly once; when a batch
    is ready the (guarded) update runs on it (one batch in four; the others are discarded
    here to keep the suite fast) and either learns or counts it."""
    core = learner
    before = core.filter.accepted + core.rejects.total
    seq = data.draw(st.integers(0, 2**20))
    # a drawn stream (actor incarnation) per example: a seq at or below one seen before in
    # its stream is a duplicate, so one stream for all would soon reject everything so
    inc = data.draw(st.integers(0, 2**40))
    # the learner stays at version 0 (reset after each update below): what is drawn must
    # not depend on state left by earlier examples (a version's msgpack length would)
    chunk = replace(synthetic_chunk(valid["cfg"], 0, seq=seq, seed=seq % 97),
                    actor_incarnation=inc)
    base = chunk.encode(LIMIT)
    source = data.draw(st.sampled_from(["mutated", "mutated", "extreme", "bytes"]))
    if source == "mutated":
        payload = mutate(data, base)
    elif source == "extreme":
        payload = extreme_chunk(data, valid["cfg"], 0, seq, inc)
    else:
        payload = data.draw(st.binary(max_size=200))
    core.offer(payload)
    assert core.filter.accepted + core.rejects.total == before + 1
    learn = data.draw(st.integers(0, 3)) == 0  # 1 batch in 4: PPO is slow
    if core.ready and not learn:
        del core.pending[:]
    if core.ready:
        version, waiting = core.version, len(core.pending)
        res = core.update()
        b = valid["cfg"].services.batch_chunks
        assert (res is None and core.version == version) or core.version == version + 1
        assert len(core.pending) <= waiting - b
        core.version, core._weights = 0, None  # see above


@pytest.fixture(scope="module")
def actor(valid):
    from services.actor.service import ActorService

    return ActorService(valid["cfg"], "a0", env_factory=house_envs, seed=1, log_episodes=False)


@FUZZ
@given(data=st.data())
def test_actor_weights_handler_counts_every_payload(valid, actor, data):
    """ActorService.take_weights on mutated weights: taken, or counted once by reason."""
    before = actor.stats.weights_applied + actor.rejects.total
    actor.take_weights(mutate(data, valid["weights"]))
    assert actor.stats.weights_applied + actor.rejects.total == before + 1


@pytest.fixture(scope="module")
def evaluator(tmp_path_factory):
    from common.config import load_config
    from common.transport.session import open_session
    from services.evaluator.evaluator import Evaluator
    from tests.test_evaluator import SMALL, SOURCES

    cfg = load_config(overrides=SMALL)
    root = tmp_path_factory.mktemp("fuzz-eval")
    with open_session(cfg.transport) as s, Evaluator(cfg, s, root / "run", episodes=1,
                                                     sources=SOURCES) as ev:
        yield ev


@FUZZ
@given(data=st.data())
def test_evaluator_notice_handler_counts_every_payload(valid, evaluator, data):
    """Evaluator.handle_notice on mutated notices (none names a readable checkpoint):
    each is rejected and counted under one reason; nothing is stored."""
    before = evaluator.stats()
    out = evaluator.handle_notice(mutate(data, valid["notice"]))
    after = evaluator.stats()
    assert out.status in ("rejected", "already_evaluated")
    changed = {k: after[k] - before.get(k, 0) for k in after if after[k] != before.get(k, 0)}
    assert changed.pop("notices_received") == 1
    assert list(changed.values()) == [1], changed
    assert evaluator.store.versions() == []


def test_the_fuzzed_learner_saw_both_accepted_and_rejected_chunks(learner):
    """Runs after the learner fuzz (file order): the mutations reach both paths, and the
    update. ``-s`` prints the tally (the long run's figures)."""
    counters = learner.counters()
    print("fuzzed learner:", counters)
    assert counters["accepted"] > 0 and learner.rejects.total > counters["accepted"]
    assert counters["updates"] > 0
