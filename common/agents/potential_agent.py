"""``ssag-potential``: the modular agent whose long-term goals come from a learned goal-distance
potential (ours, after PONI), and ``oracle-potential``, the same rule with the true distances
(privileged: its ceiling).

At every decision (whenever a long-term goal is needed: the start, every graph rebuild, a goal
reached or found unreachable; with ``potential.decide_at_interval`` only at the rebuilds, the
others replaced by the nearest frontier as ``ssag-ppo`` and ``oracle-decision`` do) every block
of the G×G goal grid gets the goal cell the agent would drive to
(:func:`~common.policy.labels.block_cells`: the frontier cell nearest the block centre) and

* ``d_agent``: the path length to that cell on the agent's own map
  (:func:`~common.potential.decision.map_distances`); a block whose cell is nearer than
  ``goals.ltg_reached`` is not chosen (it would count as reached at once);
* ``d_goal``: for ``ssag-potential`` the goal-distance network's prediction from the map
  (:class:`~common.potential.model.GoalDistanceNet`, ``potential.checkpoint`` or the packaged
  one), for ``oracle-potential`` the TRUE distance from the cell to the success region
  (:func:`~common.policy.labels.block_distances`).

It takes, among the blocks holding a frontier cell (:func:`frontier_blocks`), the one with the
least ``d_goal + max(d_agent − L, 0) − λ log w``
(:func:`~common.potential.decision.choose_block`, ``L`` = ``potential.interval_distance``,
``λ`` = ``potential.expert_weight``, ``log w`` the ``ssag`` PoE experts' log weight of Eq. 11),
the previous decision's block counted ``potential.commitment`` m nearer (unless its goal cell
was found unreachable): without it the agent turned back and forth between blocks whose
predictions differ by less than their errors.
Goal detection, approach, look before STOP and the planner are the ``ssag`` agent's, so
``ssag-potential`` − ``ssag`` on the same episodes is what the learned potential pays, and
``oracle-potential`` − ``ssag-potential`` what a perfect one would add.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import torch

from common.agents.agent import Truth
from common.agents.modular import IntervalDecisionAgent
from common.agents.policy_agent import DecisionState
from common.goals.poe import GoalSelection, pool_to_grid
from common.policy.actions import expert_log_prior
from common.policy.labels import block_cells, candidate_traversable
from common.policy.observation import global_view, observation_from_perception
from common.potential.decision import choose_block, map_distances
from common.potential.model import GoalDistanceNet

__all__ = ["OraclePotentialAgent", "PotentialAgent", "frontier_blocks"]


class PotentialAgent(IntervalDecisionAgent):
    """Decides by the learned goal-distance potential (module docstring)."""

    name: ClassVar[str] = "ssag-potential"

    def __init__(self, *args, network: GoalDistanceNet | None = None,
                 record_decisions: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.network = network
        self.record_decisions = bool(record_decisions)
        #: with ``record_decisions``, what the last decision saw (the DAgger collector's
        #: states, :mod:`common.policy.pretrain_data`); else None
        self.last_decision: DecisionState | None = None
        #: the last decision's (G²,) predicted or true goal distances, for inspection
        self.last_goal_distances: np.ndarray | None = None
        #: the last decision's block (its commitment bonus), None before the first
        self.last_block: int | None = None

    def reset(self, obs, truth: Truth | None) -> None:
        super().reset(obs, truth)
        self.last_goal_distances, self.last_block = None, None
        self.last_decision = None

    def _retire(self, cell: tuple[int, int]) -> None:
        """A long-term goal retired while still out of reach was unreachable on the map: its
        block keeps no commitment."""
        pose = self.perception.map.pose
        r, c = cell
        if math.hypot((c + 0.5) * self.res - pose.x, (r + 0.5) * self.res - pose.y) \
                >= self.config.goals.ltg_reached:
            self.last_block = None
        super()._retire(cell)

    def decides_at_interval(self) -> bool:
        return self.config.potential.decide_at_interval

    def _decide(self, truth: Truth | None) -> tuple[int, int] | None:
        per = self.perception
        m = per.map
        goals = self.config.goals
        sel = self._poe_selection(truth)
        explored = self._retired_explored()
        traversable = candidate_traversable(m.grid, m.pose, per.resolution, goals, explored)
        cells = block_cells(m.grid, sel, m.pose, per.resolution, goals, explored, traversable)
        d_agent = map_distances(traversable, m.agent_cell, cells, per.resolution)
        # a goal cell already within reach would be retired at once, deciding again
        d_agent[d_agent < goals.ltg_reached] = np.inf
        d_goal = self.goal_distances(cells, truth)
        self.last_goal_distances = d_goal
        pcfg = self.config.potential
        log_w = expert_log_prior(sel, goals.eps, self.config.policy) \
            if pcfg.expert_weight > 0 else None
        block = choose_block(d_goal, d_agent, frontier_blocks(sel), pcfg.interval_distance,
                             log_w, pcfg.expert_weight, self.last_block, pcfg.commitment)
        self.last_block = block
        if self.record_decisions:
            if log_w is None:
                log_w = expert_log_prior(sel, goals.eps, self.config.policy)
            obs = observation_from_perception(per, self.goal, self.config.policy)
            self.last_decision = DecisionState(obs, sel, log_w.astype(np.float32), explored,
                                               -1 if block is None else block)
        if block is None:
            return self._frontier_goal()
        return int(cells[block, 0]), int(cells[block, 1])

    def goal_distances(self, cells: np.ndarray, truth: Truth | None) -> np.ndarray:
        """(G²,) predicted distance (m) from each block's goal cell to the goal."""
        if self.network is None:
            raise ValueError("ssag-potential needs a goal-distance network")
        maps = torch.from_numpy(global_view(self.perception.map.grid, self.network.map_size))
        maps = maps[None]
        with torch.no_grad():
            d = self.network.for_goals(maps, torch.tensor([self.goal]),
                                       self.config.potential.symmetries)
        return d.reshape(-1).numpy().astype(np.float32)


