"""The evaluator's fixed reference: a non-learned agent (default ``ssag``, PoE with a uniform
policy expert) played once on the evaluator's episode set, so that every checkpoint version is
reported as a *paired* difference against it (issue 8: a learning curve that rises above the
heuristic, with intervals that can show it).

The results are stored in ``<run_dir>/eval/baseline_<agent>.json`` (atomic write) under a key
of the episode set and the configuration; a file of another key is recomputed, never mixed.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from common.agents.harness import EpisodeResult
from common.agents.summary import paired_comparison
from services.evaluator.store import atomic_write_json

log = logging.getLogger(__name__)

BASELINE_SCHEMA = "ssag.eval_baseline/1"


def baseline_key(agent: str, episodes: Sequence[Any], config_json: dict[str, Any]) -> str:
    """sha256 over the agent, the episodes and the config: what the results depend on."""
    text = json.dumps({"agent": agent, "episodes": [asdict(e) for e in episodes],
                       "config": config_json}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def load_or_play_baseline(path: Path, agent: str, key: str,
                          play: Callable[[], list[EpisodeResult]]) -> list[EpisodeResult]:
    """The stored results under ``key``, or ``play()``'s, stored then."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("schema") == BASELINE_SCHEMA and data.get("key") == key:
            return [EpisodeResult.from_json(json.dumps(r)) for r in data["results"]]
        log.info("baseline %s: %s is for other episodes or settings; replaying", agent, path)
    except FileNotFoundError:
        pass
    except (OSError, ValueError, KeyError, TypeError) as e:
        log.warning("baseline %s: cannot read %s (%s); replaying", agent, path, e)
    results = play()
    atomic_write_json(path, {"schema": BASELINE_SCHEMA, "agent": agent, "key": key,
                             "results": [json.loads(r.to_json()) for r in results]})
    return results


def paired_against(results: Sequence[EpisodeResult], baseline: Sequence[EpisodeResult],
                   agent: str) -> dict[str, Any]:
    """``SR`` / ``SPL`` / ``DTS`` of ``results`` minus the baseline's on the same episodes, each
    with its 95 % paired bootstrap interval (``ci95``), and the SPL ratio with its interval."""
    c = paired_comparison(results, baseline)
    out: dict[str, Any] = {"agent": agent, "episodes": c["episodes"]}
    for name, m in (("SR", "success"), ("SPL", "spl"), ("DTS", "dts")):
        d = c[m]
        out[name] = {"diff": d["diff"], "ci95": [d["ci_low"], d["ci_high"]],
                     "baseline": d["mean_b"]}
    s = c["spl"]
    out["SPL_ratio"] = {"ratio": s["ratio"], "ci95": [s["ratio_ci_low"], s["ratio_ci_high"]]}
    return out
