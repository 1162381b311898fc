"""From a semantic map to the space that room segmentation and the room graph work on.

Two of our additions to §3.2.1–3.2.2, both needed on maps built from an egocentric camera:

* :func:`segmentation_free_space`: F = traversable ∩ explored (§3.2.1), plus every pocket of
  UNKNOWN cells (neither explored nor obstacle; 4-connected) that does not touch the map border
  and has at most ``pocket_max_area`` m². The camera never sees the floor within ~1.46 m of
  itself (camera 0.88 m high, vertical half-FOV 31°), so the start pose leaves a disk of unknown
  cells inside the first room; erosion then splits the room around it (seen in tests: one
  living room became four rooms). A pocket enclosed by seen space is floor the camera has not
  looked at, not another room (an unseen room is never enclosed: its far walls are unseen).
* ``furniture_is_free`` (``SegmentationConfig.furniture_is_free``): obstacle cells that the
  semantic map marks as a detected object (bed, couch, table, ...) count as F too. Furniture is
  never a wall, but in an online map a sofa or a bed against a wall narrows the free space like
  a doorway and erosion cuts the room there; the detector says what it is (situational
  semantics helping geometry). Off by default (§3.2.1: F = traversable ∩ explored).
* :func:`room_footprints`: the segmented rooms grown into the obstacle and semantic cells within
  ``reach`` m (nearest room cell, Euclidean). Furniture is an obstacle, so a bed is never in F
  and its semantic cells would lie in no room; Eq. (1) sums P_sem over a room's cells, so the
  room graph is built on these footprints: a bedroom holds its bed.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from common.categories import NUM_OBJECT_CLASSES
from common.mapping.channels import EXPLORED, OBSTACLE, SEMANTIC_START

__all__ = ["segmentation_free_space", "room_footprints", "free_space", "furniture_cells"]


def _check_grid(grid: np.ndarray) -> None:
    if not isinstance(grid, np.ndarray) or grid.ndim != 3 or grid.shape[0] < SEMANTIC_START:
        shape = getattr(grid, "shape", None)
        raise ValueError(f"grid: expected a (channels, H, W) semantic map, got {shape}")


def free_space(grid: np.ndarray) -> np.ndarray:
    """F = traversable ∩ explored of §3.2.1: explored cells holding no obstacle point."""
    _check_grid(grid)
    return (grid[EXPLORED] > 0.5) & ~(grid[OBSTACLE] > 0.5)


def furniture_cells(grid: np.ndarray) -> np.ndarray:
    """Obstacle cells that hold a detected object (any semantic channel > 0)."""
    _check_grid(grid)
    sem = grid[SEMANTIC_START:SEMANTIC_START + NUM_OBJECT_CLASSES].max(axis=0) > 0
    return sem & (grid[OBSTACLE] > 0.5)


def segmentation_free_space(grid: np.ndarray, resolution: float,
                            pocket_max_area: float, furniture_is_free: bool = False
                            ) -> np.ndarray:
    """F plus the enclosed unknown pockets of at most ``pocket_max_area`` m² (module doc);
    with ``furniture_is_free`` also the obstacle cells of detected objects
    (:func:`furniture_cells`)."""
    free = free_space(grid)
    if furniture_is_free:
        free |= furniture_cells(grid)
    if pocket_max_area <= 0 or not free.any():
        return free
    unknown = ~(grid[EXPLORED] > 0.5) & ~(grid[OBSTACLE] > 0.5)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(unknown.view(np.uint8), connectivity=4)
    h, w = unknown.shape
    x, y, bw, bh, area = (stats[:, k] for k in range(5))
    inside = (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h)
    small = area <= pocket_max_area / (resolution * resolution)
    keep = inside & small
    keep[0] = False  # background (known cells)
    if not keep[1:].any():
        return free
    return free | keep[lab]


def room_footprints(rooms: np.ndarray, grid: np.ndarray, resolution: float,
                    reach: float) -> np.ndarray:
    """``rooms`` (int32, 0 = none) grown into obstacle/semantic cells within ``reach`` m of a
    room cell, each taking its nearest room (Euclidean; module docstring)."""
    _check_grid(grid)
    if rooms.shape != grid.shape[1:]:
        raise ValueError(f"rooms: shape {rooms.shape} does not match the map's {grid.shape[1:]}")
    has = rooms > 0
    if reach <= 0 or not has.any():
        return rooms.copy()
    k = int(math.ceil(reach / resolution))
    rr, cc = np.nonzero(has)
    h, w = rooms.shape
    r0, r1 = max(rr.min() - k, 0), min(rr.max() + k + 1, h)
    c0, c1 = max(cc.min() - k, 0), min(cc.max() + k + 1, w)
    sub = rooms[r0:r1, c0:c1]
    g = grid[:, r0:r1, c0:c1]
    target = (g[OBSTACLE] > 0.5) | (g[SEMANTIC_START:SEMANTIC_START + NUM_OBJECT_CLASSES]
                                    .max(axis=0) > 0)
    target &= sub == 0
    if not target.any():
        return rooms.copy()
    src = np.where(sub > 0, 0, 255).astype(np.uint8)
    dist, idx = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    lut = np.zeros(int(idx.max()) + 1, dtype=np.int32)
    lut[idx[sub > 0]] = sub[sub > 0]
    grow = target & (dist <= reach / resolution)
    out = rooms.copy()
    out[r0:r1, c0:c1][grow] = lut[idx[grow]]
    return out
