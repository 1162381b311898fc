"""The placement model: hard constraints checked independently on furnished scenes, spec
sizes/heights, supports, exclusion, determinism and the room statistics it produces."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import NUM_GOAL_CLASSES, OTHER_OBJECT, object_index, room_index
from common.config import AgentConfig, PlacementConfig, WorldConfig
from common.world.scene import Door, ObjectInstance, Room, Scene, object_footprint
from common.world.sources.furniture import FURNITURE, WALL_RULES
from common.world.sources.generator import generate_furnished_house, generate_house
from common.world.sources.placement import (
    canonical_label,
    footprint_crop,
    furnish,
    point_rect_distance,
    rect_corners,
    separation,
)

WORLD = WorldConfig()
AGENT = AgentConfig()
CFG = PlacementConfig()
RES = 0.05


# ---- hand-made scenes -------------------------------------------------------------------------


def _make_scene(shape: tuple[int, int], rooms: list[tuple[str, tuple[int, int, int, int]]],
                doors: list[tuple[tuple[int, int, int, int], tuple[int, int]]],
                objects: tuple[ObjectInstance, ...] = ()) -> Scene:
    """Rooms are interior cell boxes (r0, r1, c0, c1) separated by 3-cell walls; everything
    else inside the bounding box of the rooms' walls is wall; doors are cell boxes cut into
    walls."""
    walls = np.zeros(shape, dtype=bool)
    room_map = np.full(shape, -1, dtype=np.int16)
    for _, (r0, r1, c0, c1) in rooms:
        walls[r0 - 3:r1 + 3, c0 - 3:c1 + 3] = True
    for rid, (_, (r0, r1, c0, c1)) in enumerate(rooms):
        walls[r0:r1, c0:c1] = False
        room_map[r0:r1, c0:c1] = rid
    floor = room_map >= 0
    door_list = []
    for (r0, r1, c0, c1), pair in doors:
        walls[r0:r1, c0:c1] = False
        floor[r0:r1, c0:c1] = True
        along_x = (c1 - c0) > (r1 - r0)
        door_list.append(Door(((c0 + c1) / 2 * RES, (r0 + r1) / 2 * RES),
                              ((c1 - c0) if along_x else (r1 - r0)) * RES,
                              0.0 if along_x else math.pi / 2, pair))
    return Scene("hand", "test", RES, walls, floor, room_map,
                 tuple(Room(i, room_index(t)) for i, (t, _) in enumerate(rooms)),
                 tuple(door_list), objects)


def two_room_scene(objects: tuple[ObjectInstance, ...] = ()) -> Scene:
    """A 4.35 × 4.35 m bedroom and a 4.35 × 4.35 m living room joined by a 0.9 m door."""
    return _make_scene((110, 200), [("bedroom", (12, 99, 12, 99)),
                                    ("living room", (12, 99, 102, 189))],
                       [((50, 68, 99, 102), (0, 1))], objects)


def r2v_like_scene() -> Scene:
    """Kitchen with a real counter, bathroom with a real toilet, a corridor between them."""
    counter = ObjectInstance(3, OTHER_OBJECT, (1.65, 0.6 + 0.31), (0.6, 2.0), math.pi / 2,
                             0.0, 0.85, room=0, label="cooking_counter")
    toilet = ObjectInstance(5, object_index("toilet"), (5.5, 0.6 + 0.36), (0.7, 0.4),
                            math.pi / 2, 0.0, 0.75, room=2, label="toilet")
    return _make_scene((80, 160), [("kitchen", (12, 68, 12, 70)), ("corridor", (12, 68, 73, 95)),
                                   ("bathroom", (12, 56, 98, 148))],
                       [((30, 48, 70, 73), (0, 1)), ((30, 48, 95, 98), (1, 2))],
                       (counter, toilet))


# ---- independent checks -----------------------------------------------------------------------


def _polygon_point_distance(poly: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distances from points (n, 2) to a convex counter-clockwise polygon (0 inside), by its
    edges."""
    p = np.atleast_2d(p)
    inside = np.ones(len(p), dtype=bool)
    best = np.full(len(p), np.inf)
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        e, q = b - a, p - a
        inside &= e[0] * q[:, 1] - e[1] * q[:, 0] >= 0
        t = np.clip((q @ e) / (e @ e), 0, 1)
        best = np.minimum(best, np.hypot(*(q - t[:, None] * e).T))
    return np.where(inside, 0.0, best)


