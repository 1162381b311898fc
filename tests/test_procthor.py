"""ProcTHOR loader: a hand-built house with known geometry, corrupt inputs, and the 14 shipped
houses checked against properties they must have (room types, connectivity, furniture inside
its room and clear of doors, chairs facing their tables)."""

from __future__ import annotations

import collections
import copy
import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import OBJECT_CLASSES, OTHER_OBJECT, object_index
from common.config import WorldConfig
from common.world.raster import polygon_mask
from common.world.scene import Scene, SceneRejected, object_footprint
from common.world.sources.procthor import (
    OBJECT_TYPE_TO_CLASS,
    AssetInfo,
    house_paths,
    load_assets,
    load_procthor,
    object_extents,
    unity_yaw_to_world,
)

DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()
PROCTHOR = DATA / "procthor"

# 0.16 m walls: no wall face, door edge or bed edge of the hand-built house falls on a cell
# centre (centres sit at odd multiples of 0.025 m), so cell counts are exact.
WORLD = WorldConfig(resolution=0.05, wall_thickness=0.16)
RES, HALF = 0.05, 0.08

# ---- a hand-built house -----------------------------------------------------------------------
# Room A (Bedroom) x 0..4.02, z 0..3.01; room B (Bathroom) x 4.02..7.03, z 0..3.01. The door in
# the shared wall is measured along wall0 from polygon[0] = (4.02, 3.01) towards (4.02, 0): hole
# x 0.52..1.49 is z 2.49..1.52 (measured from the id's start (4.02, 0) it would be z 0.52..1.49).

ASSETS = {
    "Bed_T": AssetInfo("Bed", (1.2, 0.8, 2.0)),
    "Book_T": AssetInfo("Book", (0.2, 0.05, 0.3)),
    "Paint_T": AssetInfo("Painting", (0.8, 0.6, 0.03)),
    "Bar_T": AssetInfo("Desk", (2.0, 0.5, 0.2)),
}


def _wall(room: str, a: tuple[float, float], b: tuple[float, float], height: float = 2.5):
    lo, hi = min(a, b), max(a, b)
    return {
        "id": f"wall|{room}|{lo[0]:.2f}|{lo[1]:.2f}|{hi[0]:.2f}|{hi[1]:.2f}",
        "roomId": f"room|{room}" if room != "exterior" else "room|1",
        "polygon": [{"x": a[0], "y": 0, "z": a[1]}, {"x": b[0], "y": 0, "z": b[1]},
                    {"x": a[0], "y": height, "z": a[1]}, {"x": b[0], "y": height, "z": b[1]}],
    }


def _rect_walls(room: str, x0: float, x1: float, z1: float) -> list[dict]:
    c = [(x0, 0.0), (x0, z1), (x1, z1), (x1, 0.0)]
    return [_wall(room, c[i], c[(i + 1) % 4]) for i in range(4)]


def _obj(oid: str, asset: str, pos: tuple[float, float, float], rot_y: float, children=()):
    return {"id": oid, "assetId": asset, "position": dict(zip("xyz", pos, strict=True)),
            "rotation": {"x": 0, "y": rot_y, "z": 0}, "children": list(children)}


