"""Depth → point cloud → height-sliced grid projection (SemExp's mapping recipe, paper §3.1).

Geometry (exactly the renderer's camera, :mod:`common.world.sim.render`)
------------------------------------------------------------------
A level pinhole camera, focal ``f = (W/2) / tan(HFOV/2)`` px. Pixel ``(u, v)`` (``u`` column,
``v`` row from the top) has the camera-frame direction ``(x_c, y_c, 1)`` with
``x_c = (u + 0.5 − W/2) / f`` (right) and ``y_c = (H/2 − (v + 0.5)) / f`` (up); ``depth`` is the
forward (optical-axis) distance. From a pose ``(x, y, yaw)`` with forward ``(cos yaw, sin yaw)``
and right ``(sin yaw, −cos yaw)`` the pixel's point is

    z = camera_height + y_c·depth,    (X, Y) = (x, y) + depth·(forward + x_c·right).

Cell ``(r, c) = (⌊Y/res⌋, ⌊X/res⌋)`` (the grid convention of :mod:`common.world.scene`).

Which pixels count
------------------
* ``frame_downscale`` ``d``: stride sampling of pixel centres, rows and columns ``d//2, d//2+d,
  …`` (SemExp's ``depth[d//2::d, d//2::d]``); each sample keeps its own exact ``x_c, y_c``, so the
  geometry is the same at every scale, only sparser.
* Ignored (and counted in :class:`ProjectionStats`): non-finite depth (NaN, ±inf);
  ``depth ≥ max_depth`` (clipped: no return); ``depth ≤ min_depth`` (clipped: the surface is
  nearer than the sensor can tell, so its position is unknown; SemExp drops these too);
  ``depth > vision_range`` (the vision range is a forward distance, SemExp's 100-cell window);
  points whose cell lies outside the grid (``outside_map``).

What a point writes (all channels stay in ``[0, 1]``)
-------------------------------------------------------
* EXPLORED ← 1 for every counted point no higher than the obstacle band's top (camera height
  + margin): a point above the agent (the ceiling, the top of a wall or a wardrobe) says
  nothing about whether the floor below it is free, so it does not make that cell explored
  free space (ours, the default); with ``explored_high_points`` for every counted point
  (floor, walls, ceiling, objects), as SemExp does.
* OBSTACLE ← 1 when ``obstacle_min_height ≤ z ≤ camera_height + obstacle_height_margin``.
* semantic channel of class ``k`` ← ``max(P, min(conf, 1))`` when the pixel's label ``k ≥ 0``,
  ``conf > confidence_threshold`` (strictly, §4.1) and ``z ≥ semantic_min_height``.
* Floor gap filling (``fill_floor_gaps``): two consecutive sampled rows of one column whose
  points are both floor points (``z < obstacle_min_height``) lie on one ray plane through the
  camera, so the floor between them was seen: the cells on the segment between their cells are
  marked EXPLORED too (this closes the holes that sparse far floor rows leave).

Binary channels are never cleared (SemExp aggregates by max): a spurious obstacle stays.

The kernel (:func:`project_frame`) is one numba pass over the sampled rows, bottom row first
(so that floor points of a column come in increasing distance), each row in two loops: a
branch-free one that the compiler vectorises (cells, codes, counts) and a scatter of the
writes; it reuses per-column buffers (:class:`ProjectionScratch`), so nothing is allocated
per frame.
``fastmath`` is on except for the no-NaN/no-inf assumptions, which would delete the NaN tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from common.config import MappingConfig, SensorConfig

#: numba fastmath flags: everything but ``nnan``/``ninf`` (NaN depth must still be detected).
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

# indices into the kernel's stats array (see ProjectionStats)
S_PIXELS, S_NONFINITE, S_NO_RETURN, S_TOO_NEAR, S_BEYOND_RANGE = 0, 1, 2, 3, 4
S_OUTSIDE_MAP, S_PROJECTED, S_OBSTACLE, S_SEMANTIC = 5, 6, 7, 8
N_STATS = 9

# indices into the kernel's parameter array
P_CAM_H, P_MIN_D, P_MAX_D, P_RANGE, P_OBS_LO, P_OBS_HI, P_SEM_LO, P_CONF, P_INV_RES, \
    P_EXP_HI = range(10)
N_PARAMS = 10


@dataclass(frozen=True)
class PixelTable:
    """The sampled pixels of one sensor at one ``frame_downscale`` and their ray directions."""

    rows: np.ndarray  # int64 (n_rows,): sampled pixel rows v
    cols: np.ndarray  # int64 (n_cols,): sampled pixel columns u
    yc: np.ndarray  # float64 (n_rows,): (H/2 − (v + 0.5)) / f, up
    xc: np.ndarray  # float64 (n_cols,): (u + 0.5 − W/2) / f, right
    downscale: int

    @property
    def shape(self) -> tuple[int, int]:
        """(n_rows, n_cols) of the sampled image."""
        return len(self.rows), len(self.cols)

    @property
    def col0(self) -> int:
        """The first sampled column (``cols = col0 + downscale·j``)."""
        return int(self.cols[0])


def pixel_table(sensor: SensorConfig, downscale: int) -> PixelTable:
    """Stride-sampled pixel centres (``d//2::d`` both ways) and their ``y_c``, ``x_c``."""
    if downscale < 1:
        raise ValueError(f"frame_downscale must be >= 1, got {downscale}")
    f = float(sensor.focal_px)
    off = downscale // 2
    rows = np.arange(off, sensor.height, downscale, dtype=np.int64)
    cols = np.arange(off, sensor.width, downscale, dtype=np.int64)
    yc = (sensor.height / 2.0 - (rows + 0.5)) / f
    xc = (cols + 0.5 - sensor.width / 2.0) / f
    return PixelTable(rows, cols, yc.astype(np.float64), xc.astype(np.float64), int(downscale))


def kernel_params(mapping: MappingConfig, sensor: SensorConfig) -> np.ndarray:
    """The float64 parameter vector of :func:`project_frame` (indices ``P_*``)."""
    p = np.zeros(N_PARAMS, dtype=np.float64)
    p[P_CAM_H] = sensor.camera_height
    p[P_MIN_D] = sensor.min_depth
    p[P_MAX_D] = sensor.max_depth
    p[P_RANGE] = mapping.vision_range
    p[P_OBS_LO] = mapping.obstacle_min_height
    p[P_OBS_HI] = sensor.camera_height + mapping.obstacle_height_margin
    p[P_SEM_LO] = mapping.semantic_min_height
    p[P_CONF] = mapping.confidence_threshold
    p[P_INV_RES] = 1.0 / mapping.resolution
    p[P_EXP_HI] = math.inf if mapping.explored_high_points else p[P_OBS_HI]
    return p


@dataclass(frozen=True)
class ProjectionStats:
    """Pixel counts of one projected frame (sampled pixels only)."""

    pixels: int  # sampled pixels
    nonfinite: int  # NaN / ±inf depth: ignored
    no_return: int  # depth ≥ max_depth: ignored
    too_near: int  # depth ≤ min_depth: ignored
    beyond_range: int  # depth > vision_range: ignored
    outside_map: int  # point outside the grid: dropped
    projected: int  # points written into the grid (inside it)
    obstacle: int  # of which in the obstacle height band
    semantic: int  # of which passed the semantic tests (label, confidence, height)

    @classmethod
    def from_array(cls, a: np.ndarray) -> ProjectionStats:
        return cls(*(int(v) for v in a[:N_STATS]))


def point_cloud(depth: np.ndarray, table: PixelTable, mapping: MappingConfig,
                sensor: SensorConfig, x: float, y: float, yaw: float) -> np.ndarray:
    """The 3-D points ``(X, Y, z)`` of the sampled pixels, float64 ``(n_rows, n_cols, 3)``, NaN
    where the pixel is ignored (module docstring). A vectorised reference of what
    :func:`project_frame` writes, for tests and evaluation (not used per frame)."""
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[..., 0]
    d = d[np.ix_(table.rows, table.cols)]
    with np.errstate(invalid="ignore"):
        ok = (np.isfinite(d) & (d < sensor.max_depth) & (d > sensor.min_depth)
              & (d <= mapping.vision_range))
    c, s = math.cos(yaw), math.sin(yaw)
    xc = table.xc[None, :]
    out = np.empty((*d.shape, 3), dtype=np.float64)
    out[..., 0] = x + d * (c + xc * s)
    out[..., 1] = y + d * (s - xc * c)
    out[..., 2] = sensor.camera_height + table.yc[:, None] * d
    out[~ok] = np.nan
    return out


@njit(cache=True, inline="always")
def _count_bad(row: np.ndarray, n_classes: int) -> int:
    n_bad = 0
    for j in range(row.shape[0]):
        k = row[j]
        n_bad += np.int64((k < -1) | (k >= n_classes))
    return n_bad


@njit(cache=True)
def first_bad_label(labels: np.ndarray, rows: np.ndarray, col0: int, step: int,
                    n_cols: int, n_classes: int) -> int:
    """Flat index ``v·W + u`` of the first sampled pixel (rows ``rows``, columns
    ``col0 + step·j``) whose label is outside ``-1..n_classes-1``, or ``-1`` if all are valid.
    A branch-free count per row (vectorised) finds the bad row; only that row is searched."""
    w = labels.shape[1]
    for i in range(rows.shape[0]):
        v = rows[i]
        if step == 1:
            n_bad = _count_bad(labels[v], n_classes)
        else:
            n_bad = _count_bad(labels[v, col0::step][:n_cols], n_classes)
        if n_bad:
            for j in range(n_cols):
                k = labels[v, col0 + step * j]
                if k < -1 or k >= n_classes:
                    return v * w + col0 + step * j
    return -1


@njit(cache=True, fastmath=FASTMATH)
def _mark_segment(grid: np.ndarray, ch: int, r0: int, c0: int, r1: int, c1: int) -> None:
    """EXPLORED ← 1 on the cells strictly between (r0, c0) and (r1, c1) (DDA, clipped)."""
    dr, dc = r1 - r0, c1 - c0
    n = max(abs(dr), abs(dc))
    if n <= 1:
        return
    size_r, size_c = grid.shape[1], grid.shape[2]
    for t in range(1, n):
        rr = r0 + int(math.floor(dr * t / n + 0.5))
        cc = c0 + int(math.floor(dc * t / n + 0.5))
        if 0 <= rr < size_r and 0 <= cc < size_c:
            grid[ch, rr, cc] = 1.0


K_INSIDE, K_OBSTACLE, K_FLOOR, K_EXPLORED = 1, 2, 4, 8  # bits of a pixel's code (codes[0])
#: |cell| bound of the int32 cells of pass 1 (see :func:`_classify_row`)
CELL_CLAMP = float(2**30)


@dataclass(frozen=True)
class ProjectionScratch:
    """Per-column buffers :func:`project_frame` reuses every frame (no allocation per frame)."""

    dirs: np.ndarray  # float64 (2, n_cols): cells per metre of depth along x, y
    cells: np.ndarray  # int32 (5, n_cols): this row's r, c; previous floor point's r, c;
    #                    this row's flat cell index r·S + c
    codes: np.ndarray  # int32 (2, n_cols): this row's K_* code; previous row was floor
    counts: np.ndarray  # int64 (7,): pass-1 counts of the frame (see _classify_row)

    @classmethod
    def for_table(cls, table: PixelTable) -> ProjectionScratch:
        n = len(table.cols)
        return cls(np.zeros((2, n)), np.zeros((5, n), dtype=np.int32),
                   np.zeros((2, n), dtype=np.int32), np.zeros(7, dtype=np.int64))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _classify_row(drow: np.ndarray, ycv: float, dirs: np.ndarray, cells: np.ndarray,
                  codes: np.ndarray, pxc: float, pyc: float, params: np.ndarray,
                  fr_max: float, fc_max: float, size: int, counts: np.ndarray) -> None:
    """Pass 1 of :func:`project_frame` over one sampled row ``drow`` (n_cols,): every pixel's
    cell and K_* code, and the counts (``counts`` += [nonfinite, no_return, too_near,
    beyond_range, valid, inside, obstacle]). No branches: the compiler vectorises it (``drow``
    contiguous at ``frame_downscale`` 1, a strided view otherwise)."""
    cam_h, min_d, max_d = params[P_CAM_H], params[P_MIN_D], params[P_MAX_D]
    vrange, obs_lo, obs_hi = params[P_RANGE], params[P_OBS_LO], params[P_OBS_HI]
    exp_hi = params[P_EXP_HI]
    n_nonfinite = 0
    n_no_return = 0
    n_near = 0
    n_far = 0
    n_valid = 0
    n_in = 0
    n_obs = 0
    for j in range(drow.shape[0]):
        d = np.float64(drow[j])
        fin = math.isfinite(d)
        in_band = fin & (d > min_d) & (d < max_d)
        valid = in_band & (d <= vrange)
        dd = d if valid else 0.0
        # np.floor stays a float (math.floor returns an int: a scalar conversion per lane)
        fc = np.floor(pxc + dd * dirs[0, j])
        fr = np.floor(pyc + dd * dirs[1, j])
        inside = valid & (fc >= 0.0) & (fc < fc_max) & (fr >= 0.0) & (fr < fr_max)
        z = cam_h + ycv * dd
        obstacle = inside & (z >= obs_lo) & (z <= obs_hi)
        floor = valid & (z < obs_lo)
        explored = inside & (z <= exp_hi)
        # int32 cells: AVX2 converts double lanes to int32, not to int64 (that would be one
        # scalar conversion per lane). The clamp moves only cells over 2^30 away; the gap
        # filling joins two floor points of one column, both within vision range of the
        # camera, so a clamped segment lies as far outside the grid as the true one and
        # draws nothing either
        ir = np.int32(min(max(fr, -CELL_CLAMP), CELL_CLAMP))
        ic = np.int32(min(max(fc, -CELL_CLAMP), CELL_CLAMP))
        cells[0, j] = ir
        cells[1, j] = ic
        cells[4, j] = ir * np.int32(size) + ic if inside else np.int32(0)  # flat, inside only
        codes[0, j] = (np.int32(inside) * K_INSIDE) | (np.int32(obstacle) * K_OBSTACLE) \
            | (np.int32(floor) * K_FLOOR) | (np.int32(explored) * K_EXPLORED)
        n_nonfinite += np.int64(not fin)
        n_no_return += np.int64(fin & (d >= max_d))
        n_near += np.int64(fin & (d <= min_d))
        n_far += np.int64(in_band & (d > vrange))
        n_valid += np.int64(valid)
        n_in += np.int64(inside)
        n_obs += np.int64(obstacle)
    counts[0] += n_nonfinite
    counts[1] += n_no_return
    counts[2] += n_near
    counts[3] += n_far
    counts[4] += n_valid
    counts[5] += n_in
    counts[6] += n_obs


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _scatter_row(drow: np.ndarray, lrow: np.ndarray, crow: np.ndarray, ycv: float,
                 cells: np.ndarray, codes: np.ndarray, grid: np.ndarray, ch_obstacle: int,
                 ch_explored: int, ch_sem0: int, fill: bool, params: np.ndarray) -> int:
    """Pass 2 of :func:`project_frame` over one sampled row: the writes of the module
    docstring from the cells and codes of pass 1; returns the semantic points written."""
    cam_h, sem_lo, thr = params[P_CAM_H], params[P_SEM_LO], params[P_CONF]
    flat = grid.reshape(grid.shape[0], grid.shape[1] * grid.shape[2])
    n_sem = 0
    for j in range(drow.shape[0]):
        code = codes[0, j]
        r = cells[0, j]
        c = cells[1, j]
        if fill:
            if code & K_FLOOR:
                # (adjacent floor points leave no gap: _mark_segment would return at once)
                if codes[1, j] and (abs(r - cells[2, j]) > 1 or abs(c - cells[3, j]) > 1):
                    _mark_segment(grid, ch_explored, cells[2, j], cells[3, j], r, c)
                cells[2, j] = r
                cells[3, j] = c
                codes[1, j] = 1
            else:
                codes[1, j] = 0
        if code & K_INSIDE:
            f = cells[4, j]
            if code & K_EXPLORED:
                flat[ch_explored, f] = 1.0
            if code & K_OBSTACLE:
                flat[ch_obstacle, f] = 1.0
            lab = lrow[j]
            if lab >= 0:
                cv = np.float32(crow[j])
                if cv > thr and cam_h + ycv * np.float64(drow[j]) >= sem_lo:
                    if cv > 1.0:
                        cv = np.float32(1.0)
                    ch = ch_sem0 + lab
                    if cv > flat[ch, f]:
                        flat[ch, f] = cv
                    n_sem += 1
    return n_sem


@njit(cache=True, fastmath=FASTMATH)
def project_frame(depth: np.ndarray, labels: np.ndarray, conf: np.ndarray,
                  rows: np.ndarray, yc: np.ndarray, col0: int, step: int, xc: np.ndarray,
                  px: float, py: float, yaw: float, params: np.ndarray, grid: np.ndarray,
                  ch_obstacle: int, ch_explored: int, ch_sem0: int, fill: bool,
                  dirs: np.ndarray, cells: np.ndarray, codes: np.ndarray,
                  counts: np.ndarray, stats: np.ndarray) -> None:
    """Project one frame from pose ``(px, py, yaw)`` into ``grid`` (C, S, S) in place.

    ``depth`` float32, ``labels`` int16 (pre-checked by :func:`first_bad_label`), ``conf``
    float32, all ``(H, W)``; sampled rows ``rows`` (their ``yc``), columns ``col0 + step·j``
    (their ``xc``), from :class:`PixelTable`; ``params`` from :func:`kernel_params`;
    ``dirs``/``cells``/``codes``/``counts`` from :class:`ProjectionScratch`; ``stats`` int64
    (N_STATS,) is overwritten with this frame's counts.

    Rows bottom first (a column's floor points then come in increasing distance, for the gap
    filling), each in two passes: a branch-free pass (SIMD) computes every pixel's cell and
    code and the counts (:func:`_classify_row`); a scatter pass writes (:func:`_scatter_row`).
    """
    inv_res = params[P_INV_RES]
    fr_max, fc_max = np.float64(grid.shape[1]), np.float64(grid.shape[2])
    cy, sy = math.cos(yaw), math.sin(yaw)
    pxc, pyc = px * inv_res, py * inv_res  # the camera in cell units
    n_rows, n_cols = rows.shape[0], xc.shape[0]
    for j in range(n_cols):
        dirs[0, j] = (cy + xc[j] * sy) * inv_res
        dirs[1, j] = (sy - xc[j] * cy) * inv_res
        codes[1, j] = 0
    counts[:] = 0
    n_sem = 0
    for ii in range(n_rows):
        i = n_rows - 1 - ii
        v = rows[i]
        if step == 1:  # contiguous rows: a specialisation the compiler vectorises best
            drow, lrow, crow = depth[v], labels[v], conf[v]
            _classify_row(drow, yc[i], dirs, cells, codes, pxc, pyc, params, fr_max, fc_max,
                          grid.shape[2], counts)
            n_sem += _scatter_row(drow, lrow, crow, yc[i], cells, codes, grid, ch_obstacle,
                                  ch_explored, ch_sem0, fill, params)
        else:
            sdrow = depth[v, col0::step][:n_cols]
            slrow = labels[v, col0::step][:n_cols]
            scrow = conf[v, col0::step][:n_cols]
            _classify_row(sdrow, yc[i], dirs, cells, codes, pxc, pyc, params, fr_max, fc_max,
                          grid.shape[2], counts)
            n_sem += _scatter_row(sdrow, slrow, scrow, yc[i], cells, codes, grid, ch_obstacle,
                                  ch_explored, ch_sem0, fill, params)
    stats[S_PIXELS] = n_rows * n_cols
    stats[S_NONFINITE] = counts[0]
    stats[S_NO_RETURN] = counts[1]
    stats[S_TOO_NEAR] = counts[2]
    stats[S_BEYOND_RANGE] = counts[3]
    stats[S_OUTSIDE_MAP] = counts[4] - counts[5]
    stats[S_PROJECTED] = counts[5]
    stats[S_OBSTACLE] = counts[6]
    stats[S_SEMANTIC] = n_sem
