"""The evaluator's baseline store: played once per key, replayed for another key or a corrupt
file, never mixed; paired figures against it by hand."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from common.agents.harness import EpisodeResult
from services.evaluator.baseline import load_or_play_baseline, paired_against


def _r(eid: str, spl: float, success: float = 1.0) -> EpisodeResult:
    return EpisodeResult("x", eid, "s", "r2v", "bed", 4.0,
                         {"success": success, "spl": spl, "dts": 0.0}, 0, True, 1.0)


def test_played_once_per_key_and_replayed_otherwise(tmp_path: Path) -> None:
    path = tmp_path / "eval" / "baseline_ssag.json"
    path.parent.mkdir()
    calls = []

    def play():
        calls.append(1)
        return [_r("e1", 0.5), _r("e2", 0.25)]

    first = load_or_play_baseline(path, "ssag", "k1", play)
    again = load_or_play_baseline(path, "ssag", "k1", play)
    assert len(calls) == 1 and [r.metrics for r in again] == [r.metrics for r in first]
    load_or_play_baseline(path, "ssag", "k2", play)  # other episodes or settings
    assert len(calls) == 2 and json.loads(path.read_text())["key"] == "k2"
    path.write_text('{"schema": "ssag.eval_baseline/1", "key": "k2", "results": [{"bad": 1}]}')
    load_or_play_baseline(path, "ssag", "k2", play)  # unreadable: replayed, rewritten
    assert len(calls) == 3 and json.loads(path.read_text())["results"][0]["episode_id"] == "e1"


def test_paired_against_the_baseline_by_hand() -> None:
    p = paired_against([_r("e1", 0.75), _r("e2", 0.5)], [_r("e2", 0.25), _r("e1", 0.5)], "ssag")
    assert p["agent"] == "ssag" and p["episodes"] == 2
    assert p["SPL"]["diff"] == pytest.approx(0.25) and p["SPL"]["baseline"] == pytest.approx(0.375)
    assert p["SPL"]["ci95"] == pytest.approx([0.25, 0.25])  # both episodes gained 0.25
    assert p["SPL_ratio"]["ratio"] == pytest.approx(1.25 / 0.75)
    assert p["SR"]["diff"] == 0.0
