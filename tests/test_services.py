"""The actor / learner services (issue 5): chunks, versioned weights, checkpoints, resume, and
rejected messages, on the two-room test house with a tiny policy.

The end-to-end tests run the real services in one process (``deploy/local_all.py
--in-process``: threads, one Zenoh session each, loopback)."""

from __future__ import annotations

import hashlib
import threading

import msgpack
import numpy as np
import pytest
import torch

from common.categories import room_index
from common.config import ConfigError, load_config
from common.policy.actions import action_distribution
from common.policy.observation import collate
from common.transport.codec import encode_array, quantise_map
from common.transport.keys import RunKeys
from common.transport.messages import TrajectoryChunk, Weights, pack_graphs
from common.world.sim.env import ObjectNavEnv
from deploy.local_all import run_local
from services.actor.actor import ActorLoop
from services.learner.checkpoints import list_checkpoints, read_checkpoint
from services.learner.learner import LearnerCore, chunk_observations, rollout_from_chunks
from services.learner.service import LearnerService
from services.runtime import read_jsonl
from tests.polling import wait_until
from tests.scenes import two_room_house

TINY = [
    "env.task.max_steps=40", "env.sensor.width=160", "env.sensor.height=120",
    "perception.graph_interval=5", "perception.mapping.map_size_cells=240",
    "policy.map_input_size=24", "policy.local_crop=48", "policy.cnn_channels=[8,8]",
    "policy.hidden_size=16", "policy.cnn_features=16", "goals.goal_grid_size=6",
    "reasoning.hidden_size=8", "reasoning.heads=1",
    "services.chunk_length=2", "services.batch_chunks=2", "ppo.num_minibatches=1",
    "services.checkpoint_every=1", "services.envs_per_actor=1",
]
ROOM_TYPES = {-1, room_index("living room"), room_index("bedroom")}


def tiny(tmp_path, *extra: str):
    return load_config(overrides=[*TINY, f"services.runs_dir={tmp_path}", *extra])


def house_envs(config, count: int, seed: int) -> list[ObjectNavEnv]:
    return [ObjectNavEnv(config, scenes=[two_room_house()], split="test") for _ in range(count)]


def replay(core_or_model, chunk: TrajectoryChunk):
    """Run the network over a chunk from its hidden state: (log-probs, values, last hidden)."""
    model = getattr(core_or_model, "model", core_or_model).eval()  # dropout off, as acting
    obs = chunk_observations(chunk)
    with torch.no_grad():
        out = model.forward_sequence(collate(obs), torch.from_numpy(chunk.hidden)[None],
                                     torch.from_numpy(chunk.starts).float()[:, None])
        dist = action_distribution(out.logits, torch.from_numpy(chunk.log_priors))
        return (dist.log_prob(torch.from_numpy(chunk.actions)).numpy(), out.value.numpy(),
                out.hidden[0].numpy())


def synthetic_chunk(config, version: int, steps: int | None = None, seq: int = 0,
                    seed: int = 0, incarnation: int = 1) -> TrajectoryChunk:
    """A chunk of the shapes the tiny learner expects (random content), acted with version
    ``(incarnation, version)`` (1: a learner's first start in its run folder)."""
    rng = np.random.default_rng(seed)
    t = steps or config.services.chunk_length
    k, g = config.policy.map_input_size, config.goals.goal_grid_size
    graphs = [(rng.random((2, 31), dtype=np.float32), np.array([[0], [1]]),
               rng.random((1, 8), dtype=np.float32)) for _ in range(t)]
    nodes, noff, ei, ef, eoff = pack_graphs(graphs)
    return TrajectoryChunk(
        actor_id="x", policy_version=version, env_steps=5 * t, seq=seq,
        maps=quantise_map(rng.random((t, 38, k, k))), node_features=nodes, node_offsets=noff,
        edge_index=ei, edge_features=ef, edge_offsets=eoff,
        goal_category=rng.integers(0, 6, t), pose=rng.random((t, 4), dtype=np.float32),
        actions=rng.integers(0, g * g, t), log_probs=np.full(t, -np.log(g * g), np.float32),
        values=np.zeros(t, np.float32), rewards=rng.random(t, dtype=np.float32),
        dones=np.zeros(t, bool), starts=np.zeros(t, bool),
        log_priors=np.zeros((t, g * g), np.float32), node_labels=rng.integers(-1, 7, 2 * t),
        hidden=np.zeros(config.policy.hidden_size, np.float32),
        critic_inputs=np.zeros((t, 3), np.float32), policy_incarnation=incarnation)


