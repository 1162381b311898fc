"""The supervised warm start of π_θ from privileged labels (PONI / PIRLNav style, NOTES.md).

Data: :mod:`common.policy.pretrain_data` (decision states of TRAIN-split episodes, in episode
order). Target per state: :func:`common.policy.labels.target_distribution`
(``PretrainConfig.target``). The network is :class:`~common.policy.network.PolicyNetwork`; its
graph stream starts from the packaged reasoner and stays frozen (``freeze_gat``), so the PoE
semantic expert it feeds is the ``ssag`` agent's.

Loss (:func:`sequence_loss`): the GRU runs over each episode's decision states in order from a
zero state, as the agent runs it (an extra state between decisions is one GRU step from the
hidden state after the decisions before it, :func:`sequence_logits`); per state the
cross-entropy ``−Σ_b q_b log P(b)`` of the target q
against

* ``objective = "behaviour"``: the distribution the agent draws from, ``softmax(logits +
  log w)`` with the PoE experts of Eq. (11) (``use_poe``), unselectable blocks masked;
* ``objective = "policy"``: π_θ alone (masked), later multiplied with the experts when acting.

Augmentation (``augment``): each batch is seen under one of the 8 symmetries of the square
(:func:`~common.policy.square_symmetries.dihedral`): maps, pose, PoE log weights and targets
alike (the map and the goal grid share the 480-cell frame, 20 cells per block); room-graph
features are left as they are.

Model choice (:func:`evaluate`): on the states of held-out TRAIN scenes (``holdout``), the
receding-horizon regret (m, :func:`common.policy.labels.regret` with ``interval_distance``:
how much farther from the goal than an oracle's choice the agent is after one interval)
of the block the greedy agent would take
(argmax of the behaviour distribution, ties to the block nearest the agent, as ``ssag-ppo``
acts), its mean and the share within 0.5 m of an oracle's choice; the epoch with the lowest
mean regret is kept. The uniform π_θ (the ``ssag`` agent's PoE choice) is the baseline.

How much of the target is learnable shows in nats (:func:`cross_entropy`, reported per epoch
as ``holdout_ce_nats``): the held-out cross-entropy of the objective's distribution against
the target, between the target's own entropy (``target_entropy_nats``: a perfect prediction)
and the uniform choice among selectable blocks (``ce_uniform_selectable_nats``), both in the
baseline with the uniform π_θ under the objective (``ce_nats``).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch_geometric.data import Batch, Data
from tqdm import tqdm

from common.config import PretrainConfig, SSAGConfig
from common.goals.poe import block_edges
from common.policy.actions import MASKED_LOGIT, greedy_block
from common.policy.labels import regret, target_distribution
from common.policy.network import PolicyNetwork
from common.policy.observation import PolicyBatch
from common.policy.pretrain_data import DecisionSet
from common.policy.square_symmetries import dihedral, dihedral_pose

__all__ = ["HIT_METRES", "PretrainHistory", "cross_entropy",
           "evaluate", "fit", "holdout_split", "log_priors", "logit_chunks", "regret_summary",
           "sequence_logits", "sequence_loss", "state_batch", "targets"]

#: A greedy pick within this many metres of an oracle's counts as a hit.
HIT_METRES = 0.5
#: Regret (m) counted in the mean for a pick whose cell is on no true path (``off_path``).
UNREACHABLE_REGRET = 10.0


def state_batch(ds: DecisionSet, idx: np.ndarray) -> PolicyBatch:
    """The :class:`PolicyBatch` of states ``idx`` (in that order)."""
    graphs = []
    for i in idx:
        g = ds.graph(int(i))
        graphs.append(Data(x=torch.from_numpy(np.ascontiguousarray(g["x"])),
                           edge_index=torch.from_numpy(np.ascontiguousarray(g["edge_index"])),
                           edge_attr=torch.from_numpy(np.ascontiguousarray(g["edge_attr"])),
                           num_nodes=len(g["x"])))
    return PolicyBatch(torch.from_numpy(ds.maps[idx]), torch.from_numpy(ds.goal[idx]),
                       torch.from_numpy(ds.pose[idx].astype(np.float32)),
                       Batch.from_data_list(graphs))


def log_priors(ds: DecisionSet, idx: np.ndarray, use_poe: bool) -> Tensor:
    """(n, G²) ``log w`` of the PoE experts (``use_poe``) or 0, unselectable blocks at
    :data:`MASKED_LOGIT` (as :func:`common.policy.actions.expert_log_prior` when acting)."""
    sel = torch.from_numpy(ds.selectable[idx])
    w = torch.from_numpy(ds.log_w[idx].astype(np.float32)) if use_poe else torch.zeros(sel.shape)
    # a state without any selectable block is unmasked when acting too
    any_sel = sel.any(dim=1, keepdim=True)
    return torch.where(sel | ~any_sel, w, torch.full_like(w, MASKED_LOGIT))


def targets(ds: DecisionSet, cfg: PretrainConfig) -> tuple[np.ndarray, np.ndarray]:
    """``q`` (N, G²) float32 targets restricted to selectable blocks and ``valid`` (N,) (a
    state with no finite-cost block has no target)."""
    n, a = ds.selectable.shape
    q = np.zeros((n, a), dtype=np.float32)
    valid = np.zeros(n, dtype=bool)
    da, dg = ds.d_agent.astype(np.float32), ds.d_goal.astype(np.float32)
    for i in range(n):
        t = target_distribution(cfg.target, np.where(ds.selectable[i], da[i], np.inf), dg[i],
                                cfg.tau, cfg.potential_horizon, cfg.potential_tau,
                                cfg.interval_distance)
        if t is not None:
            q[i], valid[i] = t, True
    return q, valid


def holdout_split(ds: DecisionSet, share: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Episode sequences split by SCENE: a scene is held out when the first 8 hex digits of
    sha256(name), over 16⁸, fall below ``share``."""
    train, held = [], []
    for seq in ds.sequences():
        name = str(ds.scene[seq[0]])
        u = int(hashlib.sha256(name.encode()).hexdigest()[:8], 16) / 16 ** 8
        (held if u < share else train).append(seq)
    return train, held