def _fine_overlap(a: ObjectInstance, b: ObjectInstance) -> bool:
    """Footprints share a point of a 1 cm raster (independent of the SAT in the module)."""
    pts = np.vstack((a.corners(), b.corners()))
    lo = pts.min(0) - 0.02
    shift = lambda o: ObjectInstance(o.id, o.category, tuple(np.asarray(o.center) - lo),  # noqa
                                     o.size, o.yaw, o.z_min, o.z_max)
    shape = tuple(int(v) for v in np.ceil((pts.max(0) - lo + 0.02) / 0.01))[::-1]
    fa = object_footprint(shift(a), shape, 0.01)
    fb = object_footprint(shift(b), shape, 0.01)
    return bool((fa & fb).any())


def _door_box(door: Door) -> ObjectInstance:
    reach = min(door.width / 2, 0.5) + 2 * AGENT.radius
    return ObjectInstance(999_999, OTHER_OBJECT, door.center, (door.width, 2 * reach), door.yaw,
                          0.0, 1.0)


def _split_regions(before: np.ndarray, after: np.ndarray, conn: int) -> int:
    """Number of regions of ``before`` whose surviving cells fall into > 1 region of ``after``."""
    _, l0 = cv2.connectedComponents(before.astype(np.uint8), connectivity=conn)
    _, l1 = cv2.connectedComponents(after.astype(np.uint8), connectivity=conn)
    pieces: dict[int, set[int]] = {}
    for a, b in zip(l0[after].tolist(), l1[after].tolist(), strict=True):
        pieces.setdefault(a, set()).add(b)
    return sum(len(v) > 1 for v in pieces.values())


