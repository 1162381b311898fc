"""The simulator's numba kernels against plain-numpy statements of what they compute.

``_scan`` (the detector's per-frame pass) must give, for every object index, the pixel count
and the half-open bounding box of its pixels, and the first (raster order) bad depth and bad
id with their counts, exactly; the references below are written with ``np.nonzero`` and
``np.bincount``, independently of the kernel's run-by-run loop.
"""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from common.world.sim.detector import _scan


def scan_reference(inst: np.ndarray, depth: np.ndarray, lut: np.ndarray):
    h, w = inst.shape
    n = int(lut.max()) + 1 if lut.size else 0
    v = inst.astype(np.int64)
    k = np.where((v > 0) & (v < lut.size), lut[np.clip(v, 0, lut.size - 1)], -1)
    good = (v != 0) & (k >= 0)
    bad_id = (v != 0) & (k < 0)
    area = np.bincount(k[good], minlength=n)[:n]
    box = np.empty((n, 4), np.int64)
    box[:] = (h, w, 0, 0)
    for j in range(n):
        rr, cc = np.nonzero(good & (k == j))
        if rr.size:
            box[j] = (rr.min(), cc.min(), rr.max() + 1, cc.max() + 1)
    with np.errstate(invalid="ignore"):
        bad_d = ~((depth >= 0) & (depth < np.inf))
    first_d = np.full(3, -1.0)
    if bad_d.any():
        r, c = divmod(int(np.argmax(bad_d.ravel())), w)
        first_d[:] = (r, c, depth[r, c])
    first_id = np.full(3, -1, np.int64)
    if bad_id.any():
        r, c = divmod(int(np.argmax(bad_id.ravel())), w)
        first_id[:] = (r, c, inst[r, c])
    return area, box, int(bad_d.sum()), first_d, int(bad_id.sum()), first_id


def assert_same_scan(got, want) -> None:
    for g, e in zip(got, want, strict=True):
        if isinstance(e, np.ndarray):
            np.testing.assert_array_equal(g, e)
        else:
            assert g == e


@st.composite
def frames(draw):
    h = draw(st.integers(1, 24))
    w = draw(st.integers(1, 40))
    n_obj = draw(st.integers(0, 6))
    ids = draw(st.lists(st.integers(1, 60), min_size=n_obj, max_size=n_obj, unique=True))
    lut = np.full(max(ids, default=0) + 1 + draw(st.integers(0, 3)), -1, np.int32)
    lut[ids] = np.arange(len(ids), dtype=np.int32)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # runs of one id along rows (as rendered boxes give), plus scattered single pixels
    inst = np.zeros((h, w), np.int32)
    pool = np.array([0, *ids, 99, -3], np.int32)
    for r in range(h):
        c = 0
        while c < w:
            n = int(rng.integers(1, 12))
            inst[r, c:c + n] = pool[rng.integers(pool.size)]
            c += n
    spots = rng.random((h, w)) < 0.05
    inst[spots] = rng.choice(pool, int(spots.sum()))
    depth = rng.uniform(0.0, 10.0, (h, w)).astype(np.float32)
    bad = rng.random((h, w)) < draw(st.sampled_from([0.0, 0.01, 0.2]))
    depth[bad] = rng.choice(np.array([np.nan, -0.5, np.inf, -np.inf], np.float32),
                            int(bad.sum()))
    return inst, depth, lut


@settings(max_examples=300, deadline=None)
@given(frames())
def test_scan_equals_reference_on_random_frames(frame) -> None:
    inst, depth, lut = frame
    assert_same_scan(_scan(inst, depth, lut), scan_reference(inst, depth, lut))


def test_scan_equals_reference_on_a_rendered_frame() -> None:
    from common.config import SensorConfig
    from common.world.sim.render import Renderer
    from tests.test_render import box, room_scene

    objects = (box(3, (1.6, 1.2), (0.6, 0.4), 0.0, 0.9), box(7, (2.4, 1.5), (0.5, 0.5), 0.3, 1.8,
               yaw=0.4, cat="tv"), box(11, (0.9, 2.2), (0.8, 0.3), 0.0, 0.5, cat=None))
    scene = room_scene((4, 70), (4, 60), (64, 74), objects)
    frame = Renderer(scene, SensorConfig()).render(0.5, 0.5, 0.6)
    lut = np.full(12, -1, np.int32)
    lut[[3, 7, 11]] = (0, 1, 2)
    got = _scan(frame.semantic, frame.depth, lut)
    assert got[0].sum() == np.count_nonzero(frame.semantic) > 1000
    assert_same_scan(got, scan_reference(frame.semantic, frame.depth, lut))


