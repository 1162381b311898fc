"""Fast Marching planning on a window of the map: the grid half of the local planner (§3.4).

The paper passes the long-term goal ``g_ltg`` "to a local path planner using the Fast Marching
Method (FMM)" (§3.4) and says nothing more; this follows SemExp's planner (NOTES.md):

* **Traversable cells** (:func:`traversable_window`): not an obstacle after dilating the obstacle
  map by a disk of the agent radius, not a collision-map cell, and (unless planning
  optimistically, the default) explored. The dilation is computed on the window padded by the
  disk radius, so obstacles just outside the window still dilate into it.
* **Window** (:func:`choose_window`): the bounding box of the agent cell and the goal cells grown
  by a margin, each side at most ``max_cells``. Along an axis where that box is too long, the
  window keeps the agent ``margin`` cells from its near edge and extends towards the goal.
* **Distance field** (:func:`distance_field`): geodesic distance from the goal cells through the
  traversable cells, by :func:`common.world.task.geodesic.geodesic_distance` (scikit-fmm's
  second-order march, ported to numba; half-cell corrected: metres between cell centres,
  ``inf`` where unreachable).
* **Path** (:func:`descend`): steepest descent of that field over the 8 neighbours, never onto
  an unreachable cell and never cutting a corner (a diagonal step needs both orthogonal
  neighbours reachable), so the path stays on traversable cells.
* **Action** (:func:`heading_action`): turn towards the short-term subgoal when the heading
  error exceeds ``threshold`` (half the 30° turn), else FORWARD.

Cells: ``(r, c)`` covers ``x ∈ [c·res, (c+1)·res)``, ``y ∈ [r·res, (r+1)·res)`` (the map frame of
:mod:`common.mapping.semantic_map`); yaw runs from +x towards +y and LEFT increases it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from common.world.sim.actions import Action
from common.world.sim.noise import wrap_angle
from common.world.task.geodesic import geodesic_distance


@dataclass(frozen=True)
class Window:
    """A half-open block ``rows [r0, r1) × cols [c0, c1)`` of the map."""

    r0: int
    r1: int
    c0: int
    c1: int

    @property
    def shape(self) -> tuple[int, int]:
        return self.r1 - self.r0, self.c1 - self.c0

    @property
    def slices(self) -> tuple[slice, slice]:
        return slice(self.r0, self.r1), slice(self.c0, self.c1)

    def contains(self, r: int, c: int) -> bool:
        return self.r0 <= r < self.r1 and self.c0 <= c < self.c1

    def local(self, r: int, c: int) -> tuple[int, int]:
        """Window coordinates of map cell ``(r, c)``."""
        return r - self.r0, c - self.c0


def _span(a: int, lo: int, hi: int, margin: int, max_cells: int, size: int) -> tuple[int, int]:
    """Half-open span along one axis holding ``a`` and, if it fits, ``[lo, hi]``."""
    s0, s1 = min(a, lo) - margin, max(a, hi) + margin + 1
    if s1 - s0 > max_cells:
        toward_high = (lo + hi) / 2.0 >= a
        if toward_high:
            s0 = a - margin
            s1 = s0 + max_cells
        else:
            s1 = a + margin + 1
            s0 = s1 - max_cells
    if s0 < 0:
        s1, s0 = min(size, s1 - s0), 0
    if s1 > size:
        s0, s1 = max(0, s0 - (s1 - size)), size
    return s0, s1


def choose_window(shape: tuple[int, int], agent_rc: tuple[int, int],
                  goal_bbox: tuple[int, int, int, int], margin: int, max_cells: int) -> Window:
    """The planning window (module docstring) for the agent cell and the goal cells' bounding box
    ``(rmin, rmax, cmin, cmax)`` (inclusive)."""
    rmin, rmax, cmin, cmax = goal_bbox
    r0, r1 = _span(agent_rc[0], rmin, rmax, margin, max_cells, shape[0])
    c0, c1 = _span(agent_rc[1], cmin, cmax, margin, max_cells, shape[1])
    return Window(r0, r1, c0, c1)


def clamp_goal_cell(win: Window, agent_rc: tuple[int, int],
                    goal_rc: tuple[int, int]) -> tuple[int, int]:
    """The last cell inside ``win`` on the segment from the agent cell to ``goal_rc``: a goal
    outside the window is clamped towards the agent along the direction to it."""
    ar, ac = agent_rc
    dr, dc = goal_rc[0] - ar, goal_rc[1] - ac
    t = 1.0
    for d, a, lo, hi in ((dr, ar, win.r0, win.r1 - 1), (dc, ac, win.c0, win.c1 - 1)):
        if d > 0:
            t = min(t, (hi - a) / d)
        elif d < 0:
            t = min(t, (lo - a) / d)
    r = int(round(ar + t * dr))
    c = int(round(ac + t * dc))
    return min(max(r, win.r0), win.r1 - 1), min(max(c, win.c0), win.c1 - 1)


def traversable_window(obstacle: np.ndarray, explored: np.ndarray, collision: np.ndarray,
                       win: Window, kernel: np.ndarray,
                       unexplored_traversable: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(traversable, raw_blocked)`` on ``win``: traversable = not dilated obstacle, not
    collision, and explored unless ``unexplored_traversable``; raw_blocked = obstacle | collision
    (undilated). The dilation reads obstacles up to the kernel radius outside the window."""
    k = kernel.shape[0] // 2
    h, w = obstacle.shape
    p0, p1 = max(0, win.r0 - k), min(h, win.r1 + k)
    q0, q1 = max(0, win.c0 - k), min(w, win.c1 + k)
    padded = obstacle[p0:p1, q0:q1].astype(np.uint8)
    dil = cv2.dilate(padded, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) if k else padded
    dil = dil[win.r0 - p0:win.r1 - p0, win.c0 - q0:win.c1 - q0].astype(bool)
    coll = collision[win.slices]
    trav = ~dil & ~coll
    if not unexplored_traversable:
        trav &= explored[win.slices]
    return trav, obstacle[win.slices] | coll