def frontier_blocks(selection: GoalSelection) -> np.ndarray:
    """(G²,) bool: the selectable blocks that hold a frontier cell (PONI scores frontiers
    only), or every selectable block when none does. A block of explored space only is no
    candidate: the goal cell there is an explored cell, and a network's low prediction for one
    drew the agent back and forth through what it had seen."""
    sel = np.asarray(selection.selectable, bool).ravel()
    if selection.frontier is None:
        return sel
    g = selection.distribution.shape[0]
    out = sel & (pool_to_grid(selection.frontier.astype(np.float64), g, "max") > 0).ravel()
    return out if out.any() else sel


class OraclePotentialAgent(PotentialAgent):
    """The rule of :class:`PotentialAgent` with each block's TRUE distance to the goal
    (privileged; a cell on no true path counts as ``potential.distance_cap``, as in the
    network's training targets). With ``potential.oracle_error_share`` = β > 0 (and a
    network) it takes ``true + β · (predicted − true)``: the network's own errors, scaled by
    β, between the ceiling (0) and ``ssag-potential`` (1)."""

    name: ClassVar[str] = "oracle-potential"
    privileged: ClassVar[bool] = True

    def goal_distances(self, cells: np.ndarray, truth: Truth | None) -> np.ndarray:
        from common.agents.oracle_decision import true_block_distances

        _, d_goal = true_block_distances(self, cells, truth)
        cap = self.config.potential.distance_cap
        true = np.where(np.isfinite(d_goal), np.minimum(d_goal, cap), cap).astype(np.float32)
        share = self.config.potential.oracle_error_share
        if share == 0:
            return true
        predicted = super().goal_distances(cells, truth)
        return (true + np.float32(share) * (predicted - true)).astype(np.float32)
