"""Goal selection (§3.4): Eq. (12) heatmap, Eq. (13) frontier, Eq. (11) product, the map goal,
goal detection and the STOP rule, against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES, goal_index, room_index
from common.config import ConfigError, GoalConfig, GraphConfig, load_config
from common.goals import (
    block_edges,
    detect_goal,
    distance_to_mask,
    frontier_mask,
    geometric_expert,
    object_given_room,
    poe_goal,
    pool_to_grid,
    product_of_experts,
    reachable_mask,
    room_goal_probability,
    semantic_heatmap,
    semantic_heatmap_for_graph,
    should_stop,
)
from common.goals.frontier import cell_classes, frontier_gain_expert
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE, semantic_channel
from common.ssag.cooccurrence import Cooccurrence
from common.ssag.room_graph import build_room_graph
from common.world.sim.noise import Pose

RES = 0.05
BED = goal_index("bed")
BEDROOM, BATHROOM = room_index("bedroom"), room_index("bathroom")


def empty_grid(size: int) -> np.ndarray:
    return np.zeros((NUM_CHANNELS, size, size), np.float32)


def table_with_bed_row(row: list[float]) -> np.ndarray:
    """P(o | room_c): 0.1 everywhere except the given bed row."""
    t = np.full((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), 0.1)
    t[BED] = row
    return t


def one_hot(c: int) -> np.ndarray:
    v = np.zeros(NUM_ROOM_CLASSES)
    v[c] = 1.0
    return v


# ---- Eq. (12) -----------------------------------------------------------------------------

BED_ROW = [0.9, 0.05, 0.1, 0.02, 0.2, 0.05, 0.1]  # sums to 1.42; marginal 1.42 / 7


def two_room_labels() -> np.ndarray:
    """10×10: room 3 = cols 0..3, room 7 = cols 6..9, cols 4..5 no room."""
    lab = np.zeros((10, 10), np.int32)
    lab[:, 0:4] = 3
    lab[:, 6:10] = 7
    return lab


TWO_ROOM_PROBS = np.array([[0.7, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0],
                           [0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0]])


def test_eq12_two_rooms_by_hand() -> None:
    table = table_with_bed_row(BED_ROW)
    # room 3: 0.7·0.9 + 0.1·0.05 + 0.2·0.2 = 0.675; room 7: 0.5·0.1 + 0.5·0.02 = 0.06
    np.testing.assert_allclose(room_goal_probability(TWO_ROOM_PROBS, table, BED), [0.675, 0.06])
    heat = semantic_heatmap(two_room_labels(), TWO_ROOM_PROBS, table, BED,
                            room_ids=np.array([3, 7]))
    assert heat.dtype == np.float32 and heat.shape == (10, 10)
    np.testing.assert_allclose(heat[:, 0:4], 0.675, rtol=1e-6)
    np.testing.assert_allclose(heat[:, 6:10], 0.06, rtol=1e-6)
    np.testing.assert_allclose(heat[:, 4:6], 1.42 / 7, rtol=1e-6)  # outside: the marginal
    heat_eps = semantic_heatmap(two_room_labels(), TWO_ROOM_PROBS, table, BED,
                                room_ids=np.array([3, 7]), outside="eps", eps=0.004)
    np.testing.assert_allclose(heat_eps[:, 4:6], 0.004, rtol=1e-6)
    # default ids 1..n; rows order follows room_ids, not label order
    heat_rev = semantic_heatmap(two_room_labels(), TWO_ROOM_PROBS[::-1].copy(), table, BED,
                                room_ids=np.array([7, 3]))
    np.testing.assert_array_equal(heat, heat_rev)


def test_eq12_huge_room_ids_take_the_sorted_path() -> None:
    lab = two_room_labels()
    big = 1 << 30
    lab[lab == 7] = big
    heat = semantic_heatmap(lab, TWO_ROOM_PROBS, table_with_bed_row(BED_ROW), BED,
                            room_ids=np.array([3, big]))
    np.testing.assert_allclose(heat[:, 6:10], 0.06, rtol=1e-6)
    np.testing.assert_allclose(heat[:, 0:4], 0.675, rtol=1e-6)


def test_object_given_room_from_counts() -> None:
    inst = np.zeros((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), np.int64)
    inst[BED, BEDROOM] = 8
    inst[BED, BATHROOM] = 0
    rooms = np.array([10, 4, 1, 1, 1, 1, 1])
    holding = np.zeros_like(inst)
    holding[BED, BEDROOM] = 8
    cooc = Cooccurrence(inst, rooms, holding, 1.0)
    presence = object_given_room(cooc, "presence")
    # (r + 1) / (R + 2): bedroom (8 + 1)/(10 + 2) = 0.75; bathroom (0 + 1)/(4 + 2) = 1/6
    assert presence[BED, BEDROOM] == pytest.approx(0.75)
    assert presence[BED, BATHROOM] == pytest.approx(1 / 6)
    m = object_given_room(cooc, "room_given_object")
    # (n + 1) / (Σn + 7): bedroom 9/15, every other 1/15
    assert m[BED, BEDROOM] == pytest.approx(9 / 15)
    assert m[BED, BATHROOM] == pytest.approx(1 / 15)
    with pytest.raises(ValueError, match="source"):
        object_given_room(cooc, "bayes")  # type: ignore[arg-type]


def test_eq12_on_a_room_graph_with_its_heuristic_prior() -> None:
    """Rooms with persistent ids 4 and 9; a bed seen in room 4; P(room | R) = the graph's own
    heuristic prior p^h (Eq. 6), as the "w/o GAT" agent uses it."""
    grid = empty_grid(40)
    grid[EXPLORED] = 1
    lab = np.zeros((40, 40), np.int32)
    lab[5:20, 5:20] = 4
    lab[5:20, 21:35] = 9
    grid[semantic_channel(BED), 8:14, 8:12] = 1.0
    m = np.full((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), 1 / NUM_ROOM_CLASSES)
    m[BED] = [0.8, 0.02, 0.03, 0.03, 0.05, 0.03, 0.04]
    graph = build_room_graph(grid, lab, m, GraphConfig(), RES)
    table = table_with_bed_row(BED_ROW)
    heat = semantic_heatmap_for_graph(graph, graph.prior, table, BED)
    for i in range(graph.num_nodes):
        expect = float(graph.prior[i].astype(np.float64) @ np.array(BED_ROW))
        np.testing.assert_allclose(heat[graph.mask(i)], expect, rtol=1e-5)
    assert heat[10, 10] > heat[10, 30]  # the room with the bed
    np.testing.assert_allclose(heat[lab == 0], 1.42 / 7, rtol=1e-6)


# ---- Eq. (13) -----------------------------------------------------------------------------


def left_half_grid() -> np.ndarray:
    """8×8: cols 0..3 explored, obstacle at (2, 3), plus explored cell (5, 4)."""
    g = empty_grid(8)
    g[EXPLORED, :, 0:4] = 1
    g[EXPLORED, 5, 4] = 1
    g[OBSTACLE, 2, 3] = 1
    return g


def cells(mask: np.ndarray) -> set[tuple[int, int]]:
    return {(int(r), int(c)) for r, c in zip(*np.nonzero(mask), strict=True)}


def test_frontier_exact_cells() -> None:
    f = frontier_mask(left_half_grid(), RES, min_length=0.0)
    # col 3 touches unknown col 4, except the obstacle (2, 3) and (5, 3), whose right
    # neighbour (5, 4) is explored (its other neighbours too); (5, 4) touches unknown.
    assert cells(f) == {(0, 3), (1, 3), (3, 3), (4, 3), (6, 3), (7, 3), (5, 4)}


def test_frontier_small_components_removed() -> None:
    # components (8-connected): {(0,3),(1,3)} 2 cells; {(3,3),(4,3),(5,4),(6,3),(7,3)} 5 cells
    f = frontier_mask(left_half_grid(), RES, min_length=3 * RES)  # keep >= 3 cells
    assert cells(f) == {(3, 3), (4, 3), (6, 3), (7, 3), (5, 4)}
    f = frontier_mask(left_half_grid(), RES, min_length=6 * RES)
    assert not f.any()


def test_frontier_clearance_and_map_edge() -> None:
    g = empty_grid(8)
    g[EXPLORED, :, 0:4] = 1
    g[OBSTACLE, 2, 3] = 1
    # clearance of one cell blocks the 4-neighbours of the obstacle: (1, 3), (3, 3), (2, 2)
    f = frontier_mask(g, RES, min_length=0.0, clearance=RES)
    assert cells(f) == {(0, 3), (4, 3), (5, 3), (6, 3), (7, 3)}
    # the map edge is not unknown space: a fully explored map has no frontier
    g[EXPLORED] = 1
    assert not frontier_mask(g, RES, min_length=0.0).any()


def test_retired_cells_only_leave_the_frontier_when_not_explored() -> None:
    g = left_half_grid()
    before = g.copy()
    plain = cells(frontier_mask(g, RES, min_length=0.0))
    retired = np.zeros(g.shape[1:], dtype=bool)
    retired[3:5, 3] = True  # two frontier cells of the explored half's right edge
    retired[0:8, 5:8] = True  # unknown cells only: no rim of new frontier cells there
    f = cells(frontier_mask(g, RES, min_length=0.0, retired=retired,
                             retired_are_explored=False))
    assert f == plain - {(3, 3), (4, 3)}
    assert (1, 3) in f and (5, 4) in f  # (5, 4) touches retired unknown cells: still frontier
    np.testing.assert_array_equal(g, before)  # the caller's map is not modified
    for flag in (False, True):
        with pytest.raises(ValueError, match="retired"):
            frontier_mask(g, RES, retired=retired.astype(np.uint8), retired_are_explored=flag)
        with pytest.raises(ValueError, match="retired"):
            frontier_mask(g, RES, retired=retired[:-1], retired_are_explored=flag)
    with pytest.raises(ValueError, match="also_explored"):
        cell_classes(g, RES, 0.0, retired[:-1])


def test_a_retired_disk_in_unknown_space_puts_no_frontier_on_its_rim() -> None:
    """The rule's reason: a disk of retired cells around a long-term goal at the edge of the
    explored area, counted as explored, put a frontier on the disk's rim, in unknown space."""
    g = empty_grid(40)
    g[EXPLORED, :, :20] = 1
    rr, cc = np.ogrid[:40, :40]
    disk_mask = (rr - 20) ** 2 + (cc - 19) ** 2 <= 10 ** 2
    f = frontier_mask(g, RES, min_length=0.0, retired=disk_mask, retired_are_explored=False)
    assert cells(f) == {(r, 19) for r in range(40)} - cells(disk_mask)
    assert not f[:, 20:].any()
    # counted as explored (the default), the disk's part in unknown space (columns >= 20) has
    # a frontier on its rim: exactly its cells with a 4-neighbour in unknown space
    rim = frontier_mask(g, RES, min_length=0.0, retired=disk_mask)
    unknown = ~disk_mask
    unknown[:, :20] = False
    want = {(r, c) for r, c in cells(disk_mask) if c >= 20 and any(
        0 <= r + dr < 40 and 0 <= c + dc < 40 and unknown[r + dr, c + dc]
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)))}
    assert {(r, c) for r, c in cells(rim) if c >= 20} == want
    assert rim[:, 20:].sum() > 20  # about half the rim of a radius-10 disk (π·10 cells)


