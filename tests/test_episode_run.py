"""The step-at-a-time episode loop: the same episode as ``run_episode``, its hooks and its
protocol; the random-actions floor agent."""

from __future__ import annotations

import pytest

from common.agents.harness import EpisodeRun, run_episode
from common.agents.random_actions import RandomActionsAgent
from common.agents.registry import make_agent
from common.config import load_config
from common.world.actions import Action
from tests.test_env import episode, make


def test_stepwise_run_equals_run_episode_and_times_each_step():
    cfg = load_config()
    env = make()
    ep = episode(env, 1.5, 1.0, 3.0, goal="bed")
    whole = run_episode(env, make_agent("frontier", cfg, seed=ep.seed), ep)
    timings: dict[str, list[float]] = {}
    run = EpisodeRun(env, make_agent("frontier", cfg, seed=ep.seed), ep, timings=timings)
    with pytest.raises(RuntimeError, match="still running"):
        run.result()
    while not run.step():
        pass
    stepped = run.result()
    assert stepped.trajectory == whole.trajectory and stepped.metrics == whole.metrics
    assert stepped.collisions == whole.collisions and stepped.stopped == whole.stopped
    assert len(timings["act"]) == len(timings["env"]) == run.steps == whole.metrics["steps"]
    assert all(t >= 0 for t in timings["env"])
    with pytest.raises(RuntimeError, match="has ended"):
        run.step()


def test_random_actions_are_uniform_seeded_and_stop_early():
    agent = RandomActionsAgent(seed=7)
    agent.reset({}, None)
    first = [agent.act({}, None, False) for _ in range(4000)]
    agent.reset({}, None)
    assert [agent.act({}, None, False) for _ in range(4000)] == first  # same seed, same actions
    for a in Action:  # ~1000 each; 5 standard deviations of a binomial(4000, 1/4) ≈ 137
        assert abs(first.count(a) - 1000) < 140
    env = make()
    r = run_episode(env, RandomActionsAgent(seed=1), episode(env, 1.5, 1.0, 3.0, goal="bed"))
    assert r.stopped and r.metrics["success"] == 0.0  # STOP comes long before the bed


def test_a_long_lived_agents_timings_stay_bounded():
    from common.agents.modular import TIMING_WINDOW

    agent = make_agent("frontier", load_config(), seed=0)
    for _ in range(TIMING_WINDOW + 50):
        agent._time("plan", 0.0)
    assert len(agent.timings["plan"]) == TIMING_WINDOW
    assert agent.stats()["plan_calls"] == TIMING_WINDOW + 50
