"""Tests of the egocentric renderer against independent analytic facts.

The reference values never come from the renderer's own code path: wall, floor and ceiling
depths are closed-form for a rectangular room, box depths are plane intersections computed here,
and the property test compares with a brute-force 3-D ray caster (slab intersection of each pixel
ray with every solid cell, box, the floor and the ceiling) written below in plain numpy.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import OTHER_OBJECT, object_index, room_index
from common.config import SensorConfig
from common.world.scene import ObjectInstance, Room, Scene, SceneError
from common.world.sim.render import FOG_COLOUR, WALL_PALETTE, Frame, Renderer

RES = 0.05
SENSOR = SensorConfig()
H_CAM = SENSOR.camera_height
CEIL = 2.6


def room_scene(
    cols: tuple[int, int],
    rows: tuple[int, int],
    shape: tuple[int, int],
    objects: tuple[ObjectInstance, ...] = (),
    room_type: str = "living room",
    extra_solid: np.ndarray | None = None,
) -> Scene:
    """A rectangular room: cells ``rows[0] <= r < rows[1]``, ``cols[0] <= c < cols[1]`` are
    free floor, a one-cell wall ring around them, nothing (``~floor``) outside."""
    floor = np.zeros(shape, dtype=bool)
    floor[rows[0] - 1 : rows[1] + 1, cols[0] - 1 : cols[1] + 1] = True
    walls = floor.copy()
    walls[rows[0] : rows[1], cols[0] : cols[1]] = False
    if extra_solid is not None:
        walls |= extra_solid & floor
    room_map = np.full(shape, -1, dtype=np.int16)
    room_map[~walls & floor] = 0
    return Scene(
        name="test-room", source="test", resolution=RES, walls=walls, floor=floor,
        room_map=room_map, rooms=(Room(0, room_index(room_type)),), objects=objects,
        ceiling_height=CEIL,
    )


def box(oid: int, center, size, z0, z1, yaw=0.0, cat: str | None = "chair") -> ObjectInstance:
    k = OTHER_OBJECT if cat is None else object_index(cat)
    return ObjectInstance(id=oid, category=k, center=center, size=size, yaw=yaw,
                          z_min=z0, z_max=z1)


def pixel_dirs(sensor: SensorConfig) -> tuple[np.ndarray, np.ndarray]:
    """(x_c per column, y_c per row) from the documented camera model."""
    f = (sensor.width / 2.0) / math.tan(math.radians(sensor.hfov_deg) / 2.0)
    xc = (np.arange(sensor.width) + 0.5 - sensor.width / 2.0) / f
    yc = (sensor.height / 2.0 - (np.arange(sensor.height) + 0.5)) / f
    return xc, yc


# free space x in [0.5, 4.5], y in [0.5, 2.5]
ROOM = dict(cols=(10, 90), rows=(10, 50), shape=(60, 100))


@pytest.fixture(scope="module")
def empty_room() -> Renderer:
    return Renderer(room_scene(**ROOM), SENSOR)


def _clip(d):
    return np.clip(d, SENSOR.min_depth, SENSOR.max_depth)


# ---- structure --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "yaw, x, y, d_wall",
    [
        (0.0, 1.0, 1.5, 3.5),  # facing +x: wall x = 4.5
        (math.pi / 2, 2.0, 0.9, 1.6),  # facing +y: wall y = 2.5 (rotated 90°)
        (-math.pi / 2, 2.0, 2.3, 1.8),  # facing -y: wall y = 0.5
        (math.pi, 3.0, 1.5, 2.5),  # facing -x: wall x = 0.5
    ],
)
def test_wall_floor_ceiling_depths(empty_room, yaw, x, y, d_wall):
    f = empty_room.render(x, y, yaw)
    xc, yc = pixel_dirs(SENSOR)
    # where each column's horizontal ray is at depth d_wall; keep columns that meet the
    # facing wall 5 cm or more away from the side walls (free space [0.5, 4.5] x [0.5, 2.5])
    px = x + d_wall * (math.cos(yaw) + xc * math.sin(yaw))
    py = y + d_wall * (math.sin(yaw) - xc * math.cos(yaw))
    if abs(math.cos(yaw)) > 0.5:  # an x = const wall: its y must be off the corners
        inside = (py > 0.5 + 0.05) & (py < 2.5 - 0.05)
    else:
        inside = (px > 0.5 + 0.05) & (px < 4.5 - 0.05)
    cols = np.nonzero(inside)[0]
    assert len(cols) > 100
    z_at_wall = H_CAM + yc * d_wall
    wall_rows = np.nonzero((z_at_wall > 1e-3) & (z_at_wall < CEIL - 1e-3))[0]
    floor_rows = np.nonzero(z_at_wall < -1e-3)[0]
    ceil_rows = np.nonzero(z_at_wall > CEIL + 1e-3)[0]
    assert len(wall_rows) and len(floor_rows)
    # the ceiling is in view only beyond (C - h) / tan(VFOV / 2) = 2.78 m
    assert (len(ceil_rows) > 0) == (d_wall > 2.8)
    np.testing.assert_allclose(f.depth[np.ix_(wall_rows, cols)], d_wall, atol=1e-4)
    exp_floor = _clip(H_CAM / -yc[floor_rows])[:, None]
    np.testing.assert_allclose(f.depth[np.ix_(floor_rows, cols)],
                               np.broadcast_to(exp_floor, (len(floor_rows), len(cols))),
                               atol=1e-4)
    exp_ceil = _clip((CEIL - H_CAM) / yc[ceil_rows])[:, None]
    np.testing.assert_allclose(f.depth[np.ix_(ceil_rows, cols)],
                               np.broadcast_to(exp_ceil, (len(ceil_rows), len(cols))),
                               atol=1e-4)
    assert (f.semantic == 0).all()


def test_depth_clipping_and_render_range():
    # a 20 m long corridor: the far wall is beyond the render range
    scene = room_scene(cols=(10, 410), rows=(10, 50), shape=(60, 420))
    r = Renderer(scene, SENSOR)
    f = r.render(0.8, 1.5, math.pi)  # 0.3 m from the wall x = 0.5
    xc, yc = pixel_dirs(SENSOR)
    centre = slice(SENSOR.width // 2 - 100, SENSOR.width // 2 + 100)
    assert np.all(f.depth[:, centre] == np.float32(SENSOR.min_depth))
    f = r.render(0.8, 1.5, 0.0)  # far wall at x = 20.5, 19.7 m away
    mid = SENSOR.height // 2
    band = f.depth[mid - 3 : mid + 3, SENSOR.width // 2 - 5 : SENSOR.width // 2 + 5]
    assert np.all(band == np.float32(SENSOR.max_depth))
    assert np.all(f.semantic == 0)
    # beyond 15 m nothing is drawn: fog colour exactly
    assert np.all(f.rgb[mid, SENSOR.width // 2] == np.array(FOG_COLOUR, np.uint8))
    # the floor is drawn up to 15 m and not beyond (rows by the analytic floor depth)
    floor_depth = H_CAM / -yc[mid:]
    near_rows = mid + np.nonzero(floor_depth < 14.0)[0]
    far_rows = mid + np.nonzero(floor_depth > 16.0)[0]
    u = SENSOR.width // 2
    assert np.all(f.rgb[far_rows, u] == np.array(FOG_COLOUR, np.uint8))
    assert not np.any(np.all(f.rgb[near_rows, u] == np.array(FOG_COLOUR, np.uint8), axis=1))


def test_positive_yaw_turns_left(empty_room):
    # a box at +y of the camera facing +x is on the camera's left: image columns < W/2
    scene = room_scene(**ROOM, objects=(box(7, (2.5, 2.2), (0.3, 0.3), 0.0, 2.0),))
    f = Renderer(scene, SENSOR).render(1.0, 1.5, 0.0)
    cols = np.nonzero((f.semantic == 7).any(axis=0))[0]
    assert len(cols) > 0 and cols.max() < SENSOR.width // 2


# ---- boxes ------------------------------------------------------------------------------------


def _plane_depth(origin, direction, normal, offset):
    """Ray parameter of the plane n·p = offset."""
    return (offset - normal @ origin) / (normal @ direction)


def _ray(x, y, yaw, u, v):
    xc, yc = pixel_dirs(SENSOR)
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    return np.array([x, y, H_CAM]), fwd + xc[u] * right + np.array([0, 0, yc[v]])


def test_rotated_box_side_and_top_faces():
    yaw_b = 0.3
    b = box(5, (3.0, 1.5), (0.8, 0.6), 0.0, 0.6, yaw=yaw_b, cat="bed")
    r = Renderer(room_scene(**ROOM, objects=(b,)), SENSOR)
    cam = (1.0, 1.5, 0.0)
    f = r.render(*cam)
    c, s = math.cos(yaw_b), math.sin(yaw_b)
    ex, ey = np.array([c, s, 0.0]), np.array([-s, c, 0.0])  # box axes
    centre = np.array([3.0, 1.5, 0.0])
    checked = {"side": 0, "top": 0}
    rng = np.random.default_rng(0)
    for _ in range(400):
        u, v = int(rng.integers(SENSOR.width)), int(rng.integers(SENSOR.height))
        o, d = _ray(*cam, u, v)
        # the face towards the camera is the -x face of the box (normal -ex)
        t = _plane_depth(o, d, -ex, -ex @ centre + 0.4)
        p = o + t * d
        q = p - centre
        if abs(q @ ey) < 0.3 - 1e-3 and 1e-3 < p[2] < 0.6 - 1e-3:
            assert f.semantic[v, u] == 5
            assert f.depth[v, u] == pytest.approx(t, abs=1e-4)
            checked["side"] += 1
            continue
        t = _plane_depth(o, d, np.array([0, 0, 1.0]), 0.6)
        q = o + t * d - centre
        if t > 0 and abs(q @ ex) < 0.4 - 1e-3 and abs(q @ ey) < 0.3 - 1e-3:
            assert f.semantic[v, u] == 5
            assert f.depth[v, u] == pytest.approx(t, abs=1e-4)
            checked["top"] += 1
    assert checked["side"] > 5 and checked["top"] > 2


def test_low_bed_does_not_hide_wall_above():
    bed = box(3, (3.5, 1.5), (2.0, 1.4), 0.0, 0.5, cat="bed")  # x 2.5..4.5, against the wall
    r = Renderer(room_scene(**ROOM, objects=(bed,)), SENSOR)
    f = r.render(1.0, 1.5, 0.0)
    xc, yc = pixel_dirs(SENSOR)
    u = SENSOR.width // 2
    z_at_wall = H_CAM + yc * 3.5
    above = np.nonzero((z_at_wall > 0.5 + 1e-3) & (z_at_wall < CEIL - 1e-3))[0]
    np.testing.assert_allclose(f.depth[above, u], 3.5, atol=1e-4)
    assert np.all(f.semantic[above, u] == 0)
    # rays that come down onto the top face z = 0.5 between x = 2.5 and 4.5
    t_top = (0.5 - H_CAM) / np.where(yc < 0, yc, -1e-9)
    top = np.nonzero((yc < 0) & (t_top > 1.5 + 1e-3) & (t_top < 3.5 - 1e-3))[0]
    assert len(top) > 3
    np.testing.assert_allclose(f.depth[top, u], _clip(t_top[top]), atol=1e-4)
    assert np.all(f.semantic[top, u] == 3)
    # the front face x = 2.5 below z = 0.5
    z_front = H_CAM + yc * 1.5
    front = np.nonzero((z_front > 1e-3) & (z_front < 0.5 - 1e-3))[0]
    np.testing.assert_allclose(f.depth[front, u], 1.5, atol=1e-4)
    assert np.all(f.semantic[front, u] == 3)


def test_floating_table_top_shows_floor_below_and_hanging_box():
    table = box(4, (2.5, 1.5), (1.0, 0.8), 0.7, 0.75, cat="dining table")  # x 2.0..3.0
    shelf = box(9, (2.3, 1.5), (0.6, 0.5), 1.2, 1.6, cat=None)  # hangs above the floor
    r = Renderer(room_scene(**ROOM, objects=(table, shelf)), SENSOR)
    f = r.render(1.0, 1.5, 0.0)
    xc, yc = pixel_dirs(SENSOR)
    u = SENSOR.width // 2
    s_floor = H_CAM / -np.where(yc < 0, yc, -1e-9)
    # floor seen under the table: rays reaching the floor between x = 2 and 3
    under = np.nonzero((yc < 0) & (s_floor > 1.0 + 1e-3) & (s_floor < 2.0 - 1e-3))[0]
    assert len(under) > 3
    np.testing.assert_allclose(f.depth[under, u], _clip(s_floor[under]), atol=1e-4)
    assert np.all(f.semantic[under, u] == 0)
    # table front face x = 2.0 (depth 1.0) at 0.7 < z < 0.75
    z1 = H_CAM + yc * 1.0
    front = np.nonzero((z1 > 0.7 + 1e-4) & (z1 < 0.75 - 1e-4))[0]
    assert len(front) >= 1
    np.testing.assert_allclose(f.depth[front, u], 1.0, atol=1e-4)
    assert np.all(f.semantic[front, u] == 4)
    # the shelf: front face x = 2.0 at 1.2 < z < 1.6, bottom face z = 1.2 seen from below
    side = np.nonzero((z1 > 1.2 + 1e-3) & (z1 < 1.6 - 1e-3))[0]
    np.testing.assert_allclose(f.depth[side, u], 1.0, atol=1e-4)
    assert np.all(f.semantic[side, u] == 9)
    t_bot = (1.2 - H_CAM) / np.where(yc > 0, yc, 1e-9)
    bottom = np.nonzero((yc > 0) & (t_bot > 1.0 + 1e-3) & (t_bot < 1.6 - 1e-3))[0]
    assert len(bottom) > 3
    np.testing.assert_allclose(f.depth[bottom, u], t_bot[bottom], atol=1e-4)
    assert np.all(f.semantic[bottom, u] == 9)
    # between the table top and the shelf the far wall (x = 4.5) shows
    z_wall = H_CAM + yc * 3.5
    over_table = H_CAM + yc * 2.0 > 0.75 + 1e-3  # passes over the table top (x 2.0..3.0)
    under_shelf = H_CAM + yc * 1.6 < 1.2 - 1e-3  # and under the shelf (x 2.0..2.6)
    gap = np.nonzero((z1 > 0.75 + 1e-3) & over_table & under_shelf & (z_wall > 0))[0]
    assert len(gap) > 3
    np.testing.assert_allclose(f.depth[gap, u], 3.5, atol=1e-4)


def test_semantic_mask_equals_analytic_projection():
    b = box(11, (2.6, 1.7), (0.5, 0.4), 0.2, 1.3, yaw=0.0, cat="refrigerator")
    r = Renderer(room_scene(**ROOM, objects=(b,)), SENSOR)
    f = r.render(1.0, 1.5, 0.0)
    xc, yc = pixel_dirs(SENSOR)
    # pixels (u, v) whose ray meets the axis-aligned box x 2.35..2.85, y 1.5..1.9, z 0.2..1.3
    dx = np.ones((SENSOR.height, SENSOR.width))
    dy = np.broadcast_to(-xc[None, :], dx.shape)
    dz = np.broadcast_to(yc[:, None], dx.shape)
    t_lo = np.full(dx.shape, -np.inf)
    t_hi = np.full(dx.shape, np.inf)
    for o, d, lo, hi in ((1.0, dx, 2.35, 2.85), (1.5, dy, 1.5, 1.9), (H_CAM, dz, 0.2, 1.3)):
        with np.errstate(divide="ignore"):
            a, bb = (lo - o) / d, (hi - o) / d
        t_lo = np.maximum(t_lo, np.minimum(a, bb))
        t_hi = np.minimum(t_hi, np.maximum(a, bb))
    hit = (t_lo <= t_hi) & (t_hi > 0)
    margin = np.abs(t_hi - t_lo)
    sure = margin > 1e-3  # pixels not grazing an edge
    assert hit.sum() > 500
    assert np.array_equal((f.semantic == 11)[sure], hit[sure])
    assert set(np.unique(f.semantic).tolist()) == {0, 11}


# ---- brute-force reference ray caster ------------------------------------------------------


def _reference_hit(scene: Scene, sensor: SensorConfig, x, y, yaw, u, v):
    """(t, id) of the nearest surface along pixel (u, v), by slab intersection with every solid
    cell as a 3-D box, every object box, the floor and the ceiling; t = inf for none."""
    xc, yc = pixel_dirs(sensor)
    h = sensor.camera_height
    o = np.array([x, y, h])
    d = np.array([math.cos(yaw) + xc[u] * math.sin(yaw),
                  math.sin(yaw) - xc[u] * math.cos(yaw), yc[v]])
    best_t, best_id = math.inf, 0
    if d[2] < 0:
        best_t = h / -d[2]
    elif d[2] > 0:
        best_t = (scene.ceiling_height - h) / d[2]
    rr, cc = np.nonzero(scene.walls | ~scene.floor)
    lo = np.stack([cc * scene.resolution, rr * scene.resolution, np.zeros(len(rr))], 1)
    hi = np.stack([(cc + 1) * scene.resolution, (rr + 1) * scene.resolution,
                   np.full(len(rr), scene.ceiling_height)], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (lo - o) / d, (hi - o) / d
    a = np.where(np.isnan(a), -np.inf, a)  # d = 0 along an axis: inside the slab always
    b = np.where(np.isnan(b), np.inf, b)
    t0 = np.minimum(a, b).max(axis=1)
    t1 = np.maximum(a, b).min(axis=1)
    ok = (t0 <= t1) & (t1 >= 0)
    if ok.any():
        t = max(float(t0[ok].min()), 0.0)
        if t < best_t:
            best_t = t
    for ob in scene.objects:
        c, s = math.cos(ob.yaw), math.sin(ob.yaw)
        rel = o[:2] - np.asarray(ob.center)
        ol = np.array([rel[0] * c + rel[1] * s, -rel[0] * s + rel[1] * c, h])
        dl = np.array([d[0] * c + d[1] * s, -d[0] * s + d[1] * c, d[2]])
        lo_b = np.array([-ob.size[0] / 2, -ob.size[1] / 2, ob.z_min])
        hi_b = np.array([ob.size[0] / 2, ob.size[1] / 2, ob.z_max])
        t0, t1 = -math.inf, math.inf
        for k in range(3):
            if dl[k] == 0:
                if not lo_b[k] <= ol[k] <= hi_b[k]:
                    t0, t1 = 1.0, 0.0
                continue
            a_, b_ = (lo_b[k] - ol[k]) / dl[k], (hi_b[k] - ol[k]) / dl[k]
            t0, t1 = max(t0, min(a_, b_)), min(t1, max(a_, b_))
        if t0 <= t1 and t1 >= 0 and max(t0, 0.0) < best_t:
            best_t, best_id = max(t0, 0.0), ob.id
    return best_t, best_id


@st.composite
def random_world(draw):
    n_cols = draw(st.integers(30, 70))
    n_rows = draw(st.integers(30, 70))
    shape = (n_rows + 10, n_cols + 10)
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    extra = rng.random(shape) < draw(st.sampled_from([0.0, 0.01, 0.03]))
    scene0 = room_scene(cols=(5, 5 + n_cols), rows=(5, 5 + n_rows), shape=shape,
                        extra_solid=extra)
    free = ~(scene0.walls | ~scene0.floor)
    lo_x, hi_x = 5 * RES, (5 + n_cols) * RES
    lo_y, hi_y = 5 * RES, (5 + n_rows) * RES
    objs = []
    for k in range(draw(st.integers(0, 12))):
        z0 = float(rng.choice([0.0, rng.uniform(0.0, 1.5)]))
        objs.append(box(k + 1, (float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y))),
                        (float(rng.uniform(0.05, 1.5)), float(rng.uniform(0.05, 1.5))),
                        z0, z0 + float(rng.uniform(0.02, 1.5)),
                        yaw=float(rng.uniform(-math.pi, math.pi)),
                        cat=str(rng.choice(["chair", "bed", "tv", "sink"]))))
    scene = room_scene(cols=(5, 5 + n_cols), rows=(5, 5 + n_rows), shape=shape,
                       objects=tuple(objs), extra_solid=extra)
    sensor = SensorConfig(
        width=draw(st.integers(16, 120)), height=draw(st.integers(16, 90)),
        hfov_deg=draw(st.floats(30.0, 120.0)), camera_height=draw(st.floats(0.2, 2.0)),
        render_range=draw(st.floats(1.0, 10.0)),
        min_depth=draw(st.sampled_from([0.0, 0.1, 0.5])), max_depth=draw(st.floats(1.5, 8.0)),
    )
    # camera: a free cell, not inside any box
    rr, cc = np.nonzero(free)
    for _ in range(50):
        i = int(rng.integers(len(rr)))
        x = (cc[i] + rng.uniform(0.05, 0.95)) * RES
        y = (rr[i] + rng.uniform(0.05, 0.95)) * RES
        inside = False
        for ob in objs:
            c, s = math.cos(ob.yaw), math.sin(ob.yaw)
            dx, dy = x - ob.center[0], y - ob.center[1]
            if (abs(dx * c + dy * s) <= ob.size[0] / 2 and abs(-dx * s + dy * c) <= ob.size[1] / 2
                    and ob.z_min <= sensor.camera_height <= ob.z_max):
                inside = True
        if not inside:
            break
    else:
        x = y = None
    return scene, sensor, x, y, float(rng.uniform(-math.pi, math.pi)), int(rng.integers(2**31))


@settings(max_examples=40, deadline=None)
@given(random_world())
def test_matches_brute_force_ray_caster(world):
    scene, sensor, x, y, yaw, seed = world
    if x is None:
        return
    frame = Renderer(scene, sensor).render(x, y, yaw)
    rng = np.random.default_rng(seed)
    for _ in range(40):
        u, v = int(rng.integers(sensor.width)), int(rng.integers(sensor.height))
        t, oid = _reference_hit(scene, sensor, x, y, yaw, u, v)
        if t > sensor.render_range:
            exp_d, exp_id = sensor.max_depth, 0
        else:
            exp_d, exp_id = float(np.clip(t, sensor.min_depth, sensor.max_depth)), oid
        assert frame.depth[v, u] == pytest.approx(exp_d, abs=1e-4), (u, v, t)
        if abs(t - sensor.render_range) > 1e-6:
            assert frame.semantic[v, u] == exp_id, (u, v, t)


# ---- images and API ---------------------------------------------------------------------------


def test_rgb_shape_dtype_determinism_and_no_rgb():
    objs = (box(1, (2.5, 1.2), (0.6, 0.6), 0.0, 0.9), box(2, (3.5, 2.0), (1.0, 0.5), 0.7, 0.75,
                                                           cat=None))
    scene = room_scene(**ROOM, objects=objs)
    r1, r2 = Renderer(scene, SENSOR), Renderer(scene, SENSOR)
    a = r1.render(1.0, 1.4, 0.2)
    b = r2.render(1.0, 1.4, 0.2)
    assert isinstance(a, Frame)
    assert a.rgb.shape == (480, 640, 3) and a.rgb.dtype == np.uint8
    assert a.depth.shape == (480, 640) and a.depth.dtype == np.float32
    assert a.semantic.shape == (480, 640) and a.semantic.dtype == np.int32
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert np.array_equal(a.semantic, b.semantic)
    assert len(np.unique(a.rgb.reshape(-1, 3), axis=0)) > 20  # shaded, not flat
    n = r1.render(1.0, 1.4, 0.2, rgb=False)
    assert not n.rgb.any() and n.rgb.shape == a.rgb.shape
    assert np.array_equal(n.depth, a.depth) and np.array_equal(n.semantic, a.semantic)
    d = np.empty((480, 640), np.float32)
    s = np.empty((480, 640), np.int32)
    c = np.empty((480, 640, 3), np.uint8)
    r1.render_into(1.0, 1.4, 0.2, d, s, c)
    assert np.array_equal(d, a.depth) and np.array_equal(s, a.semantic)
    assert np.array_equal(c, a.rgb)


def test_wall_tint_follows_room_type(empty_room):
    other = Renderer(room_scene(**ROOM, room_type="bathroom"), SENSOR)
    a = empty_room.render(1.0, 1.5, 0.0)
    b = other.render(1.0, 1.5, 0.0)
    mid = (SENSOR.height // 2, SENSOR.width // 2)  # on the far wall
    assert np.array_equal(a.depth, b.depth)
    assert not np.array_equal(a.rgb[mid], b.rgb[mid])


def test_bad_inputs_are_rejected(empty_room):
    with pytest.raises(ValueError, match="depth must be float32"):
        empty_room.render_into(1.0, 1.0, 0.0, np.empty((480, 640), np.float64),
                               np.empty((480, 640), np.int32))
    with pytest.raises(ValueError, match="semantic must be int32"):
        empty_room.render_into(1.0, 1.0, 0.0, np.empty((480, 640), np.float32),
                               np.empty((48, 64), np.int32))
    with pytest.raises(ValueError, match="finite"):
        empty_room.render(float("nan"), 1.0, 0.0)
    with pytest.raises(SceneError, match="camera_height"):
        Renderer(room_scene(**ROOM), SensorConfig(camera_height=3.0))


def test_camera_inside_structure_sees_nothing_but_wall(empty_room):
    # x = 0.47 lies in the wall ring (cells 9 = x 0.45..0.5); y = -1 is outside the grid
    for x, y in ((0.47, 1.5), (2.0, -1.0)):
        f = empty_room.render(x, y, 0.3)
        assert np.all(f.depth == np.float32(SENSOR.min_depth))
        assert np.all(f.semantic == 0)


def two_rooms() -> Scene:
    """Free space x 0.5..4.5, y 0.5..2.5 split by a wall at x 2.5..2.55 (a bedroom on the left,
    a kitchen on the right) with a door opening at y 1.25..1.75, and three boxes."""
    partition = np.zeros((60, 100), dtype=bool)
    partition[10:50, 50] = True
    partition[25:35, 50] = False
    scene = room_scene(**ROOM, extra_solid=partition)
    room_map = np.where(scene.room_map == 0, np.int16(0), np.int16(-1))
    room_map[:, 51:][scene.room_map[:, 51:] == 0] = 1
    room_map[25:35, 50] = -1
    objs = (box(1, (1.5, 2.2), (0.8, 0.5), 0.0, 0.8, cat="couch"),
            box(2, (3.5, 0.9), (0.6, 0.6), 0.7, 0.75, yaw=0.5, cat="dining table"),
            box(3, (3.2, 2.4), (0.5, 0.1), 1.0, 1.5, cat="tv"))
    return Scene(name="two-rooms", source="test", resolution=RES, walls=scene.walls,
                 floor=scene.floor, room_map=room_map,
                 rooms=(Room(0, room_index("bedroom")), Room(1, room_index("kitchen"))),
                 objects=objs, ceiling_height=CEIL)


def test_two_rooms_wall_tint_by_side_and_reference_pixels():
    scene = two_rooms()
    r = Renderer(scene, SENSOR)
    mid_v = SENSOR.height // 2
    looks = {}
    # columns 60 px to the camera's right (bedroom) / left (kitchen) meet the partition at
    # y = 0.78, below the door opening
    for name, pose, mid_u, d_wall, tint in (
        ("bedroom", (1.0, 1.0, 0.0), SENSOR.width // 2 + 60, 1.5, 0),
        ("kitchen", (4.0, 1.0, math.pi), SENSOR.width // 2 - 60, 1.45, 3),
    ):
        f = r.render(*pose)
        assert f.depth[mid_v, mid_u] == pytest.approx(d_wall, abs=1e-4)
        colour = f.rgb[mid_v, mid_u].astype(float)
        expected = np.asarray(WALL_PALETTE[tint], dtype=float)
        # shading and distance scale the tint; its hue is that of the camera's room
        np.testing.assert_allclose(colour / colour.sum(), expected / expected.sum(), atol=0.01)
        looks[name] = colour / colour.sum()
        rng = np.random.default_rng(1)
        for _ in range(150):
            u, v = int(rng.integers(SENSOR.width)), int(rng.integers(SENSOR.height))
            t, oid = _reference_hit(scene, SENSOR, *pose, u, v)
            assert f.depth[v, u] == pytest.approx(float(_clip(t)), abs=1e-4), (u, v)
            assert f.semantic[v, u] == oid, (u, v)
    assert np.abs(looks["bedroom"] - looks["kitchen"]).max() > 0.02


def test_frames_are_never_overwritten_while_referenced(empty_room):
    poses = [(1.0 + 0.4 * k, 1.0 + 0.1 * k, 0.7 * k) for k in range(8)]
    kept = [empty_room.render(*p) for p in poses]  # more frames alive than blocks pooled
    only_depth = empty_room.render(2.0, 2.0, 1.0).depth
    depth_copy = only_depth.copy()
    for _ in range(6):  # frames dropped at once: their memory is reused
        empty_room.render(1.2, 1.3, -2.0)
    for p, f in zip(poses, kept, strict=True):
        fresh = Renderer(empty_room.scene, SENSOR).render(*p)
        assert np.array_equal(f.depth, fresh.depth) and np.array_equal(f.rgb, fresh.rgb)
        assert np.array_equal(f.semantic, fresh.semantic)
    assert np.array_equal(only_depth, depth_copy)