def test_block_pool_reuses_only_unreferenced_blocks() -> None:
    from common.world.sim.buffers import BlockPool

    pool = BlockPool(64, keep=2)
    a = pool.take()
    view = a[8:16].view(np.float32)
    b = pool.take()
    assert a is not b and not np.shares_memory(a, b)
    del a
    c = pool.take()  # a's block is still referenced by ``view``: a fresh one
    assert not np.shares_memory(c, view) and not np.shares_memory(c, b)
    del view, b
    d = pool.take()  # now the first pooled block is free again
    assert d.size == 64 and not np.shares_memory(d, c)


def test_detections_are_never_overwritten_while_referenced() -> None:
    """The detector's pooled label/confidence images: results kept alive stay intact while
    later frames are detected, and equal a fresh detector's results on the same draws."""
    from common.config import DetectorConfig
    from common.world.scene import ObjectInstance
    from common.world.sim.detector import SimulatedDetector

    objects = [ObjectInstance(id=i + 1, category=i % 6, center=(1.0, 1.0), size=(0.5, 0.5),
                              yaw=0.0, z_min=0.0, z_max=1.0) for i in range(6)]
    inst = np.zeros((120, 160), np.int32)
    depth = np.full((120, 160), 2.0, np.float32)
    for k in range(6):
        inst[10 + 15 * k:22 + 15 * k, 5 + 20 * k:30 + 20 * k] = k + 1
    cfg = DetectorConfig(preset="strong", false_positives_per_frame=2.0)

    def play(det: SimulatedDetector, n: int, keep: bool):
        rng = np.random.default_rng(3)
        det.reset(rng)
        out = []
        for _ in range(n):
            d = det.detect(inst, depth, rng)
            out.append((d, d.labels.copy(), d.confidence.copy()) if keep else
                       (None, d.labels.copy(), d.confidence.copy()))
        return out

    kept = play(SimulatedDetector(cfg, objects), 12, keep=True)  # more alive than pooled
    for det, labels, conf in kept:
        np.testing.assert_array_equal(det.labels, labels)
        np.testing.assert_array_equal(det.confidence, conf)
    dropped = play(SimulatedDetector(cfg, objects), 12, keep=False)  # blocks reused
    for (_, l0, c0), (_, l1, c1) in zip(kept, dropped, strict=True):
        np.testing.assert_array_equal(l0, l1)
        np.testing.assert_array_equal(c0, c1)
    assert any((labels >= 0).any() for _, labels, _ in kept)


def _render_both(renderer, x: float, y: float, yaw: float, rgb: bool):
    from tests.reference_render_kernel import render_frame_reference

    h, w = renderer.height, renderer.width
    depth = np.empty((h, w), np.float32)
    sem = np.empty((h, w), np.int32)
    img = np.zeros((h, w, 3), np.uint8)
    s = renderer.sensor
    render_frame_reference(
        renderer._info, renderer._res, x + renderer._res, y + renderer._res, yaw,
        float(s.camera_height), float(s.render_range), float(s.min_depth), float(s.max_depth),
        renderer.focal, renderer._row_yc, renderer._row_s, renderer._row_kind, renderer._objs,
        renderer._ids, renderer._palette, renderer._spans.copy(), np.zeros(h),
        np.zeros(h, np.int8), np.zeros(h, np.int32), np.zeros((h, 3), np.float32),
        depth, sem, img, rgb)
    return renderer.render(x, y, yaw, rgb=rgb), (depth, sem, img)


def _furnished_renderer():
    from common.config import SensorConfig
    from common.world.sim.render import Renderer
    from tests.test_render import box, room_scene

    objects = (box(3, (1.6, 1.2), (0.6, 0.4), 0.0, 0.9), box(7, (2.4, 1.5), (0.5, 0.5), 0.3, 1.8,
               yaw=0.4, cat="tv"), box(11, (0.9, 2.2), (0.8, 0.3), 0.0, 0.5, cat=None),
               box(12, (3.0, 0.6), (0.4, 0.4), 1.2, 1.5, cat="bed"))
    return Renderer(room_scene((4, 70), (4, 60), (64, 74), objects), SensorConfig())


@settings(max_examples=40, deadline=None)
@given(st.floats(0.25, 3.4), st.floats(0.25, 2.9), st.floats(-7.0, 7.0), st.booleans())
@example(0.5, 2.25, 1.0, False)  # the camera on a low box's far edge: s_out = 0 (it crashed)
def test_render_equals_the_reference_kernel_pixel_for_pixel(x, y, yaw, rgb) -> None:
    """Floor, ceiling, walls (skirting included), boxes and fog: the colour tables give
    exactly the colours the column kernel shaded pixel by pixel, and the same depth/ids."""
    frame, (depth, sem, img) = _render_both(_RENDERER, x, y, yaw, rgb)
    np.testing.assert_array_equal(frame.depth, depth)
    np.testing.assert_array_equal(frame.semantic, sem)
    np.testing.assert_array_equal(frame.rgb, img)


