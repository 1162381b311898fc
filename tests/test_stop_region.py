"""The STOP region as the planner's target (``common.goals.detection.stop_region``,
``goals.approach_stop_region``): hand-counted cells, a brute-force reference, its agreement
with the STOP rule, and the TV seen on its cabinet that motivated it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.goals.detection import should_stop, stop_region
from common.world.sim.noise import Pose
from tests.scenes import needs_data

RES = 0.05


def test_one_goal_cell_and_a_two_cell_radius_by_hand():
    mask = np.zeros((11, 11), bool)
    mask[5, 5] = True
    got = stop_region(mask, RES, 0.1)  # within 2 cells: itself, 8 along the axes, 4 diagonals
    assert got.sum() == 13 and got[5, 5] and got[5, 7] and got[6, 6] and not got[6, 7]
    assert not stop_region(np.zeros((4, 4), bool), RES, 1.0).any()
    assert stop_region(mask, RES, 0.0).sum() == 1  # the goal cells themselves
    with pytest.raises(ValueError, match="radius"):
        stop_region(mask, RES, -0.1)
    with pytest.raises(ValueError, match="goal_mask"):
        stop_region(np.zeros(5, bool), RES, 0.5)


@settings(max_examples=40, deadline=None)
@given(cells=st.lists(st.tuples(st.integers(0, 29), st.integers(0, 29)), min_size=1, max_size=6),
       radius=st.floats(0.0, 0.8))
def test_matches_brute_force_centre_distances(cells, radius):
    mask = np.zeros((30, 30), bool)
    for r, c in cells:
        mask[r, c] = True
    rr, cc = np.mgrid[0:30, 0:30]
    d = np.min([np.hypot(rr - r, cc - c) for r, c in cells], axis=0) * RES
    clear = np.abs(d - radius) > 1e-5  # cv2 computes in float32: compare away from the edge
    got = stop_region(mask, RES, radius)
    np.testing.assert_array_equal(got[clear], (d <= radius)[clear])


@settings(max_examples=60, deadline=None)
@given(r=st.integers(0, 39), c=st.integers(0, 39), fx=st.floats(0, 0.999),
       fy=st.floats(0, 0.999))
def test_any_point_of_the_agents_target_cells_may_stop(r, c, fx, fy):
    """The agent targets stop_region(mask, success − margin − one cell): from anywhere in such a
    cell the STOP rule holds (a point is at most 0.71 cell from its cell's centre)."""
    mask = np.zeros((40, 40), bool)
    mask[18:22, 17:20] = True
    success, margin = 1.0, 0.25
    target = stop_region(mask, RES, success - margin - RES)
    if target[r, c]:
        pose = Pose((c + fx) * RES, (r + fy) * RES, 0.0)
        assert should_stop(pose, mask, RES, success, margin)


@needs_data
def test_a_tv_seen_on_its_cabinet_is_approached_from_the_near_side():
    """val_std gen_00111:semexp-000 (world 1): the TV stands at the back of a cabinet, its map cells
    reachable only around it. Planning to the goal cells (``approach_stop_region=false``,
    SemExp's target), the agent turns away for a 10 m detour at 1.2 m from the TV and times
    out; planning to the STOP region (the default) it stops at the TV after 25 steps."""
    from common.agents.harness import EpisodeRun
    from common.agents.registry import make_agent
    from common.config import load_config
    from common.world.catalog import SceneCatalog
    from common.world.sim.env import ObjectNavEnv
    from common.world.task.episodes import load_episodes
    from tests.test_bench_nav import VAL_STD_WORLD1, WORLD1

    cfg = load_config(overrides=["goals.approach_stop_region=true", WORLD1])
    (e,) = [e for e in load_episodes(VAL_STD_WORLD1) if e.episode_id == "gen_00111:semexp-000"]
    cat = SceneCatalog(cfg.world, cfg.env.agent)
    env = ObjectNavEnv(cfg, scenes=[cat.load(cat.find(e.scene))], episodes=[e])
    run = EpisodeRun(env, make_agent("ssag", cfg, seed=e.seed), e)
    while not run.step():
        pass
    m = run.result().metrics
    assert m["success"] == 1.0 and m["steps"] <= 40 and math.isfinite(m["spl"])