def mini_house(hole: tuple[float, float] = (0.52, 1.49)) -> dict:
    walls = _rect_walls("1", 0.0, 4.02, 3.01) + _rect_walls("2", 4.02, 7.03, 3.01)
    walls[2] = _wall("1", (4.02, 3.01), (4.02, 0.0))  # shared wall, polygon from the top end
    for a, b in [((0, 0), (0, 3.01)), ((0, 3.01), (4.02, 3.01)), ((0, 0), (4.02, 0)),
                 ((4.02, 3.01), (7.03, 3.01)), ((7.03, 0), (7.03, 3.01)), ((4.02, 0), (7.03, 0))]:
        walls.append(_wall("exterior", a, b))
    return {
        "rooms": [
            {"id": "room|1", "roomType": "Bedroom", "floorPolygon": [
                {"x": 0, "y": 0, "z": 0}, {"x": 0, "y": 0, "z": 3.01},
                {"x": 4.02, "y": 0, "z": 3.01}, {"x": 4.02, "y": 0, "z": 0}]},
            {"id": "room|2", "roomType": "Bathroom", "floorPolygon": [
                {"x": 4.02, "y": 0, "z": 0}, {"x": 4.02, "y": 0, "z": 3.01},
                {"x": 7.03, "y": 0, "z": 3.01}, {"x": 7.03, "y": 0, "z": 0}]},
        ],
        "walls": walls,
        "doors": [
            {"id": "door|1|2", "room0": "room|1", "room1": "room|2",
             "wall0": "wall|1|4.02|0.00|4.02|3.01", "wall1": "wall|2|4.02|0.00|4.02|3.01",
             "holePolygon": [{"x": hole[0], "y": 0, "z": 0}, {"x": hole[1], "y": 2.1, "z": 0}]},
            {"id": "door|ext", "room0": "room|2", "room1": "room|2",
             "wall0": "wall|2|7.03|0.00|7.03|3.01", "wall1": "wall|exterior|7.03|0.00|7.03|3.01",
             "holePolygon": [{"x": 1.0, "y": 0, "z": 0}, {"x": 2.0, "y": 2.1, "z": 0}]},
        ],
        "objects": [
            _obj("Bed|1|0", "Bed_T", (2.0, 0.4, 1.5), 90.0,
                 [_obj("Book|1|1", "Book_T", (2.0, 0.825, 1.5), 90.0)]),
            _obj("Painting|1|2", "Paint_T", (1.0, 1.5, -0.01), 0.0),  # hangs just outside
            _obj("Bar|2|0", "Bar_T", (5.5, 0.25, 1.5), 30.0),
        ],
        "windows": [],
    }


def _write(tmp_path: Path, house: dict | str, name: str = "house_7.json") -> Path:
    p = tmp_path / name
    p.write_text(house if isinstance(house, str) else json.dumps(house))
    return p


def _centres_between(lo: float, hi: float, offset: float) -> int:
    """Cells whose centre (in ProcTHOR coordinates) lies strictly between lo and hi."""
    c = (np.arange(-200, 400) + 0.5) * RES - offset
    return int(np.count_nonzero((c > lo) & (c < hi)))


@pytest.fixture(scope="module")
def mini(tmp_path_factory) -> Scene:
    return load_procthor(_write(tmp_path_factory.mktemp("mini"), mini_house()), WORLD, ASSETS)


def test_mini_frame_rooms_and_areas(mini: Scene) -> None:
    assert mini.name == "house_7" and mini.source == "procthor"
    ox, oy = mini.metadata["offset"]
    assert ox == pytest.approx(0.5) and oy == pytest.approx(0.5)  # margin 0.5 m, min at 0
    assert [(r.id, r.type_name, r.label) for r in mini.rooms] == [
        (0, "bedroom", "Bedroom"), (1, "bathroom", "Bathroom")]
    assert mini.metadata["room_ids"] == ["room|1", "room|2"]
    assert mini.ceiling_height == pytest.approx(2.5)
    # room interiors: polygon minus half a wall on every side, counted cell by cell
    na = _centres_between(HALF, 4.02 - HALF, ox) * _centres_between(HALF, 3.01 - HALF, oy)
    nb = _centres_between(4.02 + HALF, 7.03 - HALF, ox) * _centres_between(HALF, 3.01 - HALF, oy)
    assert na == 77 * 57 and nb == 57 * 57  # hand count: 0.125..3.925 and 0.125..2.925 etc.
    assert np.count_nonzero(mini.room_map == 0) == na
    assert np.count_nonzero(mini.room_map == 1) == nb
    # continuous area within one cell row of the raster
    area_a = (4.02 - 2 * HALF) * (3.01 - 2 * HALF)
    assert abs(na * RES**2 - area_a) <= RES * (4.02 - 2 * HALF)
    assert not (mini.walls & mini.floor).any()
    assert (mini.room_map[mini.walls] == -1).all()


