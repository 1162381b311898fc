"""``oracle-decision``: the warm start's target taken as the decision (privileged: the ceiling
of a perfectly learned π_θ under :mod:`common.policy.labels`).

It is ``ssag-ppo`` with π_θ replaced by its supervision: at every policy decision (graph
rebuild, every ``graph_interval`` steps, and the start; ``PolicyConfig.decide_at_interval``)
every block of the G×G goal grid gets the goal cell the agent would drive to
(:func:`~common.policy.labels.block_cells`) and its TRUE distances from the agent and to the
success region (:func:`~common.policy.labels.block_distances`); the agent takes the block the
target ``PretrainConfig.target`` rates best (``horizon``, the default: least remaining
distance ``d_goal + max(d_agent − L, 0)`` after one interval of ``L`` =
``PretrainConfig.interval_distance`` m; ``detour``: least ``d_agent + d_goal``; ``potential``:
PONI's highest object potential), ties to the block with the smaller index. Between decisions
it drives to the nearest frontier, as ``ssag-ppo`` does. Goal detection, look-before-STOP and
the planner are the ``ssag`` agent's, so ``oracle-decision`` − ``ssag`` on the same episodes
is what a policy that learned its labels perfectly could gain, and ``ssag-ppo`` − ``ssag`` is
how much of it the warm start reaches.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from common.agents.agent import Truth
from common.agents.modular import IntervalDecisionAgent
from common.policy.actions import expert_log_prior, greedy_block


class OracleDecisionAgent(IntervalDecisionAgent):
    """The PoE agent whose policy decisions are the warm start's privileged target (module
    docstring)."""

    name: ClassVar[str] = "oracle-decision"
    privileged: ClassVar[bool] = True

    def _decide(self, truth: Truth | None) -> tuple[int, int] | None:
        block, cells = self.decision(truth)
        if block is None:
            return self._frontier_goal()
        return int(cells[block, 0]), int(cells[block, 1])

    def decision(self, truth: Truth | None) -> tuple[int | None, np.ndarray]:
        """The block the target rates best (None when no block has a finite cost) and every
        block's goal cell (G², 2) (``-1`` where a block has none)."""
        from common.policy.labels import target_distribution

        sel, cells, d_agent, d_goal = self._labels(truth)
        pcfg = self.config.policy.pretrain
        q = target_distribution(pcfg.target, d_agent, d_goal, pcfg.tau, pcfg.potential_horizon,
                                pcfg.potential_tau, pcfg.interval_distance)
        if q is None:
            return None, cells
        return int(np.argmax(q)), cells

    def _labels(self, truth: Truth | None):
        """The PoE selection, every block's goal cell and its true distances from the agent
        (``inf`` for unselectable blocks) and to the success region."""
        from common.policy.labels import block_cells

        if truth is None:
            raise ValueError(f"{self.name} is privileged: it needs the episode's Truth")
        per = self.perception
        m = per.map
        sel = self._poe_selection(truth)
        cells = block_cells(m.grid, sel, m.pose, per.resolution, self.config.goals,
                            self._retired_explored())
        d_agent, d_goal = true_block_distances(self, cells, truth)
        return sel, cells, np.where(sel.selectable.ravel(), d_agent, np.inf), d_goal


def true_block_distances(agent, cells: np.ndarray, truth: Truth | None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``(d_agent, d_goal)`` (G²,) TRUE distances of a privileged modular ``agent``'s block
    goal ``cells`` (:func:`common.policy.labels.block_distances`, its map frame from the
    episode's start truth, ``policy.pretrain.snap``); a clear error without the truth."""
    from common.mapping.frames import map_from_world
    from common.policy.labels import block_distances
    from common.world.sim.noise import Pose

    start = getattr(agent, "start_truth", None)
    if start is None or truth is None:
        raise ValueError(f"{agent.name} is privileged: it needs the episode's Truth")
    m = agent.perception.map
    frame = map_from_world(Pose(*start.pose), m.size, m.resolution)
    return block_distances(cells, frame, truth.goal_field, truth.pose[:2],
                           agent.config.policy.pretrain.snap)


class OracleReachableAgent(OracleDecisionAgent):
    """``oracle-reachable``: the ``ssag`` PoE's own choice (Eq. 11, uniform π) among the blocks
    whose goal cell is TRULY on a path from the agent and to the goal (finite true distances),
    ties to the block nearest the agent; privileged. Against ``ssag`` it measures what the PoE
    loses to picks that its map shows reachable but the world does not (map artefacts: free
    cells seen outdoors or inside walls), against ``oracle-decision`` what goal knowledge adds."""

    name: ClassVar[str] = "oracle-reachable"

    def decision(self, truth: Truth | None) -> tuple[int | None, np.ndarray]:
        sel, cells, d_agent, d_goal = self._labels(truth)
        ok = np.isfinite(d_agent) & np.isfinite(d_goal)
        if not ok.any():
            return None, cells
        log_w = expert_log_prior(sel, self.config.goals.eps, self.config.policy)
        w = np.where(ok, np.exp(log_w - log_w[ok].max()), 0.0)
        m = self.perception.map
        return greedy_block(w, sel.edges, m.agent_cell), cells
