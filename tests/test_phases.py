"""``bench phases``: the goal-room mask against the two-room house's known geometry, the phase
of every step on a hand-checked episode, and the summary's shares by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.phases import PHASES, EpisodePhases, goal_room_mask, play, summarise
from common.agents.registry import make_agent
from common.config import load_config
from common.mapping.channels import EXPLORED
from common.mapping.frames import map_from_world
from common.world.sim.noise import Pose
from tests.test_env import QUIET, episode, make


def test_goal_room_mask_is_the_bedroom_in_the_map_frame():
    env = make(QUIET)
    ep = episode(env, 2.0, 2.5, 0.0, goal="bed")
    env.reset(seed=0, options={"episode": ep})
    scene = env.scene
    frame = map_from_world(Pose(2.0, 2.5, 0.0), 480, 0.05)
    mask = goal_room_mask(scene, ep.goal, frame)
    # start at the map centre heading +x (yaw 0): world (x, y) = map (x, y) - centre + start
    rr, cc = np.nonzero(mask)
    xw, yw = frame.map_to_world((cc + 0.5) * 0.05, (rr + 0.5) * 0.05)
    assert np.all((xw >= 5.65 - 1e-6) & (xw < 9.5 + 1e-6) & (yw >= 0.5 - 1e-6)
                  & (yw < 4.5 + 1e-6))
    assert mask.sum() == 80 * 77  # the bedroom's cells, one map cell per world cell


def test_phases_of_an_episode_that_sees_the_bedroom_then_the_bed():
    """Start in the living room facing the open door: the bedroom (with the bed) is in view
    from the first frame, so no step is room-unknown; the phases add up to the steps."""
    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 2.0, 2.5, 0.0, goal="bed")
    res = cfg.perception.mapping.resolution
    min_cells = math.ceil(cfg.perception.segmentation.min_room_area / res ** 2)
    out = play(env, make_agent("frontier", cfg, seed=0), ep, min_cells)
    assert out.success == 1.0
    assert sum(out.steps.values()) == int(env._steps)
    assert out.steps["room-unknown"] == 0 and out.known_at == 1
    assert out.seen_at is not None and out.seen_at > 1
    assert out.steps["goal-seen"] == env._steps - out.seen_at + 1
    assert out.steps["room-known"] == out.seen_at - 1
    assert not out.start_in_goal_room


def test_summary_shares_by_hand():
    a = EpisodePhases("x", "r2v", "e1", {"room-unknown": 10, "room-known": 30, "goal-seen": 20},
                      False, known_at=11, seen_at=41, success=1.0, spl=0.5)
    b = EpisodePhases("x", "r2v", "e2", {"room-unknown": 50, "room-known": 10, "goal-seen": 0},
                      True, known_at=51, seen_at=None, success=0.0, spl=0.0)
    s = summarise([a, b])
    assert set(s["steps"]) == set(PHASES)
    assert s["steps"] == {"room-unknown": 30.0, "room-known": 20.0, "goal-seen": 10.0}
    assert s["room_known_share_of_search"] == round(40 / 100, 3)
    assert s["start_in_goal_room"] == 0.5 and s["sr"] == 0.5 and s["spl"] == 0.25
    assert s["known_to_seen_steps_median"] == 30.0
    assert s["room_known_before_seen"] == 1.0


def test_paired_phase_steps_on_common_episodes():
    from bench.phases import paired_phase_steps

    def row(eid, unknown, known, seen):
        return EpisodePhases("x", "r2v", eid,
                             {"room-unknown": unknown, "room-known": known, "goal-seen": seen})

    base = [row("a", 10, 20, 5), row("b", 30, 0, 10), row("only-base", 99, 99, 99)]
    other = [row("b", 20, 0, 10), row("a", 10, 10, 5)]
    d = paired_phase_steps(base, other)
    assert d["episodes"] == 2
    assert d["room-unknown"]["diff"] == -5.0 and d["room-known"]["diff"] == -5.0
    assert d["goal-seen"] == {"diff": 0.0, "ci": [0.0, 0.0]}
    lo, hi = d["room-unknown"]["ci"]
    assert -10.0 <= lo <= -5.0 <= hi <= 0.0


def test_selection_facts_by_hand():
    """A 4×4-cell map of 2×2 blocks: frontier in blocks (0, 0) and (1, 1), the goal room the
    right half. The semantic expert favours (1, 1), the geometric one (0, 0)."""
    from bench.phases import selection_facts
    from common.goals.poe import GoalSelection

    frontier = np.zeros((4, 4), dtype=bool)
    frontier[0, 0:2] = True  # block (0, 0): two frontier cells
    frontier[3, 3] = True  # block (1, 1): one
    mask = np.zeros((4, 4), dtype=bool)
    mask[:, 2:] = True
    experts = {"policy": np.full((2, 2), 0.25), "semantic": np.array([[0.1, 0.1], [0.1, 1.0]]),
               "geometric": np.array([[0.5, 0.0], [0.0, 0.25]])}
    sel = GoalSelection(distribution=np.full((2, 2), 0.25), block=(1, 1), goal_cell=(3, 3),
                        goal_mask=np.zeros((4, 4), dtype=bool), source="frontier",
                        edges=np.array([0, 2, 4]), experts=experts, frontier=frontier,
                        selectable=np.ones((2, 2), dtype=bool))
    cell_of = {(0, 0): (0, 1), (0, 1): (1, 3), (1, 0): (3, 0), (1, 1): (3, 3)}.get  # rule 6
    f = selection_facts(sel, mask, (0, 0), 1e-3, cell_of)
    assert f == {"selections": 1, "no_frontier": 0, "goal_room_frontier": 1,
                 "chose_goal_room": 1, "semantic_changed": 1, "nosem_goal_room": 0,
                 "chose_given_frontier": 1, "nosem_given_frontier": 0}
    # without a frontier in the goal room, and none at all
    f = selection_facts(sel, np.zeros_like(mask), (0, 0), 1e-3, cell_of)
    assert f["goal_room_frontier"] == 0 and f["chose_given_frontier"] == 0
    empty = GoalSelection(distribution=sel.distribution, block=(0, 1), goal_cell=(1, 3),
                          goal_mask=sel.goal_mask, source="traversable", edges=sel.edges,
                          experts=experts, frontier=np.zeros_like(frontier),
                          selectable=sel.selectable)
    from common.goals.poe import argmax_block_without

    with pytest.raises(ValueError, match="expert: 'distance'"):
        argmax_block_without(sel, "distance", 1e-3, (0, 0))
    assert argmax_block_without(sel, "semantic", 1e-3, (0, 0)) == (0, 0)
    f = selection_facts(empty, mask, (0, 0), 1e-3, cell_of)
    assert f["no_frontier"] == 1 and f["chose_goal_room"] == 1  # its goal cell (1, 3)


def test_phases_count_the_poe_selections_of_an_episode():
    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 2.0, 2.5, math.pi, goal="bed")  # the living room, back to the bedroom
    res = cfg.perception.mapping.resolution
    min_cells = math.ceil(cfg.perception.segmentation.min_room_area / res ** 2)
    agent = make_agent("ssag-prior", cfg, seed=0)
    out = play(env, agent, ep, min_cells)
    n = sum(c["selections"] for c in out.selections.values())
    assert n >= 1 and set(out.selections) <= set(PHASES)
    for c in out.selections.values():
        assert all(0 <= c[k] <= c["selections"] for k in c)
        assert c["chose_given_frontier"] <= c["goal_room_frontier"]
    s = summarise([out])
    assert set(s["selections"]) == {"room-unknown", "room-known"}
    search = out.steps["room-unknown"] + out.steps["room-known"]
    assert 0 <= sum(out.no_frontier_steps.values()) <= search
    assert s["no_frontier_share_of_search"] == round(sum(out.no_frontier_steps.values())
                                                     / search, 3)
    # the flood ratio, by hand from the agent's own retired cells and final map
    explored = agent.perception.map.grid[EXPLORED] > 0.5
    retired = agent.retired if agent.retired is not None else np.zeros_like(explored)
    want = (retired & ~explored).sum() / explored.sum()
    assert out.retired_unexplored_ratio == pytest.approx(want, abs=1e-4)
    assert s["retired_flood_share"] == float(want > 1)
    assert s["retired_unexplored_ratio_median"] == round(out.retired_unexplored_ratio, 3)