def test_geometric_expert_values() -> None:
    f = np.array([[True, False], [False, True]])
    np.testing.assert_array_equal(geometric_expert(f, 0.01),
                                  np.array([[1, 0.01], [0.01, 1]], np.float32))


def test_frontier_gain_is_the_unknown_share_of_the_square_by_hand() -> None:
    """Explored cols 0..4 of a 10×10 map, unknown cols 5..9, frontier col 4. A 3×3 square
    (k = 1) around (r, 4) holds col 5's three unknown cells: 3/9; at the top and bottom rows the
    square leaves the map, whose outside counts as explored: 2/9. k = 2: 10/25 and 6/25."""
    explored = np.zeros((10, 10), bool)
    explored[:, :5] = True
    frontier = np.zeros((10, 10), bool)
    frontier[:, 4] = True
    m = frontier_gain_expert(frontier, explored, 1, 0.01)
    expect = np.full((10, 10), 0.01, np.float32)
    expect[1:9, 4] = 3 / 9
    expect[[0, 9], 4] = 2 / 9
    np.testing.assert_allclose(m, expect, rtol=1e-6)
    m = frontier_gain_expert(frontier, explored, 2, 0.01)
    np.testing.assert_allclose(m[2:8, 4], 10 / 25, rtol=1e-6)
    np.testing.assert_allclose(m[[0, 9], 4], 6 / 25, rtol=1e-6)
    # a frontier cell beside a one-cell pocket of unknown scores 1/9, less than open unknown
    explored[:] = True
    explored[5, 5] = False
    frontier[:] = False
    frontier[5, 4] = True
    assert frontier_gain_expert(frontier, explored, 1, 0.01)[5, 4] == pytest.approx(1 / 9)
    with pytest.raises(ValueError, match="radius_cells"):
        frontier_gain_expert(frontier, explored, 0, 0.01)
    with pytest.raises(ValueError, match="explored"):
        frontier_gain_expert(frontier, explored[:-1], 1, 0.01)


