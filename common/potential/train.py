"""Training of the goal-distance network (:mod:`common.potential.model`) by supervision from
TRAIN scenes (PONI's recipe: regression of potentials on frontier blocks, no RL).

Data: the warm start's decision states (:mod:`common.policy.pretrain_data`: partial maps of
TRAIN episodes driven by the ``ssag`` PoE, one state per decision and every 5 steps between,
while no goal is on the map), with the TRUE distance from every block's goal cell to the
episode's success region (``d_goal``, :func:`common.policy.labels.block_distances`); after
each DAgger round (``potential.training.dagger_rounds``, :mod:`common.potential.__main__`)
also the states ``ssag-potential`` drove to with the last round's network, labelled alike.

Targets (:func:`block_targets`): ``min(d_goal, cap)`` on every block the agent could choose
(``selectable``; a cell on no true path counts as ``cap``) and on every other block whose goal
cell has a finite distance; no target elsewhere. Loss: the Huber loss (δ = 1 m) over those
blocks, each state weighing the same. With ``potential.training.other_goals_weight`` > 0 and
states collected with ``policy.pretrain.all_goal_labels`` (:func:`other_goal_targets`), every
other goal category the scene has is supervised alike on its own head, as PONI supervises
every category's potential on each map: one played state teaches up to six distance maps.
Augmentation: one of the 8 symmetries of the square per batch (maps and targets alike).

Model choice (:func:`evaluate_states`) on the states of held-out TRAIN scenes: the receding-
horizon regret (m) of :func:`common.potential.decision.choose_block` with the predicted
distance and the straight-line distance from the agent to each block centre (the stored path
lengths are true ones, which the agent does not have), against the ``ssag`` PoE's own pick on
the same states (``baseline``); the epoch with the lowest mean regret is kept. It chooses among
all selectable blocks: the stored states do not say which hold a frontier cell, the agent's
own candidates (:func:`common.agents.potential_agent.frontier_blocks`). ``mae_m``: mean
absolute error on the selectable blocks with a finite distance. Both against ``constant_*``,
the best constant prediction's (:func:`constant_baseline`).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from common.config import SSAGConfig
from common.goals.poe import block_edges
from common.mapping.channels import NUM_CHANNELS
from common.policy.labels import regret
from common.policy.pretrain import evaluate, holdout_split, regret_summary
from common.policy.pretrain_data import DecisionSet
from common.policy.square_symmetries import dihedral
from common.potential.decision import choose_block
from common.potential.model import GoalDistanceNet

__all__ = ["PotentialHistory", "block_targets", "centre_distances", "constant_baseline",
           "evaluate_states", "fit", "held_out_figures", "history_dict", "other_goal_targets",
           "plot_history", "predict_states", "score_predictions"]

#: Huber loss threshold, metres.
HUBER_METRES = 1.0


def block_targets(ds: DecisionSet, cap: float) -> tuple[np.ndarray, np.ndarray]:
    """``(y, mask)`` (N, G²): targets in metres and where they are defined (module
    docstring)."""
    dg = ds.d_goal.astype(np.float32)
    finite = np.isfinite(dg)
    mask = ds.selectable | finite
    y = np.where(finite, np.minimum(dg, cap), cap).astype(np.float32)
    return np.where(mask, y, 0.0).astype(np.float32), mask


def other_goal_targets(ds: DecisionSet, cap: float) -> tuple[np.ndarray, np.ndarray] | None:
    """``(y, mask)`` (N, 6, G²) of every goal category but each state's own (module
    docstring), from ``ds.d_goal_all``; None without it. A category is labelled as the own goal
    is (every selectable block, and every block with a finite distance), unless its
    distances are NaN (absent from the scene, or a state collected without them)."""
    if ds.d_goal_all is None:
        return None
    d = ds.d_goal_all.astype(np.float32)
    finite = np.isfinite(d)
    mask = ~np.isnan(d) & (ds.selectable[:, None, :] | finite)
    mask[np.arange(ds.size), ds.goal] = False  # the own goal is block_targets'
    y = np.where(finite & mask, np.minimum(d, cap), np.where(mask, cap, 0.0))
    return y.astype(np.float32), mask


def _global_views(ds: DecisionSet, idx: np.ndarray) -> Tensor:
    return torch.from_numpy(np.ascontiguousarray(ds.maps[idx, :NUM_CHANNELS]))


@torch.no_grad()
def predict_states(net: GoalDistanceNet, ds: DecisionSet, idx: np.ndarray,
                   batch: int = 64, symmetries: int = 1) -> np.ndarray:
    """(len(idx), G²) predicted distances (m) for each state's own goal (``symmetries``:
    :meth:`~common.potential.model.GoalDistanceNet.for_goals`)."""
    out = []
    for k in range(0, len(idx), batch):
        part = idx[k:k + batch]
        d = net.for_goals(_global_views(ds, part), torch.from_numpy(ds.goal[part]), symmetries)
        out.append(d.reshape(len(part), -1).numpy())
    return np.concatenate(out) if out else np.zeros((0, ds.selectable.shape[1]), np.float32)


def centre_distances(ds: DecisionSet, i: int, map_size: int, resolution: float) -> np.ndarray:
    """(G²,) straight-line distance (m) from state ``i``'s agent cell to every block centre:
    what the agent's map says of ``d_agent`` without its walls (the stored one is the TRUE
    path, which the agent does not have)."""
    edges = block_edges(map_size, ds.grid_size)
    centre = (edges[:-1] + edges[1:] - 1) / 2.0
    r, c = (float(v) for v in ds.cell[i])
    rr, cc = np.meshgrid(centre, centre, indexing="ij")
    return (np.hypot(rr - r, cc - c) * resolution).ravel()


def evaluate_states(net: GoalDistanceNet, ds: DecisionSet, idx: np.ndarray, interval: float,
                    map_size: int, resolution: float) -> dict[str, float]:
    """Held-out figures of ``net`` on states ``idx`` (module docstring):
    :func:`score_predictions` of its predictions."""
    return score_predictions(predict_states(net, ds, idx), ds, idx, interval, map_size,
                             resolution, net.config.distance_cap)


def score_predictions(pred: np.ndarray, ds: DecisionSet, idx: np.ndarray, interval: float,
                      map_size: int, resolution: float, cap: float) -> dict[str, float]:
    """Regret and error of predicted distances ``pred`` (len(idx), G²) on states ``idx``. The
    rule chooses with ``pred`` and :func:`centre_distances` for ``d_agent`` (nothing
    privileged); the regret is scored with the true distances, a pick on no true path counted
    as the PoE baseline's are (:func:`~common.policy.pretrain.regret_summary`)."""
    da, dg = ds.d_agent.astype(np.float32), ds.d_goal.astype(np.float32)
    pairs, errors = [], []
    for row, i in enumerate(idx):
        sel = ds.selectable[i]
        b = choose_block(pred[row], centre_distances(ds, i, map_size, resolution), sel,
                         interval)
        if b is not None:
            r = regret(b, np.where(sel, da[i], np.inf), dg[i], interval)
            if not math.isnan(r):
                pairs.append((r, regret(b, da[i], dg[i])))
        ok = sel & np.isfinite(dg[i])
        errors.append(np.abs(pred[row][ok] - np.minimum(dg[i][ok], cap)))
    err = np.concatenate(errors) if errors else np.zeros(0)
    out = regret_summary(pairs)
    out["mae_m"] = float(err.mean()) if err.size else math.nan
    return out


