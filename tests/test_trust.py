"""Issue 11, "trust the wire": no message crashes or steers a service; bad batches, weights
and env steps are rejected and counted while the service goes on."""

from __future__ import annotations

import json
import threading

import msgpack
import numpy as np
import pytest
import torch

from common.transport.codec import Reason, encode_array
from common.transport.messages import Weights, state_hash
from services.actor.actor import ActorLoop
from services.learner.learner import LearnerCore
from services.runtime import read_jsonl
from tests.polling import wait_until
from tests.test_services import house_envs, synthetic_chunk, tiny

LIMIT = 1 << 26


def _mutated(payload: bytes, **body) -> bytes:
    obj = msgpack.unpackb(payload, raw=False)
    obj["body"].update(body)
    return msgpack.packb(obj, use_bin_type=True)


def test_poisoned_chunks_of_the_issue_are_counted_and_the_learner_updates(tmp_path):
    """The payloads that ended the learner before issue 11 (a shape bomb, a goal category of
    10**6, rewards of 3e38, env_steps of 2**63) are rejected by reason; good chunks are
    still learned from."""
    cfg = tiny(tmp_path)
    core = LearnerCore(cfg, tmp_path / "run")
    good = synthetic_chunk(cfg, 0).encode(LIMIT)
    t = cfg.services.chunk_length
    bad = {
        "bad_shape": _mutated(good, rewards={"dtype": "float32", "shape": [0, 2**63],
                                             "data": b""}),
        "bad_value": _mutated(good, goal_category=encode_array(np.full(t, 10**6))),
    }
    assert core.offer(bad["bad_shape"]) is None and core.offer(bad["bad_value"]) is None
    assert core.offer(_mutated(good, rewards=encode_array(np.full(t, 3e38, np.float32)))) \
        is None
    assert core.offer(_mutated(good, env_steps=2**63)) is None
    # in range for the wire, but more steps than T + 1 episodes can have
    assert core.offer(_mutated(good, env_steps=(t + 2) * cfg.env.task.max_steps)) is None
    counts = core.rejects.as_dict()
    assert counts["bad_shape"] == 1 and counts["bad_value"] == 4 and core.filter.accepted == 0
    assert core.offer(synthetic_chunk(cfg, 0, seq=1).encode(LIMIT)) is not None
    assert core.offer(synthetic_chunk(cfg, 0, seq=2, seed=1).encode(LIMIT)) is not None
    assert core.update() is not None and core.version == 1


def test_a_failed_update_is_rolled_back_counted_and_the_next_one_runs(tmp_path, monkeypatch):
    """An update that raises, or that leaves a NaN weight behind, restores the model, Adam
    and the trainer exactly; the version stays; the batch is counted as update_failed."""
    cfg = tiny(tmp_path)
    core = LearnerCore(cfg, tmp_path / "run")
    seqs = iter(range(100))  # rising: a repeated seq would be a duplicate
    for seq in range(2):
        core.offer(synthetic_chunk(cfg, 0, seq=next(seqs), seed=seq).encode(LIMIT))
    assert core.update() is not None
    before = {k: v.clone() for k, v in core.model.state_dict().items()}
    adam = core.trainer.optimizer.state_dict()["state"]
    step_before = int(next(iter(adam.values()))["step"])
    real = core.trainer.update

    def poisoning(buf):
        real(buf)  # a real step: Adam and the weights move ...
        with torch.no_grad():
            next(core.model.parameters()).fill_(float("nan"))  # ... and then go bad
        return {"loss": float("nan")}

    def raising(buf):
        raise ValueError("Expected parameter logits to satisfy the constraint")

    for fault in (poisoning, raising):
        monkeypatch.setattr(core.trainer, "update", fault)
        for seq in range(2):
            core.offer(synthetic_chunk(cfg, 1, seq=next(seqs), seed=seq).encode(LIMIT))
        assert core.update() is None
        assert core.version == 1 and core.updates == 1 and core.trainer.updates == 1
        for k, v in core.model.state_dict().items():
            assert torch.equal(v, before[k]), k
        adam = core.trainer.optimizer.state_dict()["state"]
        assert int(next(iter(adam.values()))["step"]) == step_before
    assert core.rejects["update_failed"] == 4
    monkeypatch.setattr(core.trainer, "update", real)
    for seq in range(2):
        core.offer(synthetic_chunk(cfg, 1, seq=next(seqs), seed=seq).encode(LIMIT))
    assert core.update() is not None and core.version == 2


