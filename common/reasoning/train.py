"""Supervised training of the room-type GAT on graph sets of the TRAIN split.

Loss: cross-entropy of the GAT's logits (p̂^gnn of §3.2.4) against the true room type of each
labelled node (label −1 ignored), AdamW, mini-batches of whole graphs (torch_geometric
``DataLoader``), with label smoothing ``ReasoningTrainingConfig.label_smoothing`` (the
reported val loss is plain cross-entropy). Optionally each node's term is weighted
(:class:`NodeWeights`, ``ReasoningTrainingConfig.observed_balance`` / ``class_balance``): by
the inverse share of its observed-fraction bin and / or of its true room type in the training
set, raised to a power, normalised to mean 1 over the labelled training nodes (so the loss
scale stays that of plain cross-entropy). The last epoch's weights are kept: the val split
only reports (no model selection on it). Per epoch: mean train loss, and on the val set loss
and accuracy of the prior, the GAT and the fusion (Eq. 8).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from common.categories import NUM_ROOM_CLASSES
from common.config import ReasoningConfig, ReasoningTrainingConfig
from common.reasoning.checkpoint import save_checkpoint
from common.reasoning.evaluate import BINS
from common.reasoning.model import RoomTypeGAT, fuse
from common.ssag.node_features import PRIOR

__all__ = ["EpochStats", "NodeWeights", "TrainResult", "evaluate_loss", "predict", "train_model"]


@dataclass
class EpochStats:
    epoch: int
    train_loss: float
    val_loss: float | None = None
    val_accuracy: dict[str, float] = field(default_factory=dict)


@dataclass
class TrainResult:
    model: RoomTypeGAT
    history: list[EpochStats]


def _loader(graphs: Sequence, batch_size: int, shuffle: bool, seed: int):
    from torch_geometric.loader import DataLoader

    gen = torch.Generator().manual_seed(seed)
    return DataLoader(list(graphs), batch_size=batch_size, shuffle=shuffle, generator=gen)


def observed_bin(observed: torch.Tensor) -> torch.Tensor:
    """Index into :data:`~common.reasoning.evaluate.BINS` of each observed fraction (NaN and
    values below the first bin: 0)."""
    edges = torch.tensor([lo for _, lo, _ in BINS[1:]], dtype=observed.dtype)
    return torch.bucketize(torch.nan_to_num(observed, nan=0.0), edges, right=True)


@dataclass(frozen=True)
class NodeWeights:
    """Loss weight of a labelled node: ``w = c · share_bin^−a · share_class^−b`` (module
    docstring), ``a = observed_balance``, ``b = class_balance``, shares over the labelled
    training nodes, ``c`` making the mean weight 1. An empty bin or class gets weight 0."""

    by_bin: torch.Tensor  #: (len(BINS),)
    by_class: torch.Tensor  #: (NUM_ROOM_CLASSES,)

    @classmethod
    def fit(cls, graphs: Sequence, config: ReasoningTrainingConfig) -> NodeWeights:
        ys = torch.cat([g.y for g in graphs])
        obs = torch.cat([g.observed for g in graphs])
        keep = ys >= 0
        b = observed_bin(obs[keep])
        y = ys[keep]
        n = max(int(keep.sum()), 1)

        def inv_share(idx: torch.Tensor, size: int, power: float) -> torch.Tensor:
            share = torch.bincount(idx, minlength=size).double() / n
            return torch.where(share > 0, share.clamp_min(1e-12) ** -power, 0.0)

        by_bin = inv_share(b, len(BINS), config.observed_balance)
        by_class = inv_share(y, NUM_ROOM_CLASSES, config.class_balance)
        mean = float((by_bin[b] * by_class[y]).mean()) if len(y) else 1.0
        return cls((by_bin / mean).float(), by_class.float())

    def __call__(self, y: torch.Tensor, observed: torch.Tensor) -> torch.Tensor:
        """Weights (N,) of nodes with labels ``y`` (−1: weight 0) and observed fractions."""
        keep = y >= 0
        w = self.by_bin[observed_bin(observed)] * self.by_class[y.clamp_min(0)]
        return torch.where(keep, w, 0.0)


def _masked_ce(logits: torch.Tensor, y: torch.Tensor, weight: torch.Tensor | None = None,
               label_smoothing: float = 0.0) -> tuple[torch.Tensor, int]:
    """Summed (optionally weighted, label-smoothed) cross-entropy over labelled nodes, and
    their count."""
    keep = y >= 0
    n = int(keep.sum())
    if n == 0:
        return logits.sum() * 0.0, 0
    ce = F.cross_entropy(logits[keep], y[keep], reduction="none",
                         label_smoothing=label_smoothing)
    if weight is not None:
        ce = ce * weight[keep]
    return ce.sum(), n


@torch.no_grad()
def predict(model: RoomTypeGAT, graphs: Sequence, lam: float | None = None,
            batch_size: int = 64) -> dict[str, np.ndarray]:
    """Per-node probabilities over ``graphs``: ``prior`` (Eq. 6), ``gat`` (p̂^gnn), ``fused``
    (Eq. 8), plus ``y`` and ``observed`` when the graphs carry them."""
    model.eval()
    lam = model.config.fusion_lambda if lam is None else lam
    out: dict[str, list[np.ndarray]] = {"prior": [], "gat": [], "fused": [], "y": [],
                                        "observed": []}
    for batch in _loader(graphs, batch_size, False, 0):
        res = model.forward_data(batch)
        prior = batch.x[:, PRIOR]
        out["prior"].append(prior.numpy())
        out["gat"].append(res.probs.numpy())
        out["fused"].append(fuse(res.probs, prior, lam).numpy())
        if "y" in batch:
            out["y"].append(batch.y.numpy())
        if "observed" in batch:
            out["observed"].append(batch.observed.numpy())
    return {k: np.concatenate(v) if v else np.zeros((0,)) for k, v in out.items()}


@torch.no_grad()
def evaluate_loss(model: RoomTypeGAT, graphs: Sequence) -> tuple[float, dict[str, float]]:
    """Mean node cross-entropy of the GAT and the accuracy of prior / GAT / fusion."""
    if not graphs:
        return math.nan, {}
    model.eval()
    total, count = 0.0, 0
    for batch in _loader(graphs, 64, False, 0):
        loss, n = _masked_ce(model.forward_data(batch).logits, batch.y)
        total, count = total + float(loss), count + n
    p = predict(model, graphs)
    keep = p["y"] >= 0
    acc = {k: float((p[k][keep].argmax(1) == p["y"][keep]).mean()) if keep.any() else math.nan
           for k in ("prior", "gat", "fused")}
    return total / max(count, 1), acc


def train_model(train_graphs: Sequence, config: ReasoningConfig,
                val_graphs: Sequence = (), epochs: int | None = None,
                progress: bool = True) -> TrainResult:
    """Train a fresh :class:`RoomTypeGAT` (module docstring); ``epochs`` overrides
    ``config.training.epochs``."""
    tcfg = config.training
    epochs = tcfg.epochs if epochs is None else epochs
    if not train_graphs:
        raise ValueError("train_graphs is empty: nothing to train on")
    if not any(bool((g.y >= 0).any()) for g in train_graphs):
        raise ValueError("train_graphs hold no labelled node (all labels are -1)")
    weighted = tcfg.observed_balance > 0 or tcfg.class_balance > 0
    weights = NodeWeights.fit(train_graphs, tcfg) if weighted else None
    torch.manual_seed(tcfg.seed)
    model = RoomTypeGAT(config)
    opt = torch.optim.AdamW(model.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(epochs, 1))
    history: list[EpochStats] = []
    bar = tqdm(range(1, epochs + 1), desc="train", unit="epoch", disable=not progress)
    for epoch in bar:
        model.train()
        total, count = 0.0, 0
        for batch in _loader(train_graphs, tcfg.batch_size, True, tcfg.seed + epoch):
            w = weights(batch.y, batch.observed) if weights is not None else None
            loss, n = _masked_ce(model.forward_data(batch).logits, batch.y, w,
                                 tcfg.label_smoothing)
            if n == 0:
                continue
            opt.zero_grad()
            (loss / n).backward()
            opt.step()
            total, count = total + float(loss.detach()), count + n
        sched.step()
        stats = EpochStats(epoch, total / max(count, 1))
        if val_graphs:
            stats.val_loss, stats.val_accuracy = evaluate_loss(model, val_graphs)
        history.append(stats)
        post = {"loss": f"{stats.train_loss:.3f}"}
        if stats.val_accuracy:
            post["val_fused"] = f"{stats.val_accuracy['fused']:.3f}"
        bar.set_postfix(post)
    model.eval()
    return TrainResult(model, history)


def write_run(out_dir: str | Path, result: TrainResult, metrics: dict[str, Any]) -> Path:
    """Write ``model.pt`` (weights + config + metrics), ``config.json``, ``metrics.json`` and
    ``learning_curve.png`` under ``out_dir``; returns the checkpoint path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = dict(metrics)
    metrics["history"] = [
        {"epoch": h.epoch, "train_loss": h.train_loss, "val_loss": h.val_loss,
         "val_accuracy": h.val_accuracy} for h in result.history
    ]
    ckpt = out / "model.pt"
    save_checkpoint(ckpt, result.model, metrics)
    (out / "config.json").write_text(result.model.config.model_dump_json(indent=2) + "\n")
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    plot_learning_curve(result.history, out / "learning_curve.png")
    return ckpt


def plot_learning_curve(history: Sequence[EpochStats], path: str | Path) -> None:
    """Train/val loss and val accuracies per epoch, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h.epoch for h in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(ep, [h.train_loss for h in history], label="train")
    if any(h.val_loss is not None for h in history):
        a.plot(ep, [h.val_loss for h in history], label="val")
    a.set_xlabel("epoch")
    a.set_ylabel("cross-entropy (GAT)")
    a.legend()
    for key in ("prior", "gat", "fused"):
        vals = [h.val_accuracy.get(key, math.nan) for h in history]
        if not all(math.isnan(v) for v in vals):
            b.plot(ep, vals, label=key)
    b.set_xlabel("epoch")
    b.set_ylabel("val room-type accuracy")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
