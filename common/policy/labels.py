"""Privileged labels over the G×G goal grid for the supervised warm start of π_θ.

For a decision state (the agent's map, its :class:`~common.goals.poe.GoalSelection`) every
block ``b`` has the goal cell the agent would drive to if it chose ``b`` (:func:`block_cells`,
the rule of :func:`common.policy.actions.block_goal_cell`: the reachable frontier cell nearest
the block centre, else the reachable traversable cell nearest it). :func:`block_distances`
maps those cells through the map frame into the scene and reads two TRUE geodesic distances:

* ``d_goal[b]``: from the cell to the success region (``GoalField.distance_to_success``);
* ``d_agent[b]``: from the agent's true position to the cell (one FMM over the true navigable
  grid, :func:`common.world.task.geodesic.geodesic_distance`).

A candidate cell of the estimated map may fall on a true cell that is not navigable (pose drift,
the agent radius 0.18 m vs the map clearance 0.15 m): both fields are min-filtered over a disk
of ``snap`` m first, so such a cell takes its nearest navigable neighbour's value.

Targets (distributions over the blocks with a candidate cell, 0 elsewhere):

* ``"horizon"`` (:func:`horizon_target`, the default): the receding-horizon oracle. The agent
  commits to a block for one decision interval, in which it travels about ``L`` m
  (``PretrainConfig.interval_distance``); driving towards block ``b`` leaves it at most
  ``D_b = d_goal[b] + max(d_agent[b] − L, 0)`` from the goal at the next decision (exactly
  that on a shortest path to ``b``). The oracle minimises ``D_b``; the target is
  ``q ∝ exp(−(D_b − min D) / τ)``. Blocks on a shortest path to the goal at least ``L`` away
  are its optima (progress ``L``); a block next to the agent is not (progress ≤ its distance).
* ``"detour"`` (:func:`detour_target`): the path through ``b`` costs ``c_b = d_agent[b] +
  d_goal[b]``; ``q ∝ exp(−(c_b − min c) / τ)``. Every block on a shortest path ties, the
  agent's own block included, so greedy ties (to the nearest block) make no progress.
* ``"potential"`` (:func:`potential_target`): PONI's object potential per block,
  ``p_b = clamp((H − d_goal[b]) / H, 0, 1)`` (``H`` = 10 m), as ``q ∝ exp((p_b − max p) / τ_p)``
  — it rates where the goal is, not what it costs to get there.

:func:`regret` scores a choice: ``D_choice − min D`` in metres with a horizon ``L`` (0 = the
oracle's choice), or ``c_choice − min c`` without.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import cv2
import numpy as np

from common.config import GoalConfig
from common.goals.checks import PositionLike, agent_cell
from common.goals.frontier import cell_classes, reachable_mask
from common.goals.poe import GoalSelection
from common.mapping.frames import MapFrame
from common.world.raster import disk
from common.world.task.geodesic import GoalField, geodesic_distance

__all__ = ["BIG_DISTANCE", "TargetKind", "block_cells", "block_distances",
           "candidate_traversable", "cell_values", "detour_target",
           "horizon_target", "potential_target", "regret", "remaining_distance",
           "snapped_to_success", "target_distribution"]

TargetKind = Literal["horizon", "detour", "potential"]

#: Stand-in for ``inf`` inside the min filter (cv2 works on finite floats), metres.
BIG_DISTANCE = 1e4


def candidate_traversable(grid: np.ndarray, agent: PositionLike, resolution: float,
                          config: GoalConfig,
                          also_explored: np.ndarray | None = None) -> np.ndarray:
    """bool (S, S): the traversable cells a block's goal cell may fall back on (reachable
    from the agent with ``config.reachable_only``), as :func:`block_cells` uses them."""
    _, blocked, traversable = cell_classes(grid, resolution, config.clearance, also_explored)
    if config.reachable_only:
        traversable &= reachable_mask(blocked, agent_cell(agent, resolution, grid.shape[1]),
                                      resolution)
    return traversable


def block_cells(grid: np.ndarray, selection: GoalSelection, agent: PositionLike,
                resolution: float, config: GoalConfig,
                also_explored: np.ndarray | None = None,
                traversable: np.ndarray | None = None) -> np.ndarray:
    """(G², 2) int64 map cells ``(row, col)`` of every block's goal cell (module docstring),
    ``(-1, -1)`` for a block without a candidate; row-major blocks. ``traversable``: the
    :func:`candidate_traversable` of the same inputs, when the caller has it already."""
    g = selection.distribution.shape[0]
    size = grid.shape[1]
    frontier = selection.frontier if selection.frontier is not None \
        else np.zeros((size, size), dtype=bool)
    if traversable is None:
        traversable = candidate_traversable(grid, agent, resolution, config, also_explored)
    out = np.full((g * g, 2), -1, dtype=np.int64)
    for i in range(g):
        for j in range(g):
            rs, cs = selection.block_slices(i, j)
            cells = frontier[rs, cs]
            if not cells.any():
                cells = traversable[rs, cs]
                if not cells.any():
                    continue
            rr, cc = np.nonzero(cells)
            cr, cc0 = (rs.start + rs.stop - 1) / 2.0, (cs.start + cs.stop - 1) / 2.0
            k = int(np.argmin((rr + rs.start - cr) ** 2 + (cc + cs.start - cc0) ** 2))
            out[i * g + j] = (rr[k] + rs.start, cc[k] + cs.start)
    return out


def _snapped(field: np.ndarray, radius_cells: float) -> np.ndarray:
    """Min of ``field`` over a disk (inf kept as inf)."""
    f = np.where(np.isfinite(field), field, BIG_DISTANCE).astype(np.float32)
    if radius_cells >= 1:
        f = cv2.erode(f, disk(radius_cells), borderType=cv2.BORDER_CONSTANT,
                      borderValue=BIG_DISTANCE)
    return np.where(f >= BIG_DISTANCE, np.inf, f).astype(np.float32)


def block_distances(cells: np.ndarray, frame: MapFrame, goal_field: GoalField,
                    agent_world: tuple[float, float], snap: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``(d_agent, d_goal)`` float32 (G²,) in metres for :func:`block_cells`'s ``cells``
    (module docstring); ``inf`` for blocks without a cell or cells off every navigable path."""
    res = goal_field.resolution
    nav = np.asarray(goal_field.navigable, dtype=bool)
    h, w = nav.shape
    k = snap / res
    src = np.zeros_like(nav)
    ar, ac = int(math.floor(agent_world[1] / res)), int(math.floor(agent_world[0] / res))
    if 0 <= ar < h and 0 <= ac < w:
        src[ar, ac] = True
        if not nav[ar, ac]:  # an agent against a wall: the navigable cells within snap
            r = max(1, int(math.ceil(k)))
            win = np.zeros_like(nav)
            win[max(ar - r, 0):ar + r + 1, max(ac - r, 0):ac + r + 1] = True
            src = win & nav if (win & nav).any() else src
    from_agent = _snapped(geodesic_distance(nav, src, res), k)
    d_agent, d_goal = cell_values(cells, frame,
                                  [from_agent, snapped_to_success(goal_field, snap)], res)
    return d_agent, d_goal


