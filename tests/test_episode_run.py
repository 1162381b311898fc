"""The step-at-a-time episode loop: the same episode as ``run_episode``, its hooks and its
protocol; the random-actions floor agent."""

from __future__ import annotations

import pytest

from common.agents.harness import EpisodeRun, run_episode
from common.agents.random_actions import RandomActionsAgent
from common.agents.registry import make_agent
from common.config import load_config
from common.world.sim.actions import Action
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


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_stops_the_run_naming_agent_and_episode(workers):
    """A crash in one job must end the run at once (it used to leave the parent waiting for
    every queued job), keeping the results already handed over."""
    from common.agents.harness import run_many
    from tests.scenes import needs_data

    if needs_data.args[0]:
        pytest.skip(needs_data.kwargs["reason"])
    from common.world.task.episodes import load_episodes
    from tests.test_bench_nav import VAL_STD

    cfg = load_config()
    eps = load_episodes(VAL_STD)[:3]
    seen = []
    with pytest.raises(RuntimeError, match=r"agent no-such-agent on episode .* failed: "
                                           r"ValueError: unknown agent"):
        run_many(["random-actions", "no-such-agent"], cfg, eps,
                 ("r2v", "procthor", "generated"), workers=workers, progress=False,
                 trajectories=False, on_result=seen.append)
    assert all(r.agent == "random-actions" for r in seen)


def test_the_maps_border_is_an_obstacle_to_the_planner():
    import numpy as np

    from common.mapping.channels import NUM_CHANNELS, OBSTACLE

    cfg = load_config()
    agent = make_agent("frontier", cfg, seed=0)
    size = cfg.perception.mapping.map_size_cells
    grid = np.zeros((NUM_CHANNELS, size, size), dtype=np.float32)
    grid[OBSTACLE, 100, 100] = 1.0
    obstacle = agent._obstacles(grid)
    b = 5  # 0.25 m at 5 cm
    assert obstacle[:b].all() and obstacle[-b:].all() and obstacle[:, :b].all()
    assert obstacle[:, -b:].all() and obstacle[100, 100]
    assert obstacle[b:-b, b:-b].sum() == 1


def test_a_house_wider_than_the_map_no_longer_crashes_the_planner():
    """val_std gen_00128:semexp-002 (world 1): the frontier agent walked 12 m from its start,
    off the 24 m map, and the planner raised (the whole bench nav run stopped there)."""
    from tests.scenes import needs_data

    if needs_data.args[0]:
        pytest.skip(needs_data.kwargs["reason"])
    from common.world.catalog import SceneCatalog
    from common.world.sim.env import ObjectNavEnv
    from common.world.task.episodes import load_episodes
    from tests.test_bench_nav import VAL_STD_WORLD1, WORLD1

    cfg = load_config(overrides=[WORLD1])
    ep = next(e for e in load_episodes(VAL_STD_WORLD1)
              if e.episode_id == "gen_00128:semexp-002")
    cat = SceneCatalog(cfg.world, cfg.env.agent)
    env = ObjectNavEnv(cfg, scenes=[cat.load(cat.find(ep.scene))], episodes=[ep])
    r = run_episode(env, make_agent("frontier", cfg, seed=ep.seed), ep, keep_trajectory=False)
    assert r.metrics["steps"] >= 1
