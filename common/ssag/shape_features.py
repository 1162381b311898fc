"""The six geometric descriptors of a room, v_geo of §3.2.2, each normalised to [0, 1].

A room is a set of grid cells (a bool/uint8 mask). Its OUTLINE is the room with its holes
filled (cells it encloses, e.g. furniture the segmentation left out of the free space), so that
a bed in a bedroom does not change the room's shape; ``areas`` of the room graph, and Eq. (1),
use the room's own cells instead. Measures are taken in cell units and normalised as follows
(``res`` m per cell; ``A`` outline cells; ``P`` perimeter in cells; ``H`` the convex hull of the
outline's cells, as unit squares; ``a ≤ b`` the sides of the minimum-area rectangle of ``H``):

``area``       ``min(1, A·res² / area_norm)``.
``perimeter``  ``min(1, P·res / perimeter_norm)`` with ``P = Σ_contours (arcLength + 4)``: the
               arc length (``cv2.arcLength``, closed) of each external contour found by
               ``cv2.findContours`` (the top-level contours of ``RETR_TREE``) — an 8-connected chain
               through the centres of the boundary cells, axis steps 1, diagonal steps √2 — plus
               4 cells: the chain is the cell boundary shrunk by half a cell, and growing it
               back by half a cell (Minkowski sum with a unit square) adds the square's
               perimeter, 4, for convex outlines. Discretisation: EXACT for a
               rectangle of a×b cells (``P = 2(a+b)``; the bare arc length would be
               ``2(a+b) − 4``), for one cell (4) and for 1-cell-wide strips; the chain cuts each
               concave (reflex) corner of an axis-aligned outline diagonally, so such outlines
               come out ``2 − √2 ≈ 0.586`` cells short per reflex corner (an L-shape: 1 corner).
               Slanted walls are measured by the chain code (≈ +6 % on a digital disk) instead of
               the staircase of cell edges (up to +41 %).
``aspect``     ``a / b`` of the minimum-area rectangle of ``H`` (1 for a square, 0.1 for a
               1 × 10 m corridor); a×b cells give exactly ``min(a,b)/max(a,b)``. The
               rectangle is found by rotating calipers (one side on a hull edge, Freeman &
               Shapira 1975); where several rectangles tie on area (e.g. 4 × 6 and
               3.33 × 7.21 around one hull), the squarest is taken, so that the aspect does not
               depend on the map's orientation (``cv2.minAreaRect`` returns whichever it meets
               first).
``convexity``  solidity ``A / area(H)`` (Russ, *The Image Processing Handbook*, "solidity"):
               1 for convex outlines; ``H`` covers every cell, so ≤ 1.
``compactness`` isoperimetric quotient ``min(1, 4πA / P²)`` (Polsby–Popper): 1 for a disk,
               π/4 ≈ 0.785 for any square, ``π·ab/(a+b)²`` for a×b cells (a digital disk:
               ≈ 0.88, the chain code's excess length).
``complexity`` ``1 − P(H) / P``: one minus the perimeter-based convexity of the contour (Peura &
               Iivarinen 1997, "convexity" = hull perimeter / perimeter): 0 for convex
               outlines, growing with notches and jagged walls; ``P(H) ≤ P`` always.

The hull is taken over cell CORNERS (each hull vertex of the contour's cell centres ±½), so a
rectangle of a×b cells has hull area ``ab`` and hull perimeter ``2(a+b)`` exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

#: v_geo's names, in feature order.
GEO_NAMES: tuple[str, ...] = (
    "area", "perimeter", "aspect_ratio", "convexity", "compactness", "shape_complexity",
)
NUM_GEO = len(GEO_NAMES)

_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]], dtype=np.float32)


@dataclass(frozen=True)
class ShapeMeasures:
    """Raw measures of an outline, in cell units (see the module docstring)."""

    area: int  #: outline cells (the mask with its holes filled)
    perimeter: float  #: P = Σ (arcLength + 4)
    hull_area: float  #: area of the convex hull of the outline's cells
    hull_perimeter: float  #: perimeter of that hull
    rect_minor: float  #: shorter side of the minimum-area rectangle of the hull
    rect_major: float  #: longer side

    @property
    def empty(self) -> bool:
        return self.area == 0


_EMPTY = ShapeMeasures(0, 0.0, 0.0, 0.0, 0.0, 0.0)


def measure_u8(mask: np.ndarray) -> ShapeMeasures:
    """:func:`measure_shape` of a C-contiguous uint8 0/1 mask (cells on the array's border are
    handled like any other: OpenCV ≥ 4 traces contours along the image edge)."""
    # CHAIN_APPROX_SIMPLE keeps the end points of each straight axis or diagonal run of the
    # 8-connected chain: the same polygon, so the same arc length, hull and filling as NONE.
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_TREE, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return _EMPTY
    if len(contours) == 1:  # one component, no holes: the outline is the mask itself
        outer = contours
        area = int(cv2.countNonZero(mask))
    else:
        top = np.flatnonzero(hierarchy[0][:, 3] < 0)
        outer = [contours[k] for k in top]
        if len(outer) == len(contours):  # no holes
            area = int(cv2.countNonZero(mask))
        else:  # fill the holes: draw the external contours filled
            filled = np.zeros_like(mask)
            cv2.drawContours(filled, outer, -1, 1, thickness=cv2.FILLED)
            area = int(cv2.countNonZero(filled))
    perimeter = 0.0
    for c in outer:
        perimeter += cv2.arcLength(c, True) + 4.0
    pts = outer[0] if len(outer) == 1 else np.concatenate(outer)
    hull_c = cv2.convexHull(pts).reshape(-1, 1, 2).astype(np.float32)
    corners = (hull_c + _CORNERS[None, :, :]).reshape(-1, 2)
    hull = cv2.convexHull(corners)
    hull_area = float(cv2.contourArea(hull))
    hull_perimeter = float(cv2.arcLength(hull, True))
    minor, major = min_area_rect_sides(hull.reshape(-1, 2))
    return ShapeMeasures(area, perimeter, hull_area, hull_perimeter, minor, major)


def min_area_rect_sides(hull: np.ndarray) -> tuple[float, float]:
    """(shorter, longer) side of the minimum-area enclosing rectangle of a convex polygon
    (n, 2), by rotating calipers: the optimum has a side on one of the polygon's edges
    (Freeman & Shapira 1975). Ties on area (relative 1e-9) go to the squarest rectangle."""
    p = np.asarray(hull, dtype=np.float64).reshape(-1, 2)
    if len(p) < 3:
        ext = p.max(axis=0) - p.min(axis=0) if len(p) else np.zeros(2)
        return float(ext.min()), float(ext.max())
    edge = np.roll(p, -1, axis=0) - p
    length = np.hypot(edge[:, 0], edge[:, 1])
    keep = length > 0
    u = edge[keep] / length[keep, None]  # (e, 2) unit edge directions
    along = p @ u.T  # (n, e) projections on each edge ...
    across = p @ np.stack([-u[:, 1], u[:, 0]], axis=1).T  # ... and on its normal
    w = along.max(axis=0) - along.min(axis=0)
    h = across.max(axis=0) - across.min(axis=0)
    area = w * h
    tied = area <= area.min() * (1 + 1e-9) + 1e-12
    minor, major = np.minimum(w, h), np.maximum(w, h)
    aspect = np.where(major > 0, minor / np.where(major > 0, major, 1.0), 1.0)
    k = np.flatnonzero(tied)[np.argmax(aspect[tied])]
    return float(minor[k]), float(major[k])


def measure_shape(mask: np.ndarray) -> ShapeMeasures:
    """Raw outline measures (cells) of the non-zero cells of a 2-D mask."""
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"shape mask must be 2-D, got shape {m.shape}")
    return measure_u8(np.ascontiguousarray(m != 0).view(np.uint8))


def normalise_shape(m: ShapeMeasures, resolution: float, area_norm: float,
                    perimeter_norm: float) -> np.ndarray:
    """v_geo (6,) float64 in [0, 1] from raw measures; all zeros for an empty outline."""
    out = np.zeros(NUM_GEO, dtype=np.float64)
    if m.empty:
        return out
    out[0] = min(1.0, m.area * resolution * resolution / area_norm)
    out[1] = min(1.0, m.perimeter * resolution / perimeter_norm)
    out[2] = m.rect_minor / m.rect_major if m.rect_major > 0 else 1.0
    out[3] = min(1.0, m.area / m.hull_area) if m.hull_area > 0 else 1.0
    out[4] = min(1.0, 4.0 * math.pi * m.area / (m.perimeter * m.perimeter))
    out[5] = max(0.0, 1.0 - m.hull_perimeter / m.perimeter)
    return out


def shape_features(mask: np.ndarray, resolution: float, area_norm: float = 50.0,
                   perimeter_norm: float = 30.0) -> np.ndarray:
    """v_geo (6,) of a room mask: [area, perimeter, aspect, convexity, compactness,
    complexity], each in [0, 1] (module docstring); ``resolution`` in m per cell."""
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0, got {resolution}")
    return normalise_shape(measure_shape(mask), resolution, area_norm, perimeter_norm)
