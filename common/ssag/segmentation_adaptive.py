"""Adaptive room segmentation (``SegmentationConfig.mode = "adaptive"``, ours).

§3.2.1 cuts rooms apart with ONE erosion radius (the doorway prior); Bormann et al.'s iterative
erosion tries every radius but decides by area alone (a region is a room once it is smaller
than ``max_room_area``), which merges small rooms joined by wide openings and chops large halls
and corridors. This mode looks at every radius too, but decides by the shape of the free space
around each narrowing, with widths and areas measured relative to the narrowing itself, so it
needs no doorway width and no room-size window:

1. F' = F with the non-free specks that fit in K_c filled (``closing_size``; see
   :func:`~common.ssag.segmentation_morphology.closed_free_space`). Unlike the closing of the
   paper mode this never deletes a wall thinner than K_c (plans and online maps have 1-cell walls).
2. Structural space S = F' plus the furniture: 8-connected non-free blobs (after bridging gaps
   of at most ``wall_gap`` between fragments of one wall) that do not touch the grid border,
   are at most ``furniture_max_extent`` long and are not elongated
   (longest side² < ``furniture_max_elongation`` · area). Walls are long or thin; chairs,
   tables, beds, plants are neither. Rooms are a property of the building, so doorways are
   searched in S; the labels are still only put on free cells.
   2b. Door lines: gaps of at most ``door_line_max_width`` between two obstacles on one row or
   column that are no thicker than a wall (``door_line_max_thickness``) are closed in S
   (:func:`door_lines`): openings between wall ends in line, as the ground truth of Bormann et
   al. draws them. This cuts rooms whose opening is as wide as the room itself (open-front
   cubicles), which no narrowing of the distance map reveals. Axis-aligned only.
3. L = distance levels of S (exact Euclidean distance to the nearest cell outside S, as erosion
   steps); its component tree (max-tree): the nodes are the connected components of
   {L >= k} for every k. Where two components meet at level s, the free space narrows to an
   opening of about (2s + 1) cells.
4. Bottom-up over the tree, at each node N of level s with children c (inscribed radius
   p_c = highest level inside c, area a_c = cells of c above s), c is a *room side* when it
   already contains rooms, or when

   * (s + ½) <= ``opening_ratio`` · (p_c + ½): the space is clearly wider than the opening
     (corridor wiggles, junction bulges and a hall's gentle waist are not), and
   * a_c >= ``opening_extent`` · (2s + 1)²: the part wider than the opening is substantial
     relative to the opening (a room extends beyond its door; a bulge is a thin sliver).

   If at least two children of N are room sides, N is a doorway event: each room side that
   has no room yet becomes a room seed (its node, i.e. its part above the opening), the other
   children are absorbed. A connected component with no seed at all becomes one seed.
5. Seeds grow by a marker watershed of L (:func:`~common.ssag.segmentation_kernels.
   priority_flood`): cells are flooded in decreasing distance to obstacles, so the boundary
   between two rooms falls on the narrowest cross-section between them, the doorway.
6. The common post-processing of :mod:`common.ssag.segmentation` (A_min, geodesic fill).

Parameters are physical ratios, not fitted constants: on the three ipa maps scores stay within
±0.01 for ``opening_ratio`` in [0.75, 0.9], ``opening_extent`` in [0.1, 0.25],
``furniture_max_extent`` in [1.5, 3.5] m and ``furniture_max_elongation`` in [4, 6]. The door
line width (2.0 m) was chosen on the ipa maps (their cubicle fronts are 2.0-2.15 m): mean
plain P/R 0.920/0.986 without door lines, 0.944/0.986 with them; with furniture 0.912/0.920
and 0.936/0.920 (bench/rooms.py).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit

from common.config import SegmentationConfig
from common.ssag import segmentation_kernels as kern
from common.ssag.segmentation_morphology import distance_levels


@njit(cache=True)
def _room_side(c: int, s: int, has: np.ndarray, peak: np.ndarray, area: np.ndarray,
               ratio: float, extent: float) -> bool:
    if has[c]:
        return True
    width = 2.0 * s + 1.0
    return (s + 0.5) <= ratio * (peak[c] + 0.5) and area[c] >= extent * width * width


@njit(cache=True)
def select_seeds(level: np.ndarray, area: np.ndarray, parent: np.ndarray, peak: np.ndarray,
                 ratio: float, extent: float, min_root_cells: float) -> np.ndarray:
    """Bool mask over the tree nodes (children before parents) of the room seeds (step 4)."""
    n = len(level)
    start = np.zeros(n + 1, dtype=np.int64)  # children of node i: kids[start[i]:start[i+1]]
    for i in range(n):
        if parent[i] >= 0:
            start[parent[i] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:-1].copy()
    kids = np.empty(max(start[n], 1), dtype=np.int64)
    for i in range(n):
        if parent[i] >= 0:
            kids[fill[parent[i]]] = i
            fill[parent[i]] += 1
    has = np.zeros(n, dtype=np.bool_)  # the node contains at least one seed
    seed = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        s = level[i]
        sides = 0
        for j in range(start[i], start[i + 1]):
            if _room_side(kids[j], s, has, peak, area, ratio, extent):
                sides += 1
        if sides >= 2:
            for j in range(start[i], start[i + 1]):
                c = kids[j]
                if not has[c] and _room_side(c, s, has, peak, area, ratio, extent):
                    seed[c] = True
            has[i] = True
        else:
            for j in range(start[i], start[i + 1]):
                if has[kids[j]]:
                    has[i] = True
        if parent[i] < 0 and not has[i] and area[i] >= min_root_cells:
            seed[i] = True
    return seed


def structural_space(fp: np.ndarray, resolution: float, config: SegmentationConfig
                     ) -> np.ndarray:
    """S = F' ∪ furniture blobs (step 2), uint8 0/1."""
    max_side = config.furniture_max_extent / resolution
    if max_side <= 0:
        return fp
    h, w = fp.shape
    blocked = (fp == 0).view(np.uint8)
    bridge = int(round(config.wall_gap / (2.0 * resolution)))
    grouped = blocked
    if bridge > 0:
        grouped = cv2.dilate(blocked, np.ones((2 * bridge + 1, 2 * bridge + 1), np.uint8),
                             borderType=cv2.BORDER_CONSTANT, borderValue=0)
    _, comp, stats, _ = cv2.connectedComponentsWithStats(grouped, connectivity=8,
                                                         ltype=cv2.CV_32S)
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
    side = np.maximum(bw, bh).astype(np.float64)
    furniture = ((side <= max_side) & (side * side < config.furniture_max_elongation
                                       * stats[:, cv2.CC_STAT_AREA])
                 & (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h))
    furniture[0] = False
    if not furniture.any():
        return fp
    out = fp.copy()
    out[furniture[comp] & (blocked > 0)] = 1
    return out


