"""Semantic map (§3.1): analytic projection geometry, height slices, Eq. (1) threshold, location
channels, map frames, bad input. Rendered scenes and pose noise: tests/test_mapping_scenes.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import MappingConfig, SensorConfig
from common.mapping import projection as pj
from common.mapping.channels import (
    CURRENT_LOCATION,
    EXPLORED,
    NUM_CHANNELS,
    OBSTACLE,
    PAST_LOCATIONS,
    semantic_channel,
)
from common.mapping.frames import MapFrame
from common.mapping.semantic_map import MapUpdateError, SemanticMap
from common.world.sim.noise import Pose

SENSOR = SensorConfig()
H, W = SENSOR.height, SENSOR.width
F = (W / 2) / math.tan(math.radians(79.0) / 2)  # independent of SensorConfig.focal_px
RES = 0.05
CENTRE = 12.0  # 480 cells × 5 cm / 2


def empty_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth at max_depth everywhere (no return), no labels, zero confidence."""
    return (np.full((H, W), SENSOR.max_depth, np.float32), np.full((H, W), -1, np.int16),
            np.zeros((H, W), np.float32))


def new_map(**kw) -> SemanticMap:
    return SemanticMap(MappingConfig(**kw), SENSOR)


def hand_point(u: int, v: int, d: float, x: float, y: float, yaw: float):
    """World point of pixel (u, v) at optical depth d, written out from the pinhole model."""
    right = (u + 0.5 - W / 2) / F
    up = (H / 2 - (v + 0.5)) / F
    fx, fy = math.cos(yaw), math.sin(yaw)  # forward
    rx, ry = math.sin(yaw), -math.cos(yaw)  # right
    return x + d * (fx + right * rx), y + d * (fy + right * ry), 0.88 + up * d


def cells(mask: np.ndarray) -> set[tuple[int, int]]:
    return {(int(r), int(c)) for r, c in np.argwhere(mask)}


# ---- analytic geometry ----------------------------------------------------------------------


@pytest.mark.parametrize("u,v,d", [(320, 240, 2.0), (0, 400, 1.3), (639, 300, 3.7), (100, 10, 4.2),
                                   (500, 479, 0.8)])
def test_single_pixel_lands_in_its_cell_and_height_slice(u, v, d):
    m = new_map()
    depth, lab, conf = empty_frame()
    depth[v, u] = d
    before = m.grid.copy()
    m.update_first(depth, lab, conf)
    x, y, z = hand_point(u, v, float(depth[v, u]), CENTRE, CENTRE, 0.0)  # the float32 depth
    cell = (math.floor(y / RES), math.floor(x / RES))
    # explored only up to the band's top (explored_high_points=False, the default)
    assert cells(m.grid[EXPLORED] > 0) == ({cell} if z <= 0.88 + 0.01 else set())
    expect_obstacle = 0.25 <= z <= 0.88 + 0.01
    assert cells(m.grid[OBSTACLE] > 0) == ({cell} if expect_obstacle else set())
    assert m.stats.projected == 1 and m.stats.obstacle == int(expect_obstacle)
    assert m.stats.no_return == H * W - 1
    np.testing.assert_array_equal(m.grid[CURRENT_LOCATION:], before[CURRENT_LOCATION:])


def test_height_slices_floor_band_and_above_camera():
    """A column of pixels on a wall 2 m ahead: points below 0.25 m are only explored, the band
    in between is obstacle (SemExp's slices, NOTES.md), points above 0.89 m are explored only
    under SemExp's explored rule (``explored_high_points``)."""
    d = 2.0
    zs = {v: 0.88 + (H / 2 - (v + 0.5)) / F * d for v in range(H)}
    for v_edge, want in ((min(v for v, z in zs.items() if z < 0.25), False),
                            (max(v for v, z in zs.items() if z >= 0.25), True),
                            (max(v for v, z in zs.items() if z > 0.89), False),
                            (min(v for v, z in zs.items() if z <= 0.89), True)):
        m = new_map(explored_high_points=True)
        depth, lab, conf = empty_frame()
        depth[v_edge, 320] = d
        m.update_first(depth, lab, conf)
        assert m.grid[EXPLORED].sum() == 1
        assert bool(m.grid[OBSTACLE].any()) is want, (v_edge, zs[v_edge])
    # the margin above the camera is a config field: raise it and the high point counts
    v_high = max(v for v, z in zs.items() if z > 0.89)
    m = new_map(obstacle_height_margin=zs[v_high] - 0.88 + 0.01)
    depth, lab, conf = empty_frame()
    depth[v_high, 320] = d
    m.update_first(depth, lab, conf)
    assert m.grid[OBSTACLE].sum() == 1