def test_mini_door_opening(mini: Scene) -> None:
    ox, oy = mini.metadata["offset"]
    opening = mini.floor & (mini.room_map == -1)
    rows, cols = np.nonzero(opening)
    # rows: hole z 1.52..2.49 (from polygon[0]); cols: the wall band |x - 4.02| < 0.08
    assert set(rows) == set(np.nonzero(
        [(1.52 < (r + 0.5) * RES - oy < 2.49) for r in range(mini.shape[0])])[0])
    assert len(set(rows)) == _centres_between(1.52, 2.49, oy) == 20
    assert len(set(cols)) == _centres_between(4.02 - HALF, 4.02 + HALF, ox) == 3
    assert abs(len(set(rows)) * RES - 0.97) <= RES  # opening width within one cell
    (door,) = mini.doors  # the exterior door is kept closed and is no Door
    assert door.width == pytest.approx(0.97)
    assert door.center == pytest.approx((4.02 + ox, 3.01 - 1.005 + oy))
    assert math.sin(door.yaw) == pytest.approx(-1.0)  # the wall runs from z 3.01 towards 0
    assert door.rooms == (0, 1)
    assert mini.metadata["door_sources"] == ["door|1|2"]
    (ext,) = mini.metadata["exterior_doors"]
    assert ext["id"] == "door|ext" and ext["width"] == pytest.approx(1.0)
    # both rooms in one free component; the outdoors reaches neither (exterior door closed)
    _, lab = cv2.connectedComponents((~mini.walls).astype(np.uint8), connectivity=4)
    a, b = lab[mini.room_map == 0], lab[mini.room_map == 1]
    assert len(set(a)) == 1 and set(a) == set(b)
    assert lab[0, 0] not in set(a)


def test_mini_objects(mini: Scene) -> None:
    ox, oy = mini.metadata["offset"]
    bed, book, painting, bar = mini.objects
    assert [o.id for o in mini.objects] == [1, 2, 3, 4]
    assert mini.metadata["object_ids"] == ["Bed|1|0", "Book|1|1", "Painting|1|2", "Bar|2|0"]
    assert bed.category == object_index("bed") and bed.label == "Bed"
    assert book.category == object_index("book")
    assert painting.category == OTHER_OBJECT and painting.label == "Painting"
    # bed: bb (x 1.2, y 0.8, z 2.0) at (2.0, 0.4, 1.5) turned 90°: 2.0 m along world x
    c = bed.corners()
    assert c[:, 0].min() == pytest.approx(1.0 + ox) and c[:, 0].max() == pytest.approx(3.0 + ox)
    assert c[:, 1].min() == pytest.approx(0.9 + oy) and c[:, 1].max() == pytest.approx(2.1 + oy)
    assert (bed.z_min, bed.z_max) == pytest.approx((0.0, 0.8))
    assert object_footprint(bed, mini.shape, RES).sum() == 40 * 24
    assert (book.z_min, book.z_max) == pytest.approx((0.8, 0.85))
    assert bed.room == book.room == 0 and bar.room == 1
    assert painting.room == 0  # centre 1 cm outside the polygon: snapped to the room
    assert painting.z_min == pytest.approx(1.2)


def test_rotation_convention_analytic(mini: Scene) -> None:
    # Unity: rotation θ about +y maps local +x to Ry(θ)·x̂ = (cos θ, 0, −sin θ) (left-handed,
    # standard matrix); in our (x, y=z) frame that direction has angle −θ.
    bar = mini.objects[3]
    edge = bar.corners()[1] - bar.corners()[0]  # along the object's local +x (2.0 m long)
    th = math.radians(30.0)
    assert edge == pytest.approx([2.0 * math.cos(th), -2.0 * math.sin(th)])


@settings(max_examples=40, deadline=None)
@given(st.floats(-720.0, 720.0, allow_nan=False))
def test_unity_yaw_maps_local_axes(theta: float) -> None:
    t = math.radians(theta)
    ry = np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])
    yaw = unity_yaw_to_world(theta)
    assert -math.pi < yaw <= math.pi
    for local, ours in (((1, 0, 0), (math.cos(yaw), math.sin(yaw))),
                        ((0, 0, 1), (-math.sin(yaw), math.cos(yaw)))):
        v = ry @ np.array(local, dtype=float)
        assert (v[0], v[2]) == pytest.approx(ours, abs=1e-9)


def test_tilted_extents() -> None:
    # a bat lying on its side (rotation.x 270): its 0.96 m length becomes horizontal along z
    assert object_extents((0.08, 0.96, 0.09), (270.0, 0.0, 0.0)) == pytest.approx(
        (0.08, 0.09, 0.96))
    assert object_extents((0.08, 0.96, 0.09), (0.0, 0.0, 90.0)) == pytest.approx(
        (0.96, 0.08, 0.09))
    assert object_extents((1.0, 2.0, 3.0), (0.0, 0.0, 0.0)) == (1.0, 2.0, 3.0)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.05, 1.6), st.floats(0.7, 1.3))
