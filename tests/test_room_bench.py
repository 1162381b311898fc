"""The room-segmentation measures of ``bench rooms``: true rooms in a map frame, the online
scorer and the boundary ceiling, on the hand-built two-room house (geometry known exactly)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.room_boundaries import boundary_lengths, boundary_shares, merge_shares, pair_merges
from common.categories import room_index
from common.config import load_config
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE
from common.mapping.frames import map_from_world
from common.reasoning.labels import true_room_labels
from common.world.sim.noise import Pose
from tests.scenes import two_room_house

S, RES = 480, 0.05


def _full_map(scene, frame) -> np.ndarray:
    """A perfect, fully explored semantic map of ``scene`` in ``frame`` (no objects)."""
    grid = np.zeros((NUM_CHANNELS, S, S), np.float32)
    grid[EXPLORED] = frame.world_grid_to_map(scene.floor, RES, fill=False)
    grid[OBSTACLE] = frame.world_grid_to_map(scene.walls, RES, fill=False)
    return grid


def test_true_room_labels_follow_the_start_pose_and_the_mask():
    scene = two_room_house()
    frame = map_from_world(Pose(5.0, 2.5, np.pi), S, RES)  # facing -x: x_map = 12 - (x - 5)
    mask = np.ones((S, S), bool)
    t = true_room_labels(scene, frame, mask)
    assert t.room_ids.tolist() == [1, 2]
    assert t.types.tolist() == [room_index("living room"), room_index("bedroom")]
    # world x in [0.5, 5.5) (living) lands at map x in (11.5, 16.5]; the bedroom at x < 11.85
    row = int(12.0 / RES)
    assert t.labels[row, int(14.0 / RES)] == 1 and t.labels[row, int(10.0 / RES)] == 2
    assert (t.labels > 0).sum() == (scene.room_map >= 0).sum()  # exact at yaw π, cell corners
    # the mask cuts, and a room under min_cells is dropped
    half = np.zeros((S, S), bool)
    half[:, int(11.5 / RES):] = True  # only the living-room side
    t = true_room_labels(scene, frame, half, min_cells=50)
    assert t.room_ids.tolist() == [1]
    with pytest.raises(ValueError, match="mask"):
        true_room_labels(scene, frame, np.ones((S, S)))


def test_online_scorer_on_a_perfect_map_matches_hand_computed_scores():
    """Adaptive cuts the 1 m door (2 segments for 2 rooms: P = R = 1); the paper mode's
    0.9 m prior does not (one segment: P = living / both rooms, R = 1 for both rooms)."""
    from bench.rooms_online import _Scorer

    scene = two_room_house()
    frame = map_from_world(Pose(3.0, 2.5, 0.0), S, RES)
    grid = _full_map(scene, frame)
    cfg = load_config(overrides=["perception.pocket_max_area=0"])
    seg = cfg.perception.segmentation
    sc = _Scorer(cfg, {m: seg.model_copy(update={"mode": m}) for m in ("adaptive", "paper")})
    sc.score("end", "test", grid, scene, frame)
    out = sc.summary()["end"]
    a, p = out["adaptive"]["test"], out["paper"]["test"]
    assert a["segments_per_room"] == 1.0 and a["precision"] > 0.97 and a["recall"] > 0.97
    living, bed = 100 * 80, 77 * 80
    assert p["segments_per_room"] == 0.5
    assert p["precision"] == pytest.approx(living / (living + bed + 3 * 20), abs=0.01)
    assert p["recall"] == pytest.approx(1.0, abs=0.01)
    assert out["adaptive"]["all"]["maps"] == 1 and a["nodes"] == 2
    assert set(a["type_accuracy"]) == {"prior", "gat", "fusion"}
    # the one door pair: adaptive keeps it apart, paper merges it; neither room is narrow
    assert a["merges"]["door"]["pairs"] == 1 and a["merges"]["door"]["merged"] == 0
    assert p["merges"]["door"]["merged"] == 1 and p["merges"]["door"]["merged_narrow"] == 0
    assert p["merges"]["rooms"] == 2 and p["merges"]["open"]["pairs"] == 0


def test_boundary_lengths_of_a_door_and_of_an_open_plan():
    scene = two_room_house()  # a 4 m wall between the rooms with a 1 m door
    b = boundary_lengths(scene.room_map, scene.walls, scene.resolution)
    assert b["door"] == pytest.approx(1.0) and b["open"] == 0
    assert b["wall"] == pytest.approx(3.0, abs=0.15)
    walls = scene.walls.copy()
    walls[10:90, 110:113] = False  # no wall at all: an open plan
    o = boundary_lengths(scene.room_map, walls, scene.resolution)
    assert o["open"] == pytest.approx(4.0) and o["open_over_2m"] == pytest.approx(4.0)
    assert o["wall"] <= 0.15 and o["door"] == 0
    shares = boundary_shares([b, o])
    assert shares["door_share"] == pytest.approx(1.0 / (b["wall"] + 1 + o["wall"] + 4), abs=1e-4)
    one_room = np.where(scene.room_map == 1, 0, scene.room_map)
    assert boundary_lengths(one_room, scene.walls, RES)["wall"] == 0.0


def test_pair_merges_by_opening_and_by_narrow_room():
    scene = two_room_house()  # living | 0.15 m wall with a 1 m door | bedroom 3.85 m wide
    free, rooms = ~scene.walls, scene.room_map
    apart = pair_merges(rooms, free, rooms.astype(np.int32) + 1, RES)
    assert apart["door"] == {"pairs": 1, "merged": 0, "merged_narrow": 0}
    assert apart["open"]["pairs"] == 0
    one = pair_merges(rooms, free, free.astype(np.int32), RES)
    assert one["door"] == {"pairs": 1, "merged": 1, "merged_narrow": 0}  # neither is narrow
    walls = scene.walls.copy()
    walls[10:90, 110:113] = False  # no wall: an open plan, a 4 m opening
    open_plan = pair_merges(rooms, ~walls, (~walls).astype(np.int32), RES)
    assert open_plan["open"] == {"pairs": 1, "merged": 1, "merged_narrow": 0}
    assert open_plan["door"]["pairs"] == 0
    # a 0.85 m closet (columns 113..129) behind the 1 m door, then a wall with a 0.8 m door
    walls = scene.walls.copy()
    walls[10:90, 130:133] = True
    walls[40:56, 130:133] = False
    closet = rooms.copy()
    closet[10:90, 113:130] = 2
    closet[10:90, 130:133] = -1
    free = ~walls
    merged = np.where(closet == 2, 1, closet + 1).astype(np.int32) * free  # closet -> living
    m = pair_merges(closet, free, merged, RES)
    assert m["door"] == {"pairs": 2, "merged": 1, "merged_narrow": 1}
    assert (m["rooms"], m["narrow_rooms"], apart["narrow_rooms"]) == (3, 1, 0)
    assert pair_merges(closet, free, merged, RES, narrow_max=0.8)["door"]["merged_narrow"] == 0
    shares = merge_shares([apart, m])
    assert shares["door"]["merged_share"] == pytest.approx(1 / 3, abs=1e-4)
    assert shares["door"]["narrow_share_of_merged"] == 1.0
    assert shares["open"]["merged_share"] is None
    assert (shares["rooms"], shares["narrow_rooms"]) == (5, 1)
    with pytest.raises(ValueError, match="one 2-D shape"):
        pair_merges(closet, free[:, :10], merged, RES)
    with pytest.raises(ValueError, match="free must be a bool grid"):
        pair_merges(closet, free.astype(np.uint8), merged, RES)
    with pytest.raises(ValueError, match="labels must hold integer ids"):
        pair_merges(closet, free, merged.astype(np.float32), RES)


def test_mode_variants_parse_and_bad_ones_exit_naming_the_field():
    from bench.rooms import mode_config

    base = load_config().perception.segmentation
    c = mode_config(base, "paper@door_width=1.2@min_room_area=2")
    assert c.mode == "paper" and c.door_width == 1.2 and c.min_room_area == 2.0
    assert mode_config(base, "adaptive") == base.model_copy(update={"mode": "adaptive"})
    for bad, word in (("nope", "nope"), ("paper@door_wdth=1", "door_wdth"),
                      ("paper@door_width=-1", "door_width"), ("paper@door_width", "FIELD")):
        with pytest.raises(SystemExit, match=word):
            mode_config(base, bad)


def test_identity_stability_counts_switches_of_the_id_under_a_true_room():
    from bench.rooms_online import IdentityStability

    gt = np.zeros((40, 40), np.int32)
    gt[:, :20], gt[:, 20:] = 1, 2
    ids = IdentityStability()
    a = np.where(gt == 1, 5, 6)
    ids.update("r2v", a, gt)  # first sight: no pair yet
    ids.update("r2v", a, gt)  # same ids: 2 pairs, no switch
    b = np.where(gt == 1, 5, 7)
    ids.update("r2v", b, gt)  # room 2 changed id: 1 switch in 2 pairs
    ids.new_episode()
    ids.update("r2v", b, gt)  # a new episode starts afresh
    out = ids.summary()
    assert out["r2v"] == {"switch_rate": 0.25, "pairs": 4, "switches": 1}
    assert out["all"]["switch_rate"] == 0.25
