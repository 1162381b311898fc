"""Standard episode sets: protocol rules checked on a hand-built house, the CDF and targets by
hand, the header checks, and the shipped sets against their protocols."""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from common.config import SSAGConfig, load_config
from common.world.task.episode_sets import (
    PROTOCOLS,
    SEMEXP_START_CDF,
    SEMEXP_STATS,
    bin_targets,
    cdf_at,
    check_episode_set,
    episode_set_meta,
    get_protocol,
    select_episodes,
    start_distance_summary,
    straight_keep_probability,
)
from common.world.task.episodes import EpisodeFileError, load_episode_file, save_episodes
from common.world.task.geodesic import goal_field
from tests.scenes import needs_data, two_room_house

CFG = SSAGConfig()
EPISODE_DIR = Path(__file__).resolve().parents[1] / "bench" / "episodes"


def _cfg(tmp_path: Path) -> SSAGConfig:
    return SSAGConfig.model_validate(CFG.model_dump() | {"world": CFG.world.model_dump()
                                                         | {"cache_dir": tmp_path}})


def test_semexp_cdf_passes_through_semexp_figures_and_has_its_mean() -> None:
    assert cdf_at(SEMEXP_START_CDF, 1.90) == pytest.approx(0.10)
    assert cdf_at(SEMEXP_START_CDF, 3.0) == pytest.approx(0.34)
    assert cdf_at(SEMEXP_START_CDF, 4.12) == pytest.approx(0.50)
    assert cdf_at(SEMEXP_START_CDF, 9.22) == pytest.approx(0.90)
    assert 1 - cdf_at(SEMEXP_START_CDF, 10.0) == pytest.approx(0.08)
    assert cdf_at(SEMEXP_START_CDF, 1.0) == 0.0 and cdf_at(SEMEXP_START_CDF, 20.0) == 1.0
    # mean of a piecewise-linear CDF: each segment's share times its midpoint
    mean = sum((p1 - p0) * (x0 + x1) / 2
               for (x0, p0), (x1, p1) in zip(SEMEXP_START_CDF[:-1], SEMEXP_START_CDF[1:],
                                             strict=True))
    assert mean == pytest.approx(SEMEXP_STATS["mean"], abs=0.05)


@pytest.mark.parametrize("count", [0, 1, 7, 100, 300, 999])
def test_bin_targets_sum_to_the_count_and_follow_the_cdf(count: int) -> None:
    bins = bin_targets(PROTOCOLS["semexp"], count)
    assert sum(n for _, _, n in bins) == count
    assert bins[0][0] == 1.5 and bins[-1][1] == PROTOCOLS["semexp"].max_distance
    total = cdf_at(SEMEXP_START_CDF, 16.4) - cdf_at(SEMEXP_START_CDF, 1.5)
    for lo, hi, n in bins:  # largest remainder: each within one of its exact share
        exact = count * (cdf_at(SEMEXP_START_CDF, hi) - cdf_at(SEMEXP_START_CDF, lo)) / total
        assert abs(n - exact) < 1.0
    assert bin_targets(PROTOCOLS["long"], count) == [(5.0, 30.0, count)]


def test_straight_line_keep_probability_is_habitats() -> None:
    assert straight_keep_probability(1.0) == pytest.approx(20 * 0.02**2)  # 0.8 %
    assert straight_keep_probability(1.04) == pytest.approx(20 * 0.06**2)
    assert straight_keep_probability(1.05) == 1.0
    assert straight_keep_probability(2.0) == 1.0


def test_unknown_protocol_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match="habitat"):
        get_protocol("gibson")