def test_poe_takes_the_frontier_gain_expert_when_asked() -> None:
    g, lab = house()
    table = table_with_bed_row(BED_ROW)
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])
    r0 = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG)
    cfg = CFG.model_copy(update={"frontier_gain_radius": 2 * RES})  # k = 2 cells
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg)
    explored = g[EXPLORED] > 0.5
    np.testing.assert_array_equal(r.frontier, r0.frontier)
    np.testing.assert_array_equal(r.cell_experts["geometric"],
                                  frontier_gain_expert(r.frontier, explored, 2, CFG.eps))
    assert not np.array_equal(r.experts["geometric"], r0.experts["geometric"])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4))
def test_frontier_gain_is_eps_off_the_frontier_and_a_share_on_it(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    explored = rng.random((24, 24)) < 0.6
    frontier = explored & (rng.random((24, 24)) < 0.3)
    m = frontier_gain_expert(frontier, explored, k, 0.01)
    np.testing.assert_array_equal(m[~frontier], np.float32(0.01))
    # brute force: the unknown count of the square (outside the map = explored) / its area
    for r, c in zip(*np.nonzero(frontier), strict=True):
        win = ~explored[max(r - k, 0):r + k + 1, max(c - k, 0):c + k + 1]
        assert m[r, c] == pytest.approx(max(win.sum() / (2 * k + 1) ** 2, 0.01), abs=1e-6)


def test_reachable_stops_at_walls_and_uses_nearest_passable_cell() -> None:
    blocked = np.zeros((6, 6), bool)
    blocked[:, 3] = True  # a wall splits the map
    r = reachable_mask(blocked, (2, 1), RES)
    assert cells(r) == {(i, j) for i in range(6) for j in range(3)}
    # agent's own cell blocked: the nearest passable cell (2, 2) decides the component
    assert cells(reachable_mask(blocked, (2, 3), RES)) == cells(r)


# ---- Eq. (11) -----------------------------------------------------------------------------


def test_product_and_normalisation_by_hand() -> None:
    a = np.array([[1.0, 2.0], [3.0, 4.0]])  # / max: .25 .5 .75 1
    b = np.array([[4.0, 0.5], [1.0, 2.0]])  # / max: 1 .125 .25 .5
    # products .25 .0625 .1875 .5, summing to exactly 1
    np.testing.assert_allclose(product_of_experts([a, b], 1e-3),
                               [[0.25, 0.0625], [0.1875, 0.5]], rtol=1e-12)


def test_eps_lower_bound_changes_the_result_as_computed() -> None:
    a = np.array([[1.0, 0.5]])
    b = np.array([[0.0, 1.0]])  # vetoes cell 0 ...
    c = np.array([[1.0, 0.01]])
    # ε = 0.1: a → [1, .5], b → [.1, 1], c → [1, .1]; products [.1, .05] → [2/3, 1/3]
    np.testing.assert_allclose(product_of_experts([a, b, c], 0.1), [[2 / 3, 1 / 3]])
    # ε = 1e-6: b → [1e-6, 1], c → [1, .01]; products [1e-6, .005]: b's veto wins
    p = product_of_experts([a, b, c], 1e-6)
    np.testing.assert_allclose(p, [[1e-6 / 0.005001, 0.005 / 0.005001]])
    assert p.argmax() == 1


def test_all_zero_expert_is_uniform() -> None:
    a = np.array([[1.0, 3.0]])
    np.testing.assert_allclose(product_of_experts([a, np.zeros((1, 2))], 1e-3), [[0.25, 0.75]])


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 5), st.integers(1, 3), st.floats(1e-6, 0.5), st.integers(0, 2),
       st.floats(1e-3, 1e3), st.integers(0, 2**31 - 1))
