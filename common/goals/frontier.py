"""The geometric expert ``M_geo`` of Eq. (13) and its support ``F_frt`` (§3.4), on the semantic
map ``(19, S, S)`` (channel layout :mod:`common.mapping.channels`).

Cell classes (thresholds at 0.5 of the binary channels):

* explored = ``EXPLORED > 0.5``; obstacle = ``OBSTACLE > 0.5``; unknown = not explored;
* near-obstacle (``clearance`` m): cells whose centre lies within ``clearance`` of an obstacle
  cell's centre (a disk of radius ``clearance/res`` cells; 0 = none). The local planner dilates
  obstacles the same way, so a goal there would be unreachable;
* traversable = explored, not obstacle, not near-obstacle;
* FRONTIER ``F_frt`` (:func:`frontier_mask`) = traversable cells with an unknown 4-neighbour
  (cells beyond the map edge are not unknown), an agent's retired cells left out (or, with
  ``GoalConfig.retired_are_explored``, counted as explored), then 8-connected components of
  fewer than ``ceil(min_length / res)`` cells removed (specks from sensor noise);
* REACHABLE (:func:`reachable_mask`) = the 4-connected component of non-obstacle,
  non-near-obstacle cells (unknown cells included: the FMM planner treats unknown as free)
  that holds the agent's cell; when that cell is itself blocked (an agent hugging a wall, or
  a pose estimate that drifted into one), the component of the nearest passable cell within
  1 m of it.

``M_geo(g) = 1`` on ``F_frt``, ``ε`` elsewhere (:func:`geometric_expert`, Eq. 13).
:func:`frontier_gain_expert` (ours) weighs each frontier cell by the unknown space around it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from common.goals.checks import check_grid, check_resolution
from common.mapping.channels import EXPLORED, OBSTACLE
from common.world.raster import disk

_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
#: How far (m) :func:`reachable_mask` looks for a passable cell when the agent's is blocked.
NEAREST_PASSABLE_SEARCH = 1.0


def near_obstacle(obstacle: np.ndarray, resolution: float, clearance: float) -> np.ndarray:
    """Cells within ``clearance`` m (centre to centre) of an obstacle cell, obstacles included."""
    if clearance < 0 or not math.isfinite(clearance):
        raise ValueError(f"clearance: must be a finite number of m >= 0, got {clearance}")
    if clearance == 0:
        return obstacle.copy()
    k = disk(clearance / check_resolution(resolution))
    out = cv2.dilate(obstacle.view(np.uint8), k, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return out.view(bool)


def cell_classes(grid: np.ndarray, resolution: float, clearance: float,
                 also_explored: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(explored, blocked, traversable)`` bool ``S×S``: blocked = obstacle or near-obstacle
    (module docstring). ``also_explored``: bool ``S×S`` cells to count as explored as well
    (an agent's retired cells with ``GoalConfig.retired_are_explored``), so callers need not
    copy the map to mark them."""
    size = check_grid(grid)
    explored = np.ascontiguousarray(grid[EXPLORED] > 0.5)
    if check_retired(also_explored, size, "also_explored") is not None:
        explored |= also_explored
    obstacle = np.ascontiguousarray(grid[OBSTACLE] > 0.5)
    blocked = near_obstacle(obstacle, resolution, clearance)
    return explored, blocked, explored & ~blocked


def check_retired(retired: np.ndarray | None, size: int, name: str = "retired"
                  ) -> np.ndarray | None:
    """An agent's retired cells: ``None`` or a bool ``(size, size)`` mask (else ``ValueError``
    naming the argument ``name``)."""
    if retired is not None and not (isinstance(retired, np.ndarray) and retired.dtype == bool
                                    and retired.shape == (size, size)):
        got = getattr(retired, "shape", type(retired).__name__)
        raise ValueError(f"{name}: expected a bool ({size}, {size}) mask, got {got}")
    return retired


def min_frontier_cells(min_length: float, resolution: float) -> int:
    """Smallest kept frontier component, in cells: ``ceil(min_length / res)`` (0 keeps all)."""
    if min_length < 0 or not math.isfinite(min_length):
        raise ValueError(f"min_length: must be a finite number of m >= 0, got {min_length}")
    return max(0, math.ceil(min_length / check_resolution(resolution) - 1e-6))


def frontier_mask(grid: np.ndarray, resolution: float, min_length: float = 0.25,
                  clearance: float = 0.0, retired: np.ndarray | None = None,
                  retired_are_explored: bool = True) -> np.ndarray:
    """``F_frt`` of Eq. (13): traversable cells next to unknown space, small components
    removed (module docstring). Returns bool ``S×S``. An agent's ``retired`` cells (bool
    ``S×S``) count as explored with ``retired_are_explored`` (``GoalConfig``), else they only
    leave the frontier."""
    retired = check_retired(retired, check_grid(grid))
    explored, _, traversable = cell_classes(grid, resolution, clearance,
                                            retired if retired_are_explored else None)
    return frontier_of(explored, traversable, min_frontier_cells(min_length, resolution),
                       None if retired_are_explored else retired)