def test_selected_episodes_obey_the_protocol(tmp_path: Path) -> None:
    scene = two_room_house()
    cfg = _cfg(tmp_path)
    for name in ("semexp", "habitat", "long"):
        p = PROTOCOLS[name]
        eps = select_episodes([scene], "val", 12, p, cfg, seed=3)
        assert eps, name
        assert eps == select_episodes([scene], "val", 12, p, cfg, seed=3)  # deterministic
        assert len({e.episode_id for e in eps}) == len(eps)
        if p.cdf is None:  # one bin: goals alternate while both have candidates (8 each)
            few = Counter(e.goal for e in select_episodes([scene], "val", 6, p, cfg, seed=3))
            assert max(few.values()) - min(few.values()) <= 1 or len(few) == 1, (name, few)
        for e in eps:
            field = goal_field(scene, e.goal, cfg.env.agent, cfg.env.task)
            # the stored distance is the field's at the start cell, inside the protocol's range
            assert field.at(e.start[0], e.start[1]) == pytest.approx(e.start_distance)
            assert p.min_distance <= e.start_distance <= p.max_distance
            if p.goal_outside_start_room:
                row, col = scene.to_cell(e.start[0], e.start[1])
                goal_rooms = {o.room for o in scene.objects if o.category == e.goal}
                assert int(scene.room_map[row, col]) not in goal_rooms


@needs_data
def test_candidates_are_mobile_where_the_shipped_val_std_start_is_not() -> None:
    """World 1's val_std start 03_26_…_0001:semexp-001 (bed; the scene is the same in world 2)
    allows no free 0.25 m step in any of the
    180 headings; drawn again with the same seeded rng, it is no candidate any more, and every
    candidate left can move."""
    from common.categories import goal_index
    from common.world.catalog import SceneCatalog
    from common.world.task.episode_sets import _pair_rng, scene_candidates
    from common.world.task.motion import can_move

    cat = SceneCatalog()
    name = "03_26_cde238773a5128e7e3c5cd2fae0e_0001"
    (ref,) = [r for r in cat.refs("val") if r.name == name]
    scene, goal, agent = cat.load(ref), goal_index("bed"), CFG.env.agent
    field = goal_field(scene, goal, agent, CFG.env.task)
    stuck = (0.925, 1.925)  # the shipped start
    step = agent.forward_step
    assert not can_move(field.navigable, scene.resolution, *stuck, step)
    p = PROTOCOLS["semexp"]
    found = scene_candidates(scene, goal, field, p, _pair_rng(0, scene, goal, p), step)
    starts = [scene.cell_center(c.row, c.col) for cands in found.values() for c in cands]
    assert starts and stuck not in starts
    assert all(can_move(field.navigable, scene.resolution, x, y, step) for x, y in starts)
    # the same draw without the check (a step of one cell: every navigable cell passes) holds it
    loose = scene_candidates(scene, goal, field, p, _pair_rng(0, scene, goal, p), 1e-9)
    assert stuck in [scene.cell_center(c.row, c.col) for cs in loose.values() for c in cs]


def test_semexp_selection_stratifies_start_distances(tmp_path: Path) -> None:
    scene = two_room_house()
    eps = select_episodes([scene], "val", 20, PROTOCOLS["semexp"], _cfg(tmp_path), seed=0)
    d = np.array([e.start_distance for e in eps])
    # the house is 9 m long: bins up to ~8 m exist; none gets more than its target, and the
    # first (1.5-2.5 m, which the house holds plenty of) gets exactly its share of SemExp's CDF
    targets = bin_targets(PROTOCOLS["semexp"], 20)
    for lo, hi, n in targets:
        assert ((d >= lo) & (d < hi)).sum() <= n
    assert (d < 2.5).sum() == targets[0][2]


def test_header_refuses_other_scenes_and_settings(tmp_path: Path) -> None:
    scene = two_room_house()
    cfg = _cfg(tmp_path)
    p = PROTOCOLS["semexp"]
    eps = select_episodes([scene], "val", 6, p, cfg)
    meta = episode_set_meta(p, "val", ["test"], 0, eps, [scene], cfg, "cmd")
    path = tmp_path / "set.json"
    save_episodes(path, eps, meta)
    loaded, meta2 = load_episode_file(path)
    assert loaded == eps and meta2 == json.loads(json.dumps(meta))

    def load(name: str):
        if name != scene.name:
            raise KeyError(name)
        return scene

    check_episode_set(meta2, str(path), loaded, load, cfg)  # accepted as written
    moved = replace(scene, walls=scene.walls.copy())
    moved.walls[0, 0] = not moved.walls[0, 0]
    with pytest.raises(EpisodeFileError, match=r"set.json.*meta.scenes.two_room.*hash"):
        check_episode_set(meta2, str(path), loaded, lambda n: moved, cfg)
    with pytest.raises(EpisodeFileError, match="meta.scenes.two_room.*no such scene"):
        check_episode_set(meta2, str(path), loaded, lambda n: (_ for _ in ()).throw(KeyError(n)),
                          cfg)
    other = SSAGConfig.model_validate(cfg.model_dump() | {"env": cfg.env.model_dump() | {
        "task": cfg.env.task.model_dump() | {"success_distance": 1.5}}})
    with pytest.raises(EpisodeFileError, match="meta.success_distance"):
        check_episode_set(meta2, str(path), loaded, load, other)
    with pytest.raises(EpisodeFileError, match="meta.protocol.*missing"):
        check_episode_set({}, str(path), loaded, load, cfg)
    with pytest.raises(EpisodeFileError, match="not in field 'meta.scenes'"):
        check_episode_set(meta2 | {"scenes": {}}, str(path), loaded, load, cfg)