def test_points_above_the_agent_mark_explored_only_in_semexps_setting():
    """``explored_high_points=False``: a point above the obstacle band (the ceiling, the top
    of a wardrobe) leaves its cell unknown; floor and band points still mark EXPLORED. A
    column of one wall 2 m ahead, every pixel: the wall's cell is explored either way (its
    band points), and a ceiling point 3 m ahead (no band point there) only in SemExp's."""
    d_wall, d_ceiling = 2.0, 3.0
    yc = (H / 2 - (np.arange(H) + 0.5)) / F
    z_wall = 0.88 + yc * d_wall
    v_ceiling = int(np.argmax(0.88 + yc * d_ceiling < 2.6)) - 1  # the last row above 2.6 m
    assert 0.88 + yc[v_ceiling] * d_ceiling > 0.89
    for high, want in ((True, 2), (False, 1)):
        m = new_map(explored_high_points=high)
        depth, lab, conf = empty_frame()
        depth[:, 320] = d_wall
        depth[v_ceiling, 321] = d_ceiling
        m.update_first(depth, lab, conf)
        explored = cells(m.grid[EXPLORED] > 0)
        wall = {(math.floor(hand_point(320, v, d_wall, CENTRE, CENTRE, 0.0)[1] / RES),
                 math.floor(hand_point(320, v, d_wall, CENTRE, CENTRE, 0.0)[0] / RES))
                for v in range(H)}
        assert wall <= explored and len(wall) == 1
        assert len(explored) == want, (high, explored)
        assert cells(m.grid[OBSTACLE] > 0) == wall
        assert m.stats.projected == H + 1  # both points are projected; only EXPLORED differs
    assert (z_wall > 0.89).any() and (z_wall < 0.25).any()

def flat_floor_depth() -> np.ndarray:
    """Depth of an endless floor plane: rows below the horizon see it at cam_h / (-y_c)."""
    yc = (H / 2 - (np.arange(H) + 0.5)) / F
    with np.errstate(divide="ignore"):
        d = np.where(yc < 0, 0.88 / -yc, np.inf)
    d = np.clip(d, SENSOR.min_depth, SENSOR.max_depth).astype(np.float32)
    return np.repeat(d[:, None], W, axis=1)


@pytest.mark.parametrize("downscale", [1, 4])
def test_flat_floor_is_explored_wedge_without_obstacles(downscale):
    m = new_map(frame_downscale=downscale)
    _, lab, conf = empty_frame()
    m.update_first(flat_floor_depth(), lab, conf)
    assert not m.grid[OBSTACLE].any()
    ex = np.argwhere(m.grid[EXPLORED] > 0)
    x = (ex[:, 1] + 0.5) * RES - CENTRE
    y = (ex[:, 0] + 0.5) * RES - CENTRE
    # every explored cell lies in the 79° wedge (± a cell), between the nearest visible floor
    # (depth at the bottom row) and the 5 m clip
    ang = np.degrees(np.arctan2(-y, x))
    assert np.all(np.abs(ang) <= 39.5 + np.degrees(RES / np.maximum(np.hypot(x, y), RES)) + 1)
    d_min = 0.88 / ((H / 2 - (H - 0.5)) / -F)
    assert x.min() >= d_min - 2 * RES and x.max() < 5.0 + RES
    # the wedge between 2 m and 4.5 m is covered without holes (gap filling at downscale 4)
    xc_, yc_ = np.meshgrid((np.arange(480) + 0.5) * RES - CENTRE, (np.arange(480) + 0.5) * RES
                           - CENTRE)
    inner = (xc_ > 2.0) & (xc_ < 4.5) & (np.abs(np.degrees(np.arctan2(yc_, xc_))) < 38)
    assert (m.grid[EXPLORED][inner] > 0).mean() > 0.99