def frontier_of(explored: np.ndarray, traversable: np.ndarray, keep: int,
                retired: np.ndarray | None = None) -> np.ndarray:
    """:func:`frontier_mask` from precomputed cell classes; components of >= ``keep`` cells.

    ``retired`` cells are taken out of the frontier (``GoalConfig.retired_are_explored``
    off). With it on, callers count them as explored instead (``also_explored`` of
    :func:`cell_classes`) and pass none here: then an unknown disk of them puts a frontier on
    its rim, in unknown space."""
    unknown = (~explored).view(np.uint8)
    touches_unknown = cv2.dilate(unknown, _CROSS, borderType=cv2.BORDER_CONSTANT,
                                 borderValue=0).view(bool)
    frontier = traversable & touches_unknown
    if retired is not None:
        frontier &= ~retired
    if keep > 1:
        x, y, w, h = cv2.boundingRect(frontier.view(np.uint8))
        if w and h:  # label only the frontier's bounding box
            crop = np.ascontiguousarray(frontier[y:y + h, x:x + w])
            _, lab, stats, _ = cv2.connectedComponentsWithStats(crop.view(np.uint8),
                                                                connectivity=8)
            big = stats[:, cv2.CC_STAT_AREA] >= keep
            big[0] = False
            frontier[y:y + h, x:x + w] = big[lab]
    return frontier


def geometric_expert(frontier: np.ndarray, eps: float) -> np.ndarray:
    """``M_geo`` of Eq. (13): float32, 1 on ``frontier`` cells, ``eps`` elsewhere."""
    if not (isinstance(frontier, np.ndarray) and frontier.ndim == 2):
        raise ValueError(f"frontier: expected a 2-D boolean mask, got "
                         f"{getattr(frontier, 'shape', type(frontier).__name__)}")
    if not (math.isfinite(eps) and 0 < eps <= 1):
        raise ValueError(f"eps: must be in (0, 1], got {eps}")
    return np.where(frontier.astype(bool), np.float32(1.0), np.float32(eps))


def frontier_gain_expert(frontier: np.ndarray, explored: np.ndarray, radius_cells: int,
                         eps: float) -> np.ndarray:
    """A geometric expert that weighs each frontier cell by what it may reveal (ours, not the
    paper's Eq. 13; ``GoalConfig.frontier_gain_radius``): float32, on ``frontier`` cells the
    share of unknown (not ``explored``) cells in the ``(2k+1)²`` square around it (k =
    ``radius_cells``; cells beyond the map edge count as explored), at least ``eps``; ``eps``
    elsewhere. A frontier facing open unknown space scores near 1/2, one beside a speck of
    unknown near 1/(2k+1)²."""
    m = geometric_expert(frontier, eps)  # checks frontier and eps
    if not (isinstance(explored, np.ndarray) and explored.shape == frontier.shape):
        raise ValueError(f"explored: expected a {frontier.shape} mask, got "
                         f"{getattr(explored, 'shape', type(explored).__name__)}")
    if isinstance(radius_cells, bool) or not isinstance(radius_cells, (int, np.integer)) \
            or radius_cells < 1:
        raise ValueError(f"radius_cells: must be an int >= 1, got {radius_cells!r}")
    k = 2 * int(radius_cells) + 1
    unknown = (~explored.astype(bool)).astype(np.float32)
    share = cv2.boxFilter(unknown, cv2.CV_32F, (k, k), normalize=True,
                          borderType=cv2.BORDER_CONSTANT)
    f = frontier.astype(bool)
    m[f] = np.maximum(share[f], np.float32(eps))
    return m


def reachable_mask(blocked: np.ndarray, cell: tuple[int, int], resolution: float,
                   passable: np.ndarray | None = None) -> np.ndarray:
    """Cells 4-connected to ``cell`` through non-``blocked`` cells (module docstring).

    ``blocked`` bool ``S×S`` (from :func:`cell_classes`); ``cell`` ``(row, col)`` on the map;
    ``passable`` bool ``S×S``: cells never blocked (the agent's own path,
    ``PlanningConfig.visited_traversable``). All False when no passable cell lies within
    :data:`NEAREST_PASSABLE_SEARCH` of ``cell``.
    """
    if passable is not None:
        if not (isinstance(passable, np.ndarray) and passable.dtype == bool
                and passable.shape == blocked.shape):
            got = getattr(passable, "shape", type(passable).__name__)
            raise ValueError(f"passable: expected a bool {blocked.shape} mask, got {got}")
        blocked = blocked & ~passable
    h, w = blocked.shape
    row, col = cell
    if not (0 <= row < h and 0 <= col < w):
        raise ValueError(f"cell ({row}, {col}) outside the {h}×{w} map")
    if blocked[row, col]:
        r = max(1, math.ceil(NEAREST_PASSABLE_SEARCH / check_resolution(resolution)))
        r0, c0 = max(0, row - r), max(0, col - r)
        win = ~blocked[r0:row + r + 1, c0:col + r + 1]
        rr, cc = np.nonzero(win)
        if rr.size == 0:
            return np.zeros_like(blocked)
        d2 = (rr + r0 - row) ** 2 + (cc + c0 - col) ** 2
        k = int(np.argmin(d2))
        if d2[k] > r * r:
            return np.zeros_like(blocked)
        row, col = int(rr[k] + r0), int(cc[k] + c0)
    _, lab = cv2.connectedComponents((~blocked).view(np.uint8), connectivity=4)
    return lab == lab[row, col]