def free_agent_cell(trav: np.ndarray, raw_blocked: np.ndarray, agent: tuple[int, int],
                    radius_cells: float) -> None:
    """Make the agent's own cell traversable and, if it lay in the dilation band, the band cells
    (not raw obstacles or collision cells) within ``radius_cells + 1`` of it, in place: the agent
    stands there, so it must be able to leave (SemExp clears a 3×3 block the same way)."""
    r, c = agent
    if not trav[r, c]:
        k = int(math.floor(radius_cells)) + 1
        r0, r1 = max(0, r - k), min(trav.shape[0], r + k + 1)
        c0, c1 = max(0, c - k), min(trav.shape[1], c + k + 1)
        yy, xx = np.mgrid[r0:r1, c0:c1]
        disk = (yy - r) ** 2 + (xx - c) ** 2 <= (k * k)
        block = trav[r0:r1, c0:c1]
        block |= disk & ~raw_blocked[r0:r1, c0:c1]
    trav[r, c] = True


def distance_field(trav: np.ndarray, goal: np.ndarray, res: float,
                   max_distance: float | None = None) -> np.ndarray:
    """Geodesic distance (m) from the goal cells through ``trav`` (FMM, §3.4); with
    ``max_distance`` (m) the march stops there and farther cells are ``inf``."""
    return geodesic_distance(trav, goal, res, max_distance)