def test_poe_is_a_distribution_and_scale_invariant(g: int, k: int, eps: float, which: int,
                                                   scale: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    experts = [rng.uniform(0, 10, (g, g)) * (rng.random((g, g)) > 0.3) for _ in range(k)]
    p = product_of_experts(experts, eps)
    assert p.shape == (g, g) and (p >= 0).all() and math.isclose(p.sum(), 1.0, rel_tol=1e-12)
    scaled = list(experts)
    scaled[which % k] = scaled[which % k] * scale
    np.testing.assert_allclose(product_of_experts(scaled, eps), p, rtol=1e-9, atol=1e-15)


def test_pooling_max_mean_and_masked() -> None:
    v = np.arange(16, dtype=float).reshape(4, 4)
    np.testing.assert_array_equal(block_edges(4, 2), [0, 2, 4])
    np.testing.assert_array_equal(pool_to_grid(v, 2, "max"), [[5, 7], [13, 15]])
    np.testing.assert_array_equal(pool_to_grid(v, 2, "mean"), [[2.5, 4.5], [10.5, 12.5]])
    mask = np.zeros((4, 4), bool)
    mask[0, 0] = mask[3, 2] = True
    np.testing.assert_array_equal(pool_to_grid(v, 2, "max", mask, fill=-1), [[0, -1], [-1, 14]])
    np.testing.assert_array_equal(pool_to_grid(v, 2, "mean", mask, fill=-1),
                                  [[0, -1], [-1, 14]])
    np.testing.assert_array_equal(block_edges(10, 3), [0, 3, 7, 10])  # uneven: rounded
    w = np.arange(25, dtype=float).reshape(5, 5)  # uneven blocks: edges [0, 2, 5]
    np.testing.assert_array_equal(block_edges(5, 2), [0, 2, 5])
    np.testing.assert_array_equal(pool_to_grid(w, 2, "max"), [[6, 9], [21, 24]])
    np.testing.assert_array_equal(pool_to_grid(w, 2, "mean"), [[3, 5.5], [15.5, 18]])


# ---- the map goal -------------------------------------------------------------------------

S = 40
AGENT = ((10 + 0.5) * RES, (20 + 0.5) * RES)  # map (x, y) of cell (row 20, col 10)
CFG = GoalConfig(goal_grid_size=4, clearance=RES, frontier_min_length=0.0, eps=0.01,
                 pooling="max")  # the hand-computed values below pool by max


def house() -> tuple[np.ndarray, np.ndarray]:
    """40×40, blocks of 10 cells. Explored rows 10..28 × cols 5..34; walls: row 10 (top),
    col 5 (left), col 20 rows 10..28 except a door rows 15..24, row 28 cols 20..34 (room 2's
    bottom). Room 1 = rows 11..28 × cols 6..19, open at the bottom (row 29 unknown); room 2 =
    rows 11..27 × cols 21..34, open at the right (col 35 unknown).

    With a one-cell clearance the frontier is row 28 cols 7..18 (room 1: blocks (2,0),
    (2,1)) and col 34 rows 12..26 (room 2: blocks (1,3), (2,3))."""
    g = empty_grid(S)
    g[EXPLORED, 10:29, 5:35] = 1
    g[OBSTACLE, 10, 5:35] = 1
    g[OBSTACLE, 10:29, 5] = 1
    g[OBSTACLE, 10:29, 20] = 1
    g[OBSTACLE, 15:25, 20] = 0
    g[OBSTACLE, 28, 20:35] = 1
    lab = np.zeros((S, S), np.int32)
    lab[11:29, 6:20] = 1
    lab[11:28, 21:35] = 2
    return g, lab


def test_house_frontier_is_as_documented() -> None:
    g, _ = house()
    f = frontier_mask(g, RES, min_length=0.0, clearance=RES)
    expect = {(28, c) for c in range(7, 19)} | {(r, 34) for r in range(12, 27)}
    assert cells(f) == expect


def expected_distribution(h1: float, h2: float, marginal: float, eps: float) -> np.ndarray:
    """Eq. (11) on the house by hand, uniform π: semantic blocks (max over room cells):
    rows 1-2 × cols 0-1 = room 1, rows 1-2 × cols 2-3 = room 2, rows 0 and 3 = marginal;
    geometric 1 on (2,0), (2,1), (1,3), (2,3), ε elsewhere."""
    sem = np.full((4, 4), marginal)
    sem[1:3, 0:2] = h1
    sem[1:3, 2:4] = h2
    sem = np.maximum(sem / sem.max(), eps)
    geo = np.full((4, 4), eps)
    for b in ((2, 0), (2, 1), (1, 3), (2, 3)):
        geo[b] = 1.0
    p = sem * geo
    return p / p.sum()


def test_goal_in_the_likely_room_by_hand() -> None:
    g, lab = house()
    table = table_with_bed_row([0.9, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1])
    marginal = 1.45 / 7
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])  # room 2 is the bedroom
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG)
    np.testing.assert_allclose(r.distribution, expected_distribution(0.05, 0.9, marginal, 0.01))
    # blocks (1,3) and (2,3) tie; (2,3)'s centre (24.5, 34.5) is nearer the agent (20, 10).
    # Its frontier cells col 34 rows 20..26: (24,34), (25,34) tie at 0.707 → row-major.
    assert r.block == (2, 3) and r.goal_cell == (24, 34) and r.source == "frontier"
    assert cells(r.goal_mask) == {(24, 34)}
    # swap the rooms: room 1 bedroom → blocks (2,0)/(2,1); (2,1) nearer; row 28 cols 10..18,
    # centre col 14.5 → (28, 14)
    r = poe_goal(g, lab, probs[::-1].copy(), table, BED, Pose(*AGENT, 0.3), RES, CFG)
    np.testing.assert_allclose(r.distribution, expected_distribution(0.9, 0.05, marginal, 0.01))
    assert r.block == (2, 1) and r.goal_cell == (28, 14)