def test_opening_follows_hole(tmp_path_factory, start: float, width: float) -> None:
    end = min(start + width, 3.0)
    s = load_procthor(_write(tmp_path_factory.mktemp("h"), mini_house((start, end))), WORLD,
                      ASSETS)
    oy = s.metadata["offset"][1]
    rows = set(np.nonzero(s.floor & (s.room_map == -1))[0])
    z = {(r + 0.5) * RES - oy for r in rows}
    # every opening row lies on the hole (from polygon[0] at z 3.01), with at most the two
    # rows that straddle the hole's ends missing or added
    assert all(3.01 - end - RES / 2 <= zz <= 3.01 - start + RES / 2 for zz in z)
    assert abs(len(rows) - _centres_between(3.01 - end, 3.01 - start, oy)) <= 1
    assert s.doors[0].width == pytest.approx(end - start)


def test_door_at_corner_keeps_crossing_wall(tmp_path: Path) -> None:
    # hole x 0..1 from polygon[0] (4.02, 3.01): it reaches the corner with the top exterior
    # wall, whose band z 2.93..3.09 must stay whole; the opening stops at that wall's face.
    h = mini_house((0.0, 1.0))
    closed = copy.deepcopy(h)
    closed["doors"] = []
    s = load_procthor(_write(tmp_path, h), WORLD, ASSETS)
    ref = load_procthor(_write(tmp_path, closed, "house_8.json"), WORLD, ASSETS)
    ox, oy = s.metadata["offset"]
    opening = s.floor & (s.room_map == -1)
    assert (ref.walls & ~s.walls == opening).all()
    rows, cols = np.nonzero(opening)
    assert len(set(rows)) == _centres_between(2.01, 3.01 - HALF, oy)
    assert len(set(cols)) == _centres_between(4.02 - HALF, 4.02 + HALF, ox)


def test_unknown_room_type_and_uneven_walls(tmp_path: Path) -> None:
    h = mini_house()
    h["rooms"][1]["roomType"] = "Closet"
    h["walls"][0]["polygon"][2]["y"] = 3.0  # one wall 0.5 m taller than the others
    s = load_procthor(_write(tmp_path, h), WORLD, ASSETS)
    assert s.rooms[1].type_name == "None" and s.rooms[1].label == "Closet"
    assert s.ceiling_height == WORLD.ceiling_height
    assert s.metadata["ceiling_source"] == "config"


# ---- corrupt input --------------------------------------------------------------------------


def _rejected(tmp_path: Path, house: dict | str, assets=ASSETS) -> SceneRejected:
    with pytest.raises(SceneRejected) as e:
        load_procthor(_write(tmp_path, house), WORLD, assets)
    assert "house_7.json" in e.value.detail
    return e.value


def test_missing_field(tmp_path: Path) -> None:
    h = mini_house()
    del h["rooms"][1]["roomType"]
    e = _rejected(tmp_path, h)
    assert e.reason == "malformed_house" and "rooms[1].roomType: missing" in e.detail


def test_bad_number(tmp_path: Path) -> None:
    h = mini_house()
    h["rooms"][0]["floorPolygon"][1]["x"] = "abc"
    e = _rejected(tmp_path, h)
    assert e.reason == "malformed_house" and "rooms[0].floorPolygon[1].x" in e.detail
    text = json.dumps(mini_house()).replace('"y": 0.4', '"y": NaN', 1)  # the bed's position.y
    e = _rejected(tmp_path, text)
    assert "objects[0].position.y: expected a finite number" in e.detail


def test_unknown_asset(tmp_path: Path) -> None:
    h = mini_house()
    h["objects"][0]["children"][0]["assetId"] = "Nope_1"
    e = _rejected(tmp_path, h)
    assert e.reason == "unknown_asset" and "objects[0].children[0].assetId" in e.detail