def test_actor_rejects_bad_weights_by_reason_and_keeps_the_good_ones(tmp_path):
    """A weights shape bomb, NaN weights, unknown or missing tensors and wrong shapes are
    counted; the actor keeps acting with the weights it had."""
    from services.actor.service import ActorService

    cfg = tiny(tmp_path)
    service = ActorService(cfg, "a0", env_factory=house_envs, seed=1, log_episodes=False)
    good = LearnerCore(cfg, tmp_path / "learner").weights()
    state = dict(good.state)
    name = next(k for k, v in state.items() if v.dtype == np.float32 and v.size > 1)
    bomb = msgpack.unpackb(good.encode(LIMIT), raw=False)
    bomb["body"]["state"][name] = {"dtype": "float32", "shape": [0, 2**63], "data": b""}
    nan = {**state, name: np.full_like(state[name], np.nan)}
    wrong_shape = {**state, name: state[name].reshape(-1)[:-1].copy()}
    extra = {**state, "evil.weight": np.zeros(3, np.float32)}
    missing = {k: v for k, v in state.items() if k != name}
    payloads = [msgpack.packb(bomb, use_bin_type=True), b"\x00garbage"]
    for st in (nan, wrong_shape, extra, missing):
        # encoded by hand, as a hostile sender would (from_state checks what it builds)
        body = {"version": 3, "incarnation": 1, "created": 1.0,
                "state": {k: encode_array(v) for k, v in st.items()}}
        body["content_hash"] = state_hash(st)
        payloads.append(msgpack.packb({"schema": "ssag.weights", "version": Weights.VERSION,
                                       "body": body}, use_bin_type=True))
    assert not any(service.take_weights(p) for p in payloads)
    assert not service.loop.has_weights
    rej = service.rejects.as_dict()
    assert (rej["bad_shape"], rej["malformed"], rej["bad_value"]) == (1, 1, 4), rej
    assert service.stats.bad_weights == 6
    assert service.take_weights(good.encode(LIMIT)) and service.loop.version == 0


def test_a_failing_env_step_abandons_the_episode_and_the_actor_goes_on(tmp_path):
    cfg = tiny(tmp_path)
    loop = ActorLoop(cfg, "a0", house_envs(cfg, 1, 0), seed=3)
    loop.offer_weights(LearnerCore(cfg, tmp_path / "l").weights())
    env = loop.slots[0].env
    real_step, calls = env.step, {"n": 0}

    def flaky(action):
        calls["n"] += 1
        if calls["n"] == 5:
            raise RuntimeError("renderer fault")
        return real_step(action)

    env.step = flaky
    chunks = []
    for _ in range(60):
        chunks += loop.step()
    assert loop.failed_steps == 1 and calls["n"] == 60
    assert chunks and [c.seq for c in chunks] == list(range(len(chunks)))
    for c in chunks:  # every chunk is still one version's T consecutive decisions
        assert c.steps == cfg.services.chunk_length


@pytest.mark.parametrize("reason", [r.value for r in Reason])
def test_every_reason_is_a_reject_reason(reason):
    from common.transport.staleness import REJECT_REASONS

    assert reason in REJECT_REASONS


def _wait(cond, timeout: float) -> bool:
    return wait_until(cond, timeout, step=0.05)