_RENDERER = _furnished_renderer()


def test_render_reference_comparison_sees_every_surface() -> None:
    """A pose of the comparison above that sees structure and several boxes, shaded."""
    frame, (_, _, img) = _render_both(_RENDERER, 0.5, 0.5, 0.6, True)
    np.testing.assert_array_equal(frame.rgb, img)
    assert len(np.unique(frame.semantic)) >= 3  # structure and at least two boxes
    assert len(np.unique(frame.rgb.reshape(-1, 3), axis=0)) > 100  # shaded, attenuated


@st.composite
def projection_frames(draw):
    """Depth images with floor-like rows (depth growing towards the horizon, so sparse far
    rows leave gaps), walls, holes and NaN; random labels and confidences; any pose."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    h, w = 48, 64
    v = np.arange(h)[:, None] + 0.5
    floor_depth = np.where(v > h / 2, 0.88 * (h / 2 * 1.2) / np.maximum(v - h / 2, 0.5), 9.0)
    depth = np.broadcast_to(floor_depth, (h, w)).astype(np.float32).copy()
    depth *= rng.uniform(0.7, 1.3, (1, w)).astype(np.float32)
    walls = rng.random(w) < 0.3
    depth[:, walls] = np.minimum(depth[:, walls], rng.uniform(0.5, 4.0, walls.sum()))
    depth[rng.random((h, w)) < 0.03] = np.nan
    depth[rng.random((h, w)) < 0.03] = 0.0
    labels = np.where(rng.random((h, w)) < 0.2, rng.integers(0, 15, (h, w)), -1).astype(np.int16)
    conf = rng.uniform(0.8, 1.0, (h, w)).astype(np.float32)
    pose = (draw(st.floats(0.5, 9.5)), draw(st.floats(0.5, 9.5)), draw(st.floats(-4.0, 4.0)))
    return depth, labels, conf, pose, draw(st.sampled_from([1, 2, 3]))


def _assert_projection_equals_reference(depth, labels, conf, pose, step, fill) -> None:
    from common.config import MappingConfig, SensorConfig
    from common.mapping import projection as pj
    from tests.reference_projection_kernel import project_frame_reference

    x, y, yaw = pose
    sensor = SensorConfig(width=64, height=48)
    table = pj.pixel_table(sensor, step)
    # the reference is the kernel of before explored_high_points: SemExp's explored rule
    params = pj.kernel_params(MappingConfig(explored_high_points=True), sensor)
    grids, stats = [], []
    for kernel in (pj.project_frame, project_frame_reference):
        grid = np.zeros((19, 200, 200), np.float32)
        grid[1, 90:110, 90:110] = 1.0  # some cells explored already
        k = pj.ProjectionScratch.for_table(table)
        if kernel is project_frame_reference:  # its own scratch: int64 cells, uint8 codes
            k = pj.ProjectionScratch(k.dirs, k.cells.astype(np.int64),
                                     k.codes.astype(np.uint8), k.counts)
        st_ = np.zeros(pj.N_STATS, np.int64)
        for dyaw in (0.0, 0.3):  # two frames into one grid
            kernel(depth, labels, conf, table.rows, table.yc, table.col0, step, table.xc,
                   x, y, yaw + dyaw, params, grid, 0, 1, 4, fill, k.dirs, k.cells, k.codes,
                   k.counts, st_)
        grids.append(grid)
        stats.append(st_)
    np.testing.assert_array_equal(grids[0], grids[1])
    np.testing.assert_array_equal(stats[0], stats[1])


@settings(max_examples=80, deadline=None)
@given(projection_frames(), st.booleans())
def test_projection_equals_the_reference_kernel(frame, fill) -> None:
    depth, labels, conf, pose, step = frame
    _assert_projection_equals_reference(depth, labels, conf, pose, step, fill)


@settings(max_examples=20, deadline=None)
@given(projection_frames(), st.sampled_from([-3.0, 13.0, -6.0e7, 6.0e7, 2.0e8]),
       st.booleans())
def test_projection_from_outside_the_grid_equals_the_reference_kernel(frame, x, fill) -> None:
    """Cameras beside the 10 m grid (their points reach into it) and far away, beyond the
    kernel's int32 cell clamp (2^30 cells = 53,687 km at 5 cm): the same grid and counts."""
    depth, labels, conf, (_, y, yaw), step = frame
    _assert_projection_equals_reference(depth, labels, conf, (x, y, yaw), step, fill)
