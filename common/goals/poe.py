"""Product-of-Experts long-term goal selection (§3.4, Eq. 11) on a coarse G×G goal grid.

:func:`poe_goal` does, in order (``S×S`` map, ``G = GoalConfig.goal_grid_size``):

1. Cells (:mod:`common.goals.frontier`): traversable, frontier ``F_frt`` (the agent's
   ``retired`` cells counted as explored with ``retired_are_explored``, else left out of
   ``F_frt``) and, with
   ``reachable_only``, both restricted to the agent's reachable component (the
   ``passable`` cells never blocking it); with
   ``goal_min_distance`` > 0, both without the cells closer than that to the agent (ours).
2. Cell experts: ``M_geo`` (Eq. 13, :func:`~common.goals.frontier.geometric_expert`) on the
   reachable frontier; ``P(o_goal | R_g)`` (Eq. 12, :func:`~common.goals.heatmap.
   semantic_heatmap`), with ``semantic_floor`` κ > 0 (ours) floored at κ times its value for
   a room of unknown type; with ``frontier_gain_radius`` > 0 (ours) ``M_geo`` weighs each
   frontier cell by the unknown share of the square around it
   (:func:`~common.goals.frontier.frontier_gain_expert`). With ``use_semantic_expert`` off
   (an ablation) the pooled semantic expert is 1 everywhere.
3. Pooling onto the G×G blocks (:func:`block_edges`: block ``i`` spans cells
   ``edges[i]:edges[i+1]``, ``edges = round(linspace(0, S, G+1))``), ``pooling`` = ``"max"``
   or ``"mean"`` over the block's cells. The semantic expert, with ``heatmap_rooms_only``,
   pools over the block's ROOM cells only; a block without any takes the outside value. The
   policy expert ``π_θ(g|s)`` is given on the G×G grid (uniform when ``None``). With
   ``distance_scale`` λ > 0, a fourth expert (ours, not the paper's): ``exp(-d_b/λ)`` of the
   geodesic distance from the agent to the block's nearest candidate cell
   (:func:`distance_expert`).
4. Eq. (11) (:func:`product_of_experts`): each pooled expert is divided by its maximum (so it
   is scale-free and its best block is 1; an all-zero expert becomes uniform), lower-bounded
   by ``ε`` (§3.4), multiplied, and normalised by ``Z``.
5. Selection among SELECTABLE blocks (those holding a candidate cell: a traversable, reachable
   cell): ``"argmax"`` (ties within 1e-9 relative go to the block whose centre is nearest the
   agent, then row-major) or ``"sample"`` from ``P`` renormalised over them.
6. The goal cell: the reachable frontier cell of the chosen block nearest the block centre,
   else its traversable reachable cell nearest the centre (``source`` says which); ties
   row-major. No selectable block (nothing explored and reachable) gives ``source = "none"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from common.config import GoalConfig, PoolingMode
from common.goals.checks import PositionLike, agent_cell, check_grid, check_resolution
from common.goals.frontier import (
    cell_classes,
    check_retired,
    frontier_gain_expert,
    frontier_of,
    geometric_expert,
    min_frontier_cells,
    reachable_mask,
)
from common.goals.heatmap import outside_value, semantic_heatmap
from common.world.raster import disk
from common.world.task.geodesic import geodesic_distance

#: ``π_θ`` must sum to 1 within this.
POLICY_SUM_TOL = 1e-4
_TIE_RTOL = 1e-9


def block_edges(size: int, g: int) -> np.ndarray:
    """Cell boundaries (G+1,) int of the G×G blocks over an ``size``-cell side."""
    if not 1 <= g <= size:
        raise ValueError(f"goal_grid_size: must be in 1..{size} (the map side), got {g}")
    return np.rint(np.linspace(0, size, g + 1)).astype(np.int64)


def _block_reduce(v: np.ndarray, g: int, op: str) -> np.ndarray:
    """``op`` ("max" / "sum") of an ``S×S`` array over each G×G block (:func:`block_edges`)."""
    size = v.shape[0]
    if size % g == 0:  # equal blocks: one reshaped reduction
        b = size // g
        blocks = v.reshape(g, b, g, b)
        return blocks.max(axis=(1, 3)) if op == "max" else blocks.sum(axis=(1, 3),
                                                                       dtype=np.float64)
    starts = block_edges(size, g)[:-1]
    ufunc = np.maximum if op == "max" else np.add
    dtype = None if op == "max" else np.float64
    return ufunc.reduceat(ufunc.reduceat(v, starts, axis=0, dtype=dtype), starts, axis=1,
                          dtype=dtype)


def pool_to_grid(values: np.ndarray, g: int, mode: PoolingMode, mask: np.ndarray | None = None,
                 fill: float = 0.0) -> np.ndarray:
    """Pool an ``S×S`` array onto G×G blocks by ``max`` or ``mean`` over each block's cells
    (only its ``mask`` cells when given; a block with none takes ``fill``). float64 (G, G)."""
    if values.ndim != 2 or values.shape[0] != values.shape[1]:
        raise ValueError(f"values: expected a square S×S array, got shape {values.shape}")
    block_edges(values.shape[0], g)  # checks g
    v = values if values.dtype in (np.float32, np.float64) else values.astype(np.float32)
    if mode == "max":
        if mask is not None:
            v = np.where(mask, v, v.dtype.type(-np.inf))
        out = _block_reduce(v, g, "max").astype(np.float64)
        return np.where(np.isneginf(out), fill, out)
    if mode == "mean":
        if mask is None:
            total, count = _block_reduce(v, g, "sum"), _block_reduce(np.ones_like(v), g, "sum")
        else:
            total = _block_reduce(np.where(mask, v, 0), g, "sum")
            count = _block_reduce(mask.astype(np.float32), g, "sum")
        return np.where(count > 0, total / np.maximum(count, 1.0), fill)
    raise ValueError(f"pooling: unknown {mode!r}; expected 'max' or 'mean'")


def product_of_experts(experts: Sequence[np.ndarray], eps: float) -> np.ndarray:
    """Eq. (11): ``P = (1/Z) Π_e max(E_e / max E_e, ε)`` over same-shape non-negative
    experts (an all-zero expert counts as uniform). float64, sums to 1."""
    if not (np.isfinite(eps) and 0 < eps <= 1):
        raise ValueError(f"eps: must be in (0, 1], got {eps}")
    if len(experts) == 0:
        raise ValueError("experts: need at least one expert")
    shape = np.shape(experts[0])
    prod = np.ones(shape, dtype=np.float64)
    for k, e in enumerate(experts):
        arr = np.asarray(e, dtype=np.float64)
        if arr.shape != shape or arr.ndim != 2 or arr.size == 0:
            raise ValueError(f"experts[{k}]: shape {arr.shape}, expected {shape} (2-D, "
                             "non-empty, all experts alike)")
        if not np.isfinite(arr).all() or (arr < 0).any():
            raise ValueError(f"experts[{k}]: values must be finite and >= 0")
        top = arr.max()
        scaled = arr / top if top > 0 else np.ones(shape)
        prod *= np.maximum(scaled, eps)
    return prod / prod.sum()


def block_distances(blocked: np.ndarray, traversable: np.ndarray, frontier: np.ndarray,
                    cell: tuple[int, int], resolution: float, g: int) -> np.ndarray:
    """Geodesic distance (m, float64 (G, G)) from the agent's ``cell`` to each block's nearest
    candidate cell: its frontier cells where it has some, else its traversable cells
    (the cells :func:`poe_goal` takes its goal from); ``inf`` for a block with none or none
    reached. The march runs through non-``blocked`` cells (unknown ones included, as the
    planner plans optimistically) within the bounding box of the traversable cells and the
    agent, grown by one cell."""
    size = blocked.shape[0]
    b = _block_index(size, g)
    has_frontier = _block_reduce(frontier, g, "max")[b[:, None], b[None, :]]  # per cell
    cand = np.where(has_frontier, frontier, traversable)
    if not cand.any():
        return np.full((g, g), np.inf)
    x, y, w, h = cv2.boundingRect(traversable.view(np.uint8))
    if w == 0:  # no traversable cell: the box is the agent's cell alone
        x, y = cell[1], cell[0]
    r0, r1 = max(min(y, cell[0]) - 1, 0), min(max(y + h, cell[0] + 1) + 1, size)
    c0, c1 = max(min(x, cell[1]) - 1, 0), min(max(x + w, cell[1] + 1) + 1, size)
    src = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    src[cell[0] - r0, cell[1] - c0] = True
    d = np.full((size, size), np.inf, dtype=np.float32)
    d[r0:r1, c0:c1] = geodesic_distance(~blocked[r0:r1, c0:c1], src, resolution)
    d = np.where(cand, d, np.inf)
    return -_block_reduce(-d, g, "max").astype(np.float64)


def _block_index(size: int, g: int) -> np.ndarray:
    """int (S,): the block row (or column) of every cell row (or column)."""
    return np.searchsorted(block_edges(size, g), np.arange(size), side="right") - 1


def distance_expert(blocked: np.ndarray, traversable: np.ndarray, frontier: np.ndarray,
                    cell: tuple[int, int], resolution: float, g: int, scale: float
                    ) -> np.ndarray:
    """The distance expert (ours, ``GoalConfig.distance_scale``): ``exp(-d_b / λ)`` of
    :func:`block_distances` (0 where unreached), (G, G) float64."""
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"distance_scale: must be a finite number of m > 0, got {scale}")
    d = block_distances(blocked, traversable, frontier, cell, resolution, g)
    return np.where(np.isfinite(d), np.exp(-np.where(np.isfinite(d), d, 0.0) / scale), 0.0)


def _beyond(traversable: np.ndarray, frontier: np.ndarray, cell: tuple[int, int],
            radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Both masks without the cells whose centre lies within ``radius`` cells of the agent's
    ``cell`` (``GoalConfig.goal_min_distance``); unchanged when that would leave no
    traversable cell (a map that small has nowhere else to go)."""
    size = traversable.shape[0]
    k = int(math.ceil(radius))
    r, c = cell
    r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, size), max(c - k, 0), min(c + k + 1, size)
    rr, cc = np.ogrid[r0:r1, c0:c1]
    near = (rr - r) ** 2 + (cc - c) ** 2 < radius * radius
    t = traversable.copy()
    t[r0:r1, c0:c1] &= ~near
    if not t.any():
        return traversable, frontier
    f = frontier.copy()
    f[r0:r1, c0:c1] &= ~near
    return t, f


