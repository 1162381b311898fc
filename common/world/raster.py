"""Rasterising metric geometry (segments, polygons, regions) onto the scene grid.

All inputs are in metres in the world frame of :mod:`common.world.scene`. The rule is exact and
the same for every shape: a cell is covered when its centre lies inside the shape (even-odd rule,
boundary inclusive on the low side), so areas converge to the true areas as cells shrink and a
shape's rasterisation does not depend on how it was drawn.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def disk(radius_cells: float) -> np.ndarray:
    """uint8 disk structuring element: the cells ``(dr, dc)`` with ``dr² + dc² <= radius²``
    (radius in cells; a single cell below 1). The one definition used by segmentation,
    frontier clearance and the planner's obstacle dilation."""
    r = int(math.floor(radius_cells + 1e-9))
    d = np.arange(-r, r + 1)
    return ((d[:, None] ** 2 + d[None, :] ** 2) <= radius_cells**2 + 1e-9).astype(np.uint8)


def fill_polygon(mask: np.ndarray, polygon_m: np.ndarray, res: float, value: int = 1) -> None:
    """Set ``mask[cell] = value`` for every cell whose centre lies inside the polygon.

    ``polygon_m`` is an (N, 2) array of (x, y) vertices in metres, in either orientation, not
    necessarily convex (even-odd rule). Scanline: for each row centre, the x crossings of the
    polygon's edges are sorted and the cells between consecutive pairs are filled.
    """
    poly = np.asarray(polygon_m, dtype=np.float64).reshape(-1, 2) / res  # cell units
    if len(poly) < 3:
        return
    h, w = mask.shape[:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    r_lo = max(int(np.floor(poly[:, 1].min() - 0.5)), 0)
    r_hi = min(int(np.ceil(poly[:, 1].max() - 0.5)), h - 1)
    for r in range(r_lo, r_hi + 1):
        yc = r + 0.5
        # half-open rule on y: an edge counts if yc in [min(y0,y1), max(y0,y1))
        crosses = (np.minimum(y0, y1) <= yc) & (yc < np.maximum(y0, y1))
        if not crosses.any():
            continue
        t = (yc - y0[crosses]) / (y1[crosses] - y0[crosses])
        xs = np.sort(x0[crosses] + t * (x1[crosses] - x0[crosses]))
        for a, b in zip(xs[0::2], xs[1::2], strict=False):
            # columns whose centre c + 0.5 lies in [a, b)
            c0 = max(int(np.ceil(a - 0.5)), 0)
            c1 = min(int(np.ceil(b - 0.5)) - 1, w - 1)
            if c1 >= c0:
                mask[r, c0 : c1 + 1] = value


def polygon_mask(shape: tuple[int, int], polygon_m: np.ndarray, res: float) -> np.ndarray:
    """Bool grid of the cells whose centre lies inside a polygon."""
    m = np.zeros(shape, dtype=np.uint8)
    fill_polygon(m, polygon_m, res)
    return m.astype(bool)


def segment_polygon(p0: tuple[float, float], p1: tuple[float, float], thickness_m: float,
                    extend_m: float | None = None) -> np.ndarray:
    """The rectangle (4, 2) of a thick segment: ``thickness_m`` wide, its ends extended by
    ``extend_m`` (default: half the thickness, so that walls meeting at a corner overlap)."""
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    d = b - a
    length = float(np.hypot(*d))
    u = d / length if length > 1e-12 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    half = thickness_m / 2.0
    ext = half if extend_m is None else extend_m
    a2, b2 = a - u * ext, b + u * ext
    return np.array([a2 + n * half, b2 + n * half, b2 - n * half, a2 - n * half])


def draw_segment(mask: np.ndarray, p0: tuple[float, float], p1: tuple[float, float],
                 thickness_m: float, res: float, value: int = 1,
                 extend_m: float | None = None) -> None:
    """Mark the cells whose centre lies within ``thickness_m / 2`` of the segment (ends extended
    by ``extend_m``, default half the thickness). Thickness is raised to one cell, so a thin
    wall never leaks between cells."""
    fill_polygon(mask, segment_polygon(p0, p1, max(thickness_m, res), extend_m), res, value)


def label_regions(mask: np.ndarray, connectivity: int = 4) -> tuple[int, np.ndarray]:
    """Connected components of a bool grid: ``(n, labels)`` with labels 0 = background,
    1..n-1 = regions (OpenCV's convention)."""
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=connectivity)
    return n, labels.astype(np.int32)
