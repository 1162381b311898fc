"""R2V loader: hand-written plans whose geometry and scale are known exactly, malformed files,
every rejection path, and a fixed sample of the shipped plans checked against properties
real apartments have (fixture sizes, label/room agreement, connectivity through doors)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import OTHER_OBJECT, ROOM_CLASSES, object_index, room_index
from common.config import R2VConfig, WorldConfig
from common.world.raster import label_regions
from common.world.scene import Scene, SceneRejected, object_footprint
from common.world.sources.r2v import LABEL_TO_ROOM, load_r2v, room_type_of
from common.world.sources.r2v_parse import ROOM_LABELS, gap_connectors, parse_r2v
from common.world.sources.r2v_scale import agreeing_majority, estimate_scale

DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()
R2V = DATA / "r2v"

# 0.16 m walls: the plan's origin lands at margin + thickness = 0.66 m, so every wall face
# (0.66 + k·0.04 ± 0.08 for the plans below) avoids the cell centres (odd multiples of
# 0.025 m) and cell counts are exact.
WORLD = WorldConfig(wall_thickness=0.16)
CFG = R2VConfig()
RES, HALF, OFF = 0.05, 0.08, 0.66
S = 0.01  # m per px of the hand-written plans: coordinates are centimetres

# Fixture sizes in px that give exactly S under the default reference sizes.
DOOR = CFG.door_m / S
TOILET = (CFG.toilet_length_m / S, CFG.toilet_width_m / S)
TUB = CFG.bathtub_m / S


def write_plan(path: Path, items: list[tuple], trailing_tab: bool = True) -> Path:
    lines = []
    for it in items:
        x1, y1, x2, y2, cat = it[:5]
        d = it[5:] or (1, 1)
        lines.append("\t".join([*(repr(float(v)) for v in (x1, y1, x2, y2)), cat,
                                *map(str, d)]) + ("\t" if trailing_tab else ""))
    path.write_text("\n".join(lines) + "\n")
    return path


def rect_walls(x0: float, y0: float, x1: float, y1: float) -> list[tuple]:
    return [(x0, y0, x1, y0, "wall"), (x1, y0, x1, y1, "wall"), (x1, y1, x0, y1, "wall"),
            (x0, y1, x0, y0, "wall")]


def basic_items(k: float = 1.0) -> list[tuple]:
    """Two 4 m × 4 m rooms side by side (bedroom | restroom), split by a wall at x = 400 with a
    door in it; a toilet and a bathtub in the restroom. All coordinates times ``k``."""
    d0 = 200 - DOOR / 2
    items = [
        (0, 0, 800, 0, "wall"), (800, 0, 800, 400, "wall"), (800, 400, 0, 400, "wall"),
        (0, 400, 0, 0, "wall"),
        (400, 0, 400, d0, "wall"), (400, d0 + DOOR, 400, 400, "wall"),
        (400, d0, 400, d0 + DOOR, "door"),
        (150, 180, 250, 220, "bedroom"), (550, 180, 650, 220, "restroom"),
        (700, 20, 700 + TOILET[1], 20 + TOILET[0], "toilet"),
        (450, 300, 450 + TUB, 380, "bathtub"),
    ]
    return [(it[0] * k, it[1] * k, it[2] * k, it[3] * k, *it[4:]) for it in items]


def cells_between(lo: float, hi: float) -> int:
    """Cells whose centre lies in (lo, hi) (no face lies on a centre)."""
    return int(np.floor(hi / RES - 0.5) - np.ceil(lo / RES - 0.5) + 1)


def room_by_label(scene: Scene, label: str) -> int:
    (rid,) = [r.id for r in scene.rooms if label in r.label.split("+")]
    return rid


# ---- the hand-written plan ------------------------------------------------------------------


@pytest.fixture
def basic(tmp_path: Path) -> Scene:
    return load_r2v(write_plan(tmp_path / "basic.txt", basic_items()), WORLD)


def test_basic_scale_is_exact(basic: Scene) -> None:
    sc = basic.metadata["scale"]
    assert basic.metadata["m_per_px"] == pytest.approx(S, rel=1e-9)
    for cue in ("door", "toilet", "bathtub"):
        assert sc["cues"][cue] == pytest.approx(S, rel=1e-9)
    assert sc["consistent"] and sc["outliers"] == []
    assert basic.source == "r2v" and basic.name == "basic"


def test_basic_room_areas_and_types(basic: Scene) -> None:
    bed, rest = room_by_label(basic, "bedroom"), room_by_label(basic, "restroom")
    assert basic.room(bed).type_name == "bedroom"
    assert basic.room(rest).type_name == "bathroom"
    assert len(basic.rooms) == 2 and {r.id for r in basic.rooms} == {0, 1}
    ny = cells_between(OFF + HALF, OFF + 4.0 - HALF)
    for rid, (xl, xh) in ((bed, (0.0, 4.0)), (rest, (4.0, 8.0))):
        nx = cells_between(OFF + xl + HALF, OFF + xh - HALF)
        assert int((basic.room_map == rid).sum()) == nx * ny
        # and the analytic area 3.84 m × 3.84 m within one cell row around the room
        assert abs(nx * ny * RES**2 - 3.84**2) <= 4 * 3.84 * RES
    assert basic.metadata["components"] == [[0, 1]]


def test_basic_door_opening(basic: Scene) -> None:
    (door,) = basic.doors
    bed, rest = room_by_label(basic, "bedroom"), room_by_label(basic, "restroom")
    assert door.width == pytest.approx(CFG.door_m, abs=1e-9)
    assert door.center == pytest.approx((OFF + 4.0, OFF + 2.0))
    assert door.yaw == pytest.approx(math.pi / 2)
    # n = (-sin yaw, cos yaw) = (-1, 0): the -n side is +x, the restroom
    assert door.rooms == (rest, bed)
    c0, c1 = cells_between(0, OFF + 4.0 - HALF), cells_between(0, OFF + 4.0 + HALF)
    band = slice(c0, c1)  # the wall's columns
    opened = basic.floor[:, band] & ~basic.walls[:, band]
    assert (basic.room_map[:, band][opened] == -1).all()
    rows = np.flatnonzero(opened.all(axis=1))
    assert rows.size == cells_between(OFF + 2.0 - CFG.door_m / 2, OFF + 2.0 + CFG.door_m / 2)
    assert abs(rows.size * RES - CFG.door_m) <= RES
    assert (np.diff(rows) == 1).all()
    n, lab = label_regions(basic.floor)
    assert n == 2  # background + one floor component: the door joins the rooms


def test_basic_toilet_footprint(basic: Scene) -> None:
    toilets = [o for o in basic.objects if o.category == object_index("toilet")]
    (t,) = toilets
    assert t.center == pytest.approx((OFF + 7.0 + CFG.toilet_width_m / 2,
                                      OFF + 0.2 + CFG.toilet_length_m / 2))
    assert t.size == pytest.approx((CFG.toilet_width_m, CFG.toilet_length_m), abs=1e-5)
    assert (t.z_min, t.z_max) == (0.0, CFG.toilet_height)
    assert t.room == room_by_label(basic, "restroom")
    fp = object_footprint(t, basic.shape, RES)
    assert fp.sum() == (cells_between(OFF + 7.0, OFF + 7.0 + CFG.toilet_width_m)
                        * cells_between(OFF + 0.2, OFF + 0.2 + CFG.toilet_length_m))
    (tub,) = [o for o in basic.objects if "bathtub" in o.label]
    assert tub.category == OTHER_OBJECT and tub.size[0] == pytest.approx(CFG.bathtub_m, abs=1e-5)
    assert [o.id for o in basic.objects] == [1, 2]


def test_basic_grid_margin_and_save(basic: Scene, tmp_path: Path) -> None:
    f = basic.floor
    assert not (f[0].any() or f[-1].any() or f[:, 0].any() or f[:, -1].any())
    rows, cols = np.nonzero(basic.walls)
    assert rows.min() * RES >= CFG.margin_m and cols.min() * RES >= CFG.margin_m
    assert not (basic.walls & basic.floor).any()
    basic.save(tmp_path / "s.npz")
    back = Scene.load(tmp_path / "s.npz")
    assert back.content_hash() == basic.content_hash()


@settings(max_examples=12, deadline=None)
@given(st.floats(0.5, 4.0))
def test_scale_follows_the_pixel_size(tmp_path_factory, k: float) -> None:
    """Drawing the same flat k times larger in pixels divides m_per_px by k and leaves the
    metric scene (room cell counts, door width) unchanged."""
    p = write_plan(tmp_path_factory.mktemp("k") / "k.txt", basic_items(k))
    est = estimate_scale(parse_r2v(p), WORLD)
    assert est.consistent and est.m_per_px == pytest.approx(S / k, rel=1e-9)
    scene = load_r2v(p, WORLD)
    assert scene.doors[0].width == pytest.approx(CFG.door_m)
    counts = sorted(int((scene.room_map == r.id).sum()) for r in scene.rooms)
    n = cells_between(OFF + HALF, OFF + 4.0 - HALF)
    assert counts == [n * n, n * n]


# ---- features: closed exterior door, clipping, pipe space, slivers, multi-label -------------


def test_feature_plan(tmp_path: Path) -> None:
    items = basic_items()
    items = [it for it in items if it[4] != "bedroom"]
    items += [
        (120, 180, 220, 220, "kitchen"), (150, 260, 250, 300, "living_room"),
        (0, 100, 0, 100 + DOOR, "door"),  # on the outer wall: an exterior opening
        (20, 400 - 50, 200, 400 - 50 + CFG.counter_depth_m / S, "cooking_counter"),  # crosses
        (300, 420, 340, 460, "special"),  # wholly outdoors
        (760, 350, 790, 390, "PS"),  # pipe space inside the restroom
        *rect_walls(600, 300, 650, 350),  # a 0.34 m × 0.34 m enclosed sliver
        (250, 0, 250, 100, "wall"), (250, 100, 400, 100, "wall"),  # a 1.34 × 0.84 m closet
    ]
    scene = load_r2v(write_plan(tmp_path / "features.txt", items), WORLD)
    md = scene.metadata
    assert md["m_per_px"] == pytest.approx(S, rel=1e-9)
    liv = room_by_label(scene, "kitchen")
    assert scene.room(liv).label == "kitchen+living_room"
    assert scene.room(liv).type_name == "living room"
    # the unlabelled closet (1.13 m² ≥ 1 m²) is a room of type None with no door
    (closet,) = [r for r in scene.rooms if r.label == "unlabelled"]
    assert closet.room_type == room_index("None")
    assert len(md["components"]) == 2 and md["components"][1] == [closet.id]
    # the sliver became wall
    r, c = scene.to_cell(OFF + 6.25, OFF + 3.25)
    assert scene.walls[r, c] and scene.room_map[r, c] == -1
    assert md["slivers_walled"] == 1
    # the exterior opening stays closed: wall, listed in the metadata, no Door
    assert len(scene.doors) == 1
    (ext,) = md["exterior_doors"]
    assert -1 in ext["rooms"] and liv in ext["rooms"]
    r, c = scene.to_cell(OFF, OFF + 1.0 + CFG.door_m / 2)
    assert scene.walls[r, c]
    # the pipe space is wall
    r, c = scene.to_cell(OFF + 7.75, OFF + 3.7)
    assert scene.walls[r, c] and not scene.floor[r, c]
    # the counter is clipped at the outer wall's inner face; the special is dropped
    (counter,) = [o for o in scene.objects if "cooking_counter" in o.label]
    first_wall_row = cells_between(0, OFF + 4.0 - HALF)  # the outer wall's first cell row
    assert scene.walls[first_wall_row, scene.to_cell(*counter.center)[1]]
    assert counter.center[1] + counter.size[1] / 2 == pytest.approx(first_wall_row * RES, abs=1e-5)
    assert counter.center[1] - counter.size[1] / 2 == pytest.approx(OFF + 3.5, abs=1e-5)
    assert counter.size[0] == pytest.approx(1.8, abs=1e-5)
    assert md["fixtures_dropped"] == {"special": 1}
    for o in scene.objects:
        fp = object_footprint(o, scene.shape, RES)
        assert (scene.room_map[fp] == o.room).all(), o.label


# ---- rejections -----------------------------------------------------------------------------


def test_reject_inconsistent_cues(tmp_path: Path) -> None:
    items = [it for it in basic_items() if it[4] not in ("toilet", "bathtub")]
    items += [(700, 20, 700 + 2 * TOILET[1], 20 + 2 * TOILET[0], "toilet"),  # says S / 2
              (450, 300, 450 + TUB / 2, 330, "bathtub")]  # says 2 S
    with pytest.raises(SceneRejected) as e:
        load_r2v(write_plan(tmp_path / "bad.txt", items), WORLD)
    assert e.value.reason == "scale_inconsistent" and "bad.txt" in e.value.detail


def test_reject_no_cues(tmp_path: Path) -> None:
    items = [*rect_walls(0, 0, 400, 400), (100, 100, 200, 140, "bedroom")]
    with pytest.raises(SceneRejected) as e:
        load_r2v(write_plan(tmp_path / "nocue.txt", items), WORLD)
    assert e.value.reason == "scale_no_cues"


def test_reject_huge_flat(tmp_path: Path) -> None:
    """Normal doors and fixtures in a 30 m × 15 m flat: the bedroom cue is outvoted, and the
    resulting 440 m² is implausible."""
    items = [it for it in basic_items() if it[4] not in ("wall", "door")]
    items += [*rect_walls(0, 0, 3000, 1500), (1500, 0, 1500, 700, "wall"),
              (1500, 700 + DOOR, 1500, 1500, "wall"), (1500, 700, 1500, 700 + DOOR, "door")]
    items = [it if it[4] != "restroom" else (1800, 180, 1900, 220, "restroom") for it in items]
    with pytest.raises(SceneRejected) as e:
        load_r2v(write_plan(tmp_path / "huge.txt", items), WORLD)
    assert e.value.reason == "implausible_area" and "m²" in e.value.detail


def test_reject_open_envelope(tmp_path: Path) -> None:
    items = [it for it in basic_items() if it[:4] != (0, 400, 0, 0)]
    items += [(0, 0, 0, 150, "wall"), (0, 250, 0, 400, "wall")]  # a 1 m hole by the bedroom
    with pytest.raises(SceneRejected) as e:
        load_r2v(write_plan(tmp_path / "open.txt", items), WORLD)
    assert e.value.reason == "open_envelope" and "bedroom" in e.value.detail


def test_reject_disconnected(tmp_path: Path) -> None:
    items = [it for it in basic_items() if it[4] not in ("door",) and it[0] != 400]
    items.append((400, 0, 400, 400, "wall"))  # no door: two equal rooms, 50 % each
    with pytest.raises(SceneRejected) as e:
        load_r2v(write_plan(tmp_path / "split.txt", items), WORLD)
    assert e.value.reason == "disconnected"


def test_small_gap_is_closed(tmp_path: Path) -> None:
    """A dividing wall stopping 9 cm short of the outer wall still separates the rooms."""
    items = [it for it in basic_items() if it[:2] != (400, 0)]
    items.append((400, 9, 400, 200 - DOOR / 2, "wall"))
    scene = load_r2v(write_plan(tmp_path / "gap.txt", items), WORLD)
    assert len(scene.rooms) == 2


def test_gap_before_a_door_is_joined(tmp_path: Path) -> None:
    """A wall stopping 25 cm short of its door leaves a slot (door rectangles are not
    extended): the rooms leak into one; a gap_close_m above 25 cm joins wall and door."""
    d0 = 200 - DOOR / 2
    items = [it for it in basic_items() if it[:2] != (400, 0)]
    items.append((400, 0, 400, d0 - 25, "wall"))
    p = write_plan(tmp_path / "slot.txt", items)
    leaky = load_r2v(p, WORLD)
    assert [r.label for r in leaky.rooms] == ["bedroom+restroom"]
    world = WORLD.model_copy(update={"r2v": R2VConfig(gap_close_m=0.3)})
    sealed = load_r2v(p, world)
    assert sorted(r.label for r in sealed.rooms) == ["bedroom", "restroom"]
    assert sealed.metadata["gaps_closed"] == 1


def test_door_opens_a_doubled_wall(tmp_path: Path) -> None:
    """A second wall line drawn 10 cm beside the door's own is cut through as well."""
    items = [*basic_items(), (410, 0, 410, 400, "wall")]
    scene = load_r2v(write_plan(tmp_path / "double.txt", items), WORLD)
    (door,) = scene.doors
    assert sorted(door.rooms) == [0, 1]
    n, _ = label_regions(scene.floor)
    assert n == 2  # one floor component