def check_policy(policy: np.ndarray | None, g: int) -> np.ndarray:
    """``π_θ(g|s)`` (G, G), a distribution; uniform when ``None``. float64."""
    if policy is None:
        return np.full((g, g), 1.0 / (g * g))
    if not isinstance(policy, np.ndarray) or policy.shape != (g, g):
        got = getattr(policy, "shape", type(policy).__name__)
        raise ValueError(f"policy: expected π_θ as an array ({g}, {g}) (goal_grid_size), got "
                         f"{got}")
    p = policy.astype(np.float64)
    if not np.isfinite(p).all() or (p < 0).any():
        raise ValueError("policy: values must be finite probabilities >= 0")
    if abs(p.sum() - 1.0) > POLICY_SUM_TOL:
        raise ValueError(f"policy: must sum to 1, sums to {p.sum():.6g}")
    return p


@dataclass(frozen=True, eq=False)
class GoalSelection:
    """The result of :func:`poe_goal` (module docstring). Cells are ``(row, col)``."""

    distribution: np.ndarray  #: float64 (G, G), P(g | s_t) of Eq. (11), sums to 1
    block: tuple[int, int] | None  #: chosen block (i, j); None when nothing is selectable
    goal_cell: tuple[int, int] | None  #: the map goal
    goal_mask: np.ndarray  #: bool (S, S), True at ``goal_cell``
    source: Literal["frontier", "traversable", "none"]  #: which cells the goal came from
    edges: np.ndarray  #: int (G+1,) block boundaries in cells (:func:`block_edges`)
    experts: dict[str, np.ndarray] = field(default_factory=dict)
    """Pooled (G, G) experts ``policy``, ``semantic``, ``geometric`` (and ``distance``),
    before the max-normalisation and ε floor of :func:`product_of_experts`."""
    cell_experts: dict[str, np.ndarray] = field(default_factory=dict)
    """(S, S) cell experts: ``semantic`` (Eq. 12), ``geometric`` (Eq. 13), for PNGs."""
    frontier: np.ndarray | None = None  #: bool (S, S), F_frt as used (reachable part)
    selectable: np.ndarray | None = None  #: bool (G, G), blocks holding a candidate cell

    def block_slices(self, i: int, j: int) -> tuple[slice, slice]:
        """Row and column slices of block ``(i, j)``."""
        e = self.edges
        return slice(int(e[i]), int(e[i + 1])), slice(int(e[j]), int(e[j + 1]))


