"""``bench clearance``: a gap that admits the agent but not a 5 cm wider one, by hand geometry
on the two-room house (a 1.0 m door at y 2.0–3.0 in the wall x 5.5–5.65)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.clearance import bottleneck, reaches
from common.categories import OTHER_OBJECT, goal_index
from common.config import SSAGConfig
from common.world.scene import ObjectInstance
from common.world.task.geodesic import compute_goal_field
from tests.scenes import two_room_house

CFG = SSAGConfig()
AGENT, TASK = CFG.env.agent, CFG.env.task
WIDE = AGENT.model_copy(update={"radius": AGENT.radius + 0.05})
START = (2.5, 2.5)  # the living room; the bed is behind the door


def _narrow_door(width_cells: int):
    """The house with its door narrowed to ``width_cells`` cells (centred on y = 2.5)."""
    s = two_room_house()
    walls = s.walls.copy()
    walls[40:60, 110:113] = True
    lo = 50 - width_cells // 2
    walls[lo:lo + width_cells, 110:113] = False
    return dataclasses.replace(s, walls=walls, floor=~walls)


def test_a_door_of_0_45_m_passes_the_agent_not_a_wider_one():
    bed = goal_index("bed")
    scene = _narrow_door(9)  # 0.45 m: 0.36 m disk fits, 0.46 m does not
    assert reaches(compute_goal_field(scene, bed, AGENT, TASK), *START, 0.25)
    assert not reaches(compute_goal_field(scene, bed, WIDE, TASK), *START, 0.25)
    assert bottleneck(scene, bed, START, WIDE, TASK, 0.25) == "structure"
    assert bottleneck(two_room_house(), bed, START, WIDE, TASK, 0.25) is None  # the 1 m door


def test_a_box_in_the_doorway_is_a_furniture_bottleneck():
    """A 0.55 m box against the door's south jamb (y 2.0–2.55) leaves 0.45 m of the 1 m door."""
    bed = goal_index("bed")
    s = two_room_house()
    box = ObjectInstance(id=9, category=OTHER_OBJECT, center=(5.3, 2.275), size=(0.4, 0.55),
                         yaw=0.0, z_min=0.0, z_max=0.8, room=0)
    scene = dataclasses.replace(s, objects=(*s.objects, box))
    assert reaches(compute_goal_field(scene, bed, AGENT, TASK), *START, 0.25)
    assert bottleneck(scene, bed, START, WIDE, TASK, 0.25) == "furniture"


def test_reaches_looks_around_the_start_only_as_far_as_near():
    """A start 0.2 m from a wall is off the wide agent's navigable map; a cell 0.05 m away
    is on it, so with near = 0.25 it reaches, with near = 0 it does not."""
    bed = goal_index("bed")
    f = compute_goal_field(two_room_house(), bed, WIDE, TASK)
    x, y = 2.5, 0.7  # the living room's south wall is at y = 0.5
    assert not np.isfinite(f.at(x, y))
    assert reaches(f, x, y, 0.25) and not reaches(f, x, y, 0.0)
    assert not reaches(f, -1.0, -1.0, 0.25)  # off the grid


def test_run_counts_and_lists_the_cut_off_episodes(tmp_path, monkeypatch):
    """run() over a two-episode file of the narrowed-door house: the start behind the door is
    cut off (structure), the one beside the bed is not; the run's SR is split by it."""
    import argparse
    import json

    import bench.clearance as bc
    from common.world.task.episodes import Episode

    scene = _narrow_door(9)
    eps = [Episode("far", scene.name, "test", "val", goal_index("bed"), (2.5, 2.5, 0.0), 6.0, 0),
           Episode("near", scene.name, "test", "val", goal_index("bed"), (7.0, 2.5, 0.0), 0.0,
                   0)]

    class Catalog:
        def __init__(self, world):
            pass

        def find(self, name):
            return name

        def load(self, ref):
            return scene

    monkeypatch.setattr("common.world.catalog.SceneCatalog", Catalog)
    monkeypatch.setattr("common.world.task.episodes.load_episode_file", lambda path: (eps, {}))
    nav = tmp_path / "nav.json"
    nav.write_text(json.dumps({"episodes": {"a": [
        {"episode_id": "far", "start_distance": 6.0, "metrics": {"success": 0.0}},
        {"episode_id": "near", "start_distance": 0.0, "metrics": {"success": 1.0}}]}}))
    p = argparse.ArgumentParser()
    bc.add_arguments(p)
    out = bc.run(p.parse_args(["--margin", "0.05", "--runs", f"a={nav}:a"]))
    assert out["cut_off"] == 1 and out["cut_off_episodes"] == ["far (structure)"]
    assert out["causes"] == {"test/structure": 1}
    assert out["runs"]["a"] == {"sr_cut_off": 0.0, "sr_rest": 1.0, "episodes": 2}


def test_bad_margin_and_runs_are_refused(tmp_path):
    import argparse

    from bench.clearance import _load_run, add_arguments, run

    p = argparse.ArgumentParser()
    add_arguments(p)
    with pytest.raises(SystemExit, match="margin"):
        run(p.parse_args(["--margin", "0"]))
    with pytest.raises(SystemExit, match="NAME=PATH:AGENT"):
        _load_run("no-equals-sign")
    f = tmp_path / "nav.json"
    f.write_text('{"episodes": {"ssag": []}}')
    with pytest.raises(SystemExit, match="no agent 'frontier'"):
        _load_run(f"x={f}:frontier")
