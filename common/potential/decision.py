"""The ``ssag-potential`` decision: the block with the least remaining distance to the goal
after one decision interval (ours; the receding-horizon rule of
:func:`common.policy.labels.horizon_target`, with the goal distance PREDICTED).

Driving towards block ``b`` for one interval of ``L`` m leaves the agent about

    D̂_b = d̂_goal[b] + max(d_agent[b] − L, 0)

from the goal: ``d̂_goal`` the goal-distance network's prediction for the block's goal cell
(:class:`~common.potential.model.GoalDistanceNet`), ``d_agent`` the path length from the agent
to that cell ON ITS OWN MAP (:func:`map_distances`; the training labels use the true one).
With the true ``d_goal`` and the true ``d_agent`` this is exactly ``oracle-decision``'s rule.
With ``prior_weight`` λ > 0 it is Eq. (11)'s product with ``π(b) ∝ exp(−D̂_b / λ)`` in place
of π_θ: the PoE experts (semantic heatmap, frontier mask) weigh in.
"""

from __future__ import annotations

import math

import numpy as np

from common.world.task.geodesic import geodesic_distance

__all__ = ["choose_block", "map_distances", "remaining_scores"]


def remaining_scores(d_goal: np.ndarray, d_agent: np.ndarray, interval: float) -> np.ndarray:
    """``D̂_b`` (module docstring), float64; ``inf`` where ``d_agent`` is not finite."""
    if not interval >= 0:
        raise ValueError(f"interval: must be >= 0 m, got {interval}")
    dg = np.asarray(d_goal, np.float64)
    da = np.asarray(d_agent, np.float64)
    if dg.shape != da.shape:
        raise ValueError(f"d_goal {dg.shape} and d_agent {da.shape} must have one shape")
    return np.where(np.isfinite(da), dg + np.maximum(da - interval, 0.0), np.inf)


def choose_block(d_goal: np.ndarray, d_agent: np.ndarray, selectable: np.ndarray,
                 interval: float, log_prior: np.ndarray | None = None,
                 prior_weight: float = 0.0, previous: int | None = None,
                 commitment: float = 0.0) -> int | None:
    """The selectable block with the least ``D̂_b − λ · log w_b`` (``λ`` = ``prior_weight``,
    m per nat; ``log w`` = ``log_prior``, the PoE experts' log weight of Eq. 11, so that
    ``exp(−D̂ / λ)`` takes the place of π_θ in Eq. 11; λ = 0: ``D̂`` alone), the ``previous``
    decision's block counted ``commitment`` m nearer (hysteresis: another block must be
    better by more than that to make the agent turn), ties to the one nearer the agent, then
    the smaller index; None when no selectable block has a finite ``d_agent``."""
    score = remaining_scores(d_goal, d_agent, interval)
    if commitment < 0:
        raise ValueError(f"commitment: must be >= 0 m, got {commitment}")
    if previous is not None and commitment > 0 and 0 <= previous < score.size:
        score[previous] -= commitment
    if prior_weight < 0:
        raise ValueError(f"prior_weight: must be >= 0 m per nat, got {prior_weight}")
    if prior_weight > 0:
        if log_prior is None:
            raise ValueError("prior_weight > 0 needs the experts' log_prior")
        score = score - prior_weight * np.asarray(log_prior, np.float64)
    ok = np.asarray(selectable, bool) & np.isfinite(score)
    if not ok.any():
        return None
    idx = np.flatnonzero(ok)
    order = np.lexsort((idx, np.asarray(d_agent, np.float64)[idx], score[idx]))
    return int(idx[order[0]])


def map_distances(traversable: np.ndarray, agent: tuple[int, int], cells: np.ndarray,
                  resolution: float) -> np.ndarray:
    """Path length (m, float32) on the ``traversable`` map from the ``agent`` cell to each of
    ``cells`` (K, 2) ``(row, col)`` (``-1`` rows: no cell → ``inf``; a cell off the agent's
    reachable part → ``inf``). One Fast Marching solve (:func:`geodesic_distance`)."""
    trav = np.asarray(traversable, bool)
    cells = np.asarray(cells, np.int64).reshape(-1, 2)
    out = np.full(len(cells), np.inf, dtype=np.float32)
    r0, c0 = int(agent[0]), int(agent[1])
    if not (0 <= r0 < trav.shape[0] and 0 <= c0 < trav.shape[1]):
        return out
    src = np.zeros_like(trav)
    src[r0, c0] = True  # a source counts as traversable: also an agent on a blocked cell
    field = geodesic_distance(trav, src, resolution)
    ok = (cells[:, 0] >= 0) & (cells[:, 0] < trav.shape[0]) \
        & (cells[:, 1] >= 0) & (cells[:, 1] < trav.shape[1])
    vals = field[cells[ok, 0], cells[ok, 1]]
    out[ok] = np.where(np.isfinite(vals), vals, math.inf)
    return out