def _nearest(cells: np.ndarray, r0: int, c0: int, centre: tuple[float, float]) -> tuple[int, int]:
    rr, cc = np.nonzero(cells)
    d2 = (rr + r0 - centre[0]) ** 2 + (cc + c0 - centre[1]) ** 2
    k = int(np.argmin(d2))  # first minimum = row-major tie-break
    return int(rr[k] + r0), int(cc[k] + c0)


def _select_block(p: np.ndarray, selectable: np.ndarray, edges: np.ndarray,
                  agent: tuple[int, int], mode: str, rng: np.random.Generator) -> tuple[int, int]:
    g = p.shape[0]
    if mode == "sample":
        q = np.where(selectable, p, 0.0).ravel()
        if q.sum() <= 0:  # unreachable in practice: p > 0 everywhere
            q = selectable.ravel().astype(np.float64)
        k = int(rng.choice(g * g, p=q / q.sum()))
        return divmod(k, g)
    if mode != "argmax":
        raise ValueError(f"selection: unknown {mode!r}; expected 'argmax' or 'sample'")
    best = np.where(selectable, p, -1.0)
    ties = np.flatnonzero(best.ravel() >= best.max() * (1.0 - _TIE_RTOL))
    centres = (edges[:-1] + edges[1:] - 1) / 2.0
    ti, tj = np.divmod(ties, g)
    d2 = (centres[ti] - agent[0]) ** 2 + (centres[tj] - agent[1]) ** 2
    k = int(ties[int(np.argmin(d2))])
    return divmod(k, g)


