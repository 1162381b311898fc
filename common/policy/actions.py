"""The PPO action: a block of the G×G goal grid, drawn from π_θ refined by the PoE (Eq. 11).

With ``PolicyConfig.use_poe`` the behaviour policy IS the PoE distribution of Eq. (11)::

    P_θ(g | s) = π_θ(g | s) · w(g) / Z_θ,
    w(g) = Π_{e ∈ {semantic, geometric}} max(E_e / max E_e, ε)

with the semantic (Eq. 12) and geometric (Eq. 13) experts pooled onto the grid by
:func:`common.goals.poe.poe_goal` (``GoalSelection.experts``) and held fixed for the step. Its
logits are ``actor_logits + log w``, so ``log P_θ(a)`` is exact and differentiable in θ and the
PPO ratio is that of the distribution the goal was actually drawn from. (The policy expert
itself enters here without the max-normalisation and ε floor that ``product_of_experts``
applies to every expert: with a near-uniform π_θ the two agree up to the floor.) Without PoE
("w/o PoE", Table 2) ``log w = 0``: π_θ's own cell. With ``mask_unselectable`` blocks holding no
reachable traversable cell (``GoalSelection.selectable`` False) get probability 0 in both modes,
as ``poe_goal`` never selects them. :func:`block_goal_cell` turns the drawn block into a map
goal cell by ``poe_goal``'s rule 6.
"""

from __future__ import annotations

import numpy as np
from torch import Tensor
from torch.distributions import Categorical

from common.config import GoalConfig, PolicyConfig
from common.goals.checks import PositionLike, agent_cell
from common.goals.frontier import cell_classes, reachable_mask
from common.goals.poe import GoalSelection

__all__ = ["MASKED_LOGIT", "action_distribution", "block_goal_cell", "expert_log_prior",
           "greedy_block"]

#: Log-weight of a block that may not be chosen (probability exactly 0 after softmax).
MASKED_LOGIT = -1e9
#: Probabilities within this relative margin of the best count as tied (as ``poe_goal``).
TIE_RTOL = 1e-5


def expert_log_prior(selection: GoalSelection, eps: float, config: PolicyConfig) -> np.ndarray:
    """``log w`` (G²,) float32, row-major, for :func:`action_distribution` (module
    docstring); ``eps`` = ``GoalConfig.eps``."""
    g = selection.distribution.shape[0]
    log_w = np.zeros((g, g), dtype=np.float64)
    if config.use_poe:
        for name in ("semantic", "geometric"):
            e = np.asarray(selection.experts[name], dtype=np.float64)
            top = e.max()
            scaled = e / top if top > 0 else np.ones_like(e)
            log_w += np.log(np.maximum(scaled, eps))
    if config.mask_unselectable and selection.selectable is not None \
            and selection.selectable.any():
        log_w = np.where(selection.selectable, log_w, MASKED_LOGIT)
    return log_w.ravel().astype(np.float32)


def action_distribution(logits: Tensor, log_prior: Tensor | None = None) -> Categorical:
    """The behaviour policy over the G² blocks: ``Categorical(logits + log_prior)``."""
    if log_prior is None:
        return Categorical(logits=logits)
    if log_prior.shape != logits.shape:
        raise ValueError(f"log_prior: shape {tuple(log_prior.shape)} != logits "
                         f"{tuple(logits.shape)}")
    return Categorical(logits=logits + log_prior)


def block_goal_cell(grid: np.ndarray, selection: GoalSelection, block: int,
                    agent: PositionLike, resolution: float, config: GoalConfig,
                    also_explored: np.ndarray | None = None,
                    passable: np.ndarray | None = None
                    ) -> tuple[tuple[int, int] | None, str]:
    """The map goal cell ``(row, col)`` of grid block ``block`` (row-major index) and its source
    (``"frontier"``, ``"traversable"``, ``"none"``): the reachable frontier cell of the block
    nearest its centre, else its reachable traversable cell nearest the centre (ties
    row-major), as rule 6 of :func:`common.goals.poe.poe_goal` (``also_explored`` and
    ``passable`` as there)."""
    g = selection.distribution.shape[0]
    if not 0 <= int(block) < g * g:
        raise ValueError(f"block: expected 0..{g * g - 1}, got {block}")
    i, j = divmod(int(block), g)
    rs, cs = selection.block_slices(i, j)
    centre = ((rs.start + rs.stop - 1) / 2.0, (cs.start + cs.stop - 1) / 2.0)
    cells = None
    source = "none"
    if selection.frontier is not None and selection.frontier[rs, cs].any():
        cells, source = selection.frontier[rs, cs], "frontier"
    else:
        _, blocked, traversable = cell_classes(grid, resolution, config.clearance,
                                               also_explored)
        if config.reachable_only:
            traversable &= reachable_mask(blocked, agent_cell(agent, resolution,
                                                              grid.shape[1]), resolution,
                                          passable)
        if traversable[rs, cs].any():
            cells, source = traversable[rs, cs], "traversable"
    if cells is None:
        return None, "none"
    rr, cc = np.nonzero(cells)
    d2 = (rr + rs.start - centre[0]) ** 2 + (cc + cs.start - centre[1]) ** 2
    k = int(np.argmin(d2))
    return (int(rr[k] + rs.start), int(cc[k] + cs.start)), source


def greedy_block(probs: np.ndarray, edges: np.ndarray, agent: tuple[int, int]) -> int:
    """The most probable block of ``probs`` (G²,) (row-major); ties (within
    :data:`TIE_RTOL` relative) go to the block whose centre is nearest the agent's map cell
    ``(row, col)``, then row-major, as :func:`common.goals.poe.poe_goal`'s argmax."""
    p = np.asarray(probs, dtype=np.float64).ravel()
    g = len(edges) - 1
    if p.shape != (g * g,):
        raise ValueError(f"probs: expected ({g * g},) for a {g}×{g} grid, got {p.shape}")
    ties = np.flatnonzero(p >= p.max() * (1.0 - TIE_RTOL))
    centres = (edges[:-1] + edges[1:] - 1) / 2.0
    ti, tj = np.divmod(ties, g)
    d2 = (centres[ti] - agent[0]) ** 2 + (centres[tj] - agent[1]) ** 2
    return int(ties[int(np.argmin(d2))])
