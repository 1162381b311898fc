"""The start's look-around (``goals.look_around_turns``): LEFT turns in place before the first
long-term goal, cut short by a goal on the map, the graph rebuilt on the full view, and a
policy's first decision (and its reward) starting after it."""

from __future__ import annotations

import pytest

from common.agents.harness import EpisodeRun
from common.agents.registry import make_agent
from common.config import load_config
from common.config.base import ConfigError
from common.world.sim.actions import Action
from tests.test_agents import _play_policy_agent
from tests.test_env import QUIET, episode, make

TURNS = ["goals.look_around_turns=10"]


def _run(name: str, over: list[str], x: float, y: float, yaw: float) -> EpisodeRun:
    cfg = load_config(overrides=over)
    env = make(over)
    run = EpisodeRun(env, make_agent(name, cfg), episode(env, x, y, yaw, goal="bed"))
    while not run.step():
        pass
    return run


@pytest.mark.parametrize("name", ["frontier", "ssag"])
def test_the_agent_turns_all_around_in_place_then_finds_the_bed(name):
    """The bed is behind the door: the first 10 actions are LEFT turns on the start cell (no
    path length), then the agent explores, finds the bed and STOPs."""
    run = _run(name, [*QUIET, *TURNS], 1.5, 1.0, 3.0)
    assert run.actions[:10] == [int(Action.LEFT)] * 10
    assert run.actions[10] != int(Action.LEFT) or run.trajectory[12] != run.trajectory[0]
    assert len(set(run.trajectory[:11])) == 1  # turning in place
    r = run.result()
    assert r.stopped and r.metrics["success"] == 1.0, r.metrics


def test_the_graph_is_rebuilt_on_the_full_view_before_the_first_goal():
    cfg = load_config(overrides=[*QUIET, *TURNS])
    env = make([*QUIET, *TURNS])
    agent = make_agent("ssag", cfg)
    run = EpisodeRun(env, agent, episode(env, 1.5, 1.0, 3.0, goal="bed"))
    for _ in range(10):
        run.step()
        assert agent.perception.graph_updates == 1 and agent.ltg is None  # the reset's only
    run.step()
    assert agent.perception.graph_updates == 2 and agent.ltg is not None
    assert not agent.looking_around


def test_a_goal_in_view_ends_the_look_around_at_once():
    """Facing the bed from 1.3 m: no look-around turn; the agent approaches and STOPs."""
    run = _run("ssag", [*QUIET, *TURNS], 6.2, 2.5, 0.0)
    assert run.actions[0] != int(Action.LEFT)
    r = run.result()
    assert r.stopped and r.metrics["success"] == 1.0 and r.metrics["steps"] < 10


def test_off_by_zero_plays_as_before():
    base = _run("frontier", list(QUIET), 1.5, 1.0, 3.0)
    off = _run("frontier", [*QUIET, "goals.look_around_turns=0"], 1.5, 1.0, 3.0)
    assert base.actions == off.actions and base.trajectory == off.trajectory


def test_the_policys_first_decision_follows_the_turns_and_their_reward_is_nobodys():
    """With only the time term of Eq. (10), the decisions' rewards sum to −0.01 per step after
    the 10 turns: the look-around is no decision's consequence."""
    over = ["env.task.max_steps=40", "reward.distance_coef=0", "reward.coverage_coef=0",
            "reward.use_room_reward=false", *TURNS]
    agent, _, actions = _play_policy_agent(record=True, sample=True, overrides=over)
    assert actions[:10] == [int(Action.LEFT)] * 10
    ds = agent.decisions
    assert ds and ds[0].start and not any(d.start for d in ds[1:])
    assert sum(d.reward for d in ds) == pytest.approx(-0.01 * (len(actions) - 10), abs=1e-6)


def test_a_negative_or_huge_count_is_refused_naming_the_field():
    for bad in ("-1", "37"):
        with pytest.raises(ConfigError, match="look_around_turns"):
            load_config(overrides=[f"goals.look_around_turns={bad}"])
