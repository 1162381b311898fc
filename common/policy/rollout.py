"""The rollout buffer of global steps and GAE (cleanrl's recurrent PPO layout).

A rollout is ``T`` global steps (one long-term goal decision each) of ``B`` environments.
Row ``t`` holds, per env: the observation s_t, ``starts[t]`` (1 when s_t is the first state of
an episode, i.e. the previous step ended one: the GRU state is zeroed before s_t), the action
a_t (goal-grid block index), its log-probability under the behaviour policy, V(s_t), the PoE
log prior of :mod:`common.policy.actions` (fixed per step), and the global-step reward r_t
(sum of the env-step rewards of Eq. 10 until the next decision). ``hidden0`` (B, H) is the GRU
state before row 0.

GAE (:func:`compute_gae`, Schulman et al. 2016)::

    δ_t = r_t + γ V(s_{t+1}) (1 − start_{t+1}) − V(s_t)
    A_t = δ_t + γ λ (1 − start_{t+1}) A_{t+1},   R_t = A_t + V(s_t)

with ``V(s_T)``/``start_T`` the value and start flag of the state after the rollout. An
episode cut by the step limit is treated as ended (no bootstrap), as cleanrl does.

Minibatches (:meth:`RolloutBuffer.minibatches`) split the ENVS, so every minibatch holds
whole T-step sequences and the GRU is re-run from ``hidden0`` exactly as during the rollout.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from common.policy.observation import PolicyBatch, PolicyObservation, collate

__all__ = ["Minibatch", "RolloutBuffer", "compute_gae"]


def compute_gae(rewards: Tensor, values: Tensor, starts: Tensor, next_value: Tensor,
                next_start: Tensor, gamma: float, lam: float) -> tuple[Tensor, Tensor]:
    """Advantages and returns (T, B) by GAE (module docstring). ``rewards``, ``values``,
    ``starts`` (T, B); ``next_value``, ``next_start`` (B,)."""
    if rewards.shape != values.shape or rewards.shape != starts.shape or rewards.ndim != 2:
        raise ValueError(f"rewards {tuple(rewards.shape)}, values {tuple(values.shape)}, "
                         f"starts {tuple(starts.shape)}: expected equal (T, B)")
    t_len, b = rewards.shape
    if next_value.shape != (b,) or next_start.shape != (b,):
        raise ValueError(f"next_value / next_start: expected ({b},)")
    adv = torch.zeros_like(rewards)
    last = torch.zeros(b, dtype=rewards.dtype)
    for t in reversed(range(t_len)):
        if t == t_len - 1:
            nonterminal = 1.0 - next_start.to(rewards.dtype)
            nxt = next_value
        else:
            nonterminal = 1.0 - starts[t + 1].to(rewards.dtype)
            nxt = values[t + 1]
        delta = rewards[t] + gamma * nxt * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv, adv + values


@dataclass(frozen=True, eq=False)
class Minibatch:
    """Whole sequences of ``b`` envs, flattened time-major (row ``t·b + k``)."""

    obs: PolicyBatch
    starts: Tensor  #: (T, b)
    hidden0: Tensor  #: (b, H)
    actions: Tensor  #: (T·b,)
    logprobs: Tensor  #: (T·b,)
    values: Tensor  #: (T·b,)
    advantages: Tensor  #: (T·b,)
    returns: Tensor  #: (T·b,)
    log_priors: Tensor  #: (T·b, G²)

    def to(self, device: torch.device | str) -> Minibatch:
        """The same minibatch on ``device`` (the learner's, ``services.learner_device``)."""
        return Minibatch(self.obs.to(device), *(getattr(self, k).to(device) for k in (
            "starts", "hidden0", "actions", "logprobs", "values", "advantages", "returns",
            "log_priors")))


class RolloutBuffer:
    """``num_steps`` × ``num_envs`` global steps (module docstring)."""

    def __init__(self, num_steps: int, num_envs: int, num_actions: int,
                 hidden_size: int) -> None:
        if num_steps < 1 or num_envs < 1 or num_actions < 1 or hidden_size < 1:
            raise ValueError("num_steps, num_envs, num_actions, hidden_size must be >= 1")
        self.num_steps, self.num_envs = num_steps, num_envs
        self.num_actions = num_actions
        shape = (num_steps, num_envs)
        self.obs: list[list[PolicyObservation]] = []
        self.starts = torch.zeros(shape)
        self.actions = torch.zeros(shape, dtype=torch.long)
        self.logprobs = torch.zeros(shape)
        self.values = torch.zeros(shape)
        self.rewards = torch.zeros(shape)
        self.log_priors = torch.zeros(num_steps, num_envs, num_actions)
        self.hidden0 = torch.zeros(num_envs, hidden_size)
        self.advantages: Tensor | None = None
        self.returns: Tensor | None = None

    @property
    def full(self) -> bool:
        return len(self.obs) == self.num_steps

    def reset(self, hidden0: Tensor) -> None:
        """Start a new rollout from GRU state ``hidden0`` (B, H)."""
        if tuple(hidden0.shape) != tuple(self.hidden0.shape):
            raise ValueError(f"hidden0: expected {tuple(self.hidden0.shape)}, got "
                             f"{tuple(hidden0.shape)}")
        self.hidden0 = hidden0.detach().clone()
        self.obs = []
        self.advantages = self.returns = None

    def add(self, obs: Sequence[PolicyObservation], starts: Tensor, actions: Tensor,
            logprobs: Tensor, values: Tensor, rewards: Tensor,
            log_priors: Tensor | None = None) -> None:
        """Append row t = the number of rows so far: B observations and (B,) tensors;
        ``log_priors`` (B, G²) (zeros when None: plain π_θ)."""
        t, b = len(self.obs), self.num_envs
        if t >= self.num_steps:
            raise ValueError(f"buffer full ({self.num_steps} steps); call reset()")
        if len(obs) != b:
            raise ValueError(f"obs: expected {b} observations (one per env), got {len(obs)}")
        for name, v in (("starts", starts), ("actions", actions), ("logprobs", logprobs),
                        ("values", values), ("rewards", rewards)):
            if tuple(v.shape) != (b,):
                raise ValueError(f"{name}: expected ({b},), got {tuple(v.shape)}")
        self.obs.append(list(obs))
        self.starts[t] = starts.detach().float()
        self.actions[t] = actions.detach().long()
        self.logprobs[t] = logprobs.detach().float()
        self.values[t] = values.detach().float()
        self.rewards[t] = rewards.detach().float()
        if log_priors is None:
            self.log_priors[t].zero_()
        else:
            if tuple(log_priors.shape) != (b, self.num_actions):
                raise ValueError(f"log_priors: expected ({b}, {self.num_actions}), got "
                                 f"{tuple(log_priors.shape)}")
            self.log_priors[t] = log_priors.detach().float()

    def finish(self, next_value: Tensor, next_start: Tensor, gamma: float,
               lam: float) -> tuple[Tensor, Tensor]:
        """GAE over the full buffer; stores and returns (advantages, returns) (T, B)."""
        if not self.full:
            raise ValueError(f"buffer holds {len(self.obs)} of {self.num_steps} steps")
        self.advantages, self.returns = compute_gae(
            self.rewards, self.values, self.starts, next_value.detach().float(),
            next_start.detach().float(), gamma, lam)
        return self.advantages, self.returns

    def minibatch(self, envs: Sequence[int]) -> Minibatch:
        """The whole sequences of ``envs`` (after :meth:`finish`)."""
        if self.advantages is None or self.returns is None:
            raise ValueError("call finish() before taking minibatches")
        idx = torch.as_tensor(list(envs), dtype=torch.long)
        obs = collate([self.obs[t][int(e)] for t in range(self.num_steps) for e in idx])

        def flat(x: Tensor) -> Tensor:
            return x[:, idx].reshape(-1, *x.shape[2:])

        return Minibatch(obs, self.starts[:, idx], self.hidden0[idx], flat(self.actions),
                         flat(self.logprobs), flat(self.values), flat(self.advantages),
                         flat(self.returns), flat(self.log_priors))

    def minibatches(self, num_minibatches: int,
                    generator: torch.Generator | None = None) -> Iterator[Minibatch]:
        """A random partition of the envs into ``num_minibatches`` equal groups."""
        if num_minibatches < 1 or self.num_envs % num_minibatches:
            raise ValueError(f"num_minibatches ({num_minibatches}) must divide num_envs "
                             f"({self.num_envs})")
        perm = torch.randperm(self.num_envs, generator=generator)
        size = self.num_envs // num_minibatches
        for k in range(num_minibatches):
            yield self.minibatch(perm[k * size:(k + 1) * size].tolist())