def test_gap_connectors(tmp_path: Path) -> None:
    items = [(0, 0, 100, 0, "wall"), (100, 5, 100, 100, "wall"),  # 5 px gap: joined
             (0, 10, 0, 100, "wall"),  # 10 px from (0, 0), above the 8 px limit
             (0, 100, 100, 100, "wall")]  # touches exactly
    plan = parse_r2v(write_plan(tmp_path / "g.txt", items))
    cons = {(tuple(a), tuple(b)) for a, b in gap_connectors(plan, 8.0)}
    assert cons == {((100, 5), (100, 0)), ((100, 0), (100, 5))}


# ---- parsing --------------------------------------------------------------------------------


@pytest.mark.parametrize("line, needle", [
    ("1\t2\t3\twall\t1\t", "got 5"),  # a coordinate and d2 missing
    ("1\t2\t3\t4\twall\t1\t1\t1\t1", "got 9"),
    ("1\t2\t3a\t4\twall\t1\t1\t", "'3a' is not a number"),
    ("1\t2\t3\t4\twindow\t1\t1\t", "unknown category 'window'"),
    ("1\t2\t3\t4\twall\tx\t1\t", "d1 'x' is not an integer"),
])
def test_malformed_line(tmp_path: Path, line: str, needle: str) -> None:
    p = tmp_path / "m.txt"
    p.write_text("0\t0\t10\t0\twall\t1\t1\t\n\n" + line + "\n")
    with pytest.raises(SceneRejected) as e:
        parse_r2v(p)
    assert e.value.reason == "malformed_line"
    assert f"{p}:3:" in e.value.detail and needle in e.value.detail


