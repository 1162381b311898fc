"""Episode generation and episode files, checked against independently recomputed distances."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import GOAL_CLASSES
from common.config import AgentConfig, TaskConfig
from common.world.scene import ObjectInstance, Room, Scene, object_footprint
from common.world.task.episodes import (
    EPISODE_SCHEMA,
    Episode,
    EpisodeFileError,
    generate_episodes,
    load_episodes,
    save_episodes,
    scene_goals,
)
from common.world.task.geodesic import geodesic_distance

RES = 0.05
AGENT = AgentConfig()
TASK = TaskConfig()
CHAIR, COUCH, BED, TOILET = 0, 1, 3, 4


def _obj(oid: int, cat: int, center: tuple[float, float], size: tuple[float, float]):
    return ObjectInstance(id=oid, category=cat, center=center, size=size, yaw=0.0, z_min=0.0,
                          z_max=0.6)


def house() -> Scene:
    """8 m × 6 m, one room; two chairs, a couch, a bed, and a toilet sealed in a closet too
    small to stand in (so its success region is empty)."""
    h, w = 120, 160
    walls = np.zeros((h, w), dtype=bool)
    walls[:3, :] = walls[-3:, :] = walls[:, :3] = walls[:, -3:] = True
    walls[8:24, 136:138] = walls[8:24, 150:152] = True
    walls[8:10, 136:152] = walls[22:24, 136:152] = True
    floor = ~walls
    objects = (
        _obj(1, CHAIR, (1.0, 1.0), (0.5, 0.5)),
        _obj(2, CHAIR, (4.0, 5.0), (0.5, 0.5)),
        _obj(3, COUCH, (2.0, 4.5), (1.8, 0.8)),
        _obj(4, BED, (6.5, 4.5), (2.0, 1.4)),
        _obj(5, TOILET, (7.2, 0.8), (0.4, 0.4)),
    )
    return Scene(name="house", source="test", resolution=RES, walls=walls, floor=floor,
                 room_map=np.where(floor, 0, -1).astype(np.int16), rooms=(Room(0, 4),),
                 objects=objects)


SCENE = house()


def independent_distance(scene: Scene, goal: int) -> tuple[np.ndarray, np.ndarray]:
    """(navigable, distance to success) rebuilt from the scene with geodesic_distance only."""
    foot = np.zeros(scene.shape, dtype=bool)
    for o in scene.objects:
        if o.category == goal:
            foot |= object_footprint(o, scene.shape, RES)
    free = ~scene.obstacle_map(AGENT.height) | foot
    nav = scene.navigable_map(AGENT.radius, AGENT.height)
    success = nav & (geodesic_distance(free, foot, RES) <= TASK.success_distance + 1e-4)
    return nav, geodesic_distance(nav, success, RES)


def check_episodes(episodes: list[Episode], task: TaskConfig = TASK) -> None:
    for g in {e.goal for e in episodes}:
        nav, dist = independent_distance(SCENE, g)
        succ_cells = (dist == 0).astype(np.uint8)
        euclid = cv2.distanceTransform(1 - succ_cells, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * RES
        for e in (e for e in episodes if e.goal == g):
            r, c = SCENE.to_cell(e.start[0], e.start[1])
            assert nav[r, c], e
            assert e.start_distance == pytest.approx(float(dist[r, c]), abs=1e-6)
            assert task.min_start_distance <= e.start_distance <= task.max_start_distance
            assert e.start_distance >= euclid[r, c] - 0.35 * RES  # never below the straight line
            assert -math.pi <= e.start[2] < math.pi


def test_scene_goals_excludes_absent_and_unreachable() -> None:
    assert scene_goals(SCENE, AGENT, TASK) == [CHAIR, COUCH, BED]  # no tv/plant; toilet sealed


def test_generated_starts_are_navigable_and_in_range() -> None:
    eps = generate_episodes(SCENE, "train", 30, 7, AGENT, TASK)
    assert len(eps) == 30
    check_episodes(eps)
    assert [e.episode_id for e in eps[:2]] == ["house:0000", "house:0001"]
    assert {e.scene for e in eps} == {"house"} and {e.split for e in eps} == {"train"}
    assert {e.source for e in eps} == {"test"}
    assert len({e.start for e in eps}) == 30
    for e in eps:  # starts are cell centres
        assert (e.start[0] / RES) % 1 == pytest.approx(0.5)


def test_tighter_distance_bounds() -> None:
    task = TaskConfig(min_start_distance=2.0, max_start_distance=3.0)
    eps = generate_episodes(SCENE, "val", 18, 1, AGENT, task)
    assert len(eps) == 18
    check_episodes(eps, task)


def test_goals_are_balanced_round_robin() -> None:
    eps = generate_episodes(SCENE, "train", 31, 3, AGENT, TASK)
    assert [e.goal for e in eps[:6]] == [CHAIR, COUCH, BED, CHAIR, COUCH, BED]
    counts = Counter(e.goal for e in eps)
    assert set(counts) == {CHAIR, COUCH, BED}
    assert max(counts.values()) - min(counts.values()) <= 1


def test_reproducible_from_the_seed() -> None:
    a = generate_episodes(SCENE, "train", 12, 5, AGENT, TASK)
    assert a == generate_episodes(SCENE, "train", 12, 5, AGENT, TASK)
    assert a[:5] == generate_episodes(SCENE, "train", 5, 5, AGENT, TASK)  # prefix-stable
    assert a != generate_episodes(SCENE, "train", 12, 6, AGENT, TASK)
    other_split = generate_episodes(SCENE, "test", 12, 5, AGENT, TASK)
    assert [e.start for e in a] != [e.start for e in other_split]


def test_no_valid_goal_gives_empty_list() -> None:
    bare = Scene(name="bare", source="test", resolution=RES, walls=SCENE.walls,
                 floor=SCENE.floor, room_map=SCENE.room_map, rooms=SCENE.rooms,
                 objects=SCENE.objects[4:])  # only the sealed toilet
    assert generate_episodes(bare, "train", 10, 0, AGENT, TASK) == []
    assert generate_episodes(SCENE, "train", 0, 0, AGENT, TASK) == []
    with pytest.raises(ValueError, match="count"):
        generate_episodes(SCENE, "train", -1, 0, AGENT, TASK)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**40))
def test_any_seed_gives_valid_balanced_episodes(seed: int) -> None:
    eps = generate_episodes(SCENE, "train", 9, seed, AGENT, TASK)
    check_episodes(eps)
    assert Counter(e.goal for e in eps) == {CHAIR: 3, COUCH: 3, BED: 3}
    assert all(0 <= e.seed < 2**31 for e in eps)


# ---- files ----------------------------------------------------------------------------------


def test_json_round_trip(tmp_path: Path) -> None:
    eps = generate_episodes(SCENE, "train", 7, 11, AGENT, TASK)
    path = tmp_path / "sub" / "eps.json"
    save_episodes(path, eps)
    assert load_episodes(path) == eps
    data = json.loads(path.read_text())
    assert data["schema"] == EPISODE_SCHEMA
    assert data["episodes"][0]["goal"] == GOAL_CLASSES[eps[0].goal]
    assert [p.name for p in path.parent.iterdir()] == ["eps.json"]  # no temp file left
    save_episodes(path, [])
    assert load_episodes(path) == []


def _good_file() -> dict:
    eps = generate_episodes(SCENE, "train", 3, 0, AGENT, TASK)
    return {"schema": EPISODE_SCHEMA, "meta": {},
            "episodes": [json.loads(json.dumps(e.__dict__ | {"goal": e.goal_name,
                                                            "start": list(e.start)}))
                         for e in eps]}


def _set(field: str, value):
    def edit(d: dict) -> dict:
        d["episodes"][1][field] = value
        return d
    return edit


def _drop(field: str):
    def edit(d: dict) -> dict:
        del d["episodes"][1][field]
        return d
    return edit


MALFORMED = [
    (lambda d: d | {"schema": "ssag.episodes/0"}, "field 'schema'"),
    (lambda d: d | {"schema": "ssag.episodes/1"}, "field 'schema'"),
    (lambda d: d | {"meta": []}, "field 'meta' must be an object"),
    (lambda d: d | {"episodes": {}}, "field 'episodes' must be a list"),
    (lambda d: d | {"extra": 1}, "unknown top-level field"),
    (_drop("seed"), r"episode 1: missing field\(s\) \['seed'\]"),
    (_set("goal", "sofa"), "episode 1: field 'goal': unknown goal category 'sofa'"),
    (_set("goal", "oven"), "episode 1: field 'goal': unknown goal category 'oven'"),
    (_set("goal", 3), "episode 1: field 'goal' must be a goal category name"),
    (_set("start", "1,2,3"), "episode 1: field 'start'"),
    (_set("start", [1.0, 2.0]), "episode 1: field 'start'"),
    (_set("start_distance", -1.0), "episode 1: field 'start_distance'"),
    (_set("start_distance", "5"), "episode 1: field 'start_distance'"),
    (_set("seed", True), "episode 1: field 'seed'"),
    (_set("seed", 1.5), "episode 1: field 'seed'"),
    (_set("scene", ""), "episode 1: field 'scene'"),
    (_set("colour", "red"), r"episode 1: unknown field\(s\) \['colour'\]"),
    (_set("episode_id", "house:0000"), "episode 1: field 'episode_id' 'house:0000' repeats"),
]


@pytest.mark.parametrize(("edit", "message"), MALFORMED)
def test_malformed_files_name_file_episode_and_field(tmp_path: Path, edit, message) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(edit(_good_file())))
    with pytest.raises(EpisodeFileError, match=message) as info:
        load_episodes(path)
    assert str(path) in str(info.value)


def test_unparseable_files(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text('{"schema": "ssag.episodes/2",\n "episodes": [\n')
    with pytest.raises(EpisodeFileError, match="invalid JSON at line 3"):
        load_episodes(path)
    path.write_text(json.dumps(_good_file()).replace('"start_distance": ',
                                                     '"start_distance": NaN, "x": ', 1))
    with pytest.raises(EpisodeFileError, match="NaN"):
        load_episodes(path)
    path.write_text("[]")
    with pytest.raises(EpisodeFileError, match="top level"):
        load_episodes(path)
    with pytest.raises(EpisodeFileError, match="cannot read"):
        load_episodes(tmp_path / "missing.json")


def test_episode_validates_itself() -> None:
    good = generate_episodes(SCENE, "train", 1, 0, AGENT, TASK)[0]
    with pytest.raises(ValueError, match="goal category index"):
        Episode(**(good.__dict__ | {"goal": 9}))
    with pytest.raises(ValueError, match="start"):
        Episode(**(good.__dict__ | {"start": (0.0, math.nan, 0.0)}))
    with pytest.raises(ValueError, match="duplicate"):
        save_episodes(Path("/nonexistent/never.json"), [good, good])