def check_furnished(before: Scene, after: Scene, exclude: frozenset[int] = frozenset()) -> None:
    n0 = len(before.objects)
    assert after.objects[:n0] == before.objects
    new = after.objects[n0:]
    ids = [o.id for o in after.objects]
    assert len(set(ids)) == len(ids)
    assert all(o.id > max((p.id for p in before.objects), default=0) for o in new)
    meta = after.metadata["placement"]
    assert meta["placed"] == len(new) == meta["attempted"] - meta["skipped"]
    rules = {i: (rule, sup) for i, rule, sup in meta["objects"]}
    by_id = {o.id: o for o in after.objects}
    h = AGENT.height
    wallish = after.walls | ~after.floor
    for o in new:
        assert o.category not in exclude
        f = FURNITURE[o.label]
        assert o.category == f.category
        rule, sup = rules[o.id]
        # sizes and heights inside the spec
        depth, width = o.size
        assert f.width[0] - 1e-9 <= width <= f.width[1] + 1e-9, o
        assert f.depth[0] - 1e-9 <= depth <= f.depth[1] + 1e-9, o
        assert f.height[0] - 1e-9 <= o.z_max - o.z_min <= f.height[1] + 1e-9, o
        if f.square:
            assert depth == width
        # inside its room: no wall, no door opening, no outdoors
        fp = object_footprint(o, after.shape, after.resolution)
        assert fp.any() and not (fp & after.walls).any()
        assert (after.room_map[fp] == o.room).all(), o
        # supported objects stand on their support
        if rule == "on":
            s = by_id[sup]
            assert FURNITURE[canonical_label(s)].support
            assert o.z_min == s.z_max
            c, sn = math.cos(s.yaw), math.sin(s.yaw)
            d = o.corners() - np.asarray(s.center)
            lx, ly = d @ np.array([c, sn]), d @ np.array([-sn, c])
            assert (np.abs(lx) <= s.size[0] / 2 + 1e-9).all()
            assert (np.abs(ly) <= s.size[1] / 2 + 1e-9).all()
        else:
            assert f.z_min[0] - 1e-9 <= o.z_min <= f.z_min[1] + 1e-9
        # against a wall where the rule says so: a point 0.5-5 cm behind the back face is wall
        if rule in WALL_RULES:
            cs, sn = math.cos(o.yaw), math.sin(o.yaw)
            hit = False
            for t in np.linspace(-0.45, 0.45, 7):
                for back in np.linspace(0.005, 0.05, 10):
                    x = o.center[0] - (depth / 2 + back) * cs - t * width * sn
                    y = o.center[1] - (depth / 2 + back) * sn + t * width * cs
                    hit |= bool(wallish[after.to_cell(x, y)])
            assert hit, (o, rule)
        # door clearance zones (default "box": the opening's width along the wall, and
        # min(width/2, 0.5) + agent diameter to each side across it) are empty
        for door in after.doors:
            assert not _fine_overlap(o, _door_box(door)), (o, door)
    # no two objects intersect (3-D: footprints and z-ranges), except object and support
    for a in new:
        for b in after.objects:
            if b.id == a.id or rules[a.id][1] == b.id or rules.get(b.id, ("", -1))[1] == a.id:
                continue
            if b.id in rules and b.id < a.id:
                continue  # pair already seen
            ca, cb = a.corners(), b.corners()
            if (ca.min(0) > cb.max(0)).any() or (cb.min(0) > ca.max(0)).any():
                continue
            if a.z_min < b.z_max and b.z_min < a.z_max:
                assert not _fine_overlap(a, b), (a, b)
    # placed floor-standing objects share no raster cell with each other or earlier objects
    cover = np.zeros(after.shape, dtype=np.int32)
    for o in new:
        if o.z_min < h and rules[o.id][1] < 0:
            cover += object_footprint(o, after.shape, after.resolution)
    assert cover.max() <= 1
    assert not (before.object_map(h) & (cover > 0)).any()
    # navigable connectivity is preserved
    nav0 = before.navigable_map(AGENT.radius, AGENT.height)
    nav1 = after.navigable_map(AGENT.radius, AGENT.height)
    assert not (nav1 & ~nav0).any()
    for conn in (4, 8):
        assert _split_regions(nav0, nav1, conn) == 0
    # every placed goal object keeps a navigable cell within 1.0 m
    rows, cols = np.nonzero(nav1)
    pts = np.column_stack(((cols + 0.5) * after.resolution, (rows + 0.5) * after.resolution))
    for o in new:
        if 0 <= o.category < NUM_GOAL_CLASSES:
            c = o.corners()
            near = pts[(np.abs(pts - np.asarray(o.center)).max(1) < 1.0 + max(o.size))]
            assert (_polygon_point_distance(c, near) <= 1.0).any(), o


# ---- tests ------------------------------------------------------------------------------------


@settings(max_examples=12, deadline=None)
@given(st.integers(min_value=0, max_value=10**6))
def test_generated_houses(seed: int) -> None:
    house = generate_house(seed, WORLD)
    furnished = furnish(house, seed, CFG, AGENT)
    check_furnished(house, furnished)
    assert furnished.metadata["generator"] == house.metadata["generator"]
    assert generate_furnished_house(seed, WORLD, AGENT).content_hash() == \
        furnished.content_hash()


DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()


def test_procthor_floor_plans() -> None:
    """Someone else's geometry (polygon rooms, their doors): furnish 3 ProcTHOR houses stripped
    of their own objects, and once with their objects kept (ours must fit around them)."""
    if not (DATA / "procthor" / "assets.json").is_file():
        pytest.skip(f"ProcTHOR data not found under {DATA / 'procthor'}")
    from common.world.sources.procthor import house_paths, load_procthor

    for k, path in enumerate(house_paths(DATA / "procthor")[:3]):
        house = load_procthor(path, WORLD)
        bare = dataclasses.replace(house, objects=())
        out = furnish(bare, k, CFG, AGENT)
        check_furnished(bare, out)
        assert {"bed", "toilet", "refrigerator"} <= {o.category_name for o in out.objects}
        if k == 0:
            check_furnished(house, furnish(house, k, CFG, AGENT))