def test_unreadable_and_empty(tmp_path: Path) -> None:
    with pytest.raises(SceneRejected) as e:
        load_r2v(tmp_path / "missing.txt", WORLD)
    assert e.value.reason == "unreadable" and "missing.txt" in e.value.detail
    (tmp_path / "empty.txt").write_text("\n\n")
    with pytest.raises(SceneRejected) as e:
        parse_r2v(tmp_path / "empty.txt")
    assert e.value.reason == "empty_plan"
    (tmp_path / "nowall.txt").write_text("0\t0\t10\t10\tbedroom\t1\t1\t\n")
    with pytest.raises(SceneRejected) as e:
        parse_r2v(tmp_path / "nowall.txt")
    assert e.value.reason == "empty_plan"


def test_parse_optional_d2_and_trailing_tab(tmp_path: Path) -> None:
    p = tmp_path / "ok.txt"
    p.write_text("0\t0\t10\t0\twall\t2\t1\n5\t5\t9\t9\tstairs\t1\t\n")
    plan = parse_r2v(p)
    a, b = plan.items
    assert (a.category, a.d1, a.d2, a.line) == ("wall", 2, 1, 1)
    assert (b.category, b.d1, b.d2, b.line) == ("stairs", 1, None, 2)


item = st.tuples(st.integers(-500, 3000), st.integers(-500, 3000), st.integers(-500, 3000),
                 st.integers(-500, 3000), st.sampled_from(sorted(ROOM_LABELS) + ["wall", "door",
                                                                                   "toilet"]))