def test_semantic_floor_lifts_unlikely_rooms_to_the_unknown_room_value_by_hand() -> None:
    """κ = 1: the bathroom's 0.05 rises to the marginal 1.45/7 ≈ 0.207 (an unknown room),
    the bedroom's 0.9 stays; κ = 0.5 floors at 0.104; κ = 0 is Eq. (12) as before."""
    g, lab = house()
    table = table_with_bed_row([0.9, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1])
    marginal = 1.45 / 7
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])
    for kappa, h1 in ((1.0, marginal), (0.5, 0.5 * marginal), (0.0, 0.05)):
        cfg = CFG.model_copy(update={"semantic_floor": kappa})
        r = poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg)
        np.testing.assert_allclose(r.distribution,
                                   expected_distribution(h1, 0.9, marginal, 0.01), rtol=1e-6)
        assert r.cell_experts["semantic"].min() == pytest.approx(max(kappa * marginal, 0.05),
                                                                 rel=1e-6)
    # a floor above the bedroom's own value makes the two rooms equal: the geometric tie-break
    table = table_with_bed_row([0.08, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1])  # marginal 0.63/7
    cfg = CFG.model_copy(update={"semantic_floor": 1.0})
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg)
    np.testing.assert_allclose(r.experts["semantic"], np.full((4, 4), 0.63 / 7), rtol=1e-6)


def test_heat_spread_carries_room_values_beyond_the_rooms_by_hand() -> None:
    """heat_spread = 2 cells: the door cells between the rooms (label 0) take the bedroom's
    0.9 (the larger of the two rooms within 2 cells), so do the bathroom's cells within 2 cells
    of the bedroom; the unknown row below the bathroom takes its 0.05 up to 2 cells away, the
    marginal beyond; rooms farther than 2 cells from the bedroom keep their own value. The
    semantic expert is then pooled over the spread cells too."""
    g, lab = house()
    table = table_with_bed_row([0.9, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1])
    marginal = 1.45 / 7
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])
    cfg = CFG.model_copy(update={"heat_spread": 2 * RES})
    heat = poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg).cell_experts["semantic"]
    assert heat[20, 20] == pytest.approx(0.9)  # the door: 1 cell from either room
    assert heat[15, 19] == pytest.approx(0.9)  # bathroom, 2 cells from the bedroom
    assert heat[15, 18] == pytest.approx(0.05)  # bathroom, 3 cells from it
    assert heat[29, 10] == pytest.approx(0.05) and heat[30, 10] == pytest.approx(0.05)
    assert heat[31, 10] == pytest.approx(marginal)
    assert heat[5, 10] == pytest.approx(marginal)  # far from every room
    off = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG).cell_experts["semantic"]
    assert off[20, 20] == pytest.approx(marginal) and off[15, 19] == pytest.approx(0.05)


def test_without_the_semantic_expert_the_rooms_do_not_matter() -> None:
    """use_semantic_expert=false: Eq. (11) of the geometric expert alone (uniform π), so the
    bathroom's frontier ties with the bedroom's and swapping the room types changes nothing."""
    g, lab = house()
    table = table_with_bed_row([0.9, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1])
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])
    cfg = CFG.model_copy(update={"use_semantic_expert": False})
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg)
    flat = expected_distribution(1.0, 1.0, 1.0, 0.01)  # every semantic block equal
    np.testing.assert_allclose(r.distribution, flat)
    swapped = poe_goal(g, lab, probs[::-1].copy(), table, BED, AGENT, RES, cfg)
    np.testing.assert_array_equal(swapped.distribution, r.distribution)
    assert swapped.block == r.block
    on = poe_goal(g, lab, probs[::-1].copy(), table, BED, AGENT, RES, CFG)
    assert not np.allclose(on.distribution, r.distribution)


def test_goal_cell_is_reachable_free_and_inside_block() -> None:
    g, lab = house()
    table = table_with_bed_row(BED_ROW)
    explored, blocked, traversable = cell_classes(g, RES, CFG.clearance)
    reach = reachable_mask(blocked, (20, 10), RES)
    rng = np.random.default_rng(5)
    for trial in range(20):
        probs = rng.dirichlet(np.ones(NUM_ROOM_CLASSES), size=2)
        policy = rng.dirichlet(np.ones(16)).reshape(4, 4)
        r = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG, policy=policy)
        assert r.goal_cell is not None, trial
        rs, cs = r.block_slices(*r.block)
        assert rs.start <= r.goal_cell[0] < rs.stop and cs.start <= r.goal_cell[1] < cs.stop
        assert traversable[r.goal_cell] and reach[r.goal_cell]
        assert r.selectable[r.block]
        assert r.distribution[r.block] >= r.distribution[r.selectable].max() * (1 - 1e-9)


def test_uniform_policy_leaves_the_other_two_experts() -> None:
    g, lab = house()
    table = table_with_bed_row(BED_ROW)
    probs = np.stack([one_hot(BEDROOM), 0.5 * (one_hot(BATHROOM) + one_hot(3))])
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG)
    two = product_of_experts([r.experts["semantic"], r.experts["geometric"]], CFG.eps)
    np.testing.assert_allclose(r.distribution, two, rtol=1e-12)
    r2 = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG, policy=np.full((4, 4), 1 / 16))
    np.testing.assert_allclose(r2.distribution, two, rtol=1e-12)


def test_policy_steers_the_goal() -> None:
    g, lab = house()
    table = table_with_bed_row(BED_ROW)
    probs = np.stack([one_hot(BEDROOM), one_hot(BEDROOM)])
    policy = np.full((4, 4), 0.01 / 15)
    policy[1, 3] = 0.99
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG, policy=policy)
    assert r.block == (1, 3)
    # frontier col 34 rows 12..19; block centre (14.5, 34.5) → (14, 34)
    assert r.goal_cell == (14, 34)


