"""The evaluator's JSON records (schema ``ssag.metrics`` version 1): one per evaluated
checkpoint version, summarised as ``bench nav`` does (:func:`common.agents.summary.summarise`:
SR, SPL, DTS with 95 % bootstrap intervals, per goal and per source), and the per-category view
of one record that ``metrics/category/<cat>`` answers."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from typing import Any

from common.transport.messages import CheckpointNotice, metrics_json

AGENT_NAME = "ssag-ppo"
RECORD_SCHEMA = "ssag.metrics"
RECORD_SCHEMA_VERSION = 1


def headline(agg: Mapping[str, Any]) -> dict[str, Any]:
    """``SR``, ``SPL``, ``DTS`` means and their 95 % intervals (``ci95``) from an aggregate
    of :func:`common.agents.summary.summarise` (``success`` / ``spl`` / ``dts``)."""
    out: dict[str, Any] = {}
    ci: dict[str, list[Any]] = {}
    for name, m in (("SR", "success"), ("SPL", "spl"), ("DTS", "dts")):
        a = agg.get(m, {})
        out[name] = a.get("mean")
        ci[name] = [a.get("ci_low"), a.get("ci_high")]
    out["ci95"] = ci
    return out


def version_record(*, run: str, notice: CheckpointNotice, split: str, seed: int,
                   evaluator_id: str, results: Sequence[Any],
                   stored_counters: Mapping[str, int | float], path: str,
                   wall_s: float, paired: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The record of checkpoint ``notice`` from the episode ``results``
    (:class:`~common.agents.harness.EpisodeResult`), JSON-clean (NaN/inf → null, numpy →
    numbers). ``training`` merges the checkpoint's own counters with the notice's; ``paired``
    (:func:`~services.evaluator.baseline.paired_against`) is the version against the run's
    baseline agent on the same episodes, or ``None``."""
    from common.agents.summary import summarise

    s = summarise({AGENT_NAME: list(results)})[AGENT_NAME]
    overall = s["overall"]
    record = {
        "schema": RECORD_SCHEMA, "schema_version": RECORD_SCHEMA_VERSION,
        "run": run, "version": notice.version, "incarnation": notice.incarnation,
        "agent": AGENT_NAME,
        "split": split, "seed": seed, "episodes": len(results),
        **headline(overall),
        "paired_vs_baseline": dict(paired) if paired is not None else None,
        "overall": overall, "per_goal": s["per_goal"], "per_source": s["per_source"],
        "wrong_stops": s["wrong_stops"], "mean_collisions": s["mean_collisions"],
        "mean_episode_wall_s": s["mean_wall_s"],
        "training": {**stored_counters, **notice.counters},
        "checkpoint": {"path": path, "sha256": notice.content_hash, "created": notice.created},
        "evaluator": evaluator_id, "evaluated_at": time.time(), "eval_wall_s": wall_s,
        "per_episode": [{"episode_id": r.episode_id, "scene": r.scene, "source": r.source,
                         "goal": r.goal, "stopped": r.stopped, "collisions": r.collisions,
                         **r.metrics} for r in results],
    }
    return json.loads(metrics_json(record))


def category_record(record: Mapping[str, Any], goal: str) -> dict[str, Any] | None:
    """Goal ``goal``'s metrics in one version ``record`` (None if it has no such episode)."""
    agg = record.get("per_goal", {}).get(goal)
    if agg is None:
        return None
    return {"schema": RECORD_SCHEMA, "schema_version": RECORD_SCHEMA_VERSION,
            "run": record["run"], "version": record["version"], "category": goal,
            "split": record["split"], "episodes": int(agg["success"]["n"]), **headline(agg),
            "metrics": agg, "training": record.get("training", {})}


__all__ = ["AGENT_NAME", "RECORD_SCHEMA", "RECORD_SCHEMA_VERSION", "category_record",
           "headline", "version_record"]


def record_scalars(record: Mapping[str, Any]) -> dict[str, float | None]:
    """The TensorBoard scalars of one version record: ``eval/SR``, ``eval/SPL``, ``eval/DTS``
    and, with a baseline, ``eval/dSPL_vs_<agent>`` (and its interval ends) and ``dSR``."""
    out: dict[str, float | None] = {f"eval/{k}": record.get(k) for k in ("SR", "SPL", "DTS")}
    paired = record.get("paired_vs_baseline")
    if paired:
        agent = paired.get("agent", "baseline")
        for name in ("SPL", "SR"):
            d = paired.get(name) or {}
            out[f"eval/d{name}_vs_{agent}"] = d.get("diff")
            lo, hi = (d.get("ci95") or [None, None])[:2]
            out[f"eval/d{name}_vs_{agent}_ci_low"] = lo
            out[f"eval/d{name}_vs_{agent}_ci_high"] = hi
    return out

