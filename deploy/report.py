"""The learning-curve PNG of a training run (``deploy/local_all.py``).

Three panels: the mean Eq. (10) reward per global decision of each PPO batch against env
steps; the success rate of the actors' training episodes (sampling policy, train split;
running mean over 20 episodes) against episodes; the evaluator's SR / SPL against policy
version when it published metrics (held-out scenes).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any


def _metric(m: dict[str, Any], *names: str) -> float | None:
    for scope in (m, m.get("overall") or {}, m.get("metrics") or {}):
        if isinstance(scope, dict):
            for n in names:
                v = scope.get(n)
                if isinstance(v, int | float) and not isinstance(v, bool):
                    return float(v)
    return None


def sr_spl(m: dict[str, Any]) -> tuple[float | None, float | None]:
    """SR and SPL of an evaluator metrics object (``success_rate``/``sr``/``success``, ``spl``
    at the top level or under ``overall`` / ``metrics``)."""
    return (_metric(m, "success_rate", "sr", "SR", "success"), _metric(m, "spl", "SPL"))


def _running_mean(xs: Sequence[float], k: int) -> list[float]:
    out, acc = [], 0.0
    for i, x in enumerate(xs):
        acc += x
        if i >= k:
            acc -= xs[i - k]
        out.append(acc / min(i + 1, k))
    return out


def learning_curve(updates: Sequence[dict[str, Any]], episodes: Sequence[dict[str, Any]],
                   metrics: Sequence[dict[str, Any]], path: Path) -> Path:
    """Write the PNG (module docstring) and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    ax = axes[0]
    pts = [(u["env_steps"], u["mean_reward"]) for u in updates
           if u.get("mean_reward") is not None]
    if pts:
        ax.plot([p[0] for p in pts], [p[1] for p in pts], ".-", ms=3)
    ax.set(title="PPO batches", xlabel="env steps (learner)", ylabel="mean reward / decision")
    ax = axes[1]
    eps = sorted(episodes, key=lambda e: e.get("time", 0.0))
    if eps:
        succ = [float(e["success"]) for e in eps]
        ax.plot(range(1, len(succ) + 1), _running_mean(succ, 20), "-")
    ax.set(title="training episodes (train split)", xlabel="episodes",
           ylabel="success (running mean of 20)", ylim=(-0.02, 1.02))
    ax = axes[2]
    rows = []
    for m in metrics:
        sr, spl = sr_spl(m)
        v = m.get("version", m.get("policy_version"))
        if isinstance(v, int) and (sr is not None or spl is not None):
            rows.append((v, sr, spl))
    if rows:
        rows.sort()
        ax.plot([r[0] for r in rows], [r[1] for r in rows], "o-", label="SR")
        ax.plot([r[0] for r in rows], [r[2] for r in rows], "s-", label="SPL")
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no evaluator metrics", ha="center", va="center",
                transform=ax.transAxes)
    ax.set(title="evaluator (held-out)", xlabel="policy version", ylim=(-0.02, 1.02))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
