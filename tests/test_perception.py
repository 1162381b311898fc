"""The perception stage (map → rooms → graph) of one episode, its CLI and the packaged prior."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.categories import ROOM_CLASSES, object_index, room_index
from common.config import load_config
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE, SEMANTIC_START
from common.ssag.__main__ import main as ssag_main
from common.ssag.cooccurrence import load_cooccurrence
from common.ssag.perception import SSAGPerception
from common.ssag.room_space import free_space, room_footprints, segmentation_free_space
from common.world.sim.actions import Action
from tests.scenes import needs_data
from tests.test_env import QUIET, episode, make


def _setup(interval: int = 5, mode: str = "adaptive"):
    cfg = load_config(overrides=[*QUIET, f"perception.graph_interval={interval}",
                                 f"perception.segmentation.mode={mode}"])
    env = make(QUIET)
    cooc = load_cooccurrence()
    return cfg, env, SSAGPerception(cfg.perception, cfg.env.sensor, cooc.matrix)


def test_free_space_is_explored_minus_obstacles():
    grid = np.zeros((NUM_CHANNELS, 4, 4), np.float32)
    grid[EXPLORED, :, :2] = 1
    grid[OBSTACLE, 0, :] = 1
    expected = np.zeros((4, 4), bool)
    expected[1:, :2] = True
    np.testing.assert_array_equal(free_space(grid), expected)
    with pytest.raises(ValueError, match="grid"):
        free_space(np.zeros((4, 4)))


def test_graph_is_rebuilt_at_the_interval_and_rooms_are_visited_once():
    cfg, env, per = _setup(interval=5)
    # Start in the living room facing the door to the bedroom (x = 5.5 m, y = 2.5 m).
    obs, _ = env.reset(options={"episode": episode(env, 3.0, 2.5, 0.0)})
    per.reset(obs)
    assert per.graph_updates == 1 and per.graph.num_nodes >= 1
    assert per.new_room_visits == 1  # the room the agent stands in
    rebuilt = []
    for _ in range(4):  # spin in place: sees the whole living room
        for _ in range(3):
            obs, *_ = env.step(Action.LEFT)
            rebuilt.append(per.step(obs))
    assert rebuilt == [(k + 1) % 5 == 0 for k in range(12)]
    assert per.graph_updates == 1 + 12 // 5
    # Walk through the door into the bedroom; the new room is visited exactly once.
    visits_before = per.new_room_visits
    for _ in range(16):
        obs, _, _, _, info = env.step(Action.FORWARD)
        per.step(obs)
    for _ in range(12):  # look around the bedroom
        obs, *_ = env.step(Action.LEFT)
        per.step(obs)
    per.refresh()
    assert info["pose"][0] > 6.0, "the agent should be in the bedroom"
    assert per.graph.num_nodes == 2
    assert per.new_room_visits == visits_before + 1
    assert per.current_room() in per.graph.room_ids.tolist()
    # The bedroom node's prior favours bedroom once the bed is seen (co-occurrence M).
    node = per.graph.node_of_room(per.current_room())
    assert int(np.argmax(per.graph.prior[node])) == room_index("bedroom")


def test_bad_cooccurrence_is_refused():
    cfg = load_config()
    with pytest.raises(ValueError, match="cooccurrence"):
        SSAGPerception(cfg.perception, cfg.env.sensor, np.zeros((7, 15)))


@needs_data
def test_packaged_cooccurrence_is_from_training_scenes_and_sane():
    cooc = load_cooccurrence()
    assert cooc.split == "train"
    assert len(cooc.scenes) > 500
    np.testing.assert_allclose(cooc.matrix.sum(axis=1), 1.0, atol=1e-6)
    # Independent facts about houses: beds are in bedrooms, toilets in bathrooms, ovens and
    # refrigerators in kitchens, couches in living rooms.
    for obj, room in [("bed", "bedroom"), ("toilet", "bathroom"), ("oven", "kitchen"),
                      ("refrigerator", "kitchen"), ("couch", "living room")]:
        assert ROOM_CLASSES[int(np.argmax(cooc.matrix[object_index(obj)]))] == room


def test_cooccurrence_show_prints_every_row(capsys):
    assert ssag_main(["cooccurrence", "--show"]) == 0
    out = capsys.readouterr().out
    for name in ("bed", "toilet", "bottle", "living room", "corridor"):
        assert name in out


def test_cooccurrence_write_refuses_the_test_split(tmp_path):
    with pytest.raises(SystemExit, match="test split"):
        ssag_main(["cooccurrence", "--write", "--split", "test",
                   "--path", str(tmp_path / "m.json")])


def test_env_and_perception_agree_on_odometry_with_noise_off():
    cfg, env, per = _setup(interval=25)
    obs, info = env.reset(options={"episode": episode(env, 2.0, 2.0, 0.5)})
    per.reset(obs)
    start = info["pose"]
    for a in [Action.FORWARD, Action.LEFT, Action.FORWARD, Action.FORWARD, Action.RIGHT]:
        obs, _, _, _, info = env.step(a)
        per.step(obs)
    # map frame: start at the centre heading +x; the true displacement rotated by −yaw0
    dx, dy = info["pose"][0] - start[0], info["pose"][1] - start[1]
    c, s = math.cos(start[2]), math.sin(start[2])
    half = per.map.size * per.resolution / 2
    assert per.map.pose.x == pytest.approx(half + c * dx + s * dy, abs=1e-4)
    assert per.map.pose.y == pytest.approx(half - s * dx + c * dy, abs=1e-4)


@needs_data
def test_ssag_show_writes_a_png(tmp_path):
    out = tmp_path / "graph.png"
    assert ssag_main(["show", "house_9", "--sources", "procthor", "--episode", "0",
                      "--step", "30", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000


def _grid(h=40, w=40):
    return np.zeros((NUM_CHANNELS, h, w), np.float32)


def test_enclosed_unknown_pockets_join_free_space_but_open_or_large_ones_do_not():
    g = _grid()
    g[EXPLORED, 5:35, 5:35] = 1
    g[EXPLORED, 10:14, 10:14] = 0  # enclosed pocket: 16 cells = 0.04 m² at 5 cm
    g[EXPLORED, 20:30, 20:30] = 0  # enclosed pocket: 100 cells = 0.25 m²
    free = segmentation_free_space(g, 0.05, pocket_max_area=0.1)
    assert free[10:14, 10:14].all()  # small pocket filled
    assert not free[20:30, 20:30].any()  # larger than 0.1 m²: kept unknown
    assert not free[0:5, :].any()  # the outside touches the border: never filled
    g[OBSTACLE, 11, 11] = 1
    assert not segmentation_free_space(g, 0.05, 0.1)[11, 11]  # obstacles stay obstacles
    np.testing.assert_array_equal(segmentation_free_space(g, 0.05, 0.0), free_space(g))


def test_room_footprints_take_in_nearby_furniture_by_nearest_room():
    g = _grid()
    rooms = np.zeros((40, 40), np.int32)
    rooms[5:35, 5:19] = 1
    rooms[5:35, 21:35] = 2
    g[OBSTACLE, 5:35, 19:21] = 1  # the wall between: col 19 nearer room 1, col 20 room 2
    g[OBSTACLE, 15:18, 8:11] = 1  # furniture inside room 1 ...
    rooms[15:18, 8:11] = 0  # ... is not in F, so not in the room
    g[SEMANTIC_START + 3, 38, 38] = 0.95  # √32 cells = 0.28 m from room 2's corner (34, 34)
    out = room_footprints(rooms, g, 0.05, reach=0.2)
    assert (out[15:18, 8:11] == 1).all()
    assert (out[5:35, 19] == 1).all() and (out[5:35, 20] == 2).all()
    assert out[38, 38] == 0 and out[36, 36] == 0  # too far; plain unknown is never grown into
    assert room_footprints(rooms, g, 0.05, reach=0.3)[38, 38] == 2
    np.testing.assert_array_equal(out[rooms > 0], rooms[rooms > 0])  # rooms keep their cells


def test_a_failing_segmentation_is_counted_and_the_last_good_graph_kept(monkeypatch):
    import common.ssag.perception as perception_module

    cfg, env, per = _setup(interval=5)
    obs, _ = env.reset(options={"episode": episode(env, 3.0, 2.5, 0.0)})
    per.reset(obs)
    good, rooms = per.graph, per.rooms
    assert good.num_nodes >= 1 and per.failed_updates == 0

    def broken(*args, **kwargs):
        raise IndexError("segmentation kernel out of bounds")

    monkeypatch.setattr(perception_module, "segment_rooms", broken)
    for _ in range(5):
        obs, *_ = env.step(Action.LEFT)
        per.step(obs)  # the 5th step refreshes and fails
    assert per.failed_updates == 1 and "IndexError" in per.last_failure
    assert per.graph is good and per.rooms is rooms and per.graph_updates == 1
    monkeypatch.undo()
    assert per.refresh() is not good and per.failed_updates == 1 and per.graph_updates == 2


@pytest.mark.parametrize("bad", [np.zeros((4, 4)), np.zeros((NUM_CHANNELS, 8, 8), np.int8),
                                 "map"])
def test_graph_of_malformed_maps_is_refused_naming_the_argument(bad):
    from common.ssag.room_graph import build_room_graph

    cfg = load_config()
    with pytest.raises(ValueError, match="semantic_map"):
        build_room_graph(bad, np.zeros((8, 8), np.int32), load_cooccurrence().matrix,
                         cfg.perception.graph, 0.05)


def test_empty_map_and_map_without_free_cells_give_an_empty_graph():
    from common.ssag.room_graph import build_room_graph
    from common.ssag.segmentation import segment_rooms

    cfg = load_config()
    for grid in (np.zeros((NUM_CHANNELS, 64, 64), np.float32),
                 np.ones((NUM_CHANNELS, 64, 64), np.float32)):  # all obstacle: no free cell
        free = segmentation_free_space(grid, 0.05, cfg.perception.pocket_max_area)
        labels = segment_rooms(free, 0.05, cfg.perception.segmentation)
        assert not labels.any()
        g = build_room_graph(grid, labels, load_cooccurrence().matrix, cfg.perception.graph,
                             0.05)
        assert g.num_nodes == 0 and g.num_edges == 0


def test_furniture_is_free_adds_only_obstacle_cells_of_detected_objects():
    grid = np.zeros((NUM_CHANNELS, 20, 20), np.float32)
    grid[EXPLORED, 2:18, 2:18] = 1
    grid[OBSTACLE, 2:18, 2] = 1  # a wall
    grid[OBSTACLE, 8:12, 8:12] = 1  # a bed ...
    grid[SEMANTIC_START + object_index("bed"), 8:12, 8:12] = 0.95  # ... the detector saw
    grid[SEMANTIC_START + object_index("chair"), 15, 15] = 0.9  # an object on free floor
    plain = segmentation_free_space(grid, 0.05, 0.0)
    with_furniture = segmentation_free_space(grid, 0.05, 0.0, furniture_is_free=True)
    added = with_furniture & ~plain
    expected = np.zeros((20, 20), bool)
    expected[8:12, 8:12] = True
    np.testing.assert_array_equal(added, expected)
    assert not with_furniture[2:18, 2].any()  # the wall stays a wall