def constant_baseline(ds: DecisionSet, train: np.ndarray, held: np.ndarray, y: np.ndarray,
                      mask: np.ndarray, interval: float, map_size: int, resolution: float,
                      cap: float) -> dict[str, float]:
    """:func:`score_predictions` of the best constant prediction, the median training target:
    what a network that reads nothing scores (its rule takes the nearest block)."""
    const = float(np.median(y[train][mask[train]])) if mask[train].any() else 0.0
    pred = np.full((len(held), ds.selectable.shape[1]), const, dtype=np.float32)
    return score_predictions(pred, ds, held, interval, map_size, resolution, cap)


def _loss(net: GoalDistanceNet, ds: DecisionSet, idx: np.ndarray, y: np.ndarray,
          mask: np.ndarray, transform: tuple[bool, bool, bool] | None,
          others: tuple[np.ndarray, np.ndarray] | None = None,
          others_weight: float = 0.0) -> Tensor:
    """The own goal's Huber loss (each state weighing the same), plus ``others_weight`` times
    the other categories' (:func:`other_goal_targets`; each labelled state-category pair
    weighing the same)."""
    g = ds.grid_size
    maps = _global_views(ds, idx)
    yt = torch.from_numpy(y[idx]).reshape(-1, g, g)
    mt = torch.from_numpy(mask[idx]).reshape(-1, g, g).float()
    use_others = others is not None and others_weight > 0
    if use_others:
        yo = torch.from_numpy(others[0][idx]).reshape(len(idx), -1, g, g)
        mo = torch.from_numpy(others[1][idx]).reshape(len(idx), -1, g, g).float()
    if transform is not None and any(transform):
        maps, yt, mt = (dihedral(t, transform).contiguous() for t in (maps, yt, mt))
        if use_others:
            yo, mo = (dihedral(t, transform).contiguous() for t in (yo, mo))
    pred_all = net(maps)
    pred = pred_all[torch.arange(len(idx)), torch.from_numpy(ds.goal[idx]).long()]
    per_block = torch.nn.functional.huber_loss(pred, yt, reduction="none", delta=HUBER_METRES)
    per_state = (per_block * mt).sum((1, 2)) / mt.sum((1, 2)).clamp_min(1.0)
    loss = per_state.mean()
    if use_others:
        hub = torch.nn.functional.huber_loss(pred_all, yo, reduction="none",
                                             delta=HUBER_METRES)
        n = mo.sum((2, 3))
        per_pair = (hub * mo).sum((2, 3)) / n.clamp_min(1.0)
        labelled = (n > 0).float()
        loss = loss + others_weight * (per_pair * labelled).sum() / labelled.sum().clamp_min(1.0)
    return loss


