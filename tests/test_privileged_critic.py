"""The privileged critic (``PolicyConfig.privileged_critic``, an asymmetric actor-critic):
hand-computed inputs, a term that starts at zero and never reaches the actor, chunks whose
recorded values the learner recomputes exactly, checkpoints that load across critics, and a
critic warm-up that trains the term while the actor stays put."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from common.policy.network import PolicyNetwork
from common.policy.observation import collate, critic_features
from common.policy.ppo import load_policy, save_policy
from services.actor.actor import ActorLoop
from services.learner.learner import LearnerCore, chunk_observations
from tests.test_services import house_envs, replay, tiny

PRIVILEGED = "policy.privileged_critic=true"


def test_critic_features_hand_values():
    np.testing.assert_array_equal(critic_features(5.0, 100, 500), np.float32([0.5, 1.0, 0.8]))
    np.testing.assert_array_equal(critic_features(45.0, 0, 500), np.float32([3.0, 1.0, 1.0]))
    np.testing.assert_array_equal(critic_features(math.inf, 600, 500), np.float32([0, 0, 0]))
    np.testing.assert_array_equal(critic_features(math.nan, 250, 500), np.float32([0, 0, 0.5]))
    with pytest.raises(ValueError, match="max_steps"):
        critic_features(1.0, 0, 0)


def _networks(tmp_path):
    plain, priv = tiny(tmp_path), tiny(tmp_path, PRIVILEGED)
    nets = []
    for cfg in (plain, priv):
        torch.manual_seed(7)
        nets.append(PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size).eval())
    return priv, nets


def _observations(tmp_path, cfg, count: int = 3):
    loop = ActorLoop(cfg, "a0", house_envs(cfg, 1, 0), seed=1)
    loop.offer_weights(LearnerCore(cfg, tmp_path / "w").weights())
    chunks = []
    while len(chunks) < 1:
        chunks += loop.step()
    return chunk_observations(chunks[0])[:count]


def test_the_term_starts_at_zero_and_never_reaches_the_actor(tmp_path):
    cfg, (plain, priv) = _networks(tmp_path)
    obs = _observations(tmp_path, cfg)
    batch = collate(obs)
    assert batch.critic is not None and batch.critic.shape == (len(obs), 3)
    h0, starts = plain.initial_hidden(1), torch.ones(len(obs), 1)
    with torch.no_grad():
        a = plain.forward_sequence(batch, h0, starts)
        b = priv.forward_sequence(batch, h0, starts)
        torch.testing.assert_close(a.logits, b.logits, rtol=0, atol=0)
        torch.testing.assert_close(a.value, b.value, rtol=0, atol=0)  # zero at init
        priv.critic_privileged[-1].weight.fill_(0.5)
        c = priv.forward_sequence(batch, h0, starts)
        shifted = collate([type(o)(o.maps, o.goal, o.pose, o.graph, o.critic + 0.25)
                           for o in obs])
        d = priv.forward_sequence(shifted, h0, starts)
        no_inputs = collate([type(o)(o.maps, o.goal, o.pose, o.graph) for o in obs])
        e = priv.forward_sequence(no_inputs, h0, starts)
    torch.testing.assert_close(c.logits, a.logits, rtol=0, atol=0)  # the actor never sees it
    torch.testing.assert_close(d.logits, a.logits, rtol=0, atol=0)
    assert (c.value - a.value).abs().min() > 0 and (d.value - c.value).abs().min() > 0
    assert no_inputs.critic is None
    zeros = priv.critic_privileged(torch.zeros(1, 3))[0, 0]
    torch.testing.assert_close(e.value, a.value + zeros)


def test_actor_chunks_carry_the_inputs_and_replay_to_their_values(tmp_path):
    """The decisions' critic inputs are the env's truth at the decision (finite distance in
    the connected test house, a full step budget at an episode's first decision, less
    later), and the learner's network recomputes the recorded values from them."""
    cfg = tiny(tmp_path, PRIVILEGED)
    core = LearnerCore(cfg, tmp_path / "run")
    with torch.no_grad():
        core.model.critic_privileged[-1].weight.fill_(0.5)  # a term that matters
    loop = ActorLoop(cfg, "a0", house_envs(cfg, 1, 0), seed=3)
    loop.offer_weights(core.weights())
    chunks = []
    while len(chunks) < 6:
        chunks += loop.step()
    max_steps = cfg.env.task.max_steps
    for c in chunks:
        ci = c.critic_inputs
        assert (ci[:, 1] == 1.0).all() and (ci[:, 0] > 0).all() and (ci[:, 0] <= 3).all()
        for t in range(c.steps):
            left = ci[t, 2] * max_steps
            assert abs(left - round(left)) < 1e-3  # a whole number of steps left
            if c.starts[t]:
                assert ci[t, 2] == 1.0
            elif t > 0:
                assert ci[t, 2] < ci[t - 1, 2]
        _, values, _ = replay(core, c)
        np.testing.assert_allclose(values, c.values, atol=1e-5)
    with torch.no_grad():
        core.model.critic_privileged[-1].weight.zero_()
    _, other, _ = replay(core, chunks[0])
    assert np.abs(other - chunks[0].values).max() > 1e-3  # the values did use the inputs


def test_checkpoints_load_across_critics(tmp_path):
    _, (plain, priv) = _networks(tmp_path)
    with torch.no_grad():
        for p in plain.parameters():
            p.add_(0.01)
    save_policy(tmp_path / "plain.pt", plain)
    torch.manual_seed(3)
    cfg = tiny(tmp_path, PRIVILEGED)
    fresh = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
    term = {k: v.clone() for k, v in fresh.critic_privileged.state_dict().items()}
    load_policy(tmp_path / "plain.pt", fresh)  # a warm start: the term keeps its zero start
    for k, v in fresh.critic_privileged.state_dict().items():
        torch.testing.assert_close(v, term[k], rtol=0, atol=0)
    assert float(fresh.critic_privileged[-1].weight.detach().abs().sum()) == 0.0
    torch.testing.assert_close(fresh.actor.weight, plain.actor.weight, rtol=0, atol=0)
    save_policy(tmp_path / "priv.pt", fresh)
    load_policy(tmp_path / "priv.pt", priv)
    back = PolicyNetwork(plain.config, tiny(tmp_path).reasoning, plain.goal_grid_size)
    load_policy(tmp_path / "priv.pt", back)  # acting without the term
    torch.testing.assert_close(back.critic.weight, plain.critic.weight, rtol=0, atol=0)


def test_critic_warmup_trains_the_term_and_leaves_the_actor(tmp_path):
    cfg = tiny(tmp_path, PRIVILEGED, "ppo.critic_warmup_updates=1", "ppo.lr=0.01")
    core = LearnerCore(cfg, tmp_path / "run")
    loop = ActorLoop(cfg, "a0", house_envs(cfg, 1, 0), seed=5)
    loop.offer_weights(core.weights())
    chunks = []
    while len(chunks) < cfg.services.batch_chunks:
        chunks += loop.step()
    before = {k: v.clone() for k, v in core.model.state_dict().items()}
    for c in chunks[:cfg.services.batch_chunks]:
        assert core.offer(c.encode(cfg.transport.max_message_bytes)) is not None
    result = core.update()
    assert result is not None and result.stats["warmup"] == 1.0
    after = core.model.state_dict()
    changed = {k for k in after if not torch.equal(after[k], before[k])}
    assert any(k.startswith("critic_privileged.") for k in changed)
    assert changed <= {k for k in after if k.startswith(("critic.", "critic_privileged."))}
