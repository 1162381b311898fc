"""The map projection kernel as of commit 717d90d (before the gap filling skipped adjacent
floor points), kept verbatim as the reference :mod:`tests.test_sim_kernels` compares the
current kernel with, cell for cell. It uses the module's unchanged helpers."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from common.mapping.projection import (
    FASTMATH,
    K_FLOOR,
    K_INSIDE,
    K_OBSTACLE,
    P_CAM_H,
    P_CONF,
    P_INV_RES,
    P_SEM_LO,
    S_BEYOND_RANGE,
    S_NO_RETURN,
    S_NONFINITE,
    S_OBSTACLE,
    S_OUTSIDE_MAP,
    S_PIXELS,
    S_PROJECTED,
    S_SEMANTIC,
    S_TOO_NEAR,
    _classify_row,
    _mark_segment,
)


# not cached: numba's cache is keyed on THIS file only, so a cached build would keep stale
# copies of the helpers it inlines from common.mapping.projection after they change
@njit(cache=False, fastmath=FASTMATH, inline="always")
def _scatter_ref(drow: np.ndarray, lrow: np.ndarray, crow: np.ndarray, ycv: float,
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
                if codes[1, j]:
                    _mark_segment(grid, ch_explored, cells[2, j], cells[3, j], r, c)
                cells[2, j] = r
                cells[3, j] = c
                codes[1, j] = 1
            else:
                codes[1, j] = 0
        if code & K_INSIDE:
            f = cells[4, j]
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


@njit(cache=False, fastmath=FASTMATH)
def project_frame_reference(depth: np.ndarray, labels: np.ndarray, conf: np.ndarray,
                  rows: np.ndarray, yc: np.ndarray, col0: int, step: int, xc: np.ndarray,
                  px: float, py: float, yaw: float, params: np.ndarray, grid: np.ndarray,
                  ch_obstacle: int, ch_explored: int, ch_sem0: int, fill: bool,
                  dirs: np.ndarray, cells: np.ndarray, codes: np.ndarray,
                  counts: np.ndarray, stats: np.ndarray) -> None:
    """:func:`common.mapping.projection.project_frame` as of commit 717d90d (verbatim).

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
            n_sem += _scatter_ref(drow, lrow, crow, yc[i], cells, codes, grid, ch_obstacle,
                                  ch_explored, ch_sem0, fill, params)
        else:
            sdrow = depth[v, col0::step][:n_cols]
            slrow = labels[v, col0::step][:n_cols]
            scrow = conf[v, col0::step][:n_cols]
            _classify_row(sdrow, yc[i], dirs, cells, codes, pxc, pyc, params, fr_max, fc_max,
                          grid.shape[2], counts)
            n_sem += _scatter_ref(sdrow, slrow, scrow, yc[i], cells, codes, grid, ch_obstacle,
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