@settings(max_examples=25, deadline=None)
@given(st.lists(item, min_size=1, max_size=15), st.data())
def test_parse_roundtrip_and_error_line(tmp_path_factory, items, data) -> None:
    d = tmp_path_factory.mktemp("p")
    items = [(0, 0, 1, 1, "wall"), *items]
    plan = parse_r2v(write_plan(d / "ok.txt", items, trailing_tab=data.draw(st.booleans())))
    assert [(i.x1, i.y1, i.x2, i.y2, i.category) for i in plan.items] == [
        tuple(map(float, it[:4])) + (it[4],) for it in items]
    bad = data.draw(st.integers(0, len(items) - 1))
    p = write_plan(d / "bad.txt", items)
    lines = p.read_text().splitlines()
    lines[bad] = lines[bad].replace("\t", "\tnan-ish\t", 1)
    p.write_text("\n".join(lines))
    with pytest.raises(SceneRejected) as e:
        parse_r2v(p)
    assert e.value.reason == "malformed_line" and f"{p}:{bad + 1}:" in e.value.detail


# ---- scale combination ----------------------------------------------------------------------


def test_agreeing_majority() -> None:
    assert agreeing_majority({"a": 1.0, "b": 1.1, "c": 3.0}, 1.6) == ["a", "b"]
    assert agreeing_majority({"a": 1.0, "b": 3.0}, 1.6) == []
    assert agreeing_majority({"a": 1.0, "b": 1.5, "c": 2.2, "d": 5.0}, 1.6) == []
    assert sorted(agreeing_majority({"a": 1.0, "b": 1.5, "c": 1.55, "d": 9.0}, 1.6)) == [
        "a", "b", "c"]


