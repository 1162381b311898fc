"""Goal detection on the semantic map and the STOP rule (§3.4, §4.1).

Detection (:func:`detect_goal`): the goal category's semantic channel ``P_sem^{goal}`` (map
channel ``4 + goal``) is thresholded at ``detection_threshold``; 8-connected components of the
cells at or above it holding at least ``max(ceil(detection_min_area / res²),
ceil(detection_min_footprint · a_goal / res²))`` cells are ACCEPTED blobs, ``a_goal`` the class's
typical top-down footprint (:data:`common.ssag.node_features.TYPICAL_FOOTPRINT_M2`: a couch
1.7 m², a bed 3 m², a chair 0.25 m²), so a few confused cells on a bed do not make a couch;
the goal is their union (the planner heads for the nearest). Smaller components are
counted as rejected. The map holds only detector confidences above 0.9 (§4.1), so at the
default threshold every marked cell counts and the size filter is what rejects specks. A false
detection that passes both (a persistent false positive, a confused class) becomes the goal
and will cause a wrong STOP: that is measured by the navigation benchmark, not hidden here.

STOP (:func:`should_stop`): with ``d`` the Euclidean distance (m) from the agent's ESTIMATED
map-frame position to the nearest centre of a goal cell, STOP iff the goal is non-empty and
``d <= success_distance - stop_margin``. The task's success is geodesic and ≤ 1 m (§4.1) from
the true object, so the margin (0.25 m by default) absorbs pose drift, the half-cell from a
cell centre to the object's surface and geodesic ≥ straight-line distance. Not checked: a wall
between the agent and the object (Euclidean distance through it) — a STOP there fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from common.config import GoalConfig
from common.goals.checks import (
    PositionLike,
    check_goal,
    check_grid,
    check_mask,
    check_resolution,
    position_xy,
)
from common.mapping.channels import semantic_channel
from common.ssag.node_features import TYPICAL_FOOTPRINT_M2


@dataclass(frozen=True, eq=False)
class GoalDetection:
    """The accepted goal blobs of one map (module docstring)."""

    mask: np.ndarray  #: bool (S, S), union of accepted blobs
    blob_sizes: tuple[int, ...]  #: cells of each accepted blob, largest first
    rejected_sizes: tuple[int, ...]  #: cells of each blob below the size limit, largest first
    max_confidence: float  #: highest goal-channel value on the map (0 when none)

    @property
    def found(self) -> bool:
        """Whether any blob was accepted."""
        return bool(self.blob_sizes)


def min_blob_cells(min_area: float, resolution: float) -> int:
    """Smallest accepted blob in cells: ``ceil(min_area / res²)``, at least 1."""
    if min_area < 0 or not math.isfinite(min_area):
        raise ValueError(f"detection_min_area: must be a finite m² >= 0, got {min_area}")
    res = check_resolution(resolution)
    return max(1, math.ceil(min_area / (res * res) - 1e-6))


def detect_goal(grid: np.ndarray, goal: int, resolution: float,
                config: GoalConfig) -> GoalDetection:
    """The goal category's accepted blobs on ``grid`` (19, S, S) (module docstring)."""
    ch = semantic_channel(check_goal(goal))
    size = check_grid(grid, channels=(ch,))
    conf = grid[ch]
    hot = np.ascontiguousarray(conf >= config.detection_threshold)
    empty = np.zeros((size, size), dtype=bool)
    top = float(conf.max()) if conf.size else 0.0
    if not hot.any():
        return GoalDetection(empty, (), (), max(top, 0.0))
    x, y, w, h = cv2.boundingRect(hot.view(np.uint8))  # label only the hot cells' box
    crop = np.ascontiguousarray(hot[y:y + h, x:x + w])
    _, lab, stats, _ = cv2.connectedComponentsWithStats(crop.view(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA].astype(np.int64)
    min_area = max(config.detection_min_area,
                   config.detection_min_footprint * float(TYPICAL_FOOTPRINT_M2[goal]))
    keep = areas >= min_blob_cells(min_area, resolution)
    accepted = np.concatenate([[False], keep])
    mask = empty
    mask[y:y + h, x:x + w] = accepted[lab]
    return GoalDetection(
        mask=mask,
        blob_sizes=tuple(sorted(areas[keep].tolist(), reverse=True)),
        rejected_sizes=tuple(sorted(areas[~keep].tolist(), reverse=True)),
        max_confidence=top,
    )


def distance_to_mask(agent: PositionLike, mask: np.ndarray, resolution: float) -> float:
    """Euclidean distance (m) from a map-frame position to the nearest cell centre of
    ``mask``; ``inf`` for an empty mask."""
    res = check_resolution(resolution)
    mask = _goal_mask(mask)
    x, y = position_xy(agent)
    box = _bounding_box(mask)
    if box is None:
        return math.inf
    r0, r1, c0, c1 = box
    rr, cc = np.nonzero(mask[r0:r1, c0:c1])
    rr, cc = rr + r0, cc + c0
    d2 = ((cc + 0.5) * res - x) ** 2 + ((rr + 0.5) * res - y) ** 2
    return float(math.sqrt(float(d2.min())))


def _goal_mask(mask: np.ndarray) -> np.ndarray:
    """``mask`` as a 2-D bool array; anything else is refused naming ``goal_mask``."""
    if not isinstance(mask, np.ndarray) or mask.ndim != 2:
        raise ValueError(f"goal_mask: expected a 2-D boolean array, got "
                         f"{getattr(mask, 'shape', type(mask).__name__)}")
    return check_mask(mask, mask.shape, "goal_mask")


def _bounding_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """``(r0, r1, c0, c1)``, the half-open box of a bool mask's cells, or ``None`` when it
    has none: from row and column ``any()``, 15× cheaper than ``np.nonzero`` on a 480² map."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def should_stop(agent: PositionLike, goal_mask: np.ndarray, resolution: float,
                success_distance: float, stop_margin: float) -> bool:
    """The STOP rule: ``distance_to_mask(agent, goal_mask) <= success_distance -
    stop_margin`` (module docstring); False for an empty goal."""
    if not (math.isfinite(success_distance) and success_distance > 0):
        raise ValueError(f"success_distance: must be > 0 m, got {success_distance}")
    if not (math.isfinite(stop_margin) and 0 <= stop_margin < success_distance):
        raise ValueError(f"stop_margin: must be in [0, success_distance={success_distance}) m, "
                         f"got {stop_margin}")
    return distance_to_mask(agent, goal_mask, resolution) <= success_distance - stop_margin


def stop_region(goal_mask: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """Cells whose centre lies within ``radius`` m (Euclidean, centre to centre) of a goal
    cell's centre, the goal cells included: where :func:`should_stop` holds for
    ``radius = success_distance − stop_margin``. As the planner's target
    (``GoalConfig.approach_stop_region``) it lets the agent approach a goal seen on or behind
    furniture (a TV on a cabinet, a plant behind a table) from the side it stands on, where
    the goal cells themselves are reachable only around the furniture (ours)."""
    res = check_resolution(resolution)
    if not (math.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius: must be a finite distance >= 0 m, got {radius}")
    mask = _goal_mask(goal_mask)
    out = np.zeros(mask.shape, dtype=bool)
    box = _bounding_box(mask)
    if box is None:
        return out
    k = int(math.floor(radius / res)) + 1
    h, w = mask.shape
    r0, r1 = max(box[0] - k, 0), min(box[1] + k, h)
    c0, c1 = max(box[2] - k, 0), min(box[3] + k, w)
    free = (~mask[r0:r1, c0:c1]).astype(np.uint8)
    dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    out[r0:r1, c0:c1] = dist * res <= radius + 1e-6
    return out