def _wait(cond, timeout: float) -> bool:
    return wait_until(cond, timeout, step=0.02)


# --------------------------------------------------------------------------------------------
# The pure loops
# --------------------------------------------------------------------------------------------


def test_actor_chunks_continue_each_other_and_carry_their_version(tmp_path):
    """Consecutive chunks of one env join up exactly (bootstrap value = the next chunk's first
    value, hidden = the GRU state after the previous chunk, starts follow dones); each chunk
    replays to its recorded log-probs under the weights of the version it is tagged with,
    also across a weight swap; the learner's rollout buffer rebuilds the same decisions."""
    cfg = tiny(tmp_path, "ppo.lr=0.01")  # a large step: versions 0 and 1 act differently
    core = LearnerCore(cfg, tmp_path / "run")
    loop = ActorLoop(cfg, "a0", house_envs(cfg, 1, 0), seed=3)
    with pytest.raises(RuntimeError, match="weights"):
        loop.step()
    w0 = core.weights()
    assert loop.offer_weights(w0) and not loop.offer_weights(w0)
    chunks: list[TrajectoryChunk] = []
    while len(chunks) < 4:
        chunks += loop.step()
    # new weights (a real PPO update on the first two chunks) arrive mid-rollout
    for c in chunks[:2]:
        assert core.offer(c.encode(cfg.transport.max_message_bytes)) is not None
    core.update()
    w1 = core.weights()
    assert w1.version == 1 and w1.content_hash != w0.content_hash
    assert loop.offer_weights(Weights.decode(w1.encode(1 << 26), 1 << 26))
    while len(chunks) < 9:
        chunks += loop.step()
    versions = [c.policy_version for c in chunks]
    assert versions[:4] == [0] * 4 and versions[-1] == 1
    assert versions == sorted(versions)  # one swap, at a chunk boundary
    assert [c.seq for c in chunks] == list(range(len(chunks)))
    assert sum(c.env_steps for c in chunks) <= loop.env_steps
    first = LearnerCore(cfg, tmp_path / "r0").model  # seeded: the same initial weights
    first.load_state_dict({k: torch.from_numpy(v) for k, v in w0.state.items()})
    models = {0: first, 1: core.model}
    for k, c in enumerate(chunks):
        assert c.steps == 2 and c.log_priors.shape == (2, 36) and (c.actions < 36).all()
        assert set(c.node_labels.tolist()) <= ROOM_TYPES
        logp, values, h_end = replay(models[c.policy_version], c)
        np.testing.assert_allclose(logp, c.log_probs, atol=1e-4)
        np.testing.assert_allclose(values, c.values, atol=1e-4)
        _, other_values, _ = replay(models[1 - c.policy_version], c)
        assert np.abs(other_values - c.values).max() > 1e-2  # the tag is not arbitrary
        if k + 1 < len(chunks):
            nxt = chunks[k + 1]
            assert bool(nxt.starts[0]) == bool(c.dones[-1])
            if not c.dones[-1]:
                assert c.next_value == pytest.approx(float(nxt.values[0]), abs=1e-6)
                if nxt.policy_version == c.policy_version:
                    np.testing.assert_allclose(h_end, nxt.hidden, atol=1e-5)
            else:
                assert c.next_value == 0.0
    assert any(len(c.node_labels) for c in chunks)  # the graph grew rooms
    # a learner restarted from an older checkpoint re-publishes a lower version of a higher
    # incarnation: actors follow it; a late reply of old weights is ignored, and so is a
    # sender's clock (issue 11: created = 1e300 pinned an actor)
    assert not loop.offer_weights(w0)
    assert not loop.offer_weights(Weights.from_state(0, w0.state, created=1e300,
                                                     incarnation=w1.incarnation))
    restarted = Weights.from_state(0, w0.state, incarnation=w1.incarnation + 1)
    assert loop.offer_weights(restarted) and loop.version == 0
    assert loop.key == (w1.incarnation + 1, 0)
    assert not loop.offer_weights(w1)
    # the learner's buffer holds the same decisions, one chunk per column
    buf = rollout_from_chunks(chunks[-2:], 36, 16, 0.99, 0.95)
    assert torch.equal(buf.actions[:, 1], torch.from_numpy(chunks[-1].actions))
    assert torch.equal(buf.log_priors[:, 0], torch.from_numpy(chunks[-2].log_priors))


