"""Room-type accuracy of the heuristic prior (Eq. 6), the GAT alone (p̂^gnn) and the fusion
(Eq. 8), binned by the observed fraction of each node's true room.

A node counts when it has a label (its footprint lies mostly over a true room,
:mod:`common.reasoning.labels`); its prediction is the argmax of the method's 7-way
distribution (ties: the lowest class index, as ``numpy.argmax``, so a prior with no object
evidence, uniform, says "bedroom"), correct when it equals the majority true room type.
Bins: observed fraction ``[0, .25)``, ``[.25, .5)``, ``[.5, .75)``, ``[.75, 1]``.

A room is seen in many snapshots of its episode, so a bin's nodes are far from independent:
given each node's ROOM (:func:`room_groups`: episode and true room), every row also counts
the distinct rooms and gives a 95 % bootstrap interval of fusion − prior that resamples rooms
(a cluster bootstrap) rather than nodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from common.categories import NUM_ROOM_CLASSES, ROOM_CLASSES

BINS: tuple[tuple[str, float, float], ...] = (
    ("<0.25", 0.0, 0.25), ("0.25-0.5", 0.25, 0.5), ("0.5-0.75", 0.5, 0.75),
    (">=0.75", 0.75, math.inf),
)
METHODS = ("prior", "gat", "fused")

__all__ = ["BINS", "METHODS", "accuracy_table", "markdown_table", "room_groups"]

#: Bootstrap resamples of the fusion − prior interval.
BOOTSTRAP_SAMPLES = 2000


def room_groups(episode: np.ndarray, room: np.ndarray) -> np.ndarray:
    """One integer per distinct ``(episode, true room id)`` pair, (N,) int64."""
    pairs = np.stack([np.asarray(episode, np.int64), np.asarray(room, np.int64)], axis=1)
    return np.unique(pairs, axis=0, return_inverse=True)[1].reshape(-1).astype(np.int64)


def _cluster_ci(gain: np.ndarray, group: np.ndarray, rng: np.random.Generator
                ) -> list[float] | None:
    """95 % percentile interval of ``mean(gain)`` resampling whole groups with replacement."""
    ids, inv = np.unique(group, return_inverse=True)
    if len(ids) < 2:
        return None
    sums = np.bincount(inv, weights=gain, minlength=len(ids))
    counts = np.bincount(inv, minlength=len(ids)).astype(np.float64)
    draw = rng.integers(0, len(ids), (BOOTSTRAP_SAMPLES, len(ids)))
    means = sums[draw].sum(axis=1) / counts[draw].sum(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return [float(lo), float(hi)]


def accuracy_table(pred: dict[str, np.ndarray], groups: np.ndarray | None = None,
                   seed: int = 0) -> dict[str, Any]:
    """Accuracy per method and bin from :func:`common.reasoning.train.predict` output.

    Returns ``{"bins": {bin: {"n": count, "flat_prior": count, method: accuracy}},
    "overall": {...}, "per_class": {class: {...}}}``; accuracy is ``None`` on an empty bin.
    ``flat_prior`` counts nodes whose p^h is uniform (no object evidence): the prior's
    argmax there is the tie-break, class 0 "bedroom". With ``groups`` (N,) (each node's
    room, :func:`room_groups`) every row adds ``rooms`` (distinct groups) and
    ``ci_fused_minus_prior`` (module docstring; ``None`` under 2 rooms), bootstrap seed
    ``seed``."""
    y = np.asarray(pred["y"])
    obs = np.asarray(pred["observed"], dtype=np.float64)
    keep = y >= 0
    prior = np.asarray(pred["prior"]).reshape(len(y), -1)
    flat = (prior.max(axis=1) - prior.min(axis=1) < 1e-6) if len(y) else np.zeros(0, bool)
    hits = {m: np.asarray(pred[m]).argmax(axis=1) == y if len(y) else np.zeros(0, bool)
            for m in METHODS}

    if groups is not None and np.shape(groups) != y.shape:
        raise ValueError(f"groups: expected shape {y.shape}, got {np.shape(groups)}")
    rng = np.random.default_rng(seed)

    def row(mask: np.ndarray) -> dict[str, Any]:
        n = int(mask.sum())
        out: dict[str, Any] = {"n": n, "flat_prior": int((flat & mask).sum())}
        for m in METHODS:
            out[m] = float(hits[m][mask].mean()) if n else None
        if groups is not None:
            g = np.asarray(groups)[mask]
            out["rooms"] = int(len(np.unique(g)))
            gain = hits["fused"][mask].astype(np.float64) - hits["prior"][mask]
            out["ci_fused_minus_prior"] = _cluster_ci(gain, g, rng)
        return out

    bins = {}
    for name, lo, hi in BINS:
        bins[name] = row(keep & (obs >= lo) & (obs < hi))
    per_class = {ROOM_CLASSES[c]: row(keep & (y == c)) for c in range(NUM_ROOM_CLASSES)}
    return {"bins": bins, "overall": row(keep), "per_class": per_class}


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f}"


def markdown_table(table: dict[str, Any], title: str = "") -> str:
    """The accuracy table as Markdown (percent), bins then overall, and per true class."""
    lines = [f"### {title}", ""] if title else []
    rooms = "rooms" in table["overall"]
    head = ("| observed fraction | nodes | flat p^h | prior (Eq. 6) | GAT | fusion (Eq. 8) "
            "| fusion − prior |")
    lines += [head + (" rooms | 95 % CI (rooms resampled) |" if rooms else ""),
              "|---|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if rooms else "")]
    rows: Sequence[tuple[str, dict]] = [*table["bins"].items(), ("overall", table["overall"])]
    for name, r in rows:
        gap = None if r["n"] == 0 else r["fused"] - r["prior"]
        gap_s = "—" if gap is None else f"{100 * gap:+.1f}"
        line = (f"| {name} | {r['n']} | {r['flat_prior']} | {_fmt(r['prior'])} | "
                f"{_fmt(r['gat'])} | {_fmt(r['fused'])} | {gap_s} |")
        if rooms:
            ci = r["ci_fused_minus_prior"]
            ci_s = "—" if ci is None else f"{100 * ci[0]:+.1f} … {100 * ci[1]:+.1f}"
            line += f" {r['rooms']} | {ci_s} |"
        lines.append(line)
    lines += ["", "| true room type | nodes | prior | GAT | fusion |", "|---|---:|---:|---:|---:|"]
    for name, r in table["per_class"].items():
        lines.append(f"| {name} | {r['n']} | {_fmt(r['prior'])} | {_fmt(r['gat'])} | "
                     f"{_fmt(r['fused'])} |")
    return "\n".join(lines)