@pytest.mark.parametrize("mutate, reason, where", [
    (lambda h: h.update(rooms=[]), "no_rooms", "rooms"),
    (lambda h: h["doors"][0].update(wall0="wall|9|0|0|1|1"), "malformed_house", "doors[0].wall0"),
    (lambda h: h["doors"][0]["holePolygon"][1].update(x=3.5), "bad_geometry",
     "doors[0].holePolygon"),
    (lambda h: h["rooms"][0].update(floorPolygon=h["rooms"][0]["floorPolygon"][:2]),
     "bad_geometry", "rooms[0].floorPolygon"),
    (lambda h: h["objects"].append({"id": "x"}), "malformed_house", "objects[3].assetId"),
    (lambda h: h.pop("walls"), "malformed_house", "walls: missing"),
])
def test_rejections(tmp_path: Path, mutate, reason: str, where: str) -> None:
    h = copy.deepcopy(mini_house())
    mutate(h)
    e = _rejected(tmp_path, h)
    assert e.reason == reason and where in e.detail


def test_unreadable(tmp_path: Path) -> None:
    assert _rejected(tmp_path, "{not json").reason == "unreadable"
    with pytest.raises(SceneRejected) as e:
        load_procthor(tmp_path / "house_404.json", WORLD, ASSETS)
    assert e.value.reason == "unreadable" and "house_404.json" in e.value.detail


def test_assets_errors(tmp_path: Path) -> None:
    with pytest.raises(SceneRejected) as e:
        load_assets(tmp_path)
    assert e.value.reason == "unreadable" and "assets.json" in e.value.detail
    (tmp_path / "assets.json").write_text(json.dumps(
        {"Bed_1": {"objectType": "Bed", "boundingBox": {"x": 1, "y": -0.5, "z": 2}}}))
    with pytest.raises(SceneRejected) as e:
        load_assets(tmp_path)
    assert e.value.reason == "malformed_assets"
    assert "assets.json: ['Bed_1'].boundingBox" in e.value.detail
    (tmp_path / "assets.json").write_text(json.dumps({"Bed_1": {"boundingBox": {}}}))
    with pytest.raises(SceneRejected) as e:
        load_assets(tmp_path)
    assert "['Bed_1'].boundingBox.x: missing" in e.value.detail
    # a house next to a broken assets.json is rejected for it
    _write(tmp_path, mini_house())
    with pytest.raises(SceneRejected) as e:
        load_procthor(tmp_path / "house_7.json", WORLD)
    assert e.value.reason == "malformed_assets"


def test_mapping_table() -> None:
    expect = {"Chair": "chair", "ArmChair": "chair", "Stool": "chair", "Sofa": "couch",
              "HousePlant": "potted plant", "Bed": "bed", "Toilet": "toilet",
              "Television": "tv", "DiningTable": "dining table", "Oven": "oven",
              "Sink": "sink", "Fridge": "refrigerator", "Book": "book", "AlarmClock": "clock",
              "Vase": "vase", "Cup": "cup", "Mug": "cup", "Bottle": "bottle",
              "WineBottle": "bottle"}
    for t, c in expect.items():
        assert OBJECT_CLASSES[OBJECT_TYPE_TO_CLASS[t]] == c
    assert set(OBJECT_TYPE_TO_CLASS.values()) == set(range(len(OBJECT_CLASSES)))
    assert "Desk" not in OBJECT_TYPE_TO_CLASS and "Painting" not in OBJECT_TYPE_TO_CLASS


# ---- the shipped houses ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def houses() -> list[tuple[Scene, dict]]:
    if not (PROCTHOR / "assets.json").exists():
        pytest.skip(f"ProcTHOR data not found at {PROCTHOR}")
    assets = load_assets(PROCTHOR)
    return [(load_procthor(p, WorldConfig(), assets), json.loads(p.read_text()))
            for p in house_paths(PROCTHOR)]


def _flat(objs: list[dict]) -> list[dict]:
    out = []
    for o in objs:
        out.append(o)
        out.extend(_flat(o.get("children") or []))
    return out


def test_all_houses_load(houses) -> None:
    assert len(houses) == 14
    for s, h in houses:
        assert sorted(r.type_name for r in s.rooms) == sorted(
            ["bedroom", "bathroom", "kitchen", "living room"])
        assert [r.label for r in s.rooms] == [r["roomType"] for r in h["rooms"]]
        assert all((s.room_map == r.id).sum() * 0.05**2 > 2.0 for r in s.rooms)
        assert s.ceiling_height == pytest.approx(max(p["y"] for w in h["walls"]
                                                      for p in w["polygon"]))
        assert s.metadata["ceiling_source"] == "walls"


