"""Navigation metrics on hand-computed walks along a straight corridor, and their aggregation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.config import AgentConfig, TaskConfig
from common.world.scene import ObjectInstance, Room, Scene
from common.world.task.episodes import Episode
from common.world.task.geodesic import GoalField, compute_goal_field
from common.world.task.metrics import (
    SPL,
    DistanceToSuccess,
    EpisodeMismatchError,
    MetricSet,
    PathLength,
    Steps,
    Success,
    aggregate,
)

RES = 0.05
BED = 3
Y = 1.525  # the corridor's centre row (row 30)
X0 = 3.525  # start: 6.0 m from the bed's nearest cell centre (x 9.525)
STEP = 0.25


def corridor() -> Scene:
    """Free space x ∈ [0.5, 10.5), y ∈ [1.0, 2.0) (a 1 m wide corridor), walls elsewhere; a bed
    filling the corridor's width at x ∈ [9.5, 10.0]."""
    h, w = 60, 220
    walls = np.ones((h, w), dtype=bool)
    walls[20:40, 10:210] = False
    floor = ~walls
    bed = ObjectInstance(id=1, category=BED, center=(9.75, 1.5), size=(0.5, 1.0), yaw=0.0,
                         z_min=0.0, z_max=0.5)
    return Scene(name="corridor", source="test", resolution=RES, walls=walls, floor=floor,
                 room_map=np.where(floor, 0, -1).astype(np.int16), rooms=(Room(0, 5),),
                 objects=(bed,))


SCENE = corridor()
FIELD: GoalField = compute_goal_field(SCENE, BED, AgentConfig(), TaskConfig())


def episode(x: float = X0, goal: int = BED, start_distance: float | None = None) -> Episode:
    d = FIELD.at(x, Y) if start_distance is None else start_distance
    return Episode("corridor:0000", "corridor", "test", "test", goal, (x, Y, 0.0), d, 0)


def walk(metrics: MetricSet, xs: list[float], stop: bool, first_step: int = 1) -> int:
    """Visit the x positions along the centre row one step each, then STOP in place."""
    step = first_step - 1
    for x in xs:
        step += 1
        metrics.update(x, Y, False, step)
    if stop:
        step += 1
        metrics.update(xs[-1] if xs else X0, Y, True, step)
    return step


def line(x_from: float, n: int, dx: float = STEP) -> list[float]:
    return [x_from + dx * k for k in range(1, n + 1)]


def test_corridor_geometry_is_as_hand_computed() -> None:
    # success boundary: 1.0 m from the bed's first cell centre (9.525) → x = 8.525 (col 170)
    assert FIELD.is_success(8.525, Y) and not FIELD.is_success(8.475, Y)
    assert FIELD.at(X0, Y) == pytest.approx(5.0, abs=RES)  # d0 = 6 m − 1 m
    assert FIELD.at(X0, Y) == pytest.approx(5.0, abs=1e-5)  # a planar front: exact
    assert FIELD.at(7.525, Y) == pytest.approx(1.0, abs=1e-5)


def test_straight_walk_stopping_at_the_boundary() -> None:
    m = MetricSet()
    m.reset(episode(), FIELD)
    assert m.results() == {"success": 0.0, "spl": 0.0, "dts": pytest.approx(5.0),
                           "path_length": 0.0, "steps": 0.0}
    walk(m, line(X0, 20), stop=True)  # 20 × 0.25 m = 5 m, ends at x = 8.525
    r = m.results()
    assert r["success"] == 1.0
    assert r["path_length"] == pytest.approx(5.0)
    assert r["spl"] == pytest.approx(1.0, abs=0.01)
    assert r["dts"] == 0.0
    assert r["steps"] == 21.0  # STOP counts


def test_detour_twice_as_long_halves_spl() -> None:
    m = MetricSet()
    m.reset(episode(), FIELD)
    back = line(X0, 10, -STEP)  # 2.5 m back to x = 1.025
    forward = line(back[-1], 30)  # 7.5 m forward to x = 8.525
    walk(m, back + forward, stop=True)
    r = m.results()
    assert r["success"] == 1.0
    assert r["path_length"] == pytest.approx(10.0)
    assert r["spl"] == pytest.approx(0.5, abs=0.01)


def test_stopping_short_fails_with_remaining_distance() -> None:
    m = MetricSet()
    m.reset(episode(), FIELD)
    walk(m, line(X0, 16), stop=True)  # stops at x = 7.525, 1 m short of the region
    r = m.results()
    assert r["success"] == 0.0 and r["spl"] == 0.0
    assert r["dts"] == pytest.approx(1.0, abs=1e-5)
    assert r["path_length"] == pytest.approx(4.0)


def test_timeout_inside_the_region_is_not_a_success() -> None:
    """Our metrics require STOP (unlike SemExp's evaluation, which counts this as a success)."""
    m = MetricSet()
    m.reset(episode(), FIELD)
    xs = line(X0, 20) + [X0 + 5.0] * 480  # reach the region, then turn in place until T_max
    step = walk(m, xs, stop=False)
    r = m.results()
    assert step == 500
    assert r["success"] == 0.0 and r["spl"] == 0.0
    assert r["dts"] == 0.0 and r["steps"] == 500.0


def test_immediate_stop_at_the_start_fails() -> None:
    m = MetricSet()
    m.reset(episode(), FIELD)
    m.update(X0, Y, True, 1)  # STOP at once, at the start
    assert m.results()["success"] == 0.0 and m.results()["dts"] == pytest.approx(5.0)


