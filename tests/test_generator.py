"""Procedural houses: structure, sizes, doors and connectivity measured on the grid."""

from __future__ import annotations

import math
from collections import Counter

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import room_index
from common.config import AgentConfig, WorldConfig
from common.world.scene import Scene
from common.world.sources.generator import generate_house

WORLD = WorldConfig()
AGENT = AgentConfig()
RES = WORLD.resolution
CELL_AREA = RES * RES
AREAS = {"bedroom": (8.0, 16.0), "bathroom": (3.0, 7.0), "living": (15.0, 35.0),
         "kitchen": (6.0, 15.0), "dining": (8.0, 16.0), "storage": (2.5, 6.5)}

seeds = st.integers(min_value=0, max_value=10**6)


def _components(mask: np.ndarray, conn: int = 4) -> np.ndarray:
    return cv2.connectedComponents(mask.astype(np.uint8), connectivity=conn)[1]


def _opening(scene: Scene) -> np.ndarray:
    return scene.floor & (scene.room_map < 0)


def _door_measure(scene: Scene, door) -> tuple[float, set[int]]:
    """(width along the wall, room ids on both sides) of a door, measured on the grid."""
    lab = _components(_opening(scene))
    i, j = scene.to_cell(*door.center)
    k = lab[i, j]
    assert k > 0, f"{scene.name}: door centre {door.center} is not in an opening"
    rows, cols = np.nonzero(lab == k)
    along_x = abs(math.cos(door.yaw)) > 0.5
    width = (cols.max() - cols.min() + 1 if along_x else rows.max() - rows.min() + 1) * RES
    depth = (rows.max() - rows.min() + 1 if along_x else cols.max() - cols.min() + 1)
    # step across the wall from the centre until a room (or outdoors) on each side
    nx, ny = (0.0, 1.0) if along_x else (1.0, 0.0)
    sides = set()
    for s in (-1, 1):
        d = (depth / 2 + 1) * RES
        r, c = scene.to_cell(door.center[0] + s * nx * d, door.center[1] + s * ny * d)
        sides.add(int(scene.room_map[r, c]))
    return width, sides


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_structure_and_sizes(seed: int) -> None:
    s = generate_house(seed, WORLD)
    n = len(s.rooms)
    assert 4 <= n <= 12
    assert sorted(r.id for r in s.rooms) == list(range(n))
    assert s.name == f"gen_{seed:05d}" and s.source == "generated" and not s.objects
    # grid semantics: rooms are floor and not walls; floor = rooms ∪ openings; margin outdoors
    assert not (s.walls & s.floor).any()
    assert ((s.room_map >= 0) <= s.floor).all()
    built = s.walls | s.floor
    m = math.ceil(0.5 / RES)
    assert not built[:m].any() and not built[-m:].any()
    assert not built[:, :m].any() and not built[:, -m:].any()
    kinds = Counter(r.label for r in s.rooms)
    assert kinds["living"] == 1 and kinds["kitchen"] == 1 and kinds["bathroom"] >= 1
    assert kinds["corridor"] <= 1 and kinds["bedroom"] >= 1
    meta = {r["id"]: r for r in s.metadata["generator"]["rooms"]}
    for r in s.rooms:
        r0, r1, c0, c1 = meta[r.id]["cells"]
        cells = s.room_map == r.id
        # the room is exactly its rectangle
        assert cells.sum() == (r1 - r0) * (c1 - c0)
        assert (s.room_map[r0:r1, c0:c1] == r.id).all()
        area = cells.sum() * CELL_AREA
        if r.label in AREAS:
            lo, hi = AREAS[r.label]
            assert lo - 1e-6 <= area <= hi + 1e-6, (seed, r.label, area)
        if r.label == "corridor":
            assert 1.0 - 1e-9 <= min(r1 - r0, c1 - c0) * RES <= 1.6 + 1e-9
        assert r.room_type == room_index({"living": "living room", "dining": "dining room",
                                          "storage": "None"}.get(r.label, r.label))
        # every room is surrounded by walls or door openings (a closed house)
        ring = cv2.dilate(cells.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        ring &= ~cells
        assert (s.walls[ring] | _opening(s)[ring]).all()


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_doors_and_connectivity(seed: int) -> None:
    s = generate_house(seed, WORLD)
    assert s.doors
    by_id = {r.id: r.label for r in s.rooms}
    door_pairs = set()
    for d in s.doors:
        width, sides = _door_measure(s, d)
        assert 0.8 - 1e-9 <= width <= 1.0 + 1e-9
        assert width == pytest.approx(d.width, abs=1e-9)
        assert sides == set(d.rooms), (seed, d, sides)
        door_pairs.add(frozenset(d.rooms))
    # every room reachable from every other through floor (4-connected)
    lab = _components(s.floor)
    assert len({int(lab[s.room_map == r.id][0]) for r in s.rooms}) == 1
    # ... and through the navigable space of the agent
    nav = s.navigable_map(AGENT.radius, AGENT.height)
    nlab = _components(nav)
    comps = set()
    for r in s.rooms:
        v = nlab[(s.room_map == r.id) & nav]
        assert v.size, f"seed {seed}: room {r.id} ({r.label}) has no navigable cell"
        comps |= set(np.unique(v).tolist())
    assert len(comps) == 1
    # bedrooms, bathrooms and storage open onto the corridor where there is one
    corridor = [r.id for r in s.rooms if r.label == "corridor"]
    if corridor:
        for r in s.rooms:
            if r.label in ("bedroom", "bathroom", "storage"):
                assert frozenset((r.id, corridor[0])) in door_pairs, (seed, r)
    # the kitchen borders the living or the dining room
    kit = [r.id for r in s.rooms if r.label == "kitchen"][0]
    near = cv2.dilate((s.room_map == kit).astype(np.uint8),
                      np.ones((2 * 4 + 1, 2 * 4 + 1), np.uint8)).astype(bool)
    assert any(by_id[int(v)] in ("living", "dining") for v in np.unique(s.room_map[near])
               if v >= 0 and v != kit)


@settings(max_examples=10, deadline=None)
@given(seeds)
def test_deterministic(seed: int) -> None:
    a, b = generate_house(seed, WORLD), generate_house(seed, WORLD)
    assert a.content_hash() == b.content_hash()
    assert generate_house(seed + 1, WORLD).content_hash() != a.content_hash()


def test_distribution_over_seeds() -> None:
    houses = [generate_house(s, WORLD) for s in range(200)]
    counts = Counter(len(h.rooms) for h in houses)
    assert set(counts) == set(range(4, 13))  # every count occurs
    assert max(counts.values()) < 3 * min(counts.values())  # roughly uniform
    frac = lambda key: np.mean([h.metadata["generator"][key] for h in houses])  # noqa: E731
    assert frac("dining") >= 0.30
    assert frac("corridor") >= 0.75
    assert 0.05 <= frac("l_shape") <= 0.8
    assert frac("front_door") >= 0.9
    # the living room holds the front door in most houses
    fronts = [next(h.room(d.rooms[0]).label for d in h.doors if d.rooms[1] == -1)
              for h in houses if h.metadata["generator"]["front_door"]]
    assert np.mean([f == "living" for f in fronts]) > 0.6


def test_other_resolution_and_wall_thickness() -> None:
    world = WorldConfig(resolution=0.1, wall_thickness=0.2)
    s = generate_house(7, world)
    assert s.resolution == 0.1
    for d in s.doors:
        assert 0.8 - 1e-9 <= d.width <= 1.0 + 1e-9
    lab = _components(s.floor)
    assert len({int(lab[s.room_map == r.id][0]) for r in s.rooms}) == 1


def test_bad_seed() -> None:
    with pytest.raises(ValueError, match="seed"):
        generate_house(-1, WORLD)
