"""Paired comparisons and distance bins, against hand-computed values and invariants."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.agents.summary import (
    by_start_distance,
    comparison_pairs,
    paired_comparison,
    paired_difference,
    summarise,
)


def _r(eid: str, success: float, spl: float, dts: float = 0.0, d0: float = 3.0, goal="bed",
       source="r2v", stopped=True):
    return SimpleNamespace(episode_id=eid, goal=goal, source=source, start_distance=d0,
                           stopped=stopped, collisions=0, wall_s=1.0,
                           metrics={"success": success, "spl": spl, "dts": dts})


def test_hand_computed_difference_and_ratio() -> None:
    p = paired_difference([1.0, 0.0, 1.0, 1.0], [0.0, 0.0, 1.0, 0.0])
    assert p["n"] == 4 and p["diff"] == pytest.approx(0.5)
    assert p["mean_a"] == pytest.approx(0.75) and p["mean_b"] == pytest.approx(0.25)
    assert p["ratio"] == pytest.approx(3.0)
    assert p["ci_low"] <= 0.5 <= p["ci_high"]
    assert 0.0 <= p["ci_low"]  # a never does worse than b on any episode


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=60), st.floats(-0.5, 0.5))
def test_a_constant_shift_has_a_zero_width_paired_interval(b, shift) -> None:
    """Paired: the episodes' own spread cancels; only the differences vary (none here)."""
    a = [x + shift for x in b]
    p = paired_difference(a, b)
    assert p["diff"] == pytest.approx(shift, abs=1e-9)
    assert p["ci_low"] == pytest.approx(shift, abs=1e-9)
    assert p["ci_high"] == pytest.approx(shift, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.05, 1.0), min_size=2, max_size=40), st.floats(0.5, 3.0))
def test_a_constant_factor_has_that_ratio_exactly(b, k) -> None:
    p = paired_difference([k * x for x in b], b)
    assert p["ratio"] == pytest.approx(k)
    assert p["ratio_ci_low"] == pytest.approx(k) and p["ratio_ci_high"] == pytest.approx(k)


def test_paired_interval_is_narrower_than_independent_ones_for_correlated_agents() -> None:
    rng = np.random.default_rng(0)
    base = rng.uniform(0, 1, 300)  # episode difficulty dominates
    a, b = base + rng.normal(0.03, 0.05, 300), base
    p = paired_difference(a, b)
    assert p["ci_low"] > 0  # the 0.03 gain is resolved
    independent_half_width = 1.96 * math.sqrt(a.var() / 300 + b.var() / 300)
    assert (p["ci_high"] - p["ci_low"]) / 2 < independent_half_width / 3


def test_nonfinite_pairs_are_dropped_and_mismatched_lengths_refused() -> None:
    p = paired_difference([1.0, math.inf, 2.0], [0.0, 1.0, math.nan])
    assert p["n"] == 1 and p["diff"] == 1.0
    assert paired_difference([], [])["n"] == 0
    with pytest.raises(ValueError, match="3 values against 2"):
        paired_difference([1, 2, 3], [1, 2])


def test_comparison_matches_episodes_by_id_and_ignores_unshared_ones() -> None:
    a = [_r("e2", 1, 0.8), _r("e1", 0, 0.0), _r("only_a", 1, 1.0)]
    b = [_r("e1", 1, 0.5), _r("e2", 1, 0.4), _r("only_b", 0, 0.0)]
    c = paired_comparison(a, b)
    assert c["episodes"] == 2
    assert c["success"]["diff"] == pytest.approx(((1 - 1) + (0 - 1)) / 2)
    assert c["spl"]["diff"] == pytest.approx(((0.8 - 0.4) + (0.0 - 0.5)) / 2)


def test_pairs_every_pair_or_against_the_baseline() -> None:
    assert comparison_pairs(["x", "y", "z"]) == [("y", "x"), ("z", "x"), ("z", "y")]
    assert comparison_pairs(["x", "y", "z"], ["y"]) == [("x", "y"), ("z", "y")]
    assert comparison_pairs(["x", "y", "z"], ["y", "x"]) == [("x", "y"), ("z", "y"), ("y", "x"),
                                                              ("z", "x")]
    with pytest.raises(ValueError, match="baseline agent 'w'"):
        comparison_pairs(["x"], ["w"])


def test_distance_bins_and_summary() -> None:
    rs = [_r("a", 1, 1.0, d0=1.8), _r("b", 0, 0.0, d0=1.9, stopped=True),
          _r("c", 1, 0.5, d0=12.0)]
    rows = by_start_distance(rs)
    assert [(r["lo"], r["n"]) for r in rows] == [(0.0, 2), (10.0, 1)]
    assert rows[0]["success"]["mean"] == pytest.approx(0.5)
    s = summarise({"x": rs})["x"]
    assert s["episodes"] == 3 and s["wrong_stops"] == 1
    assert s["overall"]["spl"]["mean"] == pytest.approx(0.5)