def argmax_block_without(selection: GoalSelection, expert: str, eps: float,
                         agent: tuple[int, int]) -> tuple[int, int] | None:
    """The block Eq. (11)'s argmax (rule 5) picks from ``selection``'s pooled experts without
    the one named ``expert`` (e.g. ``"semantic"``: what the room graph changed), for the
    agent's map cell ``agent``; ``None`` when nothing was selectable."""
    if expert not in selection.experts:
        raise ValueError(f"expert: {expert!r} is not one of {sorted(selection.experts)}")
    if selection.selectable is None or not selection.selectable.any():
        return None
    rest = [v for k, v in selection.experts.items() if k != expert]
    p = product_of_experts(rest, eps) if rest else np.ones_like(selection.distribution)
    return _select_block(p, selection.selectable, selection.edges, agent, "argmax",
                         np.random.default_rng(0))


def _semantic_cells(labels: np.ndarray, room_probs: np.ndarray,
                    object_given_room: np.ndarray, goal: int, room_ids: np.ndarray | None,
                    config: GoalConfig, res: float
                    ) -> tuple[np.ndarray, float, np.ndarray | None]:
    """The semantic cell expert of rule 2, its value outside rooms and the cells it is pooled
    over (``heatmap_rooms_only``: the room cells; else ``None``, all): Eq. (12) painted over
    the rooms, floored with ``semantic_floor`` κ > 0 (ours) at κ times the value of a room of
    unknown type; with ``heat_spread`` r > 0 (ours) every cell within r of a room cell takes
    the largest room value within r (its own room's included), so a frontier just outside a
    room (its doorway, the corridor it was seen from) carries the room's value."""
    heat = semantic_heatmap(labels, room_probs, object_given_room, goal, room_ids=room_ids,
                            outside=config.outside_room, eps=config.eps)
    fill = outside_value(object_given_room, goal, config.outside_room, config.eps)
    if config.semantic_floor > 0:
        floor = config.semantic_floor * outside_value(object_given_room, goal, "marginal",
                                                      config.eps)
        heat = np.maximum(heat, np.float32(floor))
        fill = max(fill, floor)
    rooms = labels > 0
    if config.heat_spread > 0 and rooms.any():
        kernel = disk(config.heat_spread / res)
        in_rooms = np.where(rooms, heat, np.float32(0))
        near = cv2.dilate(rooms.view(np.uint8), kernel).view(bool)
        heat = np.where(near, cv2.dilate(in_rooms, kernel), heat).astype(np.float32)
        rooms = near
    return heat, fill, rooms if config.heatmap_rooms_only else None