def test_semantic_threshold_is_strict_and_values_are_confidences():
    """Eq. (1)'s P_sem: only detections above 0.9 count (§4.1); the cell keeps the max."""
    m = new_map()
    depth, lab, conf = empty_frame()
    depth[300, 100:103] = 2.0
    lab[300, 100:103] = [3, 3, 5]
    conf[300, 100:103] = [0.9, 0.95, 0.97]
    m.update_first(depth, lab, conf)
    x, y, _ = hand_point(101, 300, 2.0, CENTRE, CENTRE, 0.0)
    r, c = math.floor(y / RES), math.floor(x / RES)
    bed, tv = m.grid[semantic_channel(3)], m.grid[semantic_channel(5)]
    assert bed[r, c] == pytest.approx(0.95)  # 0.9 exactly is not above the threshold
    assert bed.sum() == pytest.approx(0.95)
    assert tv.max() == pytest.approx(0.97) and np.count_nonzero(tv) == 1
    conf[300, 101] = 0.92  # a weaker detection later does not lower P
    m.update(depth, lab, conf, np.zeros(3))
    assert bed[r, c] == pytest.approx(0.95)
    assert m.stats.semantic == 2


@settings(max_examples=40, deadline=None)
@given(x=st.floats(2.0, 22.0), y=st.floats(2.0, 22.0), yaw=st.floats(-math.pi, math.pi),
       tx=st.floats(-3.0, 3.0), ty=st.floats(-3.0, 3.0), rot=st.floats(-math.pi, math.pi),
       seed=st.integers(0, 2**31 - 1))
def test_point_cloud_is_rigidly_equivariant_and_matches_the_kernel(x, y, yaw, tx, ty, rot, seed):
    """Moving the camera by a rigid motion moves every point by it; the kernel writes exactly
    the cells of the reference point cloud."""
    rng = np.random.default_rng(seed)
    mapping = MappingConfig(frame_downscale=8, fill_floor_gaps=False)
    table = pj.pixel_table(SENSOR, 8)
    depth = rng.uniform(0.3, 5.5, (H, W)).astype(np.float32)
    depth[rng.random((H, W)) < 0.05] = np.nan
    a = pj.point_cloud(depth, table, mapping, SENSOR, x, y, yaw)
    b = pj.point_cloud(depth, table, mapping, SENSOR, x + tx, y + ty, yaw + rot)
    ok = np.isfinite(a[..., 0])
    assert np.array_equal(ok, np.isfinite(b[..., 0]))
    c, s = math.cos(rot), math.sin(rot)
    dx, dy = a[..., 0] - x, a[..., 1] - y
    np.testing.assert_allclose(b[..., 0][ok], (x + tx + c * dx - s * dy)[ok], atol=1e-9)
    np.testing.assert_allclose(b[..., 1][ok], (y + ty + s * dx + c * dy)[ok], atol=1e-9)
    np.testing.assert_allclose(b[..., 2][ok], a[..., 2][ok], atol=1e-12)
    # kernel vs reference: the same cells (a point on a cell edge may round either way)
    grid = np.zeros((NUM_CHANNELS, 480, 480), np.float32)
    scratch = pj.ProjectionScratch.for_table(table)
    stats = np.zeros(pj.N_STATS, np.int64)
    lab = np.full((H, W), -1, np.int16)
    pj.project_frame(depth, lab, np.zeros((H, W), np.float32), table.rows, table.yc,
                     table.col0, 8, table.xc, x, y, yaw, pj.kernel_params(mapping, SENSOR),
                     grid, OBSTACLE, EXPLORED, 4, False, scratch.dirs, scratch.cells,
                     scratch.codes, scratch.counts, stats)
    # EXPLORED holds the points up to the obstacle band's top (explored_high_points=False)
    low = ok & (a[..., 2] <= SENSOR.camera_height + mapping.obstacle_height_margin)
    rc = np.floor(a[low][:, [1, 0]] / RES).astype(int)
    inside = np.all((rc >= 0) & (rc < 480), axis=1)
    want = {tuple(p) for p in rc[inside]}
    got = cells(grid[EXPLORED] > 0)
    for p in got ^ want:
        assert any(abs(p[0] - q[0]) <= 1 and abs(p[1] - q[1]) <= 1 for q in want | got - {p})
    assert len(got ^ want) <= max(2, len(want) // 200)
    assert stats[pj.S_NONFINITE] == np.isnan(depth[np.ix_(table.rows, table.cols)]).sum()


# ---- location channels and dead reckoning ---------------------------------------------------


def test_location_disk_and_trajectory_follow_dead_reckoning():
    m = new_map()
    r0, c0 = m.agent_cell
    assert (r0, c0) == (240, 240)
    disk = cells(m.grid[CURRENT_LOCATION] > 0)
    # cells whose centre lies within 0.18 m of (12, 12)
    want = {(r, c) for r in range(230, 250) for c in range(230, 250)
            if math.hypot((c + 0.5) * RES - 12, (r + 0.5) * RES - 12) <= 0.18}
    assert disk == want
    depth, lab, conf = empty_frame()
    m.update(depth, lab, conf, np.array([0.25, 0.0, math.pi / 2]))  # forward, then turn left
    m.update(depth, lab, conf, np.array([0.25, 0.0, 0.0]))  # now along +y
    assert m.pose.x == pytest.approx(12.25) and m.pose.y == pytest.approx(12.25)
    assert m.pose.yaw == pytest.approx(math.pi / 2)
    assert m.agent_cell == (245, 245)
    cur = m.grid[CURRENT_LOCATION] > 0
    assert cur[245, 245] and not cur[240, 240]  # the old disk is cleared
    past = m.grid[PAST_LOCATIONS] > 0
    assert past[240, 240] and past[240, 245] and past[245, 245]
    assert len(m.trajectory) == 3 and m.updates == 2


# ---- map frames ------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(x0=st.floats(-20, 20), y0=st.floats(-20, 20), yaw0=st.floats(-math.pi, math.pi),
       px=st.floats(-30, 30), py=st.floats(-30, 30), pyaw=st.floats(-math.pi, math.pi))