def snapped_to_success(goal_field: GoalField, snap: float) -> np.ndarray:
    """float32 (H, W): the field's distance to its success region, min-filtered over a disk of
    ``snap`` m (module docstring): what :func:`block_distances` reads ``d_goal`` from."""
    return _snapped(np.asarray(goal_field.distance_to_success, dtype=np.float32),
                    snap / goal_field.resolution)


def cell_values(cells: np.ndarray, frame: MapFrame, fields: Sequence[np.ndarray], res: float
                ) -> np.ndarray:
    """float32 (len(fields), G²): each of ``fields`` (scene grids of one shape, ``res`` m
    cells) at the scene cell under each block's map goal cell ``cells``, the cells mapped into
    the scene once (``inf`` without a cell or off the grid)."""
    out = np.full((len(fields), len(cells)), np.inf, dtype=np.float32)
    ok = cells[:, 0] >= 0
    if ok.any() and len(fields):
        h, w = fields[0].shape
        mres = frame.resolution
        wx, wy = frame.map_to_world((cells[ok, 1] + 0.5) * mres, (cells[ok, 0] + 0.5) * mres)
        r = np.floor(np.asarray(wy) / res).astype(np.int64)
        c = np.floor(np.asarray(wx) / res).astype(np.int64)
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        rows = np.flatnonzero(ok)[inside]
        for k, f in enumerate(fields):
            out[k, rows] = f[r[inside], c[inside]]
    return out