@settings(max_examples=40, deadline=None)
@given(st.dictionaries(st.sampled_from(["door", "bathtub", "toilet", "counter", "bedroom"]),
                       st.floats(1e-3, 1e-1), min_size=1), st.floats(0.1, 10.0))
def test_agreeing_majority_is_scale_free(cues, k) -> None:
    """Multiplying every cue by k picks the same cues, each pair within the tolerance."""
    a = agreeing_majority(cues, 1.6)
    assert sorted(agreeing_majority({n: v * k for n, v in cues.items()}, 1.6)) == sorted(a)
    if a:
        assert 2 * len(a) > len(cues)
        assert max(cues[n] for n in a) / min(cues[n] for n in a) <= 1.6 + 1e-9


# ---- label mapping --------------------------------------------------------------------------


def test_label_table() -> None:
    assert set(LABEL_TO_ROOM) == set(ROOM_LABELS)
    assert set(LABEL_TO_ROOM.values()) <= set(ROOM_CLASSES)
    assert room_type_of(["kitchen", "living_room"]) == room_index("living room")
    assert room_type_of(["bedroom", "kitchen"]) == room_index("bedroom")
    assert room_type_of(["restroom", "washing_room"]) == room_index("bathroom")
    assert room_type_of(["closet"]) == room_index("None")


