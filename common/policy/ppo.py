"""PPO (§4.2) with every step visible, after cleanrl's ``ppo_atari_lstm.py``, plus the
room-type cross-entropy of the reasoner (§3.2.4) as an auxiliary loss.

One :meth:`PPOTrainer.update` on a finished :class:`~common.policy.rollout.RolloutBuffer`:

1. for each of ``epochs`` (4) epochs, shuffle the envs into ``num_minibatches`` groups;
2. per minibatch, re-run the network over the whole sequences from ``hidden0``
   (:meth:`PolicyNetwork.forward_sequence`), build the behaviour distribution
   ``Categorical(logits + log_prior)`` (:func:`~common.policy.actions.action_distribution`);
3. :func:`ppo_loss`: ratio ``ρ = exp(log π_new(a) − log π_old(a))``; advantages normalised per
   minibatch; policy loss ``mean(max(−A ρ, −A clip(ρ, 1 − ε, 1 + ε)))``; value loss
   ``½ mean(max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²))`` (clipped with
   ``clip_value``, else ``½ mean((V − R)²)``); entropy bonus; auxiliary
   :func:`room_type_loss`; ``loss = pg − c_ent H + c_v L_V + c_aux L_aux``;
4. Adam step after clipping the global gradient norm to ``max_grad_norm``, at
   :meth:`PPOTrainer.learning_rate` (constant, §4.2, or linearly annealed);
5. optional early stop of the epochs when the approximate KL exceeds ``target_kl``.

Critic warm-up (``critic_warmup_updates``, PIRLNav's practice when fine-tuning a supervised
warm start, NOTES.md): the first updates minimise the value loss alone and step only the
critic head (and the privileged critic term, ``PolicyConfig.privileged_critic``), so a random
critic's advantages never move the warm-started actor (or the trunk it shares); ``warmup`` is
1 in those updates' results.

The network runs with dropout OFF (``eval()``) while updating, as it does while acting, so
the ratio compares one function of θ (it is exactly 1 before the first step). Returns the last
minibatch's losses and the epoch means of KL / clip fraction, plus the explained variance.

:func:`save_policy` / :func:`load_policy` store tensors and plain numbers only and load with
``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from common.config import PPOConfig
from common.policy.actions import action_distribution
from common.policy.network import PolicyNetwork
from common.policy.rollout import RolloutBuffer

#: Version of the policy file layout; bump when the network or the file changes meaning.
POLICY_FORMAT = "ssag.policy/1"
#: parameter-name prefixes used only in training (the privileged critic term)
TRAINING_ONLY = ("critic_privileged.",)

__all__ = ["POLICY_FORMAT", "PPOTrainer", "explained_variance", "load_policy", "ppo_loss",
           "room_type_loss", "save_policy"]


def room_type_loss(room_logits: Tensor | None, labels: Tensor) -> Tensor:
    """Mean cross-entropy of node room-type logits (N, 7) against labels (N,), ``-1`` ignored;
    0 when no node is labelled (or there is no graph stream)."""
    if room_logits is None or labels.numel() == 0 or not bool((labels >= 0).any()):
        device = labels.device if room_logits is None else room_logits.device
        return torch.zeros((), device=device)
    return F.cross_entropy(room_logits, labels, ignore_index=-1)


def explained_variance(values: Tensor, returns: Tensor) -> float:
    """``1 − Var(R − V) / Var(R)`` (nan when Var(R) = 0)."""
    var = float(returns.var(unbiased=False))
    if var == 0.0:
        return float("nan")
    return 1.0 - float((returns - values).var(unbiased=False)) / var


def ppo_loss(new_logprob: Tensor, old_logprob: Tensor, advantages: Tensor, new_value: Tensor,
             old_value: Tensor, returns: Tensor, entropy: Tensor, config: PPOConfig,
             aux: Tensor | None = None) -> dict[str, Tensor]:
    """Step 3 of the module docstring on flat (M,) tensors; returns ``loss``, ``policy``,
    ``value``, ``entropy``, ``aux`` and the no-grad ``approx_kl``, ``old_approx_kl``,
    ``clipfrac``."""
    logratio = new_logprob - old_logprob
    ratio = logratio.exp()
    with torch.no_grad():
        old_approx_kl = (-logratio).mean()
        approx_kl = ((ratio - 1.0) - logratio).mean()
        clipfrac = ((ratio - 1.0).abs() > config.clip_coef).float().mean()
    adv = advantages
    if config.normalize_advantages and adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    pg1 = -adv * ratio
    pg2 = -adv * torch.clamp(ratio, 1.0 - config.clip_coef, 1.0 + config.clip_coef)
    pg_loss = torch.max(pg1, pg2).mean()
    if config.clip_value:
        v_unclipped = (new_value - returns) ** 2
        v_clipped = old_value + torch.clamp(new_value - old_value, -config.clip_coef,
                                            config.clip_coef)
        v_loss = 0.5 * torch.max(v_unclipped, (v_clipped - returns) ** 2).mean()
    else:
        v_loss = 0.5 * ((new_value - returns) ** 2).mean()
    ent = entropy.mean()
    aux_loss = torch.zeros((), device=ent.device) if aux is None else aux
    loss = pg_loss - config.entropy_coef * ent + config.value_coef * v_loss \
        + config.aux_coef * aux_loss
    return {"loss": loss, "policy": pg_loss, "value": v_loss, "entropy": ent, "aux": aux_loss,
            "approx_kl": approx_kl, "old_approx_kl": old_approx_kl, "clipfrac": clipfrac}


class PPOTrainer:
    """Adam + :func:`ppo_loss` over a :class:`RolloutBuffer` (module docstring)."""

    def __init__(self, model: PolicyNetwork, config: PPOConfig, seed: int = 0,
                 device: torch.device | str = "cpu") -> None:
        """``device``: where ``model`` lives; each minibatch is moved there (the rollout
        buffer and the shuffling generator stay on the CPU)."""
        self.model = model
        self.config = config
        self.device = torch.device(device)
        self.optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, eps=config.adam_eps)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.updates = 0

    def learning_rate(self) -> float:
        """Adam's rate for the next update: ``lr``, or with ``anneal_updates`` N > 0 (cleanrl's
        linear annealing) ``lr · max(0, 1 − u/N)`` for the update after ``u`` done (resumed
        runs go on from their counter; the critic warm-up's updates count too)."""
        cfg = self.config
        if cfg.anneal_updates == 0:
            return cfg.lr
        return cfg.lr * max(0.0, 1.0 - self.updates / cfg.anneal_updates)

    def update(self, buffer: RolloutBuffer) -> dict[str, float]:
        """One PPO update (module docstring); ``buffer.finish`` must have run."""
        cfg, model = self.config, self.model
        model.eval()  # dropout off: the same function as while acting
        kls: list[float] = []
        clipfracs: list[float] = []
        stats: dict[str, Tensor] = {}
        epochs_run = 0
        warmup = self.updates < cfg.critic_warmup_updates
        lr = self.learning_rate()
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        critic = {id(p) for p in model.critic.parameters()}
        if model.critic_privileged is not None:
            critic |= {id(p) for p in model.critic_privileged.parameters()}
        for _ in range(cfg.epochs):
            epochs_run += 1
            for mb in buffer.minibatches(cfg.num_minibatches, self.generator):
                if self.device.type != "cpu":
                    mb = mb.to(self.device)
                out = model.forward_sequence(mb.obs, mb.hidden0, mb.starts)
                dist = action_distribution(out.logits, mb.log_priors)
                aux = room_type_loss(out.room_logits, mb.obs.graph.y)
                stats = ppo_loss(dist.log_prob(mb.actions), mb.logprobs, mb.advantages,
                                 out.value, mb.values, mb.returns, dist.entropy(), cfg, aux)
                self.optimizer.zero_grad()
                if warmup:
                    (cfg.value_coef * stats["value"]).backward()
                    for p in model.parameters():
                        if id(p) not in critic:
                            p.grad = None  # Adam skips it: actor and trunk stay as they are
                else:
                    stats["loss"].backward()
                grad_norm = nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                kls.append(float(stats["approx_kl"]))
                clipfracs.append(float(stats["clipfrac"]))
                stats["grad_norm"] = grad_norm.detach()
            if cfg.target_kl is not None and kls[-1] > cfg.target_kl:
                break
        self.updates += 1
        assert buffer.returns is not None
        result = {k: float(v.detach()) for k, v in stats.items()}
        result.update(approx_kl_mean=sum(kls) / len(kls),
                      clipfrac_mean=sum(clipfracs) / len(clipfracs), epochs=float(epochs_run),
                      warmup=float(warmup), lr=lr,
                      explained_variance=explained_variance(buffer.values.flatten(),
                                                            buffer.returns.flatten()))
        return result


def save_policy(path: str | os.PathLike[str], model: nn.Module,
                optimizer: torch.optim.Optimizer | None = None,
                counters: dict[str, int | float] | None = None, half: bool = False,
                expert_pooling: str | None = None) -> None:
    """Write ``{"format": POLICY_FORMAT, "model": state_dict, "optimizer": state_dict | None,
    "counters": {...}, "expert_pooling": str | None}`` atomically and durably (temp file,
    fsync, rename, fsync of the folder): after a crash the file is the old one or the new one,
    never torn; tensors, plain numbers and strings only. ``half`` stores floating weights as
    float16 (the packaged files: half the size; loading casts them back to the model's dtype).
    ``expert_pooling``: the ``PolicyConfig.expert_pooling`` the policy was trained against
    (π_θ learns around the PoE experts it is multiplied with), checked by :func:`load_policy`."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)

    def tensor(v: Tensor) -> Tensor:
        v = v.detach().cpu()
        return v.half() if half and v.is_floating_point() else v

    payload: dict[str, Any] = {
        "format": POLICY_FORMAT,
        "model": {k: tensor(v) for k, v in model.state_dict().items()},
        "optimizer": None if optimizer is None else optimizer.state_dict(),
        "counters": dict(counters or {}),
        "expert_pooling": expert_pooling,
    }
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=p.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())  # the bytes are on disk before the name points at them
        os.chmod(tmp, 0o644)  # mkstemp makes 0600
        os.replace(tmp, p)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    try:  # and the rename itself survives a crash
        dfd = os.open(p.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def load_policy(path: str | os.PathLike[str], model: nn.Module,
                optimizer: torch.optim.Optimizer | None = None,
                expert_pooling: str | None = None) -> dict[str, int | float]:
    """Load :func:`save_policy`'s file with ``weights_only=True`` into ``model`` (and the
    optimizer when given and stored); returns the counters. Errors name the file.

    ``expert_pooling``: the pooling the caller will play or train the policy with; a file that
    records another (:func:`save_policy`) is refused, naming both (a file without the record,
    such as the packaged ones made before it, loads whatever is given).

    The privileged critic term (``TRAINING_ONLY`` parameters, ``PolicyConfig.
    privileged_critic``) is the one part allowed to differ: a file without it (a warm start)
    leaves the model's own initialisation, and a file with it loads into a model without it
    (acting never uses the critic's privileged inputs)."""
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as e:
        raise ValueError(f"policy checkpoint {path}: cannot load ({e})") from e
    if not isinstance(payload, dict) or "model" not in payload:
        raise ValueError(f"policy checkpoint {path}: not a policy checkpoint")
    if payload.get("format") != POLICY_FORMAT:
        raise ValueError(f"policy checkpoint {path}: format {payload.get('format')!r}, expected "
                         f"{POLICY_FORMAT!r} (written by another code version)")
    trained = payload.get("expert_pooling")
    if expert_pooling is not None and trained is not None and trained != expert_pooling:
        raise ValueError(f"policy checkpoint {path}: trained against PoE experts pooled by "
                         f"{trained!r}, this config pools by {expert_pooling!r}: --set "
                         f"policy.expert_pooling={trained}")
    grid = getattr(model, "num_actions", None)
    actor = payload["model"].get("actor.bias")
    if grid is not None and isinstance(actor, Tensor) and actor.shape != (grid,):
        raise ValueError(f"policy checkpoint {path}: trained for {actor.shape[0]} goal blocks, "
                         f"the model has {grid} (goals.goal_grid_size² differs)")
    state = dict(payload["model"])
    own = model.state_dict()
    for k in [k for k in state if k.startswith(TRAINING_ONLY) and k not in own]:
        del state[k]  # a privileged critic's term, for a model that acts without one
    for k in own:
        if k.startswith(TRAINING_ONLY) and k not in state:
            state[k] = own[k]  # a file from a plain critic: the term keeps its zero start
    try:
        model.load_state_dict(state)
    except RuntimeError as e:
        raise ValueError(f"policy checkpoint {path}: weights do not fit the model ({e})") from e
    if optimizer is not None and payload.get("optimizer") is not None:
        optimizer.load_state_dict(payload["optimizer"])
    return dict(payload.get("counters") or {})
