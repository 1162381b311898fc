"""``ssag-ppo``: the full SSAG agent whose long-term goals come from the PPO policy (§3.4).

At every long-term-goal decision of :class:`~common.agents.modular.ModularAgent` (graph
rebuild every ``graph_interval`` steps, goal reached, goal unreachable) the policy network
(:class:`common.policy.network.PolicyNetwork`: CNN map stream + GAT graph stream + goal/pose
embeddings + GRU) scores the G×G goal grid; the PoE experts of Eq. (11)–(13) (semantic heatmap
from the network's own GAT fused with the prior by Eq. 8, frontier mask) refine it into the
action distribution :func:`common.policy.actions.action_distribution` (logits + log w), from
which a block is sampled (training) or taken greedily (evaluation; ties go to the block whose
centre is nearest the agent, as :func:`~common.goals.poe.poe_goal` breaks them, so a uniform
π_θ picks what ``ssag`` picks) and turned into a map goal.
Goal detection, look-before-STOP and the FMM planner are the modular agent's.

With ``PolicyConfig.decide_at_interval`` (default) the policy decides once per long-term-goal
interval (when the room graph is rebuilt, every ``graph_interval`` steps, and at the start); a
goal reached or found unreachable in between is replaced by the nearest frontier cell, which is
not a decision.

For training (``record=True``) each decision is kept as a :class:`Decision` with the state
(with ``PolicyConfig.privileged_critic`` also the critic's privileged inputs, from the env's
``info``), action, log-probability, value, expert log-prior, GRU state before it and the
episode-start flag; the reward of Eq. (9)–(10) accumulated until the next decision
(:class:`common.policy.reward.PerceptionReward`, fed from the env's ``info`` through
``act(..., info=info)`` — the actor's privileged training signal, never the agent's input) is
attached when the interval closes, and :meth:`finish` closes the last one at the episode end.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
import torch

from common.agents.agent import Truth
from common.agents.modular import IntervalDecisionAgent
from common.agents.room_types import NetworkRoomTypes
from common.config import SSAGConfig
from common.goals.checks import agent_cell
from common.goals.poe import GoalSelection
from common.policy.actions import (
    action_distribution,
    block_goal_cell,
    expert_log_prior,
    greedy_block,
)
from common.policy.network import PolicyNetwork
from common.policy.observation import (
    PolicyObservation,
    collate,
    critic_features,
    observation_from_perception,
)
from common.policy.reward import PerceptionReward
from common.ssag.cooccurrence import Cooccurrence
from common.world.sim.actions import Action


@dataclass(frozen=True, eq=False)
class DecisionState:
    """What the last policy decision saw (for the warm start's collector,
    :mod:`common.policy.pretrain_data`)."""

    obs: PolicyObservation
    selection: GoalSelection
    log_prior: np.ndarray  #: float32 (G²,)
    retired: np.ndarray | None  #: the retired cells counted as explored (``also_explored``)
    action: int


@dataclass
class Decision:
    """One global step of the policy (one PPO transition)."""

    obs: PolicyObservation
    action: int
    log_prob: float
    value: float
    log_prior: np.ndarray  #: float32 (G²,)
    hidden: np.ndarray  #: float32 (H,) GRU state BEFORE this decision
    start: bool  #: first decision of an episode
    pose: tuple[float, float, float]  #: estimated map-frame pose (x, y, yaw)
    reward: float = 0.0
    done: bool = False


class PolicyAgent(IntervalDecisionAgent):
    """Modular agent whose long-term goals are PPO policy decisions (module docstring)."""

    name: ClassVar[str] = "ssag-ppo"

    def __init__(self, config: SSAGConfig, cooccurrence: Cooccurrence,
                 network: PolicyNetwork | None = None, seed: int = 0, sample: bool = True,
                 record: bool = False) -> None:
        # the PoE experts pooled as the policy was trained (PolicyConfig.expert_pooling)
        config = config.model_copy(update={"goals": config.goals.model_copy(
            update={"pooling": config.policy.expert_pooling})})
        g = config.goals.goal_grid_size
        self.network = network or PolicyNetwork(config.policy, config.reasoning, g)
        self.network.eval()
        super().__init__(config, cooccurrence, "poe", NetworkRoomTypes(self.network), seed=seed)
        self.sample = bool(sample)
        self.record = bool(record)
        self.decisions: list[Decision] = []
        self._open: Decision | None = None
        self.hidden = self.network.initial_hidden(1)
        self._torch_rng = torch.Generator().manual_seed(int(seed))
        self.last_decision: DecisionState | None = None
        self._info: Mapping[str, Any] | None = None
        self.reward: PerceptionReward | None = None

    # ---- episode -----------------------------------------------------------------------

    def reset(self, obs: Mapping[str, Any], truth: Truth | None,
              info: Mapping[str, Any] | None = None) -> None:
        self._info = info  # before the modular reset, which may already decide
        super().reset(obs, truth)
        self.hidden = self.network.initial_hidden(1)
        self._episode_start = True
        self._open = None
        if self.record:
            if info is None:
                raise ValueError("a recording PolicyAgent needs the reset info (rewards)")
            self.reward = PerceptionReward(self.config.reward, self.perception, self.goal)
            self.reward.reset(dict(info))

    def act(self, obs: Mapping[str, Any], truth: Truth | None, collided: bool,
            info: Mapping[str, Any] | None = None) -> Action:
        self._info = info
        return super().act(obs, truth, collided)

    def _after_perception(self) -> None:
        if self.record and self.reward is not None and self._info is not None and self.steps:
            self.reward.step(dict(self._info))

    def finish(self, info: Mapping[str, Any], success: bool) -> None:
        """Close the episode: the last step's reward (with success) goes to the open decision,
        which becomes ``done``."""
        if not self.record or self.reward is None:
            return
        self.reward.step(dict(info), success=success)
        self._close(done=True)

    def _critic_features(self) -> np.ndarray:
        """The privileged critic inputs of this decision from the env's latest ``info``
        (training only: ``PolicyConfig.privileged_critic``)."""
        info = self._info
        if info is None or "distance_to_success" not in info or "steps" not in info:
            raise ValueError("a privileged critic needs the env info (distance_to_success, "
                             "steps) at every decision: pass info= to act()")
        return critic_features(float(info["distance_to_success"]), int(info["steps"]),
                               self.config.env.task.max_steps)

    def _close(self, done: bool) -> None:
        if self._open is not None and self.reward is not None:
            self._open.reward = float(self.reward.take().total)
            self._open.done = done
            self.decisions.append(self._open)
            self._open = None

    def set_state_dict(self, state: Mapping[str, torch.Tensor]) -> None:
        self.network.load_state_dict(dict(state))
        self.network.eval()

    # ---- the decision --------------------------------------------------------------------

    def _decide(self, truth: Truth | None) -> tuple[int, int] | None:
        """One policy decision (a PPO transition): PoE experts, π_θ, sample, goal cell."""
        per = self.perception
        grid = per.map.grid
        pose = per.map.pose
        retired = self._retired_explored()
        sel = self._poe_selection(truth)
        pobs = observation_from_perception(per, self.goal, self.config.policy)
        if self.record and self.config.policy.privileged_critic:
            pobs = replace(pobs, critic=self._critic_features())
        start = self._episode_start
        self._episode_start = False
        if start and self.reward is not None:
            self.reward.take()  # the start's look-around (goals.look_around_turns) is no decision's
        hidden_before = self.hidden[0].numpy().copy()
        log_prior = expert_log_prior(sel, self.config.goals.eps, self.config.policy)
        with torch.no_grad():
            out = self.network(collate([pobs]), self.hidden,
                               torch.tensor([1.0 if start else 0.0]))
            dist = action_distribution(out.logits, torch.from_numpy(log_prior)[None])
            if self.sample:
                a = int(torch.multinomial(dist.probs[0], 1, generator=self._torch_rng))
            else:
                a = greedy_block(dist.probs[0].numpy(), sel.edges,
                                 agent_cell(pose, self.res, grid.shape[1]))
            logp = float(dist.log_prob(torch.tensor([a]))[0])
        self.hidden = out.hidden
        self.last_decision = DecisionState(pobs, sel, log_prior, retired, a)
        if self.record:
            self._close(done=False)
            self._open = Decision(pobs, a, logp, float(out.value[0]), log_prior, hidden_before,
                                  start, (pose.x, pose.y, pose.yaw))
        cell, _ = block_goal_cell(grid, sel, a, pose, self.res, self.config.goals, retired,
                                  self.planner.visited)
        return cell if cell is not None else self._random_cell(grid.shape[1], pose)
