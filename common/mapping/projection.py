"""Depth → point cloud → height-sliced grid projection (SemExp's mapping recipe, paper §3.1).

Geometry (exactly the renderer's camera, :mod:`common.world.render`)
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
* EXPLORED ← 1 for every counted point (floor, walls, ceiling, objects).
* OBSTACLE ← 1 when ``obstacle_min_height ≤ z ≤ camera_height + obstacle_height_margin``.
* semantic channel of class ``k`` ← ``max(P, min(conf, 1))`` when the pixel's label ``k ≥ 0``,
  ``conf > confidence_threshold`` (strictly, §4.1) and ``z ≥ semantic_min_height``.
* Floor gap filling (``fill_floor_gaps``): two consecutive sampled rows of one column whose
  points are both floor points (``z < obstacle_min_height``) lie on one ray plane through the
  camera, so the floor between them was seen: the cells on the segment between their cells are
  marked EXPLORED too (this closes the holes that sparse far floor rows leave).

Binary channels are never cleared (SemExp aggregates by max): a spurious obstacle stays.

The kernel is one numba pass over the sampled pixels, column by column, bottom row first (so
that floor points of a column come in increasing distance), writing the grid in place; no
allocation per frame. A run of pixels of one column that lands in one cell (a vertical surface
puts its whole column there) writes it once.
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
P_CAM_H, P_MIN_D, P_MAX_D, P_RANGE, P_OBS_LO, P_OBS_HI, P_SEM_LO, P_CONF, P_INV_RES = range(9)
N_PARAMS = 9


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
    projected: int  # points written into the grid (EXPLORED)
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


@njit(cache=True)
def first_bad_label(labels: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                    n_classes: int) -> int:
    """Flat index ``v·W + u`` of the first sampled pixel whose label is outside
    ``-1..n_classes-1``, or ``-1`` if all are valid."""
    w = labels.shape[1]
    for i in range(rows.shape[0]):
        v = rows[i]
        for j in range(cols.shape[0]):
            k = labels[v, cols[j]]
            if k < -1 or k >= n_classes:
                return v * w + cols[j]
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


#: image columns processed together: one 64-byte cache line of float32 depth per row
COLUMN_BLOCK = 16
# rows of the kernel's per-column scratch (column_state)
C_PREV_R, C_PREV_C, C_LAST_R, C_LAST_C, C_FLAGS = range(5)
F_PREV_FLOOR, F_LAST_OBSTACLE = 1, 2


def column_state(table: PixelTable) -> np.ndarray:
    """The per-column scratch of :func:`project_frame`, int64 ``(5, n_cols)``."""
    return np.zeros((5, len(table.cols)), dtype=np.int64)


@njit(cache=True, fastmath=FASTMATH)
def project_frame(depth: np.ndarray, labels: np.ndarray, conf: np.ndarray,
                  rows: np.ndarray, yc: np.ndarray, cols: np.ndarray, xc: np.ndarray,
                  px: float, py: float, yaw: float, params: np.ndarray, grid: np.ndarray,
                  ch_obstacle: int, ch_explored: int, ch_sem0: int, fill: bool,
                  state: np.ndarray, stats: np.ndarray) -> None:
    """Project one frame from pose ``(px, py, yaw)`` into ``grid`` (C, S, S) in place.

    ``depth`` float32, ``labels`` int16 (labels pre-checked by :func:`first_bad_label`),
    ``conf`` float32, all ``(H, W)``; ``rows/yc``, ``cols/xc`` from :class:`PixelTable`;
    ``params`` from :func:`kernel_params`; ``state`` scratch from :func:`column_state`;
    ``stats`` int64 (N_STATS,) is overwritten with this frame's counts.

    Blocks of :data:`COLUMN_BLOCK` image columns, each swept bottom row first (so a column's
    floor points come in increasing distance, for the gap filling) while the image rows are
    read in cache-line pieces. Consecutive pixels of a column that land in one cell write it
    once: a vertical surface puts its whole column into one cell, so this skips most stores,
    and the result is the same because every write is a max.
    """
    cam_h, min_d, max_d = params[P_CAM_H], params[P_MIN_D], params[P_MAX_D]
    vrange, obs_lo, obs_hi = params[P_RANGE], params[P_OBS_LO], params[P_OBS_HI]
    sem_lo, thr, inv_res = params[P_SEM_LO], params[P_CONF], params[P_INV_RES]
    size_r, size_c = grid.shape[1], grid.shape[2]
    cy, sy = math.cos(yaw), math.sin(yaw)
    pxc, pyc = px * inv_res, py * inv_res  # the camera in cell units
    n_rows, n_cols = rows.shape[0], cols.shape[0]
    n_nonfinite = 0
    n_no_return = 0
    n_near = 0
    n_far = 0
    n_out = 0
    n_proj = 0
    n_obs = 0
    n_sem = 0
    for j in range(n_cols):
        state[C_LAST_R, j] = -1
        state[C_LAST_C, j] = -1
        state[C_FLAGS, j] = 0
    for j0 in range(0, n_cols, COLUMN_BLOCK):
        j1 = min(j0 + COLUMN_BLOCK, n_cols)
        for ii in range(n_rows):
            i = n_rows - 1 - ii
            v = rows[i]
            ycv = yc[i]
            for j in range(j0, j1):
                u = cols[j]
                d = np.float64(depth[v, u])
                if not (d > min_d and d < max_d and d <= vrange):
                    state[C_FLAGS, j] &= ~F_PREV_FLOOR
                    if not math.isfinite(d):
                        n_nonfinite += 1
                    elif d >= max_d:
                        n_no_return += 1
                    elif d <= min_d:
                        n_near += 1
                    else:
                        n_far += 1
                    continue
                z = cam_h + ycv * d
                xcj = xc[j]
                c = int(math.floor(pxc + d * (cy + xcj * sy) * inv_res))
                r = int(math.floor(pyc + d * (sy - xcj * cy) * inv_res))
                is_floor = z < obs_lo
                flags = state[C_FLAGS, j]
                if fill:
                    if is_floor and (flags & F_PREV_FLOOR):
                        _mark_segment(grid, ch_explored, state[C_PREV_R, j],
                                      state[C_PREV_C, j], r, c)
                    flags = (flags | F_PREV_FLOOR) if is_floor else (flags & ~F_PREV_FLOOR)
                    state[C_PREV_R, j] = r
                    state[C_PREV_C, j] = c
                if r < 0 or r >= size_r or c < 0 or c >= size_c:
                    n_out += 1
                    state[C_FLAGS, j] = flags
                    continue
                n_proj += 1
                if r != state[C_LAST_R, j] or c != state[C_LAST_C, j]:
                    grid[ch_explored, r, c] = 1.0
                    state[C_LAST_R, j] = r
                    state[C_LAST_C, j] = c
                    flags &= ~F_LAST_OBSTACLE
                if not is_floor and z <= obs_hi:
                    n_obs += 1
                    if not (flags & F_LAST_OBSTACLE):
                        grid[ch_obstacle, r, c] = 1.0
                        flags |= F_LAST_OBSTACLE
                state[C_FLAGS, j] = flags
                lab = labels[v, u]
                if lab >= 0 and z >= sem_lo:
                    cv = np.float32(conf[v, u])
                    if cv > thr:
                        if cv > 1.0:
                            cv = np.float32(1.0)
                        ch = ch_sem0 + lab
                        if cv > grid[ch, r, c]:
                            grid[ch, r, c] = cv
                        n_sem += 1
    stats[S_PIXELS] = n_rows * n_cols
    stats[S_NONFINITE] = n_nonfinite
    stats[S_NO_RETURN] = n_no_return
    stats[S_TOO_NEAR] = n_near
    stats[S_BEYOND_RANGE] = n_far
    stats[S_OUTSIDE_MAP] = n_out
    stats[S_PROJECTED] = n_proj
    stats[S_OBSTACLE] = n_obs
    stats[S_SEMANTIC] = n_sem


@njit(cache=True)
def stamp_location(grid: np.ndarray, ch_current: int, ch_past: int, x: float, y: float,
                   radius: float, res: float, box: np.ndarray) -> None:
    """Clear CURRENT_LOCATION inside the previous disk's box, then mark the disk of cells whose
    centre lies within ``radius`` of ``(x, y)`` (and always the cell holding it) in CURRENT and
    PAST_LOCATIONS; ``box`` (r0, r1, c0, c1), inclusive, is read and updated. Clipped to the
    grid: a disk outside the map marks nothing."""
    size_r, size_c = grid.shape[1], grid.shape[2]
    if box[0] <= box[1]:
        for r in range(max(box[0], 0), min(box[1], size_r - 1) + 1):
            for c in range(max(box[2], 0), min(box[3], size_c - 1) + 1):
                grid[ch_current, r, c] = 0.0
    r0 = int(math.floor((y - radius) / res))
    r1 = int(math.floor((y + radius) / res))
    c0 = int(math.floor((x - radius) / res))
    c1 = int(math.floor((x + radius) / res))
    box[0], box[1], box[2], box[3] = r0, r1, c0, c1
    ra, ca = int(math.floor(y / res)), int(math.floor(x / res))
    r2 = radius * radius
    for r in range(max(r0, 0), min(r1, size_r - 1) + 1):
        dy = (r + 0.5) * res - y
        for c in range(max(c0, 0), min(c1, size_c - 1) + 1):
            dx = (c + 0.5) * res - x
            if dx * dx + dy * dy <= r2 or (r == ra and c == ca):
                grid[ch_current, r, c] = 1.0
                grid[ch_past, r, c] = 1.0