def test_map_frame_round_trip_and_start_at_centre(x0, y0, yaw0, px, py, pyaw):
    fr = MapFrame(Pose(x0, y0, yaw0), 480, RES)
    s = fr.world_pose_to_map(Pose(x0, y0, yaw0))
    assert (s.x, s.y) == pytest.approx((12.0, 12.0)) and s.yaw == pytest.approx(0.0, abs=1e-9)
    back = fr.map_pose_to_world(fr.world_pose_to_map(Pose(px, py, pyaw)))
    assert (back.x, back.y) == pytest.approx((px, py), abs=1e-9)
    assert math.cos(back.yaw - pyaw) == pytest.approx(1.0)
    # distances are preserved
    a = fr.world_to_map(px, py)
    assert math.hypot(a[0] - 12, a[1] - 12) == pytest.approx(math.hypot(px - x0, py - y0))


def test_world_grid_to_map_quarter_turn_is_an_exact_relabelling():
    world = np.zeros((40, 60), bool)
    world[5, 7] = True  # cell centre (0.375, 0.275)
    fr = MapFrame(Pose(1.0, 1.0, math.pi / 2), 480, RES)  # start on a cell corner, facing +y
    out = fr.world_grid_to_map(world, RES)
    assert out.sum() == 1
    (r, c), = np.argwhere(out)
    mx, my = fr.world_to_map(0.375, 0.275)
    assert (r, c) == (math.floor(my / RES), math.floor(mx / RES))


# ---- bad input -------------------------------------------------------------------------------


def snapshot(m: SemanticMap):
    return m.grid.copy(), m.pose, len(m.trajectory), m.updates


def assert_unchanged(m: SemanticMap, snap) -> None:
    grid, pose, n, updates = snap
    np.testing.assert_array_equal(m.grid, grid)
    assert m.pose == pose and len(m.trajectory) == n and m.updates == updates


def primed_map() -> SemanticMap:
    m = new_map()
    m.update_first(flat_floor_depth(), *empty_frame()[1:])
    return m