def _blocked_share(ii: np.ndarray, r0: np.ndarray, c0: np.ndarray, r1: np.ndarray,
                   c1: np.ndarray) -> np.ndarray:
    """Share of blocked cells in each box [r0, r1) × [c0, c1) (clipped to the grid; an empty
    box counts as blocked) from the integral image ``ii`` of the blocked mask."""
    h, w = ii.shape[0] - 1, ii.shape[1] - 1
    r0, r1 = np.clip(r0, 0, h), np.clip(r1, 0, h)
    c0, c1 = np.clip(c0, 0, w), np.clip(c1, 0, w)
    n = (r1 - r0) * (c1 - c0)
    total = ii[r1, c1] - ii[r0, c1] - ii[r1, c0] + ii[r0, c0]
    return np.where(n > 0, total / np.maximum(n, 1), 1.0)


def door_lines(space: np.ndarray, resolution: float, config: SegmentationConfig) -> np.ndarray:
    """Virtual door lines (step 2b), uint8 0/1: the free cells of ``space`` that a closing of
    its complement with a horizontal (then a vertical) line of ``door_line_max_width`` fills,
    kept per 4-connected piece only where the piece is at most ``door_line_max_thickness``
    thick across the line (its bounding-box height for the horizontal closing, width for the
    vertical one) and the rows (columns) on either side of it are at most half blocked, i.e.
    it has open space on both sides (a sliver of a filled room cut off by a door has a wall on
    one side). Such a piece bridges a gap of at most that width between two obstacles on
    one row (or column) and is no thicker than a wall: the opening between two wall ends in
    line, i.e. a doorway or the open front of a cubicle. Wider free space the closing fills
    (a corridor or a room narrower than the line) is thicker than a wall and left alone."""
    length = int(round(config.door_line_max_width / resolution))
    thick = max(int(round(config.door_line_max_thickness / resolution)), 1)
    out = np.zeros_like(space)
    if length <= 0:
        return out
    blocked = (space == 0).view(np.uint8)
    ii = cv2.integral(blocked, sdepth=cv2.CV_32S)
    for horizontal in (True, False):
        shape = (1, length + 2) if horizontal else (length + 2, 1)
        closed = cv2.morphologyEx(blocked, cv2.MORPH_CLOSE, np.ones(shape, np.uint8),
                                  borderType=cv2.BORDER_CONSTANT, borderValue=0)
        filled = (closed > blocked).view(np.uint8)
        _, comp, stats, _ = cv2.connectedComponentsWithStats(filled, connectivity=4,
                                                             ltype=cv2.CV_32S)
        x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
        bw, bh = stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
        if horizontal:  # the rows just above and below the piece
            side_a, side_b = _blocked_share(ii, y - 1, x, y, x + bw), _blocked_share(
                ii, y + bh, x, y + bh + 1, x + bw)
        else:  # the columns just left and right of it
            side_a, side_b = _blocked_share(ii, y, x - 1, y + bh, x), _blocked_share(
                ii, y, x + bw, y + bh, x + bw + 1)
        keep = ((bh if horizontal else bw) <= thick) & (side_a <= 0.5) & (side_b <= 0.5)
        keep[0] = False
        out |= keep[comp].view(np.uint8)
    return out


def adaptive_seeds(fp: np.ndarray, resolution: float, config: SegmentationConfig) -> np.ndarray:
    """Steps 2-5 on F' (uint8): int32 room labels on F' (0 elsewhere), before post-processing."""
    space = structural_space(fp, resolution, config)
    if config.door_line_max_width > 0:
        space = space & (1 - door_lines(space, resolution, config))
    lev = distance_levels(space, None)
    n_level, n_area, n_parent, n_rep, n_peak = kern.component_tree(lev)
    labels = np.zeros(fp.shape, dtype=np.int32)
    if len(n_level) == 0:
        return labels
    min_cells = math.ceil(config.min_room_area / (resolution * resolution) - 1e-9)
    seed = select_seeds(n_level, n_area, n_parent, n_peak, config.opening_ratio,
                        config.opening_extent, float(min_cells))
    kern.paint_nodes(lev, n_rep[seed], n_level[seed], labels)
    kern.priority_flood(labels, lev)
    np.multiply(labels, fp, out=labels)  # furniture cells carry no room
    return labels
