"""Online morphological room segmentation of an occupancy grid (paper §3.2.1).

Input: ``free`` = F = T ∩ E_exp, the traversable AND explored cells (the CALLER intersects the
traversable map with the explored map; this module only sees the result), a bool ``(H, W)``
grid with the conventions of :mod:`common.world.scene`, and the cell size δ in metres. Output:
int32 labels, rooms 1..n (n = ``labels.max()``, numbered in raster order of their first cell)
on free cells and 0 on every other cell. Every mode ends with the same post-processing, so
every free cell that is 4-connected to a room gets one.

Common steps (all modes):

1. F' = F • K_c: closing with a ``closing_size``-wide disk (3 → the 3×3 cross of §3.2.1),
   united with F so that nothing free is lost at the grid border. F' fills noise holes; it is
   only the space rooms are grown in, the output is restricted to F.
2. D = the exact Euclidean distance (in cells) from each cell of F' to the nearest cell outside
   F' (outside the grid counts as not free). A cell survives erosion by the disk of radius r
   cells iff D > r, and an opening of w free cells is cut by radius r iff w <= 2r - 1. A doorway
   of width W metres is therefore cut by r = (W/δ + 1) / 2 cells: that is how every metric
   width below becomes a radius.
3. Post-processing: rooms of fewer than A_min = S_r/δ² cells (``min_room_area``) are dropped;
   every unlabelled cell of F joins the room nearest to it GEODESICALLY through F (multi-source
   4-connected BFS from all room cells, :func:`~common.ssag.segmentation_kernels.bfs_fill`;
   equidistant cells take the smaller label); a connected component of F that holds no room at
   all becomes a room of its own if it has at least A_min cells, else stays 0.

Modes (``SegmentationConfig.mode``):

* ``"paper"`` (§3.2.1 literally): F'' = F' ⊖ K_r with K_r the disk of radius ``door_width/2``
  (as a cell radius by the rule of step 2); R = CC_4(F''); each R_i is dilated by the same disk
  within F'. The union of the dilations is exactly the opening F' ∘ K_r (⊆ F'); each of its cells
  is given to the core it is geodesically nearest to inside the opening (BFS from the cores;
  ties to the smaller label). On a cell that only one dilation reaches this is R_i ⊕ K_r; a cell
  two dilations reach goes to the nearer core. Then post-processing (small R'_i removed,
  doorway cells and the removed regions join their geodesically nearest room).
* ``"iterative"`` (Bormann et al. 2016, ipa_room_segmentation's morphological segmentation):
  erode step by step, one cell of radius per step, up to ``max_erosion``; a connected region
  whose (eroded) area falls in [``min_room_area``, ``max_room_area``] m² is kept as a room and
  masked out of further erosion. Computed exactly, without repeating the erosion, on the
  component tree of the distance levels: the kept regions are the tree nodes whose area is in
  the window while their parent's exceeds ``max_room_area``. The kept regions then grow back
  into F by the geodesic wavefront of step 3 (Bormann's wavefront region growing).
* ``"adaptive"`` (ours): see :mod:`common.ssag.segmentation_adaptive`.

Around every mode (ours, :mod:`common.ssag.segmentation_frame`): the grid is cropped to F's
bounding box plus a margin (``crop_to_free``, exact), and with ``align_to_walls`` F is turned
square to its dominant wall direction before the mode runs and the labels turned back.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from common.config import SegmentationConfig
from common.ssag import segmentation_kernels as kern
from common.ssag.segmentation_adaptive import adaptive_seeds
from common.ssag.segmentation_frame import free_box, from_wall_frame, to_wall_frame, wall_angle
from common.ssag.segmentation_morphology import (
    cached_disk,
    closed_free_space,
    distance_levels,
    width_to_radius,
)

__all__ = ["segment_rooms", "postprocess"]


def _check_inputs(free: object, resolution: object, config: object) -> None:
    if not isinstance(free, np.ndarray):
        raise ValueError(f"free must be a numpy bool array of shape (H, W), got "
                         f"{type(free).__name__}")
    if free.ndim != 2:
        raise ValueError(f"free must be 2-D (H, W), got shape {free.shape}")
    if free.dtype != np.bool_:
        raise ValueError(f"free must have dtype bool, got {free.dtype}")
    if isinstance(resolution, bool) or not isinstance(resolution, int | float | np.floating):
        raise ValueError(f"resolution must be a float in metres per cell, got {resolution!r}")
    if not math.isfinite(float(resolution)) or float(resolution) <= 0:
        raise ValueError(f"resolution must be finite and > 0 m per cell, got {resolution!r}")
    if not isinstance(config, SegmentationConfig):
        raise ValueError(f"config must be a SegmentationConfig, got {type(config).__name__}")


def postprocess(labels: np.ndarray, free_u8: np.ndarray, min_cells: int) -> np.ndarray:
    """Step 3, in place on ``labels`` (int32; labels may cover cells of F' outside F). Returns
    the final labels: rooms under ``min_cells`` dropped, F filled geodesically, seedless
    components of F made rooms when large enough, 0 outside F, rooms renumbered 1..n in raster
    order of their first cell."""
    domain = free_u8.view(np.bool_)
    kern.drop_small_labels(labels, min_cells)
    kern.bfs_fill(labels, domain)
    kern.label_leftover_components(labels, domain, min_cells)
    kern.relabel_in_raster_order(labels, domain)
    return labels


def _paper(fp: np.ndarray, resolution: float, config: SegmentationConfig) -> np.ndarray:
    kr = cached_disk(width_to_radius(config.door_width, resolution))
    core = cv2.erode(fp, kr, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    _, labels = cv2.connectedComponents(core, connectivity=4, ltype=cv2.CV_32S)
    opening = cv2.dilate(core, kr, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    kern.bfs_fill(labels, opening.astype(np.bool_))
    return labels


def _iterative(fp: np.ndarray, resolution: float, config: SegmentationConfig) -> np.ndarray:
    cell_area = resolution * resolution
    lo = config.min_room_area / cell_area
    hi = config.max_room_area / cell_area
    max_level = max(int(round(config.max_erosion / resolution)), 0)
    lev = distance_levels(fp, max_level)
    n_level, n_area, n_parent, n_rep, _ = kern.component_tree(lev)
    labels = np.zeros(fp.shape, dtype=np.int32)
    if len(n_level) == 0:
        return labels
    parent_area = np.where(n_parent >= 0, n_area[np.maximum(n_parent, 0)], np.inf)
    kept = (n_area <= hi) & (n_area >= lo) & (parent_area > hi)
    kern.paint_nodes(lev, n_rep[kept], n_level[kept], labels)
    return labels


def segment_rooms(free: np.ndarray, resolution: float,
                  config: SegmentationConfig | None = None) -> np.ndarray:
    """Room labels (int32, 1..n on free cells, 0 elsewhere) of the free space ``free`` = F.

    ``free``: bool (H, W), F = traversable ∩ explored (the caller intersects); ``resolution``:
    metres per cell; ``config``: mode and metric parameters (default ``SegmentationConfig()``).
    n = ``labels.max()``. Defined for every valid input: an empty grid or one without free
    cells gives all zeros; free space smaller than A_min gives zeros. Raises ValueError naming
    the argument on a wrong type, dtype or shape.
    """
    if config is None:
        config = SegmentationConfig()
    _check_inputs(free, resolution, config)
    resolution = float(resolution)
    h, w = free.shape
    if h == 0 or w == 0 or not free.any():
        return np.zeros((h, w), dtype=np.int32)
    if not config.crop_to_free:
        return _segment(free, resolution, config)
    r0, r1, c0, c1 = free_box(free, _margin(resolution, config))
    out = np.zeros((h, w), dtype=np.int32)
    out[r0:r1, c0:c1] = _segment(np.ascontiguousarray(free[r0:r1, c0:c1]), resolution, config)
    return out


def _margin(resolution: float, config: SegmentationConfig) -> int:
    """Cells around F's bounding box that make the cropped segmentation exact: wider than
    every neighbourhood a mode uses (closing element, door-line closing, wall-gap bridge)."""
    widest = max(config.door_line_max_width, config.wall_gap, 0.0)
    return int(math.ceil(widest / resolution)) + 2 * config.closing_size + 4


def _segment(free: np.ndarray, resolution: float, config: SegmentationConfig) -> np.ndarray:
    free_u8 = np.ascontiguousarray(free, dtype=np.uint8)
    angle = wall_angle(free_u8) if config.align_to_walls else 0.0
    if abs(math.degrees(angle)) >= config.align_min_angle_deg:
        space, m = to_wall_frame(free_u8, angle)
        labels = from_wall_frame(_seeds(space, resolution, config), m, free_u8.shape)
    else:
        labels = _seeds(free_u8, resolution, config)
    min_cells = int(math.ceil(config.min_room_area / (resolution * resolution) - 1e-9))
    return postprocess(labels, free_u8, min_cells)


def _seeds(free_u8: np.ndarray, resolution: float, config: SegmentationConfig) -> np.ndarray:
    """The mode's room labels on F' (before the common post-processing)."""
    fp = closed_free_space(free_u8, config.closing_size, holes_only=config.mode == "adaptive")
    if config.mode == "paper":
        return _paper(fp, resolution, config)
    if config.mode == "iterative":
        return _iterative(fp, resolution, config)
    return adaptive_seeds(fp, resolution, config)