def test_object_counts(houses) -> None:
    types = {aid: a.object_type for aid, a in load_assets(PROCTHOR).items()}
    for s, h in houses:
        raw = [types[o["assetId"]] for o in _flat(h["objects"])]
        want = collections.Counter(OBJECT_TYPE_TO_CLASS.get(t, OTHER_OBJECT) for t in raw)
        assert collections.Counter(o.category for o in s.objects) == want
        assert [o.label for o in s.objects] == raw


def test_rooms_connected_by_openings(houses) -> None:
    for s, _ in houses:
        free = (s.floor & ~s.walls).astype(np.uint8)
        _, lab = cv2.connectedComponents(free, connectivity=4)
        assert len({int(lab[s.room_map == r.id][0]) for r in s.rooms}) == 1, s.name
        # without the door openings the rooms fall apart, except those joined by open walls
        closed = free & (s.room_map >= 0)
        _, lab2 = cv2.connectedComponents(closed.astype(np.uint8), connectivity=4)
        comps = {int(np.bincount(lab2[s.room_map == r.id]).argmax()) for r in s.rooms}
        open_pairs = {d.rooms for d, src in zip(s.doors, s.metadata["door_sources"], strict=True)
                      if src.startswith("open_wall")}
        assert len(comps) == len(s.rooms) - len(open_pairs), s.name
        # the outdoors never touches a room (exterior doors stay closed)
        _, lab3 = cv2.connectedComponents((~s.walls).astype(np.uint8), connectivity=4)
        assert lab3[0, 0] not in set(lab3[s.room_map >= 0].tolist()), s.name


def test_open_walls_join_kitchen_and_living_room(houses) -> None:
    kinds = collections.Counter()
    for s, h in houses:
        for d, src in zip(s.doors, s.metadata["door_sources"], strict=True):
            kinds[src.split("|")[0]] += 1
            if src.startswith("open_wall"):
                assert {s.room(i).type_name for i in d.rooms} == {"kitchen", "living room"}
        interior = [d for d in h["doors"] if d["room0"] != d["room1"]]
        assert sum(src.startswith("door") for src in s.metadata["door_sources"]) == len(interior)
        assert len(s.metadata["exterior_doors"]) == len(h["doors"]) - len(interior)
    assert kinds["door"] == 36 and kinds["open_wall"] == 11


def test_beds_in_bedrooms_toilets_in_bathrooms(houses) -> None:
    n = collections.Counter()
    for s, _ in houses:
        for o in s.objects:
            if o.category_name in ("bed", "toilet"):
                want = "bedroom" if o.category_name == "bed" else "bathroom"
                assert s.room(o.room).type_name == want, (s.name, o)
                n[o.category_name] += 1
    assert n == {"bed": 19, "toilet": 14}


def test_big_objects_stay_in_their_room(houses) -> None:
    """Beds, sofas, dressers and fridges back onto walls without crossing them: no footprint
    cell lies outside the object's own floor polygon, and at most 25 % overlaps the 15 cm wall
    band (ProcTHOR leaves ~2 cm to the wall line; half a wall is 7.5 cm, a thin dresser 0.29 m).
    The same footprints not turned by 90° would cross walls (checked as the failing variant)."""
    worst_wrong, n = 0.0, 0
    for s, h in houses:
        off = np.array(s.metadata["offset"])
        masks = [polygon_mask(s.shape, np.array([(q["x"], q["z"]) for q in r["floorPolygon"]])
                              + off, s.resolution) for r in h["rooms"]]
        for o in s.objects:
            if o.label not in ("Bed", "Sofa", "Dresser", "Fridge"):
                continue
            n += 1
            fp = object_footprint(o, s.shape, s.resolution)
            assert not (fp & ~masks[o.room]).any(), (s.name, o)
            assert (fp & s.walls).sum() <= 0.25 * fp.sum(), (s.name, o)
            if abs(math.sin(o.yaw)) > 0.99:
                wrong = object_footprint(dataclasses.replace(o, yaw=0.0), s.shape, s.resolution)
                worst_wrong = max(worst_wrong, (wrong & ~masks[o.room]).sum() / wrong.sum())
    assert n >= 50 and worst_wrong > 0.1