@dataclass
class PotentialHistory:
    """Per-epoch figures of :func:`fit`."""

    epochs: list[dict[str, float]] = field(default_factory=list)
    baseline: dict[str, float] = field(default_factory=dict)
    best_epoch: int = -1
    states: dict[str, int] = field(default_factory=dict)


def fit(net: GoalDistanceNet, ds: DecisionSet, config: SSAGConfig,
        progress: bool = True, epochs: int | None = None) -> PotentialHistory:
    """Train ``net`` in place on ``ds`` (module docstring) for ``epochs`` (default
    ``potential.training.epochs``), from its present weights; keeps the best epoch's."""
    pcfg = config.potential
    tcfg = pcfg.training
    y, mask = block_targets(ds, pcfg.distance_cap)
    others = other_goal_targets(ds, pcfg.distance_cap) if tcfg.other_goals_weight > 0 \
        else None
    if tcfg.other_goals_weight > 0 and others is None:
        raise ValueError("potential.training.other_goals_weight > 0 needs decision states "
                         "with every goal's labels (policy.pretrain.all_goal_labels=true)")
    train, held_list = _split(ds, mask, tcfg.holdout)
    held = np.concatenate(held_list)
    torch.manual_seed(tcfg.seed)
    gen = np.random.default_rng(tcfg.seed)
    opt = torch.optim.AdamW(net.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    hist = PotentialHistory(states={"train": int(len(train)), "held_out": int(len(held))})
    mapping = config.perception.mapping
    map_size = mapping.map_size_cells
    refs = _reference_choosers(ds, train, held_list, y, mask, config)
    hist.baseline = refs["ssag_poe"]
    hist.baseline.update({f"constant_{k}": v for k, v in refs["constant"].items()})
    best: tuple[float, dict[str, Tensor] | None] = (math.inf, None)
    for epoch in range(tcfg.epochs if epochs is None else epochs):
        t0 = time.perf_counter()
        net.train()
        order = gen.permutation(train)
        losses = []
        bar = tqdm(range(0, len(order), tcfg.batch_size), desc=f"potential epoch {epoch}",
                   unit="batch", disable=not progress, leave=False)
        for k in bar:
            transform = tuple(bool(b) for b in gen.integers(0, 2, 3)) if tcfg.augment \
                else None
            loss = _loss(net, ds, order[k:k + tcfg.batch_size], y, mask, transform, others,
                         tcfg.other_goals_weight)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            opt.step()
            losses.append(float(loss.detach()))
            bar.set_postfix_str(f"loss {np.mean(losses):.3f}")
        net.eval()
        row = {"epoch": epoch, "train_loss": float(np.mean(losses)),
               "seconds": time.perf_counter() - t0}
        row.update({f"holdout_{k}": v for k, v in
                    evaluate_states(net, ds, held, pcfg.interval_distance, map_size,
                                    mapping.resolution).items()})
        hist.epochs.append(row)
        tqdm.write(json.dumps(row))
        if row["holdout_regret_m"] < best[0]:
            best = (row["holdout_regret_m"],
                    {k: v.detach().clone() for k, v in net.state_dict().items()})
            hist.best_epoch = epoch
    if best[1] is not None:
        net.load_state_dict(best[1])
    return hist


def _split(ds: DecisionSet, mask: np.ndarray, share: float
           ) -> tuple[np.ndarray, list[np.ndarray]]:
    """The training states that have a target, and the held-out episode sequences (by scene,
    :func:`~common.policy.pretrain.holdout_split`; every state when no scene is held out)."""
    train_seqs, held_seqs = holdout_split(ds, share)
    if not train_seqs:
        train_seqs, held_seqs = held_seqs, []
    train = np.concatenate(train_seqs)
    return train[mask[train].any(axis=1)], held_seqs or train_seqs


def _reference_choosers(ds: DecisionSet, train: np.ndarray, held_list: list[np.ndarray],
                        y: np.ndarray, mask: np.ndarray,
                        config: SSAGConfig) -> dict[str, dict[str, float]]:
    """The ``ssag`` PoE's own pick and the best constant prediction on the held-out states."""
    pcfg = config.potential
    mapping = config.perception.mapping
    return {"ssag_poe": evaluate(None, ds, held_list, config.policy.use_poe,
                                 mapping.map_size_cells, pcfg.interval_distance),
            "constant": constant_baseline(ds, train, np.concatenate(held_list), y, mask,
                                          pcfg.interval_distance, mapping.map_size_cells,
                                          mapping.resolution, pcfg.distance_cap)}


def held_out_figures(net: GoalDistanceNet, ds: DecisionSet,
                     config: SSAGConfig) -> dict[str, dict[str, float]]:
    """``net``, the ``ssag`` PoE and the best constant on the held-out scenes' states of
    ``ds`` (:func:`evaluate_states`): what a DAgger round measures of the last network on the
    states it visits itself, before it is trained on them."""
    mapping = config.perception.mapping
    y, mask = block_targets(ds, config.potential.distance_cap)
    train, held_list = _split(ds, mask, config.potential.training.holdout)
    return {"network": evaluate_states(net, ds, np.concatenate(held_list),
                                       config.potential.interval_distance,
                                       mapping.map_size_cells, mapping.resolution),
            **_reference_choosers(ds, train, held_list, y, mask, config)}


def history_dict(hist: PotentialHistory, extra: dict[str, Any]) -> dict[str, Any]:
    return {"baseline_ssag_poe": hist.baseline, "best_epoch": hist.best_epoch,
            "states": hist.states, "epochs": hist.epochs, **extra}


def plot_history(hist: PotentialHistory, path: str | Path, title: str) -> None:
    """Train loss, held-out error and held-out regret per epoch (with the PoE's regret)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in hist.epochs]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(ep, [r["train_loss"] for r in hist.epochs], marker="o", label="train Huber")
    ax[0].plot(ep, [r["holdout_mae_m"] for r in hist.epochs], marker="o",
               label="held-out MAE (m)")
    ax[0].axhline(hist.baseline.get("constant_mae_m", math.nan), color="gray", ls=":",
                  label="constant prediction (MAE)")
    ax[0].set(xlabel="epoch", title="goal-distance error")
    ax[0].legend()
    ax[1].plot(ep, [r["holdout_regret_m"] for r in hist.epochs], marker="o",
               label="predicted distance")
    ax[1].axhline(hist.baseline.get("regret_m", math.nan), color="gray", ls="--",
                  label="ssag PoE")
    ax[1].axhline(hist.baseline.get("constant_regret_m", math.nan), color="gray", ls=":",
                  label="constant prediction")
    ax[1].set(xlabel="epoch", ylabel="m", title="held-out regret after one interval")
    ax[1].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