def test_r2v_floor_plans() -> None:
    """Real apartment plans with their real toilets, sinks, tubs and counters: furnished with
    toilets excluded, as the catalog does."""
    if not (DATA / "r2v").is_dir():
        pytest.skip(f"R2V data not found under {DATA / 'r2v'}")
    from common.world.scene import SceneRejected
    from common.world.sources.r2v import load_r2v

    toilet = frozenset({object_index("toilet")})
    done = 0
    for path in sorted((DATA / "r2v").glob("*.txt"))[::97]:
        try:
            plan = load_r2v(path, WORLD)
        except SceneRejected:
            continue
        out = furnish(plan, done, CFG, AGENT, exclude=toilet)
        check_furnished(plan, out, toilet)
        done += 1
    assert done >= 5


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_two_room_scene(seed: int) -> None:
    scene = two_room_scene()
    out = furnish(scene, seed, CFG, AGENT)
    check_furnished(scene, out)
    labels = Counter((o.label, o.room) for o in out.objects)
    assert labels["bed", 0] == 1 and labels["bed", 1] == 0
    assert labels["couch", 1] <= 2 and labels["couch", 0] <= 1


def test_exclude_respected() -> None:
    scene = two_room_scene()
    ex = frozenset({object_index("bed"), object_index("chair"), object_index("book")})
    for seed in range(4):
        out = furnish(scene, seed, CFG, AGENT, exclude=ex)
        check_furnished(scene, out, ex)
        assert not any(o.category in ex for o in out.objects)
        assert out.metadata["placement"]["excluded"] == sorted(ex)
    with pytest.raises(ValueError, match="exclude"):
        furnish(scene, 0, CFG, AGENT, exclude=frozenset({99}))
    with pytest.raises(ValueError, match="seed"):
        furnish(scene, -3, CFG, AGENT)


def test_existing_objects_are_kept_counted_and_used() -> None:
    scene = r2v_like_scene()
    used_counter = 0
    for seed in range(8):
        out = furnish(scene, seed, CFG, AGENT, exclude=frozenset({object_index("toilet")}))
        check_furnished(scene, out, frozenset({object_index("toilet")}))
        new = out.objects[len(scene.objects):]
        assert min(o.id for o in new) == 6  # ids continue after the existing maximum
        assert sum(o.category == object_index("toilet") for o in out.objects) == 1
        assert sum(o.label == "counter" for o in new) <= 1  # at most 2 drawn, 1 exists
        sup = {s for _, rule, s in out.metadata["placement"]["objects"] if rule == "on"}
        used_counter += 3 in sup
    assert used_counter >= 3  # the real counter carries cups, bottles, microwaves


def test_disc_door_zone() -> None:
    """With ``door_zone="disc"`` no object comes within width/2 + agent diameter of a door
    centre."""
    cfg = PlacementConfig(door_zone="disc")
    for seed in range(3):
        house = generate_house(seed, WORLD)
        out = furnish(house, seed, cfg, AGENT)
        for o in out.objects:
            for d in out.doors:
                dist = _polygon_point_distance(o.corners(), np.asarray(d.center))[0]
                assert dist > d.width / 2 + 2 * AGENT.radius


def test_skips_are_counted() -> None:
    # a 1.5 × 1.5 m "bedroom": no bed fits, the skip is recorded
    scene = _make_scene((60, 60), [("bedroom", (12, 42, 12, 42))], [])
    out = furnish(scene, 0, CFG, AGENT)
    meta = out.metadata["placement"]
    assert meta["skipped_by_label"].get("bed") == 1
    assert meta["skipped"] >= 1 and not any(o.label == "bed" for o in out.objects)


def test_incremental_navigable_map_is_exact(monkeypatch: pytest.MonkeyPatch) -> None:
    """The crop-wise navigable maps the checks run on (the walkway's and the agent's) equal the
    scene's own, recomputed."""
    from common.world.sources import placement as P

    states = []
    init = P._State.__init__

    def spy(self, *args, **kwargs) -> None:  # noqa: ANN001, ANN002, ANN003
        init(self, *args, **kwargs)
        states.append(self)

    monkeypatch.setattr(P._State, "__init__", spy)
    for seed in range(6):
        out = furnish(generate_house(seed, WORLD), seed, CFG, AGENT)
        st = states[-1]
        assert st.walk == CFG.walkway_radius > AGENT.radius
        assert np.array_equal(st.nav, out.navigable_map(st.walk, AGENT.height))
        assert np.array_equal(st.agent_nav, out.navigable_map(AGENT.radius, AGENT.height))