def test_label_table_covers_the_shipped_labels() -> None:
    if not R2V.is_dir():
        pytest.skip(f"R2V data not found at {R2V}")
    cats = set()
    for p in R2V.glob("*.txt"):
        cats |= {line.split("\t")[4] for line in p.read_text().splitlines() if line.strip()}
    labels = cats - {"wall", "door", "toilet", "bathtub", "washing_basin", "cooking_counter",
                     "special", "PS", "point"}
    assert labels == set(LABEL_TO_ROOM)


# ---- the shipped plans ----------------------------------------------------------------------


def sample_plans() -> list[Path]:
    if not R2V.is_dir():
        pytest.skip(f"R2V data not found at {R2V}")
    return sorted(R2V.glob("*.txt"))[::17]  # 61 fixed plans


def _check_real(scene: Scene, path: Path) -> None:
    plan = parse_r2v(path)
    s = scene.metadata["m_per_px"]
    ox, oy = scene.metadata["origin_px"]
    off = scene.metadata["offset_m"]
    # scale: the plan's fixtures whose cue agreed with the estimate have real sizes (a cue
    # outvoted as an outlier is an odd box, e.g. a toilet box drawn around the whole alcove)
    inliers = scene.metadata["scale"]["inliers"]
    tubs = [it.box_sides[0] * s for it in plan.of("bathtub")]
    if "bathtub" in inliers:
        assert 0.8 <= float(np.median(tubs)) <= 1.9, (path.name, tubs)
    toilets = [it.box_sides for it in plan.of("toilet")]
    if "toilet" in inliers:
        side = math.sqrt(np.median([t[0] for t in toilets]) * np.median([t[1] for t in toilets]))
        assert 0.45 <= side * s <= 0.95, path.name  # a real toilet: sqrt(0.75 m × 0.45 m) = 0.58
    assert CFG.min_total_area_m2 <= sum(scene.metadata["room_area_m2"]) <= CFG.max_total_area_m2
    # every room label lies in a room of its mapped type (or the higher-priority type of a
    # multi-label room, whose label lists it); balconies lie outdoors
    for it in plan.labels:
        r, c = scene.to_cell((it.center[0] - ox) * s + off, (it.center[1] - oy) * s + off)
        rid = int(scene.room_map[r, c])
        if rid < 0:
            if it.category == "balcony":
                assert not scene.floor[r, c]
            continue  # a label drawn over a wall or in a region outside the flat
        room = scene.room(rid)
        assert it.category in room.label.split("+"), (path.name, it.line)
        assert room.room_type == room_type_of(room.label.split("+"))
        if "+" not in room.label:
            assert room.type_name == LABEL_TO_ROOM[it.category]
    # no floor on the border; walls, floor and rooms consistent
    f = scene.floor
    assert not (f[0].any() or f[-1].any() or f[:, 0].any() or f[:, -1].any())
    assert not (scene.walls & scene.floor).any()
    assert not ((scene.room_map >= 0) & ~scene.floor).any()
    # rooms joined by a door share a floor component; the groups are the door graph's
    _, lab = label_regions(scene.floor)
    comp = {r.id: set(np.unique(lab[scene.room_map == r.id]).tolist()) for r in scene.rooms}
    for d in scene.doors:
        a, b = d.rooms
        assert a >= 0 and b >= 0  # exterior openings are kept closed
        assert comp[a] & comp[b], (path.name, d)
    groups = scene.metadata["components"]
    assert sorted(i for g in groups for i in g) == [r.id for r in scene.rooms]
    assert scene.metadata["main_group_fraction"] >= CFG.min_main_group_fraction
    for g in groups[1:]:  # no door leads out of a minor group
        assert not any((d.rooms[0] in g) != (d.rooms[1] in g) for d in scene.doors)
    for o in scene.objects:
        assert (scene.room_map[object_footprint(o, scene.shape, scene.resolution)]
                == o.room).all(), (path.name, o.label)


def test_shipped_sample() -> None:
    paths = sample_plans()
    loaded, reasons = [], []
    for p in paths:
        try:
            scene = load_r2v(p, WorldConfig())
        except SceneRejected as e:
            reasons.append(e.reason)
            continue
        _check_real(scene, p)
        loaded.append(scene)
    assert len(loaded) >= 0.85 * len(paths), reasons
    assert set(reasons) <= {"disconnected", "open_envelope", "implausible_area",
                            "scale_inconsistent", "scale_no_cues"}