# ---- the shipped sets -------------------------------------------------------------------


@needs_data
@pytest.mark.parametrize("name", ["val_std", "test_std"])
def test_shipped_standard_sets_match_semexp(name: str) -> None:
    eps, meta = load_episode_file(EPISODE_DIR / f"{name}.json")
    assert meta["protocol"] == "semexp" and len(eps) >= 300
    assert {e.split for e in eps} == {name.split("_")[0]}
    s = start_distance_summary(eps)
    assert s["min"] >= 1.5
    assert abs(s["median"] - SEMEXP_STATS["median"]) < 0.3
    assert abs(s["mean"] - SEMEXP_STATS["mean"]) < 0.4
    assert abs(s["share_under_3m"] - SEMEXP_STATS["share_under_3m"]) < 0.05
    assert abs(s["share_over_10m"] - SEMEXP_STATS["share_over_10m"]) < 0.04
    goals = Counter(e.goal for e in eps)
    assert len(goals) == 6 and max(goals.values()) - min(goals.values()) <= 2


@needs_data
@pytest.mark.parametrize("name", ["val_long", "val_long2", "test_long"])
def test_shipped_long_sets_start_far_outside_the_goal_room(name: str) -> None:
    from common.world.catalog import SceneCatalog

    eps, meta = load_episode_file(EPISODE_DIR / f"{name}.json")
    assert meta["protocol"] == "long" and len(eps) >= 100
    assert min(e.start_distance for e in eps) >= 5.0
    cat = SceneCatalog(CFG.world, CFG.env.agent)
    for e in eps[:25]:
        scene = cat.load(cat.find(e.scene))
        row, col = scene.to_cell(e.start[0], e.start[1])
        assert int(scene.room_map[row, col]) not in {o.room for o in scene.objects
                                                     if o.category == e.goal}


@needs_data
def test_shipped_sets_match_todays_scenes() -> None:
    """If this fails the scene-building code changed: regenerate the sets with the command in
    their header (README, "Standard episode sets")."""
    from common.world.catalog import SceneCatalog
    from tests.test_bench_nav import WORLD1

    for cfg, folder in ((CFG, EPISODE_DIR), (load_config(overrides=[WORLD1]),
                                              EPISODE_DIR / "world1")):
        cat = SceneCatalog(cfg.world, cfg.env.agent)
        for name in ("val_std", "val_long", "val_long2"):
            path = folder / f"{name}.json"
            eps, meta = load_episode_file(path)
            check_episode_set(meta, str(path), eps, lambda n, c=cat: c.load(c.find(n)), cfg)
            assert not math.isnan(eps[0].start_distance)


@needs_data
def test_a_world_1_file_is_refused_in_world_2_naming_the_setting() -> None:
    from common.world.catalog import SceneCatalog

    cat = SceneCatalog(CFG.world, CFG.env.agent)
    path = EPISODE_DIR / "world1" / "val_long2.json"
    eps, meta = load_episode_file(path)
    with pytest.raises(EpisodeFileError, match=r"meta\.walkway_radius' is None but this run "
                                               r"uses 0\.28.*walkway_radius=null"):
        check_episode_set(meta, str(path), eps, lambda n: cat.load(cat.find(n)), CFG)
