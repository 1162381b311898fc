"""One episode loop (issue 12): the actor's in-process loop and the benchmark's
``run_episode`` play the same seeded episode alike: the same env actions, true poses and policy
decisions, and the same SR, SPL and DTS."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from common.agents.harness import run_episode
from common.agents.policy_agent import PolicyAgent
from common.config import load_config
from common.policy.network import PolicyNetwork
from common.ssag.cooccurrence import load_cooccurrence
from common.transport.messages import Weights
from common.world.sim.env import ObjectNavEnv
from services.actor.actor import ActorLoop
from tests.scenes import two_room_house
from tests.test_env import episode
from tests.test_services import TINY


def recorded(env: ObjectNavEnv) -> list:
    """Wrap ``env.step`` to log (action, true pose) per step and the end's metrics."""
    log: list = []
    real = env.step

    def step(action):
        obs, reward, terminated, truncated, info = real(action)
        log.append((int(action), tuple(info["pose"])))
        if terminated or truncated:
            log.append(dict(info["metrics"]))
        return obs, reward, terminated, truncated, info

    env.step = step
    return log


def decisions_of(agent: PolicyAgent) -> list[int]:
    """Wrap the agent's policy decision to log each chosen goal-grid block."""
    out: list[int] = []
    real = agent._decide

    def decide(truth):
        cell = real(truth)
        out.append(agent.last_decision.action)
        return cell

    agent._decide = decide
    return out


@pytest.mark.parametrize("start", [(1.5, 1.0, 3.0), (6.4, 3.9, 0.0)])
def test_the_actor_and_the_benchmark_play_one_episode_alike(tmp_path, start):
    cfg = load_config(overrides=[*TINY, f"services.runs_dir={tmp_path}",
                                 "env.task.max_steps=60"])
    seed = 5
    probe = ObjectNavEnv(cfg, scenes=[two_room_house()], split="test")
    ep = episode(probe, *start, goal="couch")
    ep = type(ep)(**{**ep.__dict__, "seed": seed})
    torch.manual_seed(0)  # one random policy, sampled: decisions vary along the episode
    net = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
    state = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}

    bench_env = ObjectNavEnv(cfg, scenes=[two_room_house()], episodes=[ep])
    bench_log = recorded(bench_env)
    agent = PolicyAgent(cfg, load_cooccurrence(), network=net, seed=seed, sample=True)
    bench_decisions = decisions_of(agent)
    result = run_episode(bench_env, agent, ep)

    actor_env = ObjectNavEnv(cfg, scenes=[two_room_house()], episodes=[ep])
    actor_log = recorded(actor_env)
    loop = ActorLoop(cfg, "a0", [actor_env], seed=seed)
    assert loop.offer_weights(Weights.from_state(0, state, incarnation=1))
    chunks = []
    while loop.totals.episodes == 0:
        chunks += loop.step()
    for _ in range(200):  # the next episode's decisions close the last chunk
        if sum(len(c.actions) for c in chunks) >= len(bench_decisions):
            break
        chunks += loop.step()

    first = next(i for i, x in enumerate(actor_log) if isinstance(x, dict)) + 1
    assert len(bench_log) > 3 and isinstance(bench_log[-1], dict)
    assert actor_log[:first] == bench_log  # same actions, true poses and final metrics
    metrics = bench_log[-1]
    assert metrics == result.metrics
    record = loop.episodes[0]
    assert (record.success, record.spl, record.steps) == (
        result.metrics["success"], result.metrics["spl"], int(result.metrics["steps"]))
    assert np.isfinite(metrics["dts"])
    acted = [int(a) for c in chunks for a in c.actions]
    assert len(bench_decisions) >= 2
    assert acted[:len(bench_decisions)] == bench_decisions
    assert chunks[0].starts[0] and any(c.dones.any() for c in chunks)


def test_training_actor_envs_render_no_colour_and_play_the_same_steps():
    """The actor's train envs skip the colour image (nothing it runs reads obs['rgb']); the
    depth, instance image and poses of a seeded episode are those of an env that renders it."""
    import numpy as np

    from common.config import load_config
    from common.world.catalog import SceneCatalog
    from common.world.sim.env import ObjectNavEnv
    from services.actor.actor import train_envs

    cfg = load_config()
    (env,) = train_envs(cfg, 1, 0)
    assert env.env_config.render_rgb is False and cfg.env.render_rgb is True
    full = ObjectNavEnv(cfg, catalog=SceneCatalog(cfg.world, cfg.env.agent), split="train")
    a, _ = env.reset(seed=5)
    b, _ = full.reset(seed=5)
    for action in (1, 2, 1, 3, 1):
        assert not a["rgb"].any() and b["rgb"].any()
        np.testing.assert_array_equal(a["depth"], b["depth"])
        np.testing.assert_array_equal(a["semantic"], b["semantic"])
        a, *_ = env.step(action)
        b, *_ = full.step(action)