def _augmented(batch: PolicyBatch, transform: tuple[bool, bool, bool] | None) -> PolicyBatch:
    if transform is None or not any(transform):
        return batch
    return PolicyBatch(dihedral(batch.maps, transform).contiguous(), batch.goal,
                       dihedral_pose(batch.pose, transform), batch.graph)


def _grid_rows(a: Tensor, g: int, transform: tuple[bool, bool, bool] | None) -> Tensor:
    if transform is None or not any(transform):
        return a
    return dihedral(a.reshape(-1, g, g), transform).reshape(-1, g * g)


def _slots(ds: DecisionSet, seqs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per state of ``seqs`` (concatenated): its sequence ``k``, the number ``t`` of decision
    states before it in its sequence, and whether it is a decision."""
    ks, ts, dec = [], [], []
    for k, s in enumerate(seqs):
        d = ds.decision[s]
        before = np.concatenate([[0], np.cumsum(d)[:-1]]).astype(np.int64)
        ks.append(np.full(len(s), k, dtype=np.int64))
        ts.append(before)
        dec.append(d)
    return np.concatenate(ks), np.concatenate(ts), np.concatenate(dec).astype(bool)


def sequence_logits(net: PolicyNetwork, ds: DecisionSet, seqs: list[np.ndarray],
                    transform: tuple[bool, bool, bool] | None = None
                    ) -> tuple[Tensor, np.ndarray]:
    """Actor logits (n, G²) of every state of ``seqs`` (concatenated in order) and the state
    indices. The GRU runs along each sequence's DECISION states from zero, as the agent runs
    it; an extra state (``decision`` false: what the policy would decide there) is one GRU
    step from the hidden state after the decisions before it. ``transform``: the states'
    maps and poses under that :func:`dihedral` symmetry (logits then refer to the
    transformed grid)."""
    flat = np.concatenate(seqs)
    batch = _augmented(state_batch(ds, flat), transform)
    x, _ = net.encode(batch)
    kk, tt, dec = _slots(ds, seqs)
    b = len(seqs)
    t_max = int(tt[dec].max()) + 1 if dec.any() else 0
    rows_d = torch.from_numpy(np.flatnonzero(dec))
    td, kd = torch.from_numpy(tt[dec]), torch.from_numpy(kk[dec])
    grid = x.new_zeros(t_max, b, x.shape[1]).index_put((td, kd), x[rows_d])
    h = net.initial_hidden(b)
    after = [h]  # after[t]: the hidden state after t decisions
    for t in range(t_max):
        h = net.gru(grid[t], h)
        after.append(h)
    states = torch.stack(after)
    hidden = x.new_zeros(len(flat), net.hidden_size)
    hidden = hidden.index_put((rows_d,), states[td + 1, kd])
    if not dec.all():
        rows_e = torch.from_numpy(np.flatnonzero(~dec))
        before = states[torch.from_numpy(tt[~dec]), torch.from_numpy(kk[~dec])]
        hidden = hidden.index_put((rows_e,), net.gru(x[rows_e], before))
    logits = net.actor(hidden)
    block = net.block_logits(batch)
    return (logits if block is None else logits + block), flat


def _state_ce(scores: Tensor, qt: Tensor) -> Tensor:
    """Per-state ``−Σ_b q_b log softmax(scores)_b`` (blocks without target mass ignored)."""
    logp = torch.log_softmax(scores, dim=1)
    return -(qt * torch.where(qt > 0, logp, torch.zeros_like(logp))).sum(dim=1)


def sequence_loss(net: PolicyNetwork, ds: DecisionSet, seqs: list[np.ndarray], q: np.ndarray,
                  valid: np.ndarray, behaviour: bool, use_poe: bool,
                  transform: tuple[bool, bool, bool] | None = None) -> Tensor:
    """Mean cross-entropy over the valid states of ``seqs`` (module docstring), with maps,
    poses, priors and targets under the symmetry ``transform`` (data augmentation)."""
    logits, flat = sequence_logits(net, ds, seqs, transform)
    g = ds.grid_size
    prior = _grid_rows(log_priors(ds, flat, use_poe and behaviour), g, transform)
    qt = _grid_rows(torch.from_numpy(q[flat]), g, transform)
    ce = _state_ce(logits + prior, qt)
    v = torch.from_numpy(valid[flat])
    return ce[v].mean() if bool(v.any()) else ce.sum() * 0.0


def _greedy_regrets(ds: DecisionSet, flat: np.ndarray, logits: Tensor | None,
                    use_poe: bool, map_size: int, interval: float) -> list[tuple[float, float]]:
    prior = log_priors(ds, flat, use_poe)
    scores = prior if logits is None else logits + prior
    probs = torch.softmax(scores, dim=1).numpy()
    edges = block_edges(map_size, ds.grid_size)
    da, dg = ds.d_agent.astype(np.float32), ds.d_goal.astype(np.float32)
    out = []
    for row, i in enumerate(flat):
        b = greedy_block(probs[row], edges, tuple(ds.cell[i]))
        r = regret(b, da[i], dg[i], interval)
        if not math.isnan(r):
            out.append((r, regret(b, da[i], dg[i])))
    return out


def regret_summary(pairs: list[tuple[float, float]]) -> dict[str, float]:
    """Mean (an off-path pick counted as :data:`UNREACHABLE_REGRET`), median and hit rate of
    ``(horizon regret, detour regret)`` pairs, and their share off every true path."""
    if not pairs:
        return {"regret_m": math.nan, "states": 0}
    r, detour = np.asarray(pairs, dtype=np.float64).T
    finite = np.isfinite(r)
    return {"regret_m": float(np.mean(np.where(finite, r, UNREACHABLE_REGRET))),
            "off_path": float(np.mean(~finite)),
            "regret_median_m": float(np.median(r)),
            "hit": float(np.mean(r <= HIT_METRES)),
            "detour_regret_m": float(np.mean(np.where(finite, detour, UNREACHABLE_REGRET))),
            "states": int(len(r))}


Chunks = list[tuple[Tensor, np.ndarray]]


@torch.no_grad()
def logit_chunks(net: PolicyNetwork | None, ds: DecisionSet, seqs: list[np.ndarray],
                 batch: int = 16) -> Chunks:
    """``(logits, flat state indices)`` of ``net`` over ``seqs``, ``batch`` sequences at a time
    (``net`` None: zero logits, a uniform π_θ): one forward pass that :func:`evaluate` and
    :func:`cross_entropy` can share."""
    out = []
    for k in range(0, len(seqs), batch):
        part = seqs[k:k + batch]
        if net is None:
            flat = np.concatenate(part)
            out.append((torch.zeros((len(flat), ds.selectable.shape[1])), flat))
        else:
            out.append(sequence_logits(net, ds, part))
    return out


def evaluate(net: PolicyNetwork | None, ds: DecisionSet, seqs: list[np.ndarray],
             use_poe: bool, map_size: int, interval: float,
             batch: int = 16, chunks: Chunks | None = None) -> dict[str, float]:
    """Greedy regret of ``net`` (None: a uniform π_θ) on ``seqs`` (module docstring):
    ``regret_m`` with the horizon ``interval`` (the one that chooses the epoch),
    ``detour_regret_m`` without; an infinite regret (a block off every true path, share
    ``off_path``) counts as :data:`UNREACHABLE_REGRET` in the means. ``chunks``: the
    :func:`logit_chunks` of the same ``net`` and ``seqs``, when already computed."""
    pairs: list[tuple[float, float]] = []
    for logits, flat in chunks if chunks is not None else logit_chunks(net, ds, seqs, batch):
        pairs += _greedy_regrets(ds, flat, logits, use_poe, map_size, interval)
    return regret_summary(pairs)


def cross_entropy(net: PolicyNetwork | None, ds: DecisionSet, seqs: list[np.ndarray],
                  q: np.ndarray, valid: np.ndarray, use_poe: bool,
                  batch: int = 16, chunks: Chunks | None = None) -> dict[str, float]:
    """Mean cross-entropy (nats) over the valid states of ``seqs`` of the distribution
    ``softmax(logits + log w)`` (``use_poe``; else π_θ alone, masked) against the target
    ``q`` (``ce_nats``; ``net`` None: a uniform π_θ), and its two bounds: the target's own
    entropy (``target_entropy_nats``) and the uniform choice among selectable blocks
    (``ce_uniform_selectable_nats``). ``chunks`` as :func:`evaluate`."""
    ce, uniform, entropy = [], [], []
    for logits, flat in chunks if chunks is not None else logit_chunks(net, ds, seqs, batch):
        v = torch.from_numpy(valid[flat])
        qt = torch.from_numpy(q[flat])
        ce.append(_state_ce(logits + log_priors(ds, flat, use_poe), qt)[v])
        uniform.append(_state_ce(log_priors(ds, flat, False), qt)[v])
        entropy.append(-(qt * torch.log(torch.where(qt > 0, qt, torch.ones_like(qt))))
                       .sum(dim=1)[v])
    if not ce or not int(sum(len(c) for c in ce)):
        return {"ce_nats": math.nan, "target_entropy_nats": math.nan,
                "ce_uniform_selectable_nats": math.nan}
    return {"ce_nats": float(torch.cat(ce).double().mean()),
            "target_entropy_nats": float(torch.cat(entropy).double().mean()),
            "ce_uniform_selectable_nats": float(torch.cat(uniform).double().mean())}


@dataclass
class PretrainHistory:
    """Per-epoch figures of :func:`fit`."""

    epochs: list[dict[str, float]] = field(default_factory=list)
    baseline: dict[str, float] = field(default_factory=dict)
    best_epoch: int = -1


def fit(net: PolicyNetwork, ds: DecisionSet, config: SSAGConfig, epochs: int | None = None,
        progress: bool = True,
        on_best: Callable[[PolicyNetwork, PretrainHistory], None] | None = None
        ) -> PretrainHistory:
    """Train ``net`` in place on ``ds`` (module docstring); keeps the best epoch's weights
    (``on_best`` is called with them at every new best, e.g. to write them)."""
    pcfg = config.policy.pretrain
    use_poe = config.policy.use_poe
    behaviour = pcfg.objective == "behaviour"
    map_size = config.perception.mapping.map_size_cells
    q, valid = targets(ds, pcfg)
    train, held = holdout_split(ds, pcfg.holdout)
    if not train:
        train, held = held, []
    if pcfg.freeze_gat and net.gat is not None:
        for p in net.gat.parameters():
            p.requires_grad_(False)
    params = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=pcfg.lr, weight_decay=pcfg.weight_decay)
    gen = np.random.default_rng(pcfg.seed)
    torch.manual_seed(pcfg.seed)
    hist = PretrainHistory()
    eval_seqs = held or train
    chunks = logit_chunks(None, ds, eval_seqs)
    hist.baseline = evaluate(None, ds, eval_seqs, use_poe, map_size, pcfg.interval_distance,
                             chunks=chunks)
    hist.baseline.update(cross_entropy(None, ds, eval_seqs, q, valid, use_poe and behaviour,
                                       chunks=chunks))
    best = (math.inf, None)
    net.eval()  # no dropout: the function that acts
    for epoch in range(epochs or pcfg.epochs):
        t0 = time.perf_counter()
        order = gen.permutation(len(train))
        losses = []
        bar = tqdm(range(0, len(order), pcfg.batch_episodes), desc=f"pretrain epoch {epoch}",
                   unit="batch", disable=not progress, leave=False)
        for k in bar:
            seqs = [train[i] for i in order[k:k + pcfg.batch_episodes]]
            transform = tuple(bool(b) for b in gen.integers(0, 2, 3)) if pcfg.augment \
                else None
            loss = sequence_loss(net, ds, seqs, q, valid, behaviour, use_poe, transform)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()
            losses.append(float(loss.detach()))
            bar.set_postfix_str(f"loss {np.mean(losses):.3f}")
        row = {"epoch": epoch, "train_loss": float(np.mean(losses)),
               "seconds": time.perf_counter() - t0}
        chunks = logit_chunks(net, ds, eval_seqs)
        row.update({f"holdout_{k}": v for k, v in
                    evaluate(net, ds, eval_seqs, use_poe, map_size, pcfg.interval_distance,
                             chunks=chunks).items()})
        row["holdout_ce_nats"] = cross_entropy(net, ds, eval_seqs, q, valid,
                                               use_poe and behaviour, chunks=chunks)["ce_nats"]
        hist.epochs.append(row)
        tqdm.write(json.dumps(row))
        if row["holdout_regret_m"] < best[0]:
            best = (row["holdout_regret_m"],
                    {k: v.detach().clone() for k, v in net.state_dict().items()})
            hist.best_epoch = epoch
            if on_best is not None:
                on_best(net, hist)
    if best[1] is not None:
        net.load_state_dict(best[1])
    return hist


def history_json(hist: PretrainHistory, extra: dict[str, Any]) -> str:
    return json.dumps({"baseline_uniform_pi": hist.baseline, "best_epoch": hist.best_epoch,
                       "epochs": hist.epochs, **extra}, indent=1)


def plot_history(hist: PretrainHistory, path: str | Path, title: str) -> None:
    """Train loss and held-out greedy regret per epoch (with the uniform-π line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in hist.epochs]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(ep, [r["train_loss"] for r in hist.epochs], marker="o", label="train loss")
    ax[0].plot(ep, [r.get("holdout_ce_nats", math.nan) for r in hist.epochs], marker="o",
               label="held-out")
    for key, label, ls in (("ce_uniform_selectable_nats", "uniform over selectable", ":"),
                           ("target_entropy_nats", "target entropy (perfect)", "--")):
        ax[0].axhline(hist.baseline.get(key, math.nan), color="gray", ls=ls, label=label)
    ax[0].set(xlabel="epoch", ylabel="nats", title="cross-entropy against the target")
    ax[0].legend()
    ax[1].plot(ep, [r["holdout_regret_m"] for r in hist.epochs], marker="o", label="π_θ")
    ax[1].axhline(hist.baseline.get("regret_m", math.nan), color="gray", ls="--",
                  label="uniform π (ssag)")
    ax[1].set(xlabel="epoch", ylabel="m", title="held-out greedy regret")
    ax[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
