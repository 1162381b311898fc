"""Rectangle geometry of the placement model (:mod:`common.world.sources.placement`): corners of a
yawed footprint, the separating-axis gap between two footprints, the distance from points to a
footprint, and a footprint's raster cells on their bounding crop.

A footprint is a rectangle centred at ``(cx, cy)`` with sides ``sx`` along its yaw direction and
``sy`` across it, as :class:`common.world.scene.ObjectInstance` (metres, world frame).
"""

from __future__ import annotations

import math

import numpy as np


def rect_corners(cx: float, cy: float, sx: float, sy: float, yaw: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle, as :meth:`ObjectInstance.corners`."""
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = sx / 2.0, sy / 2.0
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def separation(a: np.ndarray, b: np.ndarray) -> float:
    """Separating-axis gap between two rectangles' corner arrays: the largest gap between their
    projections over the four edge normals (> 0: disjoint by at least that much)."""
    best = -math.inf
    for poly in (a, b):
        for k in (0, 1):
            e = poly[k + 1] - poly[k]
            n = np.array([-e[1], e[0]]) / math.hypot(e[0], e[1])
            pa, pb = a @ n, b @ n
            best = max(best, pb.min() - pa.max(), pa.min() - pb.max())
    return float(best)


def point_rect_distance(px: np.ndarray, py: np.ndarray, cx: float, cy: float, sx: float,
                        sy: float, yaw: float) -> np.ndarray:
    """Euclidean distance from points to a filled rectangle (0 inside)."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = np.asarray(px) - cx, np.asarray(py) - cy
    lx, ly = dx * c + dy * s, -dx * s + dy * c
    return np.hypot(np.maximum(np.abs(lx) - sx / 2, 0.0), np.maximum(np.abs(ly) - sy / 2, 0.0))


def footprint_crop(cx: float, cy: float, sx: float, sy: float, yaw: float, res: float,
                   shape: tuple[int, int]) -> tuple[int, int, np.ndarray]:
    """``(row0, col0, mask)``: the cells of :func:`object_footprint` on their bounding crop."""
    h, w = shape
    corners = rect_corners(cx, cy, sx, sy, yaw) / res
    j0 = max(int(np.floor(corners[:, 0].min())), 0)
    j1 = min(int(np.ceil(corners[:, 0].max())), w - 1)
    i0 = max(int(np.floor(corners[:, 1].min())), 0)
    i1 = min(int(np.ceil(corners[:, 1].max())), h - 1)
    if j1 < j0 or i1 < i0:
        return 0, 0, np.zeros((0, 0), dtype=bool)
    jj, ii = np.meshgrid(np.arange(j0, j1 + 1) + 0.5, np.arange(i0, i1 + 1) + 0.5)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = jj - cx / res, ii - cy / res
    mask = (np.abs(dx * c + dy * s) <= sx / res / 2.0) & (np.abs(-dx * s + dy * c)
                                                         <= sy / res / 2.0)
    ci, cj = int(cy / res), int(cx / res)
    if i0 <= ci <= i1 and j0 <= cj <= j1:
        mask[ci - i0, cj - j0] = True
    return i0, j0, mask