def test_unreachable_frontier_is_not_a_goal() -> None:
    g, lab = house()
    # a sealed box rows 31..38 × cols 25..38: explored inside, an unknown hole at (34..35,
    # 31..32): its rim is frontier but no path leads there from the agent
    g[EXPLORED, 31:39, 25:39] = 1
    g[OBSTACLE, 31, 25:39] = g[OBSTACLE, 38, 25:39] = 1
    g[OBSTACLE, 31:39, 25] = g[OBSTACLE, 31:39, 38] = 1
    g[EXPLORED, 34:36, 31:33] = 0
    lab[32:38, 26:38] = 3
    lab[34:36, 31:33] = 0
    table = table_with_bed_row(BED_ROW)
    probs = np.stack([one_hot(BATHROOM), one_hot(BATHROOM), one_hot(BEDROOM)])
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG)
    assert r.goal_cell is not None and r.goal_cell[0] < 31
    assert not r.frontier[31:39, 25:39].any()
    loose = CFG.model_copy(update={"reachable_only": False})
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, loose)
    assert r.block == (3, 3) and 31 < r.goal_cell[0] < 38 and r.source == "frontier"
    # the agent's own path (passable) through room 2's bottom wall and the box's top wall
    # opens the box to the reachability, and nothing else changes
    path = np.zeros((S, S), bool)
    path[26:34, 30] = True
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG, passable=path)
    assert r.block == (3, 3) and 31 < r.goal_cell[0] < 38 and r.source == "frontier"
    assert not r.frontier[path].any()  # passable, not explored: no frontier of its own
    with pytest.raises(ValueError, match="passable"):
        poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG, passable=path.astype(np.uint8))


def test_no_frontier_falls_back_to_traversable_cells() -> None:
    g, lab = house()
    g[EXPLORED] = 1  # everything seen: no frontier anywhere
    table = table_with_bed_row(BED_ROW)
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG)
    assert not r.frontier.any() and r.source == "traversable"
    assert r.block[1] in (2, 3)  # room 2 (the bedroom) blocks
    explored, blocked, traversable = cell_classes(g, RES, CFG.clearance)
    assert traversable[r.goal_cell]


def test_nothing_explored_gives_no_goal() -> None:
    r = poe_goal(empty_grid(S), np.zeros((S, S), np.int32), np.zeros((0, 7)),
                 table_with_bed_row(BED_ROW), BED, AGENT, RES, CFG)
    assert r.source == "none" and r.goal_cell is None and r.block is None
    assert not r.goal_mask.any()
    assert math.isclose(r.distribution.sum(), 1.0)


def test_sampling_is_seeded_and_follows_the_distribution() -> None:
    g, lab = house()
    table = table_with_bed_row(BED_ROW)
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])
    cfg = CFG.model_copy(update={"selection": "sample", "eps": 0.3})
    a = [poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg,
                  rng=np.random.default_rng(11)).block for _ in range(3)]
    assert len(set(a)) == 1  # same seed, same draw
    rng = np.random.default_rng(0)
    n = 600
    counts = np.zeros((4, 4))
    first = poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg, rng=rng)
    q = np.where(first.selectable, first.distribution, 0)
    q /= q.sum()
    for _ in range(n):
        counts[poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg, rng=rng).block] += 1
    assert counts[~first.selectable].sum() == 0
    # binomial 4-sigma band per block
    sigma = np.sqrt(n * q * (1 - q))
    assert (np.abs(counts - n * q) <= 4 * sigma + 1).all()


# ---- detection and STOP -------------------------------------------------------------------

DET = GoalConfig(detection_min_area=9 * RES * RES, detection_min_footprint=0.0)  # 9 cells


def detection_grid() -> np.ndarray:
    g = empty_grid(30)
    ch = semantic_channel(BED)
    g[ch, 10:13, 10:13] = 0.95  # 9 cells: accepted
    g[ch, 20, 20:22] = 1.0  # 2 cells: rejected
    g[ch, 25:29, 2:6] = 0.85  # below the threshold
    g[semantic_channel(goal_index("toilet")), 0:5, 0:5] = 1.0  # another class
    return g


def test_detection_blob() -> None:
    d = detect_goal(detection_grid(), BED, RES, DET)
    assert d.found and d.blob_sizes == (9,) and d.rejected_sizes == (2,)
    assert cells(d.mask) == {(r, c) for r in range(10, 13) for c in range(10, 13)}
    assert d.max_confidence == pytest.approx(1.0)
    lower = DET.model_copy(update={"detection_threshold": 0.8})
    assert detect_goal(detection_grid(), BED, RES, lower).blob_sizes == (16, 9)
    assert not detect_goal(detection_grid(), goal_index("tv"), RES, DET).found


def test_detection_scales_the_smallest_blob_with_the_class_footprint() -> None:
    from common.ssag.node_features import TYPICAL_FOOTPRINT_M2

    grid = np.zeros((19, 40, 40), np.float32)
    couch, chair = goal_index("couch"), goal_index("chair")
    grid[4 + couch, 5:10, 5:10] = 0.95  # 25 cells = 0.0625 m²
    grid[4 + chair, 5:10, 5:10] = 0.95
    cfg = GoalConfig(detection_min_area=0.0, detection_min_footprint=0.1)
    # couch: 0.1 × 1.7 m² = 68 cells needed; chair: 0.1 × 0.25 m² = 10 cells
    assert math.ceil(0.1 * TYPICAL_FOOTPRINT_M2[couch] / RES**2 - 1e-6) == 68
    assert not detect_goal(grid, couch, RES, cfg).found
    assert detect_goal(grid, chair, RES, cfg).found
    grid[4 + couch, 5:15, 5:15] = 0.95  # 100 cells
    assert detect_goal(grid, couch, RES, cfg).blob_sizes == (100,)