def test_objects_vertical_range(houses) -> None:
    for s, _ in houses:
        for o in s.objects:
            if o.label in ("Bed", "Sofa", "Dresser", "Fridge", "DiningTable", "Toilet"):
                assert o.z_min == pytest.approx(0.0, abs=0.01), (s.name, o)
            if o.label == "Painting":
                assert o.z_min > 0.5, (s.name, o)
            assert o.z_max <= s.ceiling_height


def _facing(yaw: float, direction: np.ndarray) -> float:
    """Cosine between an object's local +y axis (Unity's +z, its front) and a unit direction."""
    return -math.sin(yaw) * direction[0] + math.cos(yaw) * direction[1]


def test_chairs_face_their_table(houses) -> None:
    """Rotation sign from data: chairs whose yaw is near 0/180° (same under ±θ) face the nearest
    dining table along local +y (Unity +z); chairs near ±90° do so only with yaw = −θ."""
    same, ours, flipped = [], [], []
    for s, _ in houses:
        tables = [o for o in s.objects if o.label == "DiningTable"]
        for o in s.objects:
            if o.label != "Chair" or not tables:
                continue
            t = min(tables, key=lambda q: math.dist(q.center, o.center))
            d = np.subtract(t.center, o.center)
            if np.linalg.norm(d) > 1.2:
                continue
            d /= np.linalg.norm(d)
            if abs(math.sin(o.yaw)) < 0.5:
                same.append(_facing(o.yaw, d))
            else:
                ours.append(_facing(o.yaw, d))
                flipped.append(_facing(-o.yaw, d))
    assert len(same) >= 15 and min(same) > 0.5
    assert len(ours) >= 15 and min(ours) > 0 and max(flipped) < 0


def _zone(shape: tuple[int, int], centre: np.ndarray, u: np.ndarray, width: float) -> np.ndarray:
    """Cells within 0.4 m of a door opening of ``width`` centred at ``centre`` along ``u``."""
    n = np.array([-u[1], u[0]])
    p0, p1 = centre - u * width / 2, centre + u * width / 2
    return polygon_mask(shape, np.array([p0 + n * 0.4, p1 + n * 0.4, p1 - n * 0.4, p0 - n * 0.4]),
                        RES)


def test_door_fronts_clear_of_furniture(houses) -> None:
    """ProcTHOR keeps door fronts free: no floor-standing furniture (footprint >= 0.15 m^2, so
    not a baseball bat leaning on a wall) within 0.4 m of the loader's door openings; had the
    hole been measured from the start written in the wall's id, many would be."""
    ours = wrong = n_doors = 0
    for s, h in houses:
        blocking = np.zeros(s.shape, dtype=bool)
        for o in s.objects:
            if o.z_min < 0.4 and o.size[0] * o.size[1] >= 0.15:
                blocking |= object_footprint(o, s.shape, s.resolution)
        for d, src in zip(s.doors, s.metadata["door_sources"], strict=True):
            if src.startswith("door"):
                n_doors += 1
                u = np.array([math.cos(d.yaw), math.sin(d.yaw)])
                ours += int((_zone(s.shape, np.array(d.center), u, d.width) & blocking).sum())
        off = np.array(s.metadata["offset"])
        for d in h["doors"]:
            if d["room0"] != d["room1"]:
                x0, x1 = sorted(p["x"] for p in d["holePolygon"])
                ids = np.array([float(v) for v in d["wall0"].split("|")[2:]])
                u = (ids[2:] - ids[:2]) / np.linalg.norm(ids[2:] - ids[:2])
                centre = ids[:2] + u * (x0 + x1) / 2 + off
                wrong += int((_zone(s.shape, centre, u, x1 - x0) & blocking).sum())
    assert n_doors == 36 and ours == 0 and wrong > 100


def test_deterministic_and_saveable(houses, tmp_path: Path) -> None:
    s, _ = houses[0]
    again = load_procthor(PROCTHOR / f"{s.name}.json", WorldConfig())
    assert again.content_hash() == s.content_hash()
    s.save(tmp_path / "s.npz")
    assert Scene.load(tmp_path / "s.npz").content_hash() == s.content_hash()
