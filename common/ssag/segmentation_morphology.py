"""Free-space morphology shared by every room segmentation mode (§3.2.1, steps 1–2 of
:mod:`common.ssag.segmentation`): the closing F' = F • K_c, the erosion level of every cell
(the distance D of step 2 as integer radii) and the metric width → cell radius rule. Below both
:mod:`common.ssag.segmentation` and :mod:`common.ssag.segmentation_adaptive`."""

from __future__ import annotations

import cv2
import numpy as np

from common.ssag import segmentation_kernels as kern
from common.world.raster import disk

__all__ = ["cached_disk", "closed_free_space", "distance_levels", "width_to_radius"]


def width_to_radius(width_m: float, resolution: float) -> float:
    """The erosion radius in cells that cuts every opening up to ``width_m`` metres wide."""
    return (width_m / resolution + 1.0) / 2.0


_DISK_CACHE: dict[float, np.ndarray] = {}


def cached_disk(radius_cells: float) -> np.ndarray:
    key = round(radius_cells, 6)
    k = _DISK_CACHE.get(key)
    if k is None:
        k = _DISK_CACHE[key] = disk(radius_cells)
    return k


def closed_free_space(free_u8: np.ndarray, closing_size: int, holes_only: bool = False
                      ) -> np.ndarray:
    """F' = (F • K_c) ∪ F as uint8 0/1 (step 1); with ``holes_only``, only the non-free
    specks that fit in K_c (8-connected, at most closing_size² cells, not touching the border)
    are filled, so that no wall thinner than K_c is ever removed."""
    if closing_size <= 1:
        return free_u8.copy()
    kc = cached_disk((closing_size - 1) / 2.0)
    closed = cv2.morphologyEx(free_u8, cv2.MORPH_CLOSE, kc, borderType=cv2.BORDER_CONSTANT,
                              borderValue=0)
    if not holes_only:
        return closed | free_u8
    out = free_u8.copy()
    kern.fill_small_holes(out, closed > free_u8, closing_size * closing_size)
    return out


def distance_levels(fp_u8: np.ndarray, max_level: int | None = None) -> np.ndarray:
    """int32 erosion level of every cell: the number of unit-radius erosion steps it survives,
    ``ceil(D) - 1`` (D of step 2; a cell survives radius r iff D > r), capped at ``max_level``;
    -1 outside F'."""
    h, w = fp_u8.shape
    padded = cv2.copyMakeBorder(fp_u8, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1 : h + 1, 1 : w + 1]
    lev = np.ceil(dist - 1e-4).astype(np.int32) - 1
    if max_level is not None:
        np.minimum(lev, max_level, out=lev)
    return lev
