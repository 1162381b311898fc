"""Geodesic distances (FMM) and goal fields, against analytic geometry and hand-built scenes."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import OTHER_OBJECT
from common.config import AgentConfig, TaskConfig
from common.world.raster import label_regions
from common.world.scene import ObjectInstance, Room, Scene, object_footprint
from common.world.task import geodesic
from common.world.task.geodesic import (
    clear_memory_cache,
    compute_goal_field,
    geodesic_distance,
    goal_field,
    goal_field_key,
    goal_field_path,
)

RES = 0.05
AGENT = AgentConfig()
TASK = TaskConfig()
CHAIR, PLANT, BED = 0, 2, 3  # GOAL_CLASSES indices


def box_scene(h: int, w: int, extra_walls: np.ndarray | None = None,
              objects: tuple[ObjectInstance, ...] = (), border: int = 3,
              name: str = "box") -> Scene:
    """A single room: ``border`` cells of wall around an ``h×w`` grid, plus ``extra_walls``."""
    walls = np.zeros((h, w), dtype=bool)
    walls[:border, :] = walls[-border:, :] = True
    walls[:, :border] = walls[:, -border:] = True
    if extra_walls is not None:
        walls |= extra_walls
    floor = ~walls
    room_map = np.where(floor, 0, -1).astype(np.int16)
    return Scene(name=name, source="test", resolution=RES, walls=walls, floor=floor,
                 room_map=room_map, rooms=(Room(0, 4),), objects=objects)


def bed(center: tuple[float, float], size: tuple[float, float] = (1.0, 0.6),
        oid: int = 1) -> ObjectInstance:
    return ObjectInstance(id=oid, category=BED, center=center, size=size, yaw=0.0, z_min=0.0,
                          z_max=0.5)


def euclid_cells(src: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance (cells) from each cell centre to the nearest source centre."""
    return cv2.distanceTransform((~src).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


# ---- geodesic_distance ----------------------------------------------------------------------


def test_open_grid_matches_euclidean() -> None:
    h = w = 121
    src = np.zeros((h, w), dtype=bool)
    src[60, 60] = True
    d = geodesic_distance(np.ones((h, w), dtype=bool), src, RES)
    assert d.dtype == np.float32
    exact = euclid_cells(src) * RES
    assert d[60, 60] == 0.0
    assert d[60, 61] == pytest.approx(RES)  # a 4-neighbour is one cell away, centre to centre
    assert np.abs(d - exact).max() < RES  # within one cell everywhere
    assert np.abs(d - exact).max() < 0.35 * RES  # the bound measured in the module docstring
    assert d[60, 120] == pytest.approx(60 * RES, abs=0.35 * RES)
    assert d[120, 120] == pytest.approx(60 * math.sqrt(2) * RES, abs=0.35 * RES)


def test_flat_source_edge_is_exact_after_half_cell_correction() -> None:
    src = np.zeros((20, 50), dtype=bool)
    src[:, :5] = True  # a flat source edge: cell k columns away is exactly k·res away
    d = geodesic_distance(np.ones_like(src), src, RES)
    np.testing.assert_allclose(d[10, 5:], (np.arange(5, 50) - 4) * RES, rtol=0, atol=1e-6)
    assert (d[:, :5] == 0).all()


def test_l_shaped_wall_shortest_path_around_the_corners() -> None:
    h = w = 200  # 10 m × 10 m
    wall = np.zeros((h, w), dtype=bool)
    wall[0:140, 100:105] = True  # x ∈ [5, 5.25), y ∈ [0, 7)
    wall[135:140, 100:140] = True  # the L's foot: x ∈ [5, 7), y ∈ [6.75, 7)
    src = np.zeros((h, w), dtype=bool)
    src[40, 40] = True  # centre (2.025, 2.025)
    d = geodesic_distance(~wall, src, RES)
    a, p1, p2, b = (2.025, 2.025), (5.0, 7.0), (7.0, 7.0), (8.025, 2.025)
    expected = math.dist(a, p1) + math.dist(p1, p2) + math.dist(p2, b)  # 12.876 m
    got = float(d[40, 160])
    assert got == pytest.approx(expected, rel=0.02)
    assert got > math.dist(a, b) * 1.5  # far longer than the straight line (6 m)
    assert np.isinf(d[wall]).all()


def test_unreachable_is_inf() -> None:
    trav = np.ones((40, 40), dtype=bool)
    trav[10:30, 10] = trav[10:30, 29] = trav[10, 10:30] = trav[29, 10:30] = False  # a closed box
    src = np.zeros_like(trav)
    src[2, 2] = True
    d = geodesic_distance(trav, src, RES)
    assert np.isinf(d[11:29, 11:29]).all()
    assert np.isfinite(d[:5, :5]).all()


def test_degenerate_inputs() -> None:
    trav = np.ones((5, 6), dtype=bool)
    none = geodesic_distance(trav, np.zeros_like(trav), RES)
    assert none.shape == (5, 6) and np.isinf(none).all()
    assert geodesic_distance(np.ones((0, 4), bool), np.zeros((0, 4), bool), RES).shape == (0, 4)
    assert (geodesic_distance(trav, np.ones_like(trav), RES) == 0).all()
    one_row = np.zeros((1, 8), dtype=bool)
    one_row[0, 0] = True
    np.testing.assert_allclose(geodesic_distance(np.ones((1, 8), bool), one_row, RES),
                               np.arange(8)[None, :] * RES, atol=1e-6)
    # a source walled in on every side: itself 0, the rest unreachable, no exception
    walled = np.ones((9, 9), dtype=bool)
    walled[3:6, 3:6] = False
    src = np.zeros_like(walled)
    src[4, 4] = True
    d = geodesic_distance(walled, src, RES)
    assert d[4, 4] == 0 and np.isinf(d[~src]).all()
    with pytest.raises(ValueError, match="shape"):
        geodesic_distance(trav, np.zeros((5, 5), bool), RES)
    with pytest.raises(ValueError, match="bool"):
        geodesic_distance(trav.astype(np.uint8), np.zeros_like(trav), RES)
    with pytest.raises(ValueError, match="resolution"):
        geodesic_distance(trav, np.zeros_like(trav), 0.0)


def test_source_outside_traversable_counts() -> None:
    trav = np.ones((30, 30), dtype=bool)
    trav[10:14, 10:14] = False  # an object's footprint: not traversable ...
    src = ~trav  # ... but it is the source
    d = geodesic_distance(trav, src, RES)
    assert (d[src] == 0).all()
    assert d[12, 15] == pytest.approx(2 * RES, abs=1e-3)  # 2 cells right of column 13


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_obstacles_lower_bound_and_reachability(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = 60, 70
    trav = np.ones((h, w), dtype=bool)
    for _ in range(int(rng.integers(1, 8))):
        r, c = rng.integers(0, h), rng.integers(0, w)
        trav[r:r + rng.integers(1, 30), c:c + rng.integers(1, 4)] = False
        trav[r:r + rng.integers(1, 4), c:c + rng.integers(1, 30)] = False
    src = np.zeros_like(trav)
    src[tuple(rng.integers(0, (h, w)))] = True
    d = geodesic_distance(trav, src, RES)
    domain = trav | src
    _, labels = label_regions(domain, connectivity=4)
    reach = domain & (labels == labels[src][0])
    assert (np.isfinite(d) == reach).all()  # finite exactly on the source's 4-component
    assert (d[src] == 0).all() and (d[reach & ~src] >= RES - 1e-6).all()
    euclid = euclid_cells(src) * RES  # a geodesic is never shorter than the straight line
    assert (d[reach] >= euclid[reach] - 0.35 * RES).all()


# ---- goal fields ----------------------------------------------------------------------------


def test_success_region_of_a_room_with_one_object() -> None:
    obj = bed((2.25, 2.25))
    scene = box_scene(90, 90, objects=(obj,))
    f = compute_goal_field(scene, BED, AGENT, TASK)
    foot = object_footprint(obj, scene.shape, RES)
    assert (f.object_distance[foot] == 0).all()
    navigable = scene.navigable_map(AGENT.radius, AGENT.height)
    np.testing.assert_array_equal(f.navigable, navigable)
    # a convex room with one convex object: geodesic = straight line to the footprint
    euclid = euclid_cells(foot) * RES
    band = 0.5 * RES
    inside = navigable & (euclid <= 1.0 - band)
    outside = euclid > 1.0 + band
    assert inside.sum() > 500
    assert f.success_region[inside].all()
    assert not f.success_region[outside].any()
    assert not f.success_region[~navigable].any()
    # the footprint is 1.0 × 0.6 m at x ∈ [1.75, 2.75]: the cell 1.0 m left of its first
    # column's centre (col 35, x 1.775) is col 15 (x 0.775) and is on the boundary
    assert f.is_success(0.775, 2.25) and not f.is_success(0.725, 2.25)
    assert f.at(0.775, 2.25) == 0.0
    assert f.at(0.725, 2.25) == pytest.approx(RES, abs=1e-6)
    assert f.at(0.626, 2.25) == pytest.approx(3 * RES, abs=0.35 * RES)  # col 12
    assert f.at(-1.0, 2.0) == math.inf and not f.is_success(100.0, 2.0)
    assert np.isinf(f.distance_to_success[~navigable]).all()


def test_wall_between_blocks_straight_line_success() -> None:
    h = w = 90
    extra = np.zeros((h, w), dtype=bool)
    extra[:70, 50:52] = True  # a wall at x ∈ [2.5, 2.6) with a gap above y = 3.5
    obj = bed((3.0, 1.5), size=(0.4, 0.6))  # x ∈ [2.8, 3.2], just right of the wall
    scene = box_scene(h, w, extra_walls=extra, objects=(obj,))
    f = compute_goal_field(scene, BED, AGENT, TASK)
    x, y = 2.175, 1.525  # 0.65 m straight-line from the object, behind the wall
    r, c = scene.to_cell(x, y)
    assert f.navigable[r, c]
    assert not f.is_success(x, y)
    # through the gap: up to (2.5, 3.5), across, down to the object's top-left corner
    detour = math.dist((x, y), (2.5, 3.5)) + 0.1 + math.dist((2.6, 3.5), (2.8, 1.8))  # 3.81
    assert f.object_distance[r, c] == pytest.approx(detour, rel=0.05)
    assert math.isfinite(f.at(x, y)) and f.at(x, y) > 2.0
    # the same offset on the object's open side is a success
    assert f.is_success(3.825, 1.525)


def _box(oid: int, cat: int, center: tuple[float, float], size: tuple[float, float],
         z: tuple[float, float]) -> ObjectInstance:
    return ObjectInstance(id=oid, category=cat, center=center, size=size, yaw=0.0, z_min=z[0],
                          z_max=z[1])


def test_object_on_a_shelf_is_reached_across_the_shelf() -> None:
    shelf = _box(1, OTHER_OBJECT, (2.0, 2.0), (1.0, 0.4), (0.0, 1.0))  # blocks the agent
    plant = _box(2, PLANT, (2.0, 2.0), (0.2, 0.2), (1.0, 1.4))  # stands on it, cols 38..41
    scene = box_scene(80, 80, objects=(shelf, plant))
    f = compute_goal_field(scene, PLANT, AGENT, TASK)
    assert f.success_region.any()
    # 13 cells right of the plant's last column (x 2.075), just clear of the shelf's edge
    x, y = 2.725, 2.025
    assert f.navigable[scene.to_cell(x, y)] and not f.navigable[scene.to_cell(2.675, y)]
    assert f.object_distance[scene.to_cell(x, y)] == pytest.approx(0.65, abs=0.35 * RES)
    assert f.is_success(x, y)


def test_other_objects_still_block_the_object_distance() -> None:
    chair = _box(1, CHAIR, (2.0, 1.0), (0.4, 0.4), (0.0, 0.9))  # rows 16..23
    bench = _box(2, OTHER_OBJECT, (2.0, 1.45), (2.0, 0.3), (0.0, 0.5))  # beside it, not under
    scene = box_scene(80, 80, objects=(chair, bench))
    f = compute_goal_field(scene, CHAIR, AGENT, TASK)
    x, y = 2.025, 1.875  # 0.7 m straight across the bench from the chair
    assert f.navigable[scene.to_cell(x, y)]
    assert not f.is_success(x, y)
    around = math.dist((x, y), (1.0, 1.6)) + 0.3 + math.dist((1.0, 1.3), (1.8, 1.2))
    assert f.object_distance[scene.to_cell(x, y)] == pytest.approx(around, rel=0.05)


def test_absent_goal_gives_empty_field() -> None:
    scene = box_scene(40, 40)
    f = compute_goal_field(scene, 0, AGENT, TASK)
    assert not f.success_region.any() and np.isinf(f.distance_to_success).all()


def test_cache_round_trip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clear_memory_cache()
    scene = box_scene(60, 60, objects=(bed((1.5, 1.5)),))
    f1 = goal_field(scene, BED, AGENT, TASK, tmp_path)
    path = goal_field_path(tmp_path, scene, BED, goal_field_key(scene, BED, AGENT, TASK))
    assert path.exists() and list(tmp_path.iterdir()) == [path]  # no temp file left behind
    assert goal_field(scene, BED, AGENT, TASK, tmp_path) is f1  # the in-process LRU

    clear_memory_cache()

    def fail(*args: object) -> None:
        raise AssertionError("recomputed although the cache was valid")

    monkeypatch.setattr(geodesic, "compute_goal_field", fail)
    f2 = goal_field(scene, BED, AGENT, TASK, tmp_path)
    for name in ("object_distance", "navigable", "success_region", "distance_to_success"):
        np.testing.assert_array_equal(getattr(f2, name), getattr(f1, name))
    assert not f2.distance_to_success.flags.writeable
    # other settings are other keys
    key = goal_field_key(scene, BED, AGENT, TASK)
    assert goal_field_key(scene, BED, AGENT, TaskConfig(success_distance=0.5)) != key
    assert goal_field_key(scene, BED, AgentConfig(radius=0.2), TASK) != key
    assert goal_field_key(scene, 0, AGENT, TASK) != key


def _corrupt_garbage(path: Path, good: dict[str, np.ndarray]) -> None:
    path.write_bytes(b"not a zip file at all")


def _corrupt_truncated(path: Path, good: dict[str, np.ndarray]) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _corrupt_shape(path: Path, good: dict[str, np.ndarray]) -> None:
    np.savez(path, **{**good, "navigable": good["navigable"][:-1]})


def _corrupt_missing_key(path: Path, good: dict[str, np.ndarray]) -> None:
    np.savez(path, **{k: v for k, v in good.items() if k != "distance_to_success"})


def _corrupt_values(path: Path, good: dict[str, np.ndarray]) -> None:
    dts = good["distance_to_success"].copy()
    dts[good["success_region"]] = 1.0  # inconsistent with the success region
    np.savez(path, **{**good, "distance_to_success": dts})


@pytest.mark.parametrize("corrupt", [_corrupt_garbage, _corrupt_truncated, _corrupt_shape,
                                     _corrupt_missing_key, _corrupt_values])
def test_corrupt_cache_is_recomputed(tmp_path: Path, corrupt, caplog) -> None:
    clear_memory_cache()
    scene = box_scene(60, 60, objects=(bed((1.5, 1.5)),))
    f1 = goal_field(scene, BED, AGENT, TASK, tmp_path)
    path = goal_field_path(tmp_path, scene, BED, goal_field_key(scene, BED, AGENT, TASK))
    with np.load(path) as z:
        good = {k: z[k] for k in z.files}
    corrupt(path, good)
    clear_memory_cache()
    f2 = goal_field(scene, BED, AGENT, TASK, tmp_path)
    assert "recomputing" in caplog.text
    np.testing.assert_array_equal(f2.distance_to_success, f1.distance_to_success)
    with zipfile.ZipFile(path) as z:  # rewritten whole
        assert z.testzip() is None
    clear_memory_cache()
    caplog.clear()
    goal_field(scene, BED, AGENT, TASK, tmp_path)
    assert "recomputing" not in caplog.text