def _candidate_cells(grid: np.ndarray, res: float, config: GoalConfig, cell: tuple[int, int],
                     retired: np.ndarray | None, passable: np.ndarray | None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rule 1: ``(explored, blocked, traversable, frontier)`` bool (S, S), the last two
    restricted to the reachable cells beyond ``goal_min_distance``."""
    as_explored = retired if config.retired_are_explored else None
    explored, blocked, traversable = cell_classes(grid, res, config.clearance, as_explored)
    frontier = frontier_of(explored, traversable,
                           min_frontier_cells(config.frontier_min_length, res),
                           None if config.retired_are_explored else retired)
    if config.reachable_only:
        reachable = reachable_mask(blocked, cell, res, passable)
        traversable &= reachable
        frontier &= reachable
    if config.goal_min_distance > 0:
        traversable, frontier = _beyond(traversable, frontier, cell, config.goal_min_distance / res)
    return explored, blocked, traversable, frontier


def poe_goal(grid: np.ndarray, labels: np.ndarray, room_probs: np.ndarray,
             object_given_room: np.ndarray, goal: int, agent: PositionLike, resolution: float,
             config: GoalConfig, *, room_ids: np.ndarray | None = None,
             policy: np.ndarray | None = None,
             rng: np.random.Generator | None = None,
             retired: np.ndarray | None = None,
             passable: np.ndarray | None = None) -> GoalSelection:
    """Select a long-term goal by Eq. (11) (module docstring).

    ``grid`` (19, S, S); ``labels`` int (S, S) rooms (0 = none) with ``room_probs`` (n, 7)
    ``P(room_c | R_i)`` for room ids ``room_ids`` (default 1..n); ``object_given_room`` (15, 7)
    ``P(o | room_c)`` (:func:`~common.goals.heatmap.object_given_room`); ``goal`` 0..5;
    ``agent`` the estimated map-frame position (``Pose`` or ``(x, y)`` m); ``policy`` π_θ
    (G, G) or ``None``; ``rng`` for ``selection="sample"`` (default: a generator seeded with
    ``config.seed`` — pass one generator per episode for independent draws); ``retired``
    bool (S, S): an agent's retired cells, counted as explored (``retired_are_explored``) or
    only taken out of the frontier;
    ``passable`` bool (S, S): cells never blocked for the reachability of rule 1 (the agent's
    own path, ``PlanningConfig.visited_traversable``).
    """
    size = check_grid(grid)
    res = check_resolution(resolution)
    if not isinstance(labels, np.ndarray) or labels.shape != (size, size):
        got = getattr(labels, "shape", type(labels).__name__)
        raise ValueError(f"labels: expected shape ({size}, {size}) (the map's), got {got}")
    g = config.goal_grid_size
    edges = block_edges(size, g)
    pi = check_policy(policy, g)
    cell = agent_cell(agent, res, size)

    explored, blocked, traversable, frontier = _candidate_cells(
        grid, res, config, cell, check_retired(retired, size), passable)
    if config.frontier_gain_radius > 0:  # ours: frontier cells weighed by the unknown around
        k = max(1, round(config.frontier_gain_radius / res))
        geo_cells = frontier_gain_expert(frontier, explored, k, config.eps)
    else:
        geo_cells = geometric_expert(frontier, config.eps)
    heat_cells, fill, room_cells = _semantic_cells(labels, room_probs, object_given_room, goal,
                                                   room_ids, config, res)
    experts = {
        "policy": pi,
        "semantic": (pool_to_grid(heat_cells, g, config.pooling, room_cells, fill)
                     if config.use_semantic_expert else np.ones((g, g))),
        "geometric": pool_to_grid(geo_cells, g, config.pooling),
    }
    selectable = _block_reduce(traversable, g, "max")
    if config.distance_scale > 0:
        experts["distance"] = distance_expert(blocked, traversable, frontier, cell, res, g,
                                              config.distance_scale)
    dist = product_of_experts(list(experts.values()), config.eps)
    common = dict(distribution=dist, edges=edges, experts=experts,
                  cell_experts={"semantic": heat_cells, "geometric": geo_cells},
                  frontier=frontier, selectable=selectable)
    goal_mask = np.zeros((size, size), dtype=bool)
    if not selectable.any():
        return GoalSelection(block=None, goal_cell=None, goal_mask=goal_mask, source="none",
                             **common)

    if rng is None:
        rng = np.random.default_rng(config.seed)
    i, j = _select_block(dist, selectable, edges, cell, config.selection, rng)
    rs, cs = slice(int(edges[i]), int(edges[i + 1])), slice(int(edges[j]), int(edges[j + 1]))
    centre = ((edges[i] + edges[i + 1] - 1) / 2.0, (edges[j] + edges[j + 1] - 1) / 2.0)
    in_frontier = frontier[rs, cs]
    source: Literal["frontier", "traversable"] = "frontier" if in_frontier.any() \
        else "traversable"
    cells = in_frontier if source == "frontier" else traversable[rs, cs]
    goal_cell = _nearest(cells, rs.start, cs.start, centre)
    goal_mask[goal_cell] = True
    return GoalSelection(block=(i, j), goal_cell=goal_cell, goal_mask=goal_mask, source=source,
                         **common)
