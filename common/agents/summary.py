"""Summaries of navigation results: per agent, paired between agents, and against distance.

Below both ``bench nav`` and the evaluator service (they import it; it imports neither).

* :func:`summarise`: per agent SR / SPL / DTS means with 95 % percentile-bootstrap intervals
  (:func:`common.world.task.metrics.aggregate`), per goal category and per source, wrong stops;
* :func:`paired_comparison`: two agents on the episodes both played: the mean difference of each
  metric with a 95 % *paired* bootstrap interval (episodes resampled jointly, so the variation
  between episodes, which dwarfs the difference between agents, cancels), and the ratio of the
  SPL means with its interval from the same resamples;
* :func:`by_start_distance`: SR and SPL per start-distance bin with intervals (the plot
  Habitat's maintainers advise over easy/medium/hard labels).

Results are :class:`~common.agents.harness.EpisodeResult` objects or anything with the same
attributes (``episode_id``, ``goal``, ``source``, ``start_distance``, ``stopped``,
``collisions``, ``wall_s``, ``metrics``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from common.world.task.metrics import aggregate

#: The headline metrics, in table order.
METRICS = ("success", "spl", "dts")
#: Bootstrap resamples of every interval here, and their seed.
N_BOOT = 2000
BOOT_SEED = 0
#: Start-distance bins (m) of :func:`by_start_distance`: 1 m up to 5 m, then 2–3 m.
DISTANCE_BINS: tuple[float, ...] = (0.0, 2.0, 3.0, 4.0, 5.0, 7.0, 10.0, math.inf)


def summarise(results: Mapping[str, Sequence[Any]]) -> dict[str, dict[str, Any]]:
    """Per agent: overall, per goal category and per source aggregates, wrong stops (STOP
    outside the success region), mean collisions and wall time per episode."""
    out = {}
    for agent, rs in results.items():
        ms = [{m: r.metrics[m] for m in METRICS} for r in rs]
        by_goal: dict[str, list] = {}
        by_source: dict[str, list] = {}
        for r, m in zip(rs, ms, strict=True):
            by_goal.setdefault(r.goal, []).append(m)
            by_source.setdefault(r.source, []).append(m)
        wrong = sum(1 for r in rs if r.stopped and r.metrics["success"] < 0.5)
        out[agent] = {
            "episodes": len(rs),
            "overall": aggregate(ms),
            "per_goal": {g: aggregate(v) for g, v in sorted(by_goal.items())},
            "per_source": {s: aggregate(v) for s, v in sorted(by_source.items())},
            "wrong_stops": wrong,
            "mean_collisions": sum(r.collisions for r in rs) / max(len(rs), 1),
            "mean_wall_s": sum(r.wall_s for r in rs) / max(len(rs), 1),
            "mean_cpu_s": sum(getattr(r, "cpu_s", 0.0) for r in rs) / max(len(rs), 1),
        }
    return out


def _interval(samples: np.ndarray, confidence: float) -> tuple[float, float]:
    alpha = (1.0 - confidence) / 2.0
    finite = samples[np.isfinite(samples)]
    if not finite.size:
        return math.nan, math.nan
    return float(np.quantile(finite, alpha)), float(np.quantile(finite, 1.0 - alpha))


def paired_difference(a: Sequence[float], b: Sequence[float], n_boot: int = N_BOOT,
                      seed: int = BOOT_SEED, confidence: float = 0.95) -> dict[str, float]:
    """Mean of ``a − b`` over pairs with both values finite, its paired percentile-bootstrap
    interval, the ratio of means ``mean(a) / mean(b)`` with its interval from the same
    resamples (``nan`` where ``mean(b)`` is 0), and ``n``, the number of pairs used."""
    if len(a) != len(b):
        raise ValueError(f"paired_difference: {len(a)} values against {len(b)}")
    if n_boot < 1 or not 0 < confidence < 1:
        raise ValueError(f"need n_boot >= 1 and 0 < confidence < 1, got {n_boot}, {confidence}")
    va, vb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    keep = np.isfinite(va) & np.isfinite(vb)
    va, vb = va[keep], vb[keep]
    n = int(va.size)
    if n == 0:
        return {"n": 0, "mean_a": math.nan, "mean_b": math.nan, "diff": math.nan,
                "ci_low": math.nan, "ci_high": math.nan, "ratio": math.nan,
                "ratio_ci_low": math.nan, "ratio_ci_high": math.nan}
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    ma, mb = va[idx].mean(axis=1), vb[idx].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(mb > 0, ma / np.where(mb > 0, mb, 1.0), np.nan)
    lo, hi = _interval(ma - mb, confidence)
    rlo, rhi = _interval(ratios, confidence)
    mean_a, mean_b = float(va.mean()), float(vb.mean())
    return {"n": n, "mean_a": mean_a, "mean_b": mean_b, "diff": mean_a - mean_b,
            "ci_low": lo, "ci_high": hi,
            "ratio": mean_a / mean_b if mean_b > 0 else math.nan,
            "ratio_ci_low": rlo, "ratio_ci_high": rhi}


def paired_comparison(a: Sequence[Any], b: Sequence[Any]) -> dict[str, Any]:
    """Agent results ``a`` against ``b`` on the episodes both played (matched by
    ``episode_id``): per metric of :data:`METRICS` a :func:`paired_difference`."""
    by_id = {r.episode_id: r for r in b}
    common = [(r, by_id[r.episode_id]) for r in a if r.episode_id in by_id]
    out: dict[str, Any] = {"episodes": len(common)}
    for m in METRICS:
        out[m] = paired_difference([x.metrics[m] for x, _ in common],
                                   [y.metrics[m] for _, y in common])
    return out


def comparison_pairs(agents: Sequence[str], baselines: Sequence[str] = ()
                     ) -> list[tuple[str, str]]:
    """``(a, b)`` pairs to compare: every other agent against each of ``baselines``, or every
    pair in the given order (later against earlier) without any."""
    for b in baselines:
        if b not in agents:
            raise ValueError(f"baseline agent {b!r} is not among the agents {list(agents)}")
    if baselines:
        return [(a, b) for b in baselines for a in agents if a != b]
    return [(agents[j], agents[i]) for i in range(len(agents)) for j in range(i + 1, len(agents))]


def paired_table(results: Mapping[str, Sequence[Any]],
                 pairs: Sequence[tuple[str, str]]) -> dict[str, dict[str, Any]]:
    """``{"a - b": paired_comparison(...)}`` for each pair."""
    return {f"{a} - {b}": paired_comparison(results[a], results[b]) for a, b in pairs}


def by_start_distance(rs: Sequence[Any], edges: Sequence[float] = DISTANCE_BINS
                      ) -> list[dict[str, Any]]:
    """SR and SPL (means, 95 % bootstrap intervals, n) per start-distance bin ``[lo, hi)``;
    empty bins are left out."""
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = [r for r in rs if lo <= r.start_distance < hi]
        if not inside:
            continue
        agg = aggregate([{m: r.metrics[m] for m in ("success", "spl")} for r in inside],
                        n_boot=N_BOOT, seed=BOOT_SEED)
        rows.append({"lo": lo, "hi": hi, "n": len(inside),
                     **{m: {k: agg[m][k] for k in ("mean", "ci_low", "ci_high")}
                        for m in ("success", "spl")}})
    return rows
