"""An ensemble of trained π_θ for acting (ours, not the paper): the members' goal-block
distributions combined by their geometric mean.

Warm starts trained with different seeds differ by about 0.013 in SPL (issue 8, README);
averaging them is the standard way to take that variance out of the policy rather than only out
of the measurement. The members are combined in log space,

    log π(g | s) = (1/K) Σ_k log π_k(g | s) − log Z,

which keeps the result a product of experts like Eq. (11) itself (the PoE multiplies the
combined π with the semantic and frontier experts as it would one network). Each member keeps
its own GRU state; the ensemble's state is their concatenation. The room types of the PoE's
semantic expert and the graph stream's ``room_logits`` come from the first member (warm starts
keep the packaged reasoner frozen, so every member has the same one).

Acting only: an ensemble is not trained (the learner and the actors refuse it).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from common.config import PolicyConfig, ReasoningConfig
from common.policy.network import PolicyBatch, PolicyNetwork, PolicyOutput

__all__ = ["PolicyEnsemble", "load_ensemble"]


class PolicyEnsemble(nn.Module):
    """``members`` (same config and goal grid) acting as one network (module docstring)."""

    def __init__(self, members: Sequence[PolicyNetwork]) -> None:
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {len(members)}")
        actions = {m.num_actions for m in members}
        if len(actions) != 1:
            raise ValueError(f"ensemble members have different goal grids: {sorted(actions)}")
        self.members = nn.ModuleList(members)
        self.num_actions = members[0].num_actions
        self.goal_grid_size = members[0].goal_grid_size
        self.gat = members[0].gat
        self._sizes = [m.hidden_size for m in members]

    @property
    def hidden_size(self) -> int:
        return sum(self._sizes)

    def initial_hidden(self, batch_size: int) -> Tensor:
        return torch.cat([m.initial_hidden(batch_size) for m in self.members], dim=1)

    def forward(self, batch: PolicyBatch, hidden: Tensor, starts: Tensor) -> PolicyOutput:
        """One global step of every member from its own slice of ``hidden`` (B, ΣH)."""
        if hidden.ndim != 2 or hidden.shape[1] != self.hidden_size:
            raise ValueError(f"hidden: expected (B, {self.hidden_size}), got "
                             f"{tuple(hidden.shape)}")
        outs = [m(batch, h, starts) for m, h in
                zip(self.members, torch.split(hidden, self._sizes, dim=1), strict=True)]
        log_p = torch.stack([torch.log_softmax(o.logits, dim=-1) for o in outs]).mean(0)
        return PolicyOutput(torch.log_softmax(log_p, dim=-1),
                            torch.stack([o.value for o in outs]).mean(0),
                            torch.cat([o.hidden for o in outs], dim=1), outs[0].room_logits)

    def goal_grid(self, logits: Tensor) -> Tensor:
        g = self.goal_grid_size
        return torch.softmax(logits, dim=-1).reshape(-1, g, g)


def load_ensemble(paths: Sequence[str | os.PathLike[str]], policy: PolicyConfig,
                  reasoning: ReasoningConfig, grid: int) -> PolicyEnsemble:
    """A :class:`PolicyNetwork` per policy file in ``paths``, each loaded with
    :func:`~common.policy.ppo.load_policy` (errors name the file)."""
    from common.policy.ppo import load_policy

    members = []
    for path in paths:
        net = PolicyNetwork(policy, reasoning, grid)
        load_policy(path, net)
        members.append(net)
    return PolicyEnsemble(members)