def test_stop_just_inside_and_outside() -> None:
    mask = detect_goal(detection_grid(), BED, RES, DET).mask
    # nearest cell to a point east of the blob: (11, 12), centre (0.625, 0.575)
    cx, cy = 12.5 * RES, 11.5 * RES
    limit = 1.0 - 0.25
    assert should_stop((cx + limit - 1e-6, cy), mask, RES, 1.0, 0.25)
    assert not should_stop((cx + limit + 1e-6, cy), mask, RES, 1.0, 0.25)
    # diagonal from the corner cell (12, 12), centre (0.625, 0.625)
    d = (limit - 1e-6) / math.sqrt(2)
    assert should_stop(Pose(cx + d, 12.5 * RES + d, 0.0), mask, RES, 1.0, 0.25)
    assert distance_to_mask((cx + 0.3, cy), mask, RES) == pytest.approx(0.3)
    assert not should_stop((cx, cy), np.zeros_like(mask), RES, 1.0, 0.25)  # no goal
    with pytest.raises(ValueError, match="stop_margin"):
        should_stop((cx, cy), mask, RES, 1.0, 1.0)


@settings(max_examples=60, deadline=None)
@given(cells=st.lists(st.tuples(st.integers(0, 39), st.integers(0, 49)), max_size=8),
       x=st.floats(-1.0, 3.5), y=st.floats(-1.0, 3.0))
def test_distance_to_mask_is_the_nearest_cell_centre_by_brute_force(cells, x, y) -> None:
    """The bounding-box crop changes nothing: the same float as the minimum over all cells."""
    mask = np.zeros((40, 50), bool)
    for r, c in cells:
        mask[r, c] = True
    want = min((math.hypot((c + 0.5) * RES - x, (r + 0.5) * RES - y) for r, c in set(cells)),
               default=math.inf)
    assert distance_to_mask((x, y), mask, RES) == pytest.approx(want, rel=1e-12, abs=0)


# ---- bad input ----------------------------------------------------------------------------