def test_deterministic() -> None:
    house = generate_house(11, WORLD)
    a = furnish(house, 5, CFG, AGENT)
    b = furnish(house, 5, CFG, AGENT)
    assert a.content_hash() == b.content_hash()
    assert furnish(house, 6, CFG, AGENT).content_hash() != a.content_hash()


def test_room_statistics() -> None:
    by_cat: dict[str, Counter[str]] = {}
    for seed in range(50):
        s = generate_furnished_house(seed, WORLD, AGENT)
        types = {r.id: r.type_name for r in s.rooms}
        for o in s.objects:
            by_cat.setdefault(o.category_name, Counter())[types[o.room]] += 1
    assert set(by_cat["bed"]) == {"bedroom"}
    assert set(by_cat["toilet"]) == {"bathroom"}
    assert set(by_cat["refrigerator"]) == {"kitchen"} and set(by_cat["oven"]) == {"kitchen"}
    couch = by_cat["couch"]
    assert couch["living room"] >= 0.8 * sum(couch.values())
    tv = by_cat["tv"]
    assert tv["living room"] >= 0.5 * sum(tv.values()) and tv["bedroom"] > 0
    assert len([k for k, v in by_cat["chair"].items() if v >= 5]) >= 4
    assert len([k for k, v in by_cat["potted plant"].items() if v >= 5]) >= 4
    assert by_cat["dining table"]["dining room"] > 0


def _hall_state(objects: tuple[ObjectInstance, ...] = ()):  # noqa: ANN202 - internals
    """State of a 1.0 × 4.0 m "None" room, for driving the checks one candidate at a time."""
    from common.world.sources import placement as P

    scene = _make_scene((40, 100), [("None", (10, 30, 10, 90))], [], objects)
    st = P._State(scene, CFG, AGENT)
    rooms = {0: P._RoomCtx(scene, 0, st.wallish)}
    P._register_existing(st, rooms)
    return P, st, rooms[0]


def test_connectivity_check_rejects_a_split() -> None:
    P, st, room = _hall_state()
    box = FURNITURE["box"]
    # a 0.4 × 0.4 m box in the middle of the 1.0 m wide hall leaves 0.3 m on each side, less
    # than the agent's 0.36 m diameter: the navigable hall would split in two
    c = P._Cand(box, "centre", 2.5, 1.0, 0.4, 0.4, 0.0, 0.0, 0.5)
    assert not P._try(st, room, c) and st.rejections["disconnect"] == 1
    # the same box at the end of the hall splits nothing
    c = P._Cand(box, "centre", 4.25, 1.0, 0.4, 0.4, 0.0, 0.0, 0.5)
    assert P._try(st, room, c)


def test_walkway_radius_keeps_a_wider_passage() -> None:
    """A 0.3 × 0.3 m box against the hall's side (y 0.5–0.8 of the 1.0 m hall) leaves 0.7 m:
    enough for the agent's 0.36 m disk and for a 0.56 m walkway (radius 0.28). A 0.45 m box
    leaves 0.55 m: the agent still passes, the walkway does not, so only the walkway rejects."""
    from common.config import PlacementConfig
    from common.world.sources import placement as P

    box = FURNITURE["box"]
    for walkway, side, ok in ((None, 0.45, True), (0.28, 0.3, True), (0.28, 0.45, False)):
        scene = _make_scene((40, 100), [("None", (10, 30, 10, 90))], [], ())
        st = P._State(scene, PlacementConfig(walkway_radius=walkway), AGENT)
        rooms = {0: P._RoomCtx(scene, 0, st.wallish)}
        P._register_existing(st, rooms)
        c = P._Cand(box, "centre", 2.5, 0.5 + side / 2 + 0.01, side, side, 0.0, 0.0, 0.5)
        assert P._try(st, rooms[0], c) is ok, (walkway, side)
        assert st.rejections["disconnect"] == (0 if ok else 1)