def mask_cells(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero(mask)`` of a 2-D bool mask (same cells, same row-major order), searched only
    inside the mask's bounding box: a goal of a few cells on a 480² map costs a bounding-box
    scan instead of a full ``nonzero``."""
    if not mask.flags.c_contiguous:
        mask = np.ascontiguousarray(mask)
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    if w == 0:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty.copy()
    rr, cc = np.nonzero(mask[y:y + h, x:x + w])
    return rr + y, cc + x


def agent_component(trav: np.ndarray, sources: np.ndarray,
                    agent: tuple[int, int]) -> np.ndarray | None:
    """The 4-connected component labels of ``trav | sources`` if ``agent`` lies on it, else
    None (:func:`same_component`, :func:`nearest_reachable_cell` share one labelling)."""
    domain = trav | sources
    if not domain[agent]:
        return None
    _, labels = cv2.connectedComponents(domain.view(np.uint8), connectivity=4)
    return labels


def same_component(trav: np.ndarray, sources: np.ndarray, agent: tuple[int, int],
                   labels: np.ndarray | None = None) -> bool:
    """True if a source cell is 4-connected to ``agent`` through ``trav | sources``: exactly the
    cells the FMM front reaches (it moves between 4-neighbours), at the cost of one labelling
    (``labels``: that labelling from :func:`agent_component`, if already made)."""
    if labels is None:
        labels = agent_component(trav, sources, agent)
        if labels is None:
            return False
    return bool((labels[sources] == labels[agent]).any())


def nearest_reachable_cell(trav: np.ndarray, goal: np.ndarray, agent: tuple[int, int],
                           labels: np.ndarray | None = None) -> tuple[int, int]:
    """The cell of the agent's 4-connected component of ``trav`` nearest (Euclidean) to a goal
    cell (the first in row-major order among equals): the stand-in target when the goal cannot
    be reached. ``labels``: the labelling of ``trav | goal`` from :func:`agent_component` when
    no goal cell is connected to the agent (then the agent's component is the same in both).

    Only the goal cells' bounding box grown by the agent's own distance to the goal is
    searched: the agent is on its component, so the nearest cell is no farther than that, and
    every such cell lies in the box (same cell as a search of the whole grid: row-major order
    inside the box is row-major order of the grid, and every goal cell lies in the box)."""
    if labels is None or not trav[agent]:
        _, labels = cv2.connectedComponents(trav.astype(np.uint8), connectivity=4)
    gr, gc = mask_cells(goal)
    h, w = trav.shape
    r0, r1, c0, c1 = 0, h, 0, w
    if gr.size:
        reach = math.isqrt(int(((gr - agent[0]) ** 2 + (gc - agent[1]) ** 2).min())) + 1
        r0, r1 = max(0, int(gr.min()) - reach), min(h, int(gr.max()) + reach + 1)
        c0, c1 = max(0, int(gc.min()) - reach), min(w, int(gc.max()) + reach + 1)
    box_w = c1 - c0
    comp = np.flatnonzero(labels[r0:r1, c0:c1] == labels[agent])  # indices inside the box
    if gr.size <= FEW_GOAL_CELLS:
        # a few goal cells (a long-term goal is one): squared distances of the component's
        # cells to each, exact in integers, instead of a distance transform of the box
        cr, cc = np.divmod(comp, box_w)
        d2 = np.full(comp.shape, np.iinfo(np.int64).max, dtype=np.int64)
        for gr0, gc0 in zip((gr - r0).tolist(), (gc - c0).tolist(), strict=True):
            np.minimum(d2, (cr - gr0) ** 2 + (cc - gc0) ** 2, out=d2)
        k = comp[int(np.argmin(d2))]
    else:
        to_goal = cv2.distanceTransform((~goal[r0:r1, c0:c1]).view(np.uint8), cv2.DIST_L2,
                                        cv2.DIST_MASK_PRECISE)
        k = comp[int(np.argmin(to_goal.ravel()[comp]))]
    r, c = divmod(int(k), box_w)
    return r + r0, c + c0


#: Up to this many goal cells, :func:`nearest_reachable_cell` compares squared distances to
#: each instead of running a distance transform of the window (same cell: see the tests).
FEW_GOAL_CELLS = 16

_NEIGHBOURS = np.array(((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)),
                       dtype=np.int64)


def descend(dist: np.ndarray, start: tuple[int, int],
            max_length_cells: float) -> list[tuple[int, int]]:
    """Cells of the steepest-descent path of ``dist`` from ``start`` (included) until the path is
    ``max_length_cells`` long or no neighbour is lower (a source, or a flat/unreachable start).

    Moves go to the lowest finite 8-neighbour (the first of ``_NEIGHBOURS`` among equals); a
    diagonal move is allowed only if both orthogonal neighbours are finite (no corner cutting),
    so consecutive path cells are always joined through reachable cells.
    """
    # every move adds at least one cell to the length and goes strictly downhill (no cell
    # twice), so the path holds at most ceil(max_length_cells) + 1 cells and never more than
    # the grid: ``out`` is never too short
    cap = dist.size
    if math.isfinite(max_length_cells) and max_length_cells < cap:
        cap = max(1, math.ceil(max_length_cells) + 2)
    out = np.empty((cap, 2), dtype=np.int64)
    n = _descend(dist, int(start[0]), int(start[1]), float(max_length_cells), _NEIGHBOURS, out)
    return [(int(r), int(c)) for r, c in out[:n]]


@njit(cache=True)
def _descend(dist, r, c, max_length_cells, neighbours, out):  # pragma: no cover - compiled
    """:func:`descend` into ``out`` (rows of (r, c)); returns the number of cells."""
    h, w = dist.shape
    out[0, 0] = r
    out[0, 1] = c
    n = 1
    length = 0.0
    while length < max_length_cells - 1e-9 and n < out.shape[0]:
        best = dist[r, c]
        br = -1
        bc = -1
        for k in range(neighbours.shape[0]):
            dr = neighbours[k, 0]
            dc = neighbours[k, 1]
            rr = r + dr
            cc = c + dc
            if not (0 <= rr < h and 0 <= cc < w) or not np.isfinite(dist[rr, cc]):
                continue
            if dr != 0 and dc != 0 and not (np.isfinite(dist[r, cc])
                                            and np.isfinite(dist[rr, c])):
                continue
            if dist[rr, cc] < best:
                best = dist[rr, cc]
                br = rr
                bc = cc
        if br < 0:
            break
        length += math.hypot(br - r, bc - c)
        r = br
        c = bc
        out[n, 0] = r
        out[n, 1] = c
        n += 1
    return n


def heading_action(x: float, y: float, yaw: float, target_x: float, target_y: float,
                   threshold_rad: float) -> tuple[Action, float]:
    """``(action, heading error)`` towards ``(target_x, target_y)``: LEFT if the error (target
    bearing − yaw, wrapped) exceeds ``threshold_rad``, RIGHT if below ``−threshold_rad``, else
    FORWARD (§3.4 low-level control; LEFT increases yaw)."""
    err = wrap_angle(math.atan2(target_y - y, target_x - x) - yaw)
    if err > threshold_rad:
        return Action.LEFT, err
    if err < -threshold_rad:
        return Action.RIGHT, err
    return Action.FORWARD, err