@pytest.mark.parametrize("what,make,match", [
    ("depth shape", lambda d, l, c: (d[:, :-1], l, c), "depth: shape"),
    ("labels shape", lambda d, l, c: (d, l[:-1], c), "labels: shape"),
    ("conf 3-D", lambda d, l, c: (d, l, c[..., None].repeat(2, 2)), "confidence: shape"),
    ("labels float", lambda d, l, c: (d, l.astype(np.float32), c), "integer"),
    ("depth uint16", lambda d, l, c: (d.astype(np.uint16), l, c), "floating"),
    ("depth list", lambda d, l, c: (d.tolist(), l, c), "numpy array"),
    ("label 15", lambda d, l, c: (d, _set(l, (7, 9), 15), c), r"\(row 7, col 9\) holds 15"),
    ("label -2", lambda d, l, c: (d, _set(l, (470, 3), -2), c), "holds -2"),
    ("label wraps int16", lambda d, l, c: (d, _set(l.astype(np.int32), (1, 2), 65539), c),
     "holds 65539"),
])
def test_bad_frames_are_refused_and_change_nothing(what, make, match):
    m = primed_map()
    snap = snapshot(m)
    d, lab, conf = make(*empty_frame())
    with pytest.raises(ValueError, match=match):
        m.update(d, lab, conf, np.array([0.25, 0.0, 0.0]))
    assert_unchanged(m, snap)


def _set(a: np.ndarray, idx, value) -> np.ndarray:
    a = a.copy()
    a[idx] = value
    return a


@pytest.mark.parametrize("odo,err,match", [
    ([1.5, 0.0, 0.0], MapUpdateError, "pose jump"),
    ([0.0, -1.2, 0.0], MapUpdateError, "pose jump"),
    ([0.0, 0.0, 2.0], MapUpdateError, "pose jump"),
    ([np.nan, 0.0, 0.0], ValueError, "finite"),
    ([0.25, 0.0], ValueError, "shape"),
])
def test_bad_odometry_is_refused_and_changes_nothing(odo, err, match):
    m = primed_map()
    snap = snapshot(m)
    with pytest.raises(err, match=match):
        m.update(*empty_frame(), np.array(odo))
    assert_unchanged(m, snap)
    m.update(*empty_frame(), np.array([0.25, 0.0, 0.0]))  # still usable afterwards
    assert m.pose.x == pytest.approx(12.25)


def test_nonfinite_depth_is_ignored_and_counted():
    depth = flat_floor_depth()
    bad = depth.copy()
    bad[400:410, :] = np.nan
    bad[300, 10:20] = np.inf
    bad[301, 10:15] = -np.inf
    clean = depth.copy()
    clean[400:410, :] = SENSOR.max_depth
    clean[300, 10:20] = SENSOR.max_depth
    clean[301, 10:15] = SENSOR.max_depth
    a, b = new_map(), new_map()
    a.update_first(bad, *empty_frame()[1:])
    b.update_first(clean, *empty_frame()[1:])
    np.testing.assert_array_equal(a.grid, b.grid)
    assert a.stats.nonfinite == 10 * W + 10 + 5 and a.total_nonfinite == 10 * W + 15
    assert a.stats.projected == b.stats.projected > 0
    a.update(bad, *empty_frame()[1:], np.zeros(3))
    assert a.total_nonfinite == 2 * (10 * W + 15)


def test_empty_frame_changes_only_the_location_channels():
    m = new_map()
    before = m.grid.copy()
    m.update(*empty_frame(), np.array([0.25, 0.0, 0.0]))
    assert m.stats.projected == 0 and m.stats.no_return == H * W
    np.testing.assert_array_equal(m.grid[[OBSTACLE, EXPLORED]], before[[OBSTACLE, EXPLORED]])
    np.testing.assert_array_equal(m.grid[4:], before[4:])
    assert not np.array_equal(m.grid[CURRENT_LOCATION], before[CURRENT_LOCATION])


def test_estimate_leaving_the_map_drops_points_and_clips_the_disk():
    m = new_map(map_size_cells=64)  # 3.2 m map: 1.6 m from the centre to the edge
    depth = flat_floor_depth()
    for _ in range(8):
        m.update(depth, *empty_frame()[1:], np.array([0.5, 0.0, 0.0]))
    assert m.pose.x == pytest.approx(1.6 + 4.0)
    assert not m.in_map(*m.agent_cell)
    assert m.stats.projected == 0 and m.stats.outside_map > 0
    assert not m.grid[CURRENT_LOCATION].any()


def test_grid_is_read_only():
    m = new_map()
    with pytest.raises(ValueError):
        m.grid[0, 0, 0] = 1.0


def test_config_rejects_bad_fields_by_name():
    from pydantic import ValidationError

    for field, value in (("frame_downscale", 0), ("resolution", 0.0),
                         ("confidence_threshold", 1.5), ("map_size_cells", 8)):
        with pytest.raises(ValidationError, match=field):
            MappingConfig(**{field: value})