def test_actor_keeps_a_bounded_episode_history_and_exact_totals(tmp_path):
    """Beyond ``services.episode_history`` finished episodes the loop keeps only the newest,
    while its totals, the service's stats and the episode log count every one (tallied here
    from the environment's own terminal steps)."""
    from services.actor.service import ActorService

    cfg = tiny(tmp_path, "env.task.max_steps=4", "services.episode_history=2")
    service = ActorService(cfg, "a0", env_factory=house_envs, seed=1)
    env = service.loop.slots[0].env
    env_step = env.step
    ended: list[tuple[str, float]] = []

    def tallied_step(action):
        obs, reward, terminated, truncated, info = env_step(action)
        if terminated or truncated:
            if len(ended) % 2:  # mark every second episode a success: totals must see it
                info["metrics"] = {**info["metrics"], "success": 1.0}
            ended.append((str(info["goal_name"]), float(info["metrics"]["success"])))
        return obs, reward, terminated, truncated, info

    env.step = tallied_step
    loop = service.loop
    assert loop.offer_weights(LearnerCore(cfg, tmp_path / "learner").weights())
    while len(ended) < 5:
        loop.step()
        service.record_episodes()
        assert len(loop.episodes) <= 2
    wins = sum(success > 0.5 for _, success in ended)
    assert wins == 2 and len(loop.episodes) == 2
    assert (loop.totals.episodes, loop.totals.successes) == (5, wins)
    assert (service.stats.episodes, service.stats.successes) == (5, wins)
    assert [(e.goal, e.success) for e in loop.episodes] == ended[-2:]
    logged = read_jsonl(service.log_path)
    assert [(e["goal"], e["success"]) for e in logged] == ended
    assert loop.episodes_since(5) == [] and loop.episodes_since(4) == [loop.episodes[-1]]
    with pytest.raises(ValueError, match="not all kept"):
        loop.episodes_since(2)
    with pytest.raises(ConfigError, match="episode_history"):
        tiny(tmp_path, "services.envs_per_actor=3", "services.episode_history=2")


def test_batch_geometry_is_checked_naming_both_fields(tmp_path):
    cfg = tiny(tmp_path, "services.batch_chunks=3", "ppo.num_minibatches=2")
    with pytest.raises(ConfigError, match="ppo.num_minibatches.*services.batch_chunks"):
        LearnerCore(cfg, tmp_path)


