"""Straight motion on the navigable grid (``common.world.task.motion``) and the redraw of
immobile episode starts (``common.world.task.episodes.draw_start``), on hand-built grids whose
answers follow from the geometry, and on the shipped episode sets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.world.task.episodes import MAX_START_DRAWS, draw_start
from common.world.task.motion import can_move, segment_navigable
from tests.scenes import needs_data

RES = 0.05


def _strip_with_a_lone_cell() -> np.ndarray:
    """A navigable strip one cell wide (row 10, columns 10..39) and one navigable cell above
    its left end (row 9, column 10): the layout of the immobile val_std start."""
    nav = np.zeros((20, 50), bool)
    nav[10, 10:40] = True
    nav[9, 10] = True
    return nav


def _centre(r: int, c: int) -> tuple[float, float]:
    return (c + 0.5) * RES, (r + 0.5) * RES


def test_a_move_along_a_one_cell_strip_is_free_and_one_across_it_is_not():
    nav = _strip_with_a_lone_cell()
    x, y = _centre(10, 12)
    assert segment_navigable(nav, RES, x, y, x + 0.25, y)  # 0.25 m along row 10
    assert not segment_navigable(nav, RES, x, y, x, y + 0.25)  # off the strip
    assert not segment_navigable(nav, RES, x, y, x + 1.5, y)  # past its end (column 39)
    assert not segment_navigable(nav, RES, x, y, -0.1, y)  # off the grid
    assert can_move(nav, RES, x, y, 0.25)


def test_the_lone_cell_at_the_strip_end_is_navigable_but_cannot_move():
    nav = _strip_with_a_lone_cell()
    x, y = _centre(9, 10)
    assert nav[9, 10]
    # every 0.25 m step leaves row 9 within its first samples, or crosses (9, 11) / (10, 9)
    assert not can_move(nav, RES, x, y, 0.25)
    assert can_move(nav, RES, x, y, 0.025)  # a step that ends on (10, 10) is free
    with pytest.raises(ValueError, match="headings"):
        can_move(nav, RES, x, y, 0.25, headings=0)
    with pytest.raises(ValueError, match="step"):
        can_move(nav, RES, x, y, math.nan)


@settings(max_examples=60, deadline=None)
@given(r=st.integers(6, 13), c=st.integers(6, 13), heading=st.floats(-math.pi, math.pi),
       step=st.floats(0.01, 0.25))
def test_every_move_inside_an_open_grid_is_free(r, c, heading, step):
    nav = np.ones((20, 20), bool)
    x, y = _centre(r, c)
    x1, y1 = x + step * math.cos(heading), y + step * math.sin(heading)
    assert segment_navigable(nav, RES, x, y, x1, y1)  # 6 cells = 0.3 m from every edge
    blocked = nav.copy()
    xe, ye = x + 1.0 * (x1 - x), y + 1.0 * (y1 - y)  # the last sample, as segment_navigable
    blocked[int(math.floor(ye / RES)), int(math.floor(xe / RES))] = False
    assert not segment_navigable(blocked, RES, x, y, x1, y1)


def test_draw_start_redraws_immobile_cells_and_keeps_mobile_first_draws():
    cells = np.arange(100, 200)
    first = int(cells[np.random.default_rng(3).integers(cells.size)])
    # a mobile first draw consumes one integer: the episode is the one drawn before the check
    rng = np.random.default_rng(3)
    assert draw_start(rng, cells, lambda f: True, "t") == first
    ref = np.random.default_rng(3)
    ref.integers(cells.size)
    assert rng.integers(1 << 30) == ref.integers(1 << 30)
    # immobile draws are drawn again from the same stream
    seq = np.random.default_rng(4)
    draws = [int(cells[seq.integers(cells.size)]) for _ in range(5)]
    bad = set(draws[:2]) - {draws[2]}
    got = draw_start(np.random.default_rng(4), cells, lambda f: f not in bad, "t")
    assert got == next(d for d in draws if d not in bad)
    # only one mobile cell: found by the permutation after MAX_START_DRAWS misses (or earlier)
    assert draw_start(np.random.default_rng(5), cells, lambda f: f == 150, "t") == 150
    with pytest.raises(ValueError, match="scene/bed: none of the 100 start cells"):
        draw_start(np.random.default_rng(6), cells, lambda f: False, "scene/bed")
    assert MAX_START_DRAWS >= 1


@needs_data
def _immobile_starts(folder, overrides):
    from common.config import load_config
    from common.world.catalog import SceneCatalog
    from common.world.task.episodes import load_episodes

    cfg = load_config(overrides=overrides)
    agent = cfg.env.agent
    cat = SceneCatalog(cfg.world, agent)
    immobile, navs = [], {}
    for f in sorted(folder.glob("*.json")):
        for e in load_episodes(f):
            if e.scene not in navs:
                s = cat.load(cat.find(e.scene))
                navs[e.scene] = (s, s.navigable_map(agent.radius, agent.height))
            s, nav = navs[e.scene]
            if not can_move(nav, s.resolution, e.start[0], e.start[1], agent.forward_step):
                immobile.append(e.episode_id)
    return immobile


def test_generated_starts_move_and_the_one_immobile_shipped_start_is_known():
    """Every start of the shipped episode sets lets the agent move. World 1's sets, drawn
    before the check (the motion module's docstring), hold one that does not; the same
    scene's generated episodes move."""
    from pathlib import Path

    from common.config import load_config
    from common.world.catalog import SceneCatalog
    from common.world.task.episodes import generate_episodes
    from common.world.task.geodesic import goal_field
    from tests.test_bench_nav import WORLD1

    folder = Path(__file__).parents[1] / "bench" / "episodes"
    assert _immobile_starts(folder, []) == []
    stuck = "03_26_cde238773a5128e7e3c5cd2fae0e_0001"
    assert _immobile_starts(folder / "world1", [WORLD1]) == [f"{stuck}:semexp-001"]
    cfg = load_config()
    agent, task = cfg.env.agent, cfg.env.task
    cat = SceneCatalog(cfg.world, agent)
    scene = cat.load(cat.find(stuck))
    for e in generate_episodes(scene, "val", 40, 0, agent, task):
        nav = goal_field(scene, e.goal, agent, task).navigable
        assert can_move(nav, scene.resolution, e.start[0], e.start[1], agent.forward_step)


def test_an_env_skips_a_scene_without_a_mobile_start(monkeypatch, caplog):
    """A (scene, goal) whose every start cell is immobile makes the env sample another scene,
    with a warning naming it, instead of failing the reset."""
    import dataclasses

    from common.config import SSAGConfig
    from common.world.sim import env as env_module
    from common.world.task.episodes import NoMobileStart, generate_episodes
    from tests.scenes import two_room_house

    good = two_room_house()
    bad = dataclasses.replace(two_room_house(), name="no_mobile_start")

    def fake(scene, *args, **kw):
        if scene.name == bad.name:
            raise NoMobileStart(f"{scene.name}/bed: none of the 3 start cells in range lets "
                                "the agent move")
        return generate_episodes(scene, *args, **kw)

    monkeypatch.setattr(env_module, "generate_episodes", fake)
    env = env_module.ObjectNavEnv(SSAGConfig(), scenes=[bad, good], split="test")
    for seed in range(4):
        _, info = env.reset(seed=seed)
        assert env.episode.scene == good.name
    assert bad.name in env._bad_scenes
    assert any("skipping scene no_mobile_start" in r.getMessage() for r in caplog.records)
    # the episode of a seed does not depend on what the env played before (it knows the bad
    # scene now; a fresh env discovers it again): a collector's workers get the same episodes
    for seed in range(12):
        fresh = env_module.ObjectNavEnv(SSAGConfig(), scenes=[bad, good], split="test")
        fresh.reset(seed=seed)
        env.reset(seed=seed)
        assert (env.episode.start, env.episode.goal) == (fresh.episode.start, fresh.episode.goal)