def test_bad_inputs_raise_clear_errors() -> None:
    g, lab = house()
    table = table_with_bed_row(BED_ROW)
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])

    def run(**kw):
        args = dict(grid=g, labels=lab, room_probs=probs, object_given_room=table, goal=BED,
                    agent=AGENT, resolution=RES, config=CFG)
        args.update(kw)
        return poe_goal(**args)

    with pytest.raises(ValueError, match="grid"):
        run(grid=g[:5])
    with pytest.raises(ValueError, match="goal"):
        run(goal=6)
    with pytest.raises(ValueError, match="goal"):
        run(goal=-1)
    with pytest.raises(ValueError, match="goal"):
        run(goal=True)
    with pytest.raises(ValueError, match=r"rows \[1\] sum to \[0\.9\]"):
        run(room_probs=np.stack([one_hot(0), 0.9 * one_hot(1)]))
    with pytest.raises(ValueError, match="negative"):
        run(room_probs=np.stack([one_hot(0), one_hot(1) * 1.5 - 0.5 * one_hot(2)]))
    nan_probs = probs.copy()
    nan_probs[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        run(room_probs=nan_probs)
    with pytest.raises(ValueError, match="room_probs"):
        run(room_probs=probs[:, :6])
    with pytest.raises(ValueError, match=r"rooms \[2\] have no row"):
        run(room_probs=probs[:1])
    with pytest.raises(ValueError, match="labels"):
        run(labels=lab[:10])
    with pytest.raises(ValueError, match="object_given_room"):
        run(object_given_room=table * 2)
    with pytest.raises(ValueError, match="object_given_room"):
        run(object_given_room=table[:6])
    with pytest.raises(ValueError, match="policy"):
        run(policy=np.full((3, 3), 1 / 9))
    with pytest.raises(ValueError, match="policy: must sum to 1"):
        run(policy=np.full((4, 4), 0.1))
    with pytest.raises(ValueError, match="policy"):
        run(policy=np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="agent"):
        run(agent=(-1.0, 0.5))
    with pytest.raises(ValueError, match="agent"):
        run(agent=(np.nan, 0.5))
    bad = g.copy()
    bad[EXPLORED, 0, 0] = np.nan
    with pytest.raises(ValueError, match="channel 1"):
        run(grid=bad)
    with pytest.raises(ValueError, match="room_ids"):
        semantic_heatmap(lab, probs, table, BED, room_ids=np.array([1, 1]))
    with pytest.raises(ValueError, match="eps"):
        product_of_experts([np.ones((2, 2))], 0.0)
    with pytest.raises(ValueError, match="experts\\[1\\]"):
        product_of_experts([np.ones((2, 2)), -np.ones((2, 2))], 0.1)
    nan_goal = detection_grid()
    nan_goal[semantic_channel(BED), 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        detect_goal(nan_goal, BED, RES, DET)
    with pytest.raises(ValueError, match="goal"):
        detect_goal(detection_grid(), 6, RES, DET)


def test_config_fields_fail_naming_the_field() -> None:
    assert load_config().goals == GoalConfig()
    with pytest.raises(ConfigError, match="goals.eps"):
        load_config(overrides=["goals.eps=0"])
    with pytest.raises(ConfigError, match="goals.pooling"):
        load_config(overrides=["goals.pooling=median"])
    with pytest.raises(ConfigError, match="goals.goal_grid_size"):
        load_config(overrides=["goals.goal_grid_size=0"])
    with pytest.raises(ConfigError, match="goals.semantic_floor"):
        load_config(overrides=["goals.semantic_floor=1.5"])
    with pytest.raises(ConfigError, match="goals.frontier_gain_radius"):
        load_config(overrides=["goals.frontier_gain_radius=-1"])
    with pytest.raises(ConfigError, match="goals.heat_spread"):
        load_config(overrides=["goals.heat_spread=-0.5"])
    cfg = load_config(overrides=["goals.selection=sample", "goals.goal_grid_size=12"]).goals
    assert cfg.selection == "sample" and cfg.goal_grid_size == 12


# ---- the distance expert (ours, GoalConfig.distance_scale) -----------------------------------


def test_block_distances_on_the_house_by_hand() -> None:
    """Agent at cell (20, 10) in room 1. Room 1's frontier (row 28) is 8 cells straight down:
    block (2,1)'s nearest candidate (28, 10) at 0.40 m. Room 2's frontier (col 34) is reached
    through the door (rows 16..23 passable at a one-cell clearance) along row 20: block
    (2,3)'s nearest candidate (20, 34) at 24 cells = 1.20 m. A block with no frontier takes its
    traversable cells: (1,0)'s nearest is (19, 9), one diagonal = 0.0707 m. Closing the door
    makes room 2 unreachable: inf."""
    from common.goals.poe import block_distances

    g, _ = house()
    _, blocked, traversable = cell_classes(g, RES, CFG.clearance)
    frontier = frontier_mask(g, RES, min_length=0.0, clearance=RES)
    d = block_distances(blocked, traversable, frontier, (20, 10), RES, 4)
    assert d[2, 1] == pytest.approx(0.40, abs=0.005)
    assert d[2, 3] == pytest.approx(1.20, abs=0.01)
    assert d[1, 0] == pytest.approx(RES * math.sqrt(2), abs=0.02)  # FMM next to a point source
    assert np.isinf(d[0, 0]) and np.isinf(d[3, 3])  # no candidate cell at all
    g[OBSTACLE, 15:25, 20] = 1  # close the door
    _, blocked, traversable = cell_classes(g, RES, CFG.clearance)
    d = block_distances(blocked, traversable, frontier, (20, 10), RES, 4)
    assert np.isinf(d[2, 3]) and np.isinf(d[1, 3]) and d[2, 1] == pytest.approx(0.40, abs=0.005)


def test_distance_expert_turns_the_choice_to_the_near_room_when_lambda_is_small() -> None:
    """Room 2 (the bedroom, P(bed) 0.9) against room 1 (0.05): semantic ratio 1/18. The
    distance expert is exp(-d_b/λ) of block_distances, so it multiplies (2,1) by
    exp((d(2,3) - d(2,1))/λ) ≈ exp(0.78/λ) relative to (2,3): ≈ e^3.9 at λ = 0.2 outweighs
    18×, e^0.78 at λ = 1 does not (ε = 1e-4 so that no floor binds). λ = 0 (the default) is
    the paper's Eq. (11): no distance expert."""
    from common.goals.poe import block_distances

    g, lab = house()
    table = table_with_bed_row([0.9, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1])
    probs = np.stack([one_hot(BATHROOM), one_hot(BEDROOM)])
    cfg = CFG.model_copy(update={"eps": 1e-4})
    paper = poe_goal(g, lab, probs, table, BED, AGENT, RES, cfg)
    assert "distance" not in paper.experts and paper.block == (2, 3)
    far = poe_goal(g, lab, probs, table, BED, AGENT, RES,
                   cfg.model_copy(update={"distance_scale": 1.0}))
    assert far.block == (2, 3)
    near = poe_goal(g, lab, probs, table, BED, AGENT, RES,
                    cfg.model_copy(update={"distance_scale": 0.2}))
    assert near.block == (2, 1) and near.source == "frontier"
    _, blocked, traversable = cell_classes(g, RES, cfg.clearance)
    d = block_distances(blocked, traversable, near.frontier, (20, 10), RES, 4)
    e = near.experts["distance"]
    np.testing.assert_allclose(e, np.where(np.isfinite(d), np.exp(-d / 0.2), 0.0), rtol=1e-12)
    expect = near.experts["semantic"] / near.experts["semantic"].max()
    expect = np.maximum(expect, cfg.eps) * np.maximum(near.experts["geometric"], cfg.eps) \
        * np.maximum(e / e.max(), cfg.eps)
    np.testing.assert_allclose(near.distribution, expect / expect.sum(), rtol=1e-9)
    with pytest.raises(ConfigError, match="distance_scale"):
        load_config(overrides=["goals.distance_scale=-1"])


def test_goal_min_distance_leaves_out_the_cells_next_to_the_agent() -> None:
    """Agent at (20, 10); room 1's frontier is row 28 cols 7..18. Within 0.5 m (10 cells,
    centre to centre) lie cols 5..15 of row 28 (8² + 5² < 10²), so cols 16..18 are left, and
    block (2,0) (cols 7..9) has no frontier. With room 1 the likely room, the goal is the
    frontier cell of block (2,1) nearest its centre among those left: (28, 16)."""
    g, lab = house()
    table = table_with_bed_row([0.9, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1])
    probs = np.stack([one_hot(BEDROOM), one_hot(BATHROOM)])  # room 1 is the bedroom
    base = poe_goal(g, lab, probs, table, BED, AGENT, RES, CFG)
    assert base.block == (2, 1) and base.goal_cell == (28, 14)
    r = poe_goal(g, lab, probs, table, BED, AGENT, RES,
                 CFG.model_copy(update={"goal_min_distance": 0.5}))
    row28 = {c for (rr, c) in cells(r.frontier) if rr == 28}
    assert row28 == {16, 17, 18}
    assert r.block == (2, 1) and r.goal_cell == (28, 16)
    assert math.dist(r.goal_cell, (20, 10)) * RES >= 0.5
    # a radius that would leave nothing traversable leaves the masks as they were
    far = poe_goal(g, lab, probs, table, BED, AGENT, RES,
                   CFG.model_copy(update={"goal_min_distance": 5.0}))
    assert cells(far.frontier) == cells(base.frontier)