def _softmax_over(score: np.ndarray, valid: np.ndarray) -> np.ndarray | None:
    if not valid.any():
        return None
    s = np.where(valid, score, -np.inf)
    e = np.where(valid, np.exp(s - s[valid].max()), 0.0)
    return (e / e.sum()).astype(np.float32)


def detour_target(d_agent: np.ndarray, d_goal: np.ndarray, tau: float) -> np.ndarray | None:
    """``q ∝ exp(−(c − min c) / τ)``, ``c = d_agent + d_goal`` (module docstring); None when no
    block has a finite cost."""
    if not tau > 0:
        raise ValueError(f"tau: must be > 0 m, got {tau}")
    cost = np.asarray(d_agent, np.float64) + np.asarray(d_goal, np.float64)
    return _softmax_over(-cost / tau, np.isfinite(cost))


def remaining_distance(d_agent: np.ndarray, d_goal: np.ndarray, horizon: float) -> np.ndarray:
    """``D_b = d_goal + max(d_agent − L, 0)`` (m, float64; module docstring)."""
    if not horizon >= 0:
        raise ValueError(f"horizon: must be >= 0 m, got {horizon}")
    da = np.asarray(d_agent, np.float64)
    return np.asarray(d_goal, np.float64) + np.maximum(da - horizon, 0.0)


def horizon_target(d_agent: np.ndarray, d_goal: np.ndarray, horizon: float,
                   tau: float) -> np.ndarray | None:
    """``q ∝ exp(−(D − min D) / τ)`` (module docstring); None when no block has a finite
    cost."""
    if not tau > 0:
        raise ValueError(f"tau: must be > 0 m, got {tau}")
    rem = remaining_distance(d_agent, d_goal, horizon)
    return _softmax_over(-rem / tau, np.isfinite(rem))


def potential_target(d_agent: np.ndarray, d_goal: np.ndarray, horizon: float,
                     tau: float) -> np.ndarray | None:
    """PONI's object potential ``clamp((H − d_goal)/H, 0, 1)`` as ``q ∝ exp(p / τ)`` over blocks
    with a finite cost (module docstring); None when there is none."""
    if not (horizon > 0 and tau > 0):
        raise ValueError(f"horizon and tau must be > 0, got {horizon}, {tau}")
    dg = np.asarray(d_goal, np.float64)
    pot = np.clip((horizon - dg) / horizon, 0.0, 1.0)
    valid = np.isfinite(dg) & np.isfinite(np.asarray(d_agent, np.float64))
    return _softmax_over(np.where(valid, pot, 0.0) / tau, valid)


def target_distribution(kind: TargetKind, d_agent: np.ndarray, d_goal: np.ndarray, tau: float,
                        horizon: float, potential_tau: float,
                        interval: float = 0.0) -> np.ndarray | None:
    """The target ``kind`` for one state (``horizon`` = PONI's H, ``interval`` = the
    receding-horizon ``L``)."""
    if kind == "horizon":
        return horizon_target(d_agent, d_goal, interval, tau)
    if kind == "detour":
        return detour_target(d_agent, d_goal, tau)
    if kind == "potential":
        return potential_target(d_agent, d_goal, horizon, potential_tau)
    raise ValueError(f"target: unknown {kind!r}; expected 'horizon', 'detour' or "
                     "'potential'")


def regret(choice: int, d_agent: np.ndarray, d_goal: np.ndarray,
           horizon: float | None = None) -> float:
    """``D_choice − min D`` with ``horizon`` = L, else ``c_choice − min c``, in metres (module
    docstring); nan when no block has a finite cost, inf when the choice has none."""
    cost = (np.asarray(d_agent, np.float64) + np.asarray(d_goal, np.float64)
            if horizon is None else remaining_distance(d_agent, d_goal, horizon))
    finite = np.isfinite(cost)
    if not finite.any():
        return math.nan
    return float(cost[int(choice)] - cost[finite].min())