def test_walkway_radius_still_keeps_the_agents_own_regions_whole() -> None:
    """A 0.5 m hall is too narrow for a 0.56 m walkway (its walkway map is empty) but the
    agent's 0.36 m disk passes it. A 0.2 m box in its middle leaves 0.15 m each side: it would
    split nothing of the walkway map, and is still rejected, since it splits the agent's."""
    from common.config import PlacementConfig
    from common.world.sources import placement as P

    box = FURNITURE["box"]
    for walkway in (None, 0.28):
        scene = _make_scene((40, 100), [("None", (15, 25, 10, 90))], [], ())
        st = P._State(scene, PlacementConfig(walkway_radius=walkway), AGENT)
        assert bool(st.nav.any()) is (walkway is None)
        rooms = {0: P._RoomCtx(scene, 0, st.wallish)}
        P._register_existing(st, rooms)
        c = P._Cand(box, "centre", 2.5, 1.0, 0.2, 0.2, 0.0, 0.0, 0.5)
        assert not P._try(st, rooms[0], c) and st.rejections["disconnect"] == 1, walkway


def test_goal_check_protects_an_existing_goal() -> None:
    chair = ObjectInstance(9, object_index("chair"), (4.25, 1.0), (0.45, 0.45), math.pi, 0.0,
                           0.9, room=0, label="chair")
    P, st, room = _hall_state((chair,))
    assert len(st.goals) == 1
    # a 1.25 m block filling the hall's width next to the chair wipes out every navigable cell
    # within 1 m of it, splitting nothing (the rest of the hall stays one region)
    shelf = FURNITURE["storage_shelf"]
    c = P._Cand(shelf, "centre", 4.0 - 0.05 - 0.625 + 0.02, 1.0, 1.25, 0.98, 0.0, 0.0, 1.8)
    assert not P._try(st, room, c)
    assert st.rejections["goal_blocked"] == 1 and not st.rejections["disconnect"]
    # the same block beside a box of the chair's shape (not a goal class) is fine
    P, st, room = _hall_state((dataclasses.replace(chair, category=OTHER_OBJECT, label="box"),))
    assert not st.goals and P._try(st, room, c)


# ---- geometry helpers against analytic values ---------------------------------------------------


def test_separation_and_distance_analytic() -> None:
    a = rect_corners(0, 0, 1, 1, 0)
    assert separation(a, rect_corners(1.5, 0, 1, 1, 0)) == pytest.approx(0.5)
    assert separation(a, rect_corners(0.5, 0.5, 1, 1, 0)) == pytest.approx(-0.5)
    # a unit diamond whose left tip is 0.2 from the square's right side
    d = rect_corners(0.5 + 0.2 + math.sqrt(0.5), 0, 1, 1, math.pi / 4)
    assert separation(a, d) == pytest.approx(0.2)
    px, py = np.array([2.0, 0.0, 0.3]), np.array([2.0, 3.0, 0.1])
    got = point_rect_distance(px, py, 0, 0, 2, 2, 0)
    assert got == pytest.approx([math.sqrt(2), 2.0, 0.0])
    # rotation by 90° swaps the sides
    assert point_rect_distance(np.array([0.0]), np.array([2.0]), 0, 0, 4, 1, math.pi / 2)[0] \
        == pytest.approx(0.0)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.3, 4.7), st.floats(0.3, 4.7), st.floats(0.02, 2.0), st.floats(0.02, 2.0),
       st.floats(-math.pi, math.pi))
def test_footprint_crop_matches_object_footprint(cx: float, cy: float, sx: float, sy: float,
                                                 yaw: float) -> None:
    shape = (100, 100)
    o = ObjectInstance(1, 0, (cx, cy), (sx, sy), yaw, 0.0, 1.0)
    full = object_footprint(o, shape, RES)
    i0, j0, m = footprint_crop(cx, cy, sx, sy, yaw, RES, shape)
    mine = np.zeros(shape, dtype=bool)
    mine[i0:i0 + m.shape[0], j0:j0 + m.shape[1]] = m
    assert np.array_equal(full, mine)