def test_path_length_of_a_known_polyline() -> None:
    p = PathLength()
    p.reset(episode(), FIELD)
    pts = [(X0 + 3, Y), (X0 + 3, Y + 4), (X0, Y), (X0, Y)]  # 3 + 4 + 5 + 0
    for k, (x, y) in enumerate(pts, start=1):
        p.update(x, y, False, k)
    assert p.get() == pytest.approx(12.0)
    p.reset(episode(), FIELD)
    assert p.get() == 0.0


def test_spl_with_zero_start_distance() -> None:
    ep = episode(x=8.775)  # inside the success region: d0 = 0
    assert ep.start_distance == 0.0
    s = SPL()
    s.reset(ep, FIELD)
    s.update(8.775, Y, True, 1)
    assert s.get() == 1.0


def test_individual_measures_and_uuids() -> None:
    ms = [Success(), SPL(), DistanceToSuccess(), PathLength(), Steps()]
    assert [m.uuid for m in ms] == ["success", "spl", "dts", "path_length", "steps"]
    m = MetricSet(ms)
    m.reset(episode(), FIELD)
    walk(m, line(X0, 4), stop=False)
    assert ms[2].get() == pytest.approx(4.0, abs=1e-5) and ms[4].get() == 4.0
    with pytest.raises(ValueError, match="duplicate"):
        MetricSet([Steps(), Steps()])


def test_protocol_errors() -> None:
    m = MetricSet()
    with pytest.raises(RuntimeError, match="before reset"):
        m.update(X0, Y, False, 1)
    m.reset(episode(), FIELD)
    with pytest.raises(ValueError, match="1-based and consecutive"):
        m.update(X0, Y, False, 0)
    m.update(X0, Y, False, 1)
    with pytest.raises(ValueError, match="consecutive"):
        m.update(X0, Y, False, 3)
    m.reset(episode(), FIELD)
    m.update(X0, Y, True, 1)
    with pytest.raises(RuntimeError, match="after STOP"):
        m.update(X0, Y, False, 2)


def test_episode_must_match_the_field() -> None:
    m = MetricSet()
    with pytest.raises(EpisodeMismatchError, match="stale"):
        m.reset(episode(start_distance=4.0), FIELD)
    with pytest.raises(EpisodeMismatchError, match="goal"):
        m.reset(episode(goal=0, start_distance=5.0), FIELD)


# ---- aggregation ----------------------------------------------------------------------------


def test_aggregate_means_and_bootstrap_ci() -> None:
    rng = np.random.default_rng(0)
    small = [{"success": float(v), "spl": 0.5} for v in rng.random(50) < 0.5]
    large = [{"success": float(v), "spl": 0.5} for v in rng.random(2000) < 0.5]
    a, b = aggregate(small), aggregate(large)
    for agg, res in ((a, small), (b, large)):
        s = agg["success"]
        assert s["mean"] == pytest.approx(np.mean([r["success"] for r in res]))
        assert s["ci_low"] <= s["mean"] <= s["ci_high"]
        assert agg["spl"] == {"n": float(len(res)), "n_nonfinite": 0.0, "mean": 0.5,
                              "ci_low": 0.5, "ci_high": 0.5}
    width_small = a["success"]["ci_high"] - a["success"]["ci_low"]
    width_large = b["success"]["ci_high"] - b["success"]["ci_low"]
    assert width_large < width_small / 4  # ∝ 1/√n: √40 ≈ 6.3
    # normal approximation of a proportion: 2 · 1.96 · √(p(1−p)/n)
    p = b["success"]["mean"]
    assert width_large == pytest.approx(2 * 1.96 * math.sqrt(p * (1 - p) / 2000), rel=0.15)
    assert aggregate(large) == b  # seeded
    assert aggregate(large, seed=1) != b


def test_aggregate_edge_cases() -> None:
    assert aggregate([]) == {}
    agg = aggregate([{"dts": 1.0}, {"dts": math.inf}, {"dts": 3.0}])
    assert agg["dts"]["mean"] == 2.0 and agg["dts"]["n"] == 2 and agg["dts"]["n_nonfinite"] == 1
    assert math.isnan(aggregate([{"dts": math.inf}])["dts"]["mean"])
    with pytest.raises(ValueError, match="result 1 has keys"):
        aggregate([{"a": 1.0}, {"b": 1.0}])


def test_the_sets_spl_reads_the_sets_success_and_path_length() -> None:
    """SPL in a MetricSet is computed from the set's own Success and PathLength (each
    updated once per step), and equals a stand-alone SPL that keeps its own."""
    m = MetricSet()
    alone = SPL()
    m.reset(episode(), FIELD)
    alone.reset(episode(), FIELD)
    back = line(X0, 10, -STEP)
    steps = back + line(back[-1], 30)  # the detour of twice the shortest path: SPL 0.5
    walk(m, steps, stop=True)
    walk(alone, steps, stop=True)
    spl, path = m.measures[1], m.measures[3]
    assert isinstance(spl, SPL) and spl._path is path and spl._success is m.measures[0]
    r = m.results()
    assert r["spl"] == alone.get() == pytest.approx(0.5, abs=0.01)
    with pytest.raises(ValueError, match="both"):
        SPL(Success(), None)