@pytest.mark.timeout(180)
def test_learner_restart_from_an_older_checkpoint_never_deadlocks_the_actor(tmp_path):
    """The issue's deadlock: the learner dies at v3 with its newest checkpoint at v2 (the v3
    one lost in the crash), and is resumed from v2 while the actor goes on with v3. The
    resumed learner is incarnation 2: the actor re-syncs to its (2, 2) on its own (periodic
    query / re-publication), its chunks are accepted again and training goes on; nothing of
    the lost v3 is learned from."""
    from deploy.local_all import role_configs
    from services.actor.service import ActorService
    from services.learner.checkpoints import checkpoint_path, list_checkpoints
    from services.learner.service import LearnerService
    from services.runtime import free_loopback_port

    cfg = tiny(tmp_path, "transport.run_id=restart", "services.checkpoint_every=2",
               "services.keep_checkpoints=10", "services.weights_resync_s=0.5",
               "services.weights_republish_s=1.0")
    cfgs = role_configs(cfg, f"tcp/127.0.0.1:{free_loopback_port()}")
    actor = ActorService(cfgs["other"], "a0", env_factory=house_envs, seed=1,
                         log_episodes=False)
    astop, lstop = threading.Event(), threading.Event()
    first = LearnerService(cfgs["learner"], max_updates=3)
    lt = threading.Thread(target=first.run, args=(lstop,), daemon=True)
    lt.start()
    assert first.ready.wait(30)
    at = threading.Thread(target=actor.run, args=(astop,), daemon=True)
    at.start()
    try:
        lt.join(120)
        assert not lt.is_alive() and first.core.version == 3
        run = first.dir
        checkpoint_path(run, 3).unlink()  # "SIGKILL at v3": its checkpoint never landed
        assert [v for v, _ in list_checkpoints(run)] == [2]
        assert _wait(lambda: actor.loop.key == (1, 3), 30), actor.loop.key
        second = LearnerService(cfgs["learner"], resume=True, max_updates=2)
        core = second.core
        assert (core.incarnation, core.version, core.forks) == (2, 2, {1: 2})
        lstop.clear()
        lt = threading.Thread(target=second.run, args=(lstop,), daemon=True)
        lt.start()
        assert _wait(lambda: actor.loop.key is not None and actor.loop.key[0] == 2, 60), \
            actor.loop.key
        lt.join(120)
        assert not lt.is_alive()
        assert core.version == 4 and core.updates == 4  # trained on, no deadlock
        # chunks acted with the lost (1, 3) were dropped as stale, never learned from
        lines = read_jsonl(run / "learner.jsonl")
        assert [ln["version"] for ln in lines] == [1, 2, 3, 3, 4]
        assert all(ln["max_lag"] <= cfg.transport.max_policy_lag for ln in lines)
        assert [v for v, _ in list_checkpoints(run)] == [2, 4]
    finally:
        astop.set()
        lstop.set()
        at.join(60)
        lt.join(60)
    assert not at.is_alive()


def test_a_version_number_of_a_new_incarnation_is_evaluated_anew_and_the_old_kept(tmp_path):
    from services.evaluator.store import EvalStore

    store = EvalStore(tmp_path / "eval")
    store.put({"version": 7, "incarnation": 1, "SR": 0.25})
    assert store.has(7) and store.has(7, 1) and not store.has(7, 2)
    store.put({"version": 7, "incarnation": 2, "SR": 0.5})
    again = EvalStore(tmp_path / "eval")
    assert again.get(7)["incarnation"] == 2 and again.has(7, 2) and not again.has(7, 1)
    kept = json.loads((tmp_path / "eval" / "v7.i1.json").read_text())
    assert kept == {"version": 7, "incarnation": 1, "SR": 0.25}


def test_the_ledger_books_gaps_duplicates_drops_and_balances_the_run():
    from common.transport.accounting import Ledger, balance

    sent_chunks = {}

    class C:  # the three fields the ledger reads
        def __init__(self, actor, inc, seq):
            self.actor_id, self.actor_incarnation, self.seq = actor, inc, seq

    ledger = Ledger()
    for seq in (0, 1, 4, 5, 6):  # 2 and 3 lost on the way
        sent_chunks[seq] = C("a0", 7, seq)
        assert ledger.receive(sent_chunks[seq])
    assert not ledger.receive(C("a0", 7, 4))  # a replay
    assert ledger.receive(C("a0", 8, 0))  # the restarted actor: a new stream
    for seq in (0, 1, 4):
        ledger.used(sent_chunks[seq])
    ledger.dropped(sent_chunks[5], "stale")
    rep = ledger.report()
    assert rep["a0@7"] == {"seen_up_to": 7, "received": 5, "used": 3,
                           "dropped": {"stale": 1}, "missing": 2, "pending": 1,
                           "duplicates": 1}
    books = balance(rep, {"a0@7": 9, "a0@8": 1})  # a0@7 sent 2 more the learner never saw
    assert books["balanced"] and books["streams"]["a0@7"]["not_received"] == 2
    assert (books["sent"], books["used"], books["missing"], books["pending"],
            books["not_received"], books["dropped"]) == (10, 3, 2, 2, 2, {"stale": 1})
    assert not balance(rep, {"a0@7": 6})["balanced"]  # fewer sent than seen: unexplained
    assert not balance(rep, {"a0@7": 9})["balanced"]  # a stream whose sender is unknown


def test_a_replayed_chunk_is_a_counted_duplicate(tmp_path):
    cfg = tiny(tmp_path)
    core = LearnerCore(cfg, tmp_path / "run")
    payload = synthetic_chunk(cfg, 0, seq=3).encode(LIMIT)
    assert core.offer(payload) is not None
    assert core.offer(payload) is None and core.rejects["duplicate"] == 1
    stream = core.ledger.report()["x@0"]
    assert (stream["missing"], stream["received"], stream["pending"]) == (3, 1, 1)