def test_learner_device_cuda_without_a_gpu_fails_at_start_naming_the_field(tmp_path,
                                                                           monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    cfg = tiny(tmp_path, "services.learner_device=cuda")
    with pytest.raises(ConfigError, match="services.learner_device"):
        LearnerCore(cfg, tmp_path / "run")
    assert not (tmp_path / "run" / "checkpoints").exists()  # nothing written
    with pytest.raises(ConfigError, match="learner_device"):
        tiny(tmp_path, "services.learner_device=tpu")
    core = LearnerCore(tiny(tmp_path), tmp_path / "cpu")  # the default: the CPU
    assert core.device.type == "cpu"
    assert all(p.device.type == "cpu" for p in core.model.parameters())
    assert all(isinstance(v, np.ndarray) for v in core.weights().state.values())  # CPU


# --------------------------------------------------------------------------------------------
# The services over Zenoh
# --------------------------------------------------------------------------------------------


@pytest.mark.timeout(120)
def test_in_process_run_actor_learner_weights_checkpoint_and_resume(tmp_path):
    """actor → learner (chunks) → weights → actor (acts with version >= 1) → checkpoint
    notice (hash of the file); then a resumed learner continues every counter."""
    cfg = tiny(tmp_path, "transport.run_id=e2e", "services.keep_checkpoints=10")
    res = run_local(cfg, 1, in_process=True, max_updates=4, evaluator=False,
                    env_factory=house_envs, progress_bar=False)
    learner, actor = res.services[0], res.services[1]
    core = learner.core
    st = res.status
    assert st["updates"] == 4 and st["version"] == 4 and core.version == 4
    assert st["chunks"] == 8 and st["accepted"] >= 8
    # the only drops allowed are chunks older than max_policy_lag (the actor runs ahead)
    assert all(v == 0 for k, v in st.items() if k.startswith("reject_") and k != "reject_stale")
    # actor side: it applied learner weights beyond version 0 and its network IS that version
    assert actor.stats.weights_applied >= 2 and actor.stats.version >= 1
    acting = actor.loop.slots[0].agent
    files = dict(list_checkpoints(res.run_dir))
    assert set(files) == {1, 2, 3, 4}  # one per update
    ref = LearnerCore(cfg, tmp_path / "scratch").model
    read_checkpoint(files[acting.version], ref, None)
    for k, v in ref.state_dict().items():
        assert torch.equal(v, acting.network.state_dict()[k]), k
    # learner side: chunks of version >= 1 (acted with published weights) were learned from
    lines = read_jsonl(res.run_dir / "learner.jsonl")
    assert [ln["version"] for ln in lines] == [1, 2, 3, 4]
    assert max(max(ln["chunk_versions"]) for ln in lines) >= 1
    assert all(ln["max_lag"] <= cfg.transport.max_policy_lag for ln in lines)
    # the same numbers in the run's TensorBoard event file, stepped by env steps
    from common.eventfile import read_scalars

    (events,) = (res.run_dir / "tb").glob("events.out.tfevents.*")
    kl = [(step, v) for step, tag, v in read_scalars(events) if tag == "learner/approx_kl"]
    assert [s for s, _ in kl] == [ln["env_steps"] for ln in lines]
    assert [v for _, v in kl] == pytest.approx([ln["approx_kl"] for ln in lines], rel=1e-6)
    # checkpoint notices crossed Zenoh and name the files by their SHA-256
    assert [n.version for n in res.notices] == [1, 2, 3, 4]
    last = res.notices[-1]
    assert hashlib.sha256(open(last.path, "rb").read()).hexdigest() == last.content_hash
    assert last.counters["updates"] == 4 and last.counters["env_steps"] == core.env_steps > 0
    assert (res.run_dir / "learning_curve.png").stat().st_size > 1000
    # every chunk the actor sent is accounted for (issue 11): used, dropped, missing, pending
    # at the learner or sent after the learner's last one
    import json

    books = json.loads((res.run_dir / "summary.json").read_text())["accounting"]
    assert books["balanced"], books
    assert books["sent"] == actor.stats.chunks > 0 and books["used"] == 8
    assert books["sent"] == (books["used"] + sum(books["dropped"].values()) + books["missing"]
                             + books["pending"] + books["not_received"])

    # resume: counters continue; Adam's step count is updates × epochs × minibatches
    resumed = LearnerCore(cfg, res.run_dir, resume=True)
    assert (resumed.version, resumed.updates, resumed.env_steps, resumed.samples) == \
        (4, 4, core.env_steps, core.samples)
    adam = resumed.trainer.optimizer.state_dict()["state"]
    assert int(next(iter(adam.values()))["step"]) == 4 * cfg.ppo.epochs
    res2 = run_local(cfg, 1, in_process=True, resume=True, max_updates=1, evaluator=False,
                     env_factory=house_envs, progress_bar=False)
    assert (res2.status["version"], res2.status["updates"]) == (5, 5)
    assert res2.status["env_steps"] > core.env_steps
    assert [n.version for n in res2.notices] == [5]


def test_checkpoints_keep_the_newest_and_load_weights_only(tmp_path):
    from services.learner.checkpoints import file_sha256, newest_checkpoint, write_checkpoint

    model = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(model.parameters())
    for v in (1, 2, 3):
        path, digest = write_checkpoint(tmp_path, v, model, opt, {"version": v, "updates": v,
                                                                  "env_steps": 10 * v}, keep=2)
        assert digest == hashlib.sha256(path.read_bytes()).hexdigest() == file_sha256(path)
    assert [v for v, _ in list_checkpoints(tmp_path)] == [2, 3]
    assert newest_checkpoint(tmp_path) == path
    assert read_checkpoint(path, torch.nn.Linear(3, 2), None)["env_steps"] == 30
    with pytest.raises(ValueError, match="env_steps"):
        write_checkpoint(tmp_path, 4, model, opt, {"version": 4, "updates": 4}, keep=2)
        read_checkpoint(newest_checkpoint(tmp_path), model, None)
    with pytest.raises(ValueError, match="do not fit"):
        read_checkpoint(path, torch.nn.Linear(4, 2), None)


@pytest.mark.timeout(90)
def test_learner_counts_bad_chunks_and_keeps_learning(tmp_path):
    """Garbage, oversized, wrong-schema, wrong-version, future, misshapen and stale payloads
    sent over Zenoh are counted by reason; the learner still updates on the good ones. The
    learner runs as a Zenoh router and the sender as its client (deploy/*.toml's topology)."""
    from common.transport.session import open_session

    cfg = tiny(tmp_path, "transport.run_id=bad", "transport.max_message_bytes=300000",
               "transport.max_policy_lag=0", 'transport.mode="router"')
    learner = LearnerService(cfg)
    stop = threading.Event()
    th = threading.Thread(target=learner.run, args=(stop,), daemon=True)
    th.start()
    try:
        assert learner.ready.wait(30)
        keys = RunKeys("bad")
        sender_cfg = cfg.transport.model_copy(update={
            "mode": "client", "listen": (), "connect": tuple(learner.locators)})
        with open_session(sender_cfg) as s:
            pub = s.publisher(keys.traj("x"))
            assert pub.wait_matched(10)
            core = learner.core
            # probes (a bad value, the one reason not tested below) until one arrives: a put
            # right after matching may be lost (Publisher.put_until)
            probe = msgpack.unpackb(synthetic_chunk(cfg, 0).encode(1 << 26), raw=False)
            probe["body"]["goal_category"] = encode_array(np.full(2, 99))  # no such goal
            probe = msgpack.packb(probe, use_bin_type=True)
            assert pub.put_until(probe, lambda: core.rejects["bad_value"] > 0, 20)
            good = synthetic_chunk(cfg, 0).encode(1 << 26)
            env = msgpack.unpackb(good, raw=False)
            env["version"] = 1
            bad = [b"\x93not a chunk", b"\x00" * 310_000,
                   Weights.from_state(0, {"w": np.zeros(3, np.float32)}).encode(1 << 20),
                   msgpack.packb(env, use_bin_type=True),
                   synthetic_chunk(cfg, 7, seq=10).encode(1 << 26),
                   synthetic_chunk(cfg, 0, steps=3, seq=11).encode(1 << 26)]
            for p in bad:
                pub.put(p)
            probes = lambda: core.rejects["bad_value"]  # noqa: E731 - late ones still count
            assert _wait(lambda: core.rejects.total - probes() == 6, 20), core.rejects.as_dict()
            assert core.version == 0 and th.is_alive()
            pub.put(synthetic_chunk(cfg, 0, seq=20).encode(1 << 26))
            pub.put(synthetic_chunk(cfg, 0, seq=21, seed=1).encode(1 << 26))
            assert _wait(lambda: core.version == 1, 30)
            pub.put(synthetic_chunk(cfg, 0, seq=22, seed=2).encode(1 << 26))  # lag 1 > 0
            assert _wait(lambda: core.rejects["stale"] == 1, 20)
        counts = core.rejects.as_dict()
        assert counts == {**dict.fromkeys(counts, 0), "malformed": 1, "oversized": 1,
                          "wrong_schema": 1, "wrong_version": 1, "future": 1, "bad_shape": 1,
                          "stale": 1, "bad_value": probes()}
        assert core.filter.accepted == 2 and th.is_alive()
    finally:
        stop.set()
        th.join(30)
    assert not th.is_alive()


@pytest.mark.parametrize("name", ["learner", "actor", "evaluator"])
def test_deploy_configs_are_valid_and_agree(name):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "deploy"
    cfg = load_config(root / f"{name}.toml")
    learner = load_config(root / "learner.toml")
    assert cfg.transport.run_id == learner.transport.run_id
    assert cfg.services.chunk_length == learner.services.chunk_length
    assert cfg.transport.mode == ("router" if name == "learner" else "client")
