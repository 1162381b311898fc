"""Room node features (§3.2.2): Eq. (1), the room extents and Eq. (2)–(4), Eq. (5)–(6), worked
out by hand on small maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES, object_index, room_index
from common.config import GraphConfig
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE, semantic_channel
from common.ssag.node_features import (
    EXP,
    GEO,
    MAX_DIRECT_ID,
    NODE_DIM,
    NODE_FEATURE_NAMES,
    OBJ,
    PRIOR,
    TYPICAL_FOOTPRINT_M2,
    compact_labels,
    footprint_cells,
    prior_evidence,
    room_extents,
    room_type_prior,
    scan_rooms,
)
from common.ssag.room_graph import build_room_graph

RES = 0.05
BED = object_index("bed")
CHAIR = object_index("chair")
UNIFORM = np.full((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), 1.0 / NUM_ROOM_CLASSES)


def blank(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """A fully explored, obstacle-free map and an empty label map."""
    sem = np.zeros((NUM_CHANNELS, h, w), dtype=np.float32)
    sem[EXPLORED] = 1.0
    return sem, np.zeros((h, w), dtype=np.int32)


def test_layout() -> None:
    assert NODE_DIM == 31 and len(NODE_FEATURE_NAMES) == 31
    assert (GEO, OBJ, EXP, PRIOR) == (slice(0, 6), slice(6, 21), slice(21, 24), slice(24, 31))
    assert NODE_FEATURE_NAMES[OBJ.start + BED] == "obj_bed"
    assert NODE_FEATURE_NAMES[PRIOR.start + room_index("living room")] == "prior_living_room"


def test_eq1_mean_confidence_over_the_room() -> None:
    sem, lab = blank(30, 30)
    lab[5:15, 5:15] = 1  # 100 cells
    sem[semantic_channel(BED), 6:10, 6:11] = 0.9  # 4 × 5 = 20 cells inside the room
    sem[semantic_channel(BED), 20:25, 20:25] = 1.0  # outside every room: not counted
    sem[semantic_channel(CHAIR), 5:15, 5:15] = 1.0  # everywhere in the room
    sem[semantic_channel(object_index("tv")), 5:15, 5:15] = 2.5  # out-of-range input
    g = build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES)
    s = g.node_features[0, OBJ]
    assert s[BED] == pytest.approx(20 * 0.9 / 100)  # = 0.18
    assert s[CHAIR] == pytest.approx(1.0)
    assert s[object_index("tv")] == 1.0  # min(1, ·) of Eq. (1)
    assert g.object_mass[0, BED] == pytest.approx(18.0)
    assert np.count_nonzero(s) == 3


def exploration_map() -> tuple[np.ndarray, np.ndarray]:
    """Room 1 = rows 10..19 × cols 10..19, walls (explored obstacles) along rows 9 and 20 (cols
    9..39) and col 9; the strip rows 10..19 × cols 20..39 is unexplored; the rest explored."""
    sem, lab = blank(40, 40)
    lab[10:20, 10:20] = 1
    for sl in ((9, slice(9, 40)), (20, slice(9, 40)), (slice(9, 21), 9)):
        sem[(OBSTACLE, *sl)] = 1.0
    sem[EXPLORED, 10:20, 20:40] = 0.0
    return sem, lab


def test_eq2_to_eq4_on_a_partially_explored_room() -> None:
    sem, lab = exploration_map()
    cfg = GraphConfig(extent_distance=0.25)  # 5 cells
    ext = room_extents(sem, lab, cfg, RES)
    # extent = the room + 5 unknown columns 20..24 (the walls stop it): 10 × 15 = 150 cells
    expect = np.zeros_like(lab)
    expect[10:20, 10:25] = 1
    np.testing.assert_array_equal(ext, expect)
    v = build_room_graph(sem, lab, UNIFORM, cfg, RES).node_features[0, EXP]
    # Eq. (2): 100 explored of 150
    assert v[0] == pytest.approx(100 / 150)
    # Eq. (3): ring = rows 9..20 × cols 9..25 minus the extent = 12·17 − 150 = 54 cells;
    # explored: rows 9 and 20 (2 × 17) and col 9 (10) = 44; col 25 (10) is unknown
    assert v[1] == pytest.approx(44 / 54)
    # Eq. (4), K = 3×3: unknown extent cells next to an explored cell: col 20 (10) and rows
    # 10 and 19 of cols 21..24 (next to the walls, 8) = 18
    assert v[2] == pytest.approx(18 / 150)
    # K = 5×5: cols 20-21 (20) + rows 10, 11, 18, 19 of cols 22..24 (12) = 32
    v5 = build_room_graph(sem, lab, UNIFORM, cfg.model_copy(update={"frontier_kernel": 5}),
                          RES).node_features[0, EXP]
    assert v5[2] == pytest.approx(32 / 150)


def test_fully_explored_room_and_zero_extent() -> None:
    sem, lab = exploration_map()
    sem[EXPLORED] = 1.0  # everything seen
    v = build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES).node_features[0, EXP]
    assert v.tolist() == [1.0, 1.0, 0.0]
    sem, lab = exploration_map()
    cfg = GraphConfig(extent_distance=0.0)  # the literal Eq. (2)-(4) on the room's cells
    np.testing.assert_array_equal(room_extents(sem, lab, cfg, RES), lab)
    v = build_room_graph(sem, lab, UNIFORM, cfg, RES).node_features[0, EXP]
    # ring = 12 × 12 − 100 = 44 cells, of which col 20 rows 10..19 (10) are unknown
    assert v.tolist() == pytest.approx([1.0, 34 / 44, 0.0])


def test_extent_distance_is_octagonal_around_a_corner() -> None:
    # a 1-cell room in an unknown, obstacle-free 41×41 map; 6 layers (4-, 8-, 4-, ... steps)
    sem = np.zeros((NUM_CHANNELS, 41, 41), np.float32)
    lab = np.zeros((41, 41), np.int32)
    lab[20, 20] = 1
    ext = room_extents(sem, lab, GraphConfig(extent_distance=0.30), RES)
    # 3 four-neighbour layers (one axis step each) and 3 eight-neighbour layers (up to one
    # step on each axis): reached = max(|dr|, |dc|) <= 6 and |dr| + |dc| <= 6 + 3
    dr, dc = np.mgrid[-20:21, -20:21]
    expect = (np.maximum(abs(dr), abs(dc)) <= 6) & (abs(dr) + abs(dc) <= 9)
    np.testing.assert_array_equal(ext == 1, expect)
    # the octagon's diagonal reach 4.5·√2 = 6.4 cells vs 6 along the axes (Euclidean: 6)
    assert ext[24, 24] == 1 and ext[25, 25] == 0


@pytest.mark.parametrize("left,right", [(1, 2), (2, 1)])
def test_unknown_cells_go_to_the_nearest_room_ties_to_the_smaller_id(left: int,
                                                                     right: int) -> None:
    sem, lab = blank(30, 30)
    sem[OBSTACLE, 9, :] = sem[OBSTACLE, 20, :] = 1.0
    lab[10:20, 2:10] = left  # columns 2..9
    lab[10:20, 17:25] = right  # columns 17..24
    sem[EXPLORED, 10:20, 10:17] = 0.0  # the 7-column unknown gap 10..16
    ext = room_extents(sem, lab, GraphConfig(extent_distance=0.5), RES)
    # column 10 + j is j + 1 from the left room and 7 − j from the right one: columns 10..12
    # go left, 14..16 right, and column 13 (4 from both) to the smaller id, 1
    assert (ext[10:20, 10:13] == left).all() and (ext[10:20, 14:17] == right).all()
    assert (ext[10:20, 13] == 1).all()


def test_extent_does_not_cross_obstacles_or_explored_free_space() -> None:
    sem, lab = blank(20, 40)
    lab[5:15, 2:10] = 1
    sem[EXPLORED, 5:15, 10:12] = 0.0  # unknown next to the room ...
    sem[OBSTACLE, 5:15, 12] = 1.0  # ... then an obstacle line (unexplored obstacle)
    sem[EXPLORED, 5:15, 13:20] = 0.0  # unknown behind it: unreachable
    ext = room_extents(sem, lab, GraphConfig(extent_distance=1.0), RES)
    assert (ext[5:15, 10:12] == 1).all()
    assert not ext[:, 12:].any()


def test_saturating_footprint_table() -> None:
    assert TYPICAL_FOOTPRINT_M2.shape == (NUM_OBJECT_CLASSES,)
    a = footprint_cells(RES)
    assert a[BED] == pytest.approx(3.0 / RES**2)  # 1200 cells
    assert a.min() >= 1.0
    # at 1 m per cell the small classes are clamped to one cell
    assert footprint_cells(1.0).tolist() == np.maximum(1.0, TYPICAL_FOOTPRINT_M2).tolist()


def test_eq5_eq6_literal_and_saturating() -> None:
    m = UNIFORM.copy()
    m[BED] = [0.7] + [0.05] * 6
    mass = np.zeros((1, NUM_OBJECT_CLASSES))
    mass[0, BED] = 600.0  # half of a typical bed's 1200 cells
    counts = np.array([1200])
    # eq1: W_bed = S = 600 / 1200 = 0.5; β = 1: u = 0.5·M[bed] = (0.35, 0.025 × 6)
    w = prior_evidence(mass, counts, RES, "eq1")
    assert w[0, BED] == pytest.approx(0.5) and np.count_nonzero(w) == 1
    p = room_type_prior(w, m, 1.0)
    den = math.exp(0.35) + 6 * math.exp(0.025)
    assert p[0, 0] == pytest.approx(math.exp(0.35) / den)  # 0.18744
    assert p[0, 1:] == pytest.approx([math.exp(0.025) / den] * 6)
    # saturating: W = 1 − e^{−600/1200} = 0.39347; β = 5: u = 1.96735·M[bed]
    w = prior_evidence(mass, counts, RES, "saturating")
    assert w[0, BED] == pytest.approx(1 - math.exp(-0.5))
    p = room_type_prior(w, m, 5.0)
    s = 5 * (1 - math.exp(-0.5))
    den = math.exp(0.7 * s) + 6 * math.exp(0.05 * s)
    assert p[0, 0] == pytest.approx(math.exp(0.7 * s) / den)  # 0.3745
    assert p.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="prior_evidence"):
        prior_evidence(mass, counts, RES, "other")


def test_docstring_worked_example() -> None:
    # 4 × 4 m bedroom (6400 cells), 2 × 1.5 m bed fully seen (1200 cells)
    m = UNIFORM.copy()
    m[BED] = [0.80, 0.02, 0.03, 0.03, 0.05, 0.03, 0.04]
    mass = np.zeros((1, NUM_OBJECT_CLASSES))
    mass[0, BED] = 1200.0
    lit = room_type_prior(prior_evidence(mass, np.array([6400]), RES, "eq1"), m, 1.0)
    sat = room_type_prior(prior_evidence(mass, np.array([6400]), RES, "saturating"), m, 5.0)
    assert lit[0, 0] == pytest.approx(0.161, abs=5e-4)
    assert sat[0, 0] == pytest.approx(0.653, abs=5e-4)


def test_prior_in_the_graph_follows_the_config() -> None:
    sem, lab = blank(100, 100)
    lab[10:90, 10:90] = 7  # 6400 cells = 16 m²
    sem[semantic_channel(BED), 20:50, 20:60] = 1.0  # 1200 cells
    m = UNIFORM.copy()
    m[BED] = [0.80, 0.02, 0.03, 0.03, 0.05, 0.03, 0.04]
    g = build_room_graph(sem, lab, m, GraphConfig(), RES)  # saturating, β = 5
    assert g.prior[0, 0] == pytest.approx(0.653, abs=5e-4)
    assert g.object_scores[0, BED] == pytest.approx(1 - math.exp(-1), abs=1e-6)
    np.testing.assert_allclose(g.node_features[0, PRIOR], g.prior[0])
    lit = build_room_graph(sem, lab, m, GraphConfig(prior_evidence="eq1", prior_scale=1.0), RES)
    assert lit.prior[0, 0] == pytest.approx(0.161, abs=5e-4)
    assert lit.object_scores[0, BED] == pytest.approx(1200 / 6400)
    sem[semantic_channel(BED)] = 0.0  # no objects: uniform prior
    g = build_room_graph(sem, lab, m, GraphConfig(), RES)
    np.testing.assert_allclose(g.prior[0], 1 / 7, rtol=1e-6)


def test_scan_rooms_and_large_ids() -> None:
    sem, lab = blank(10, 12)
    lab[1:3, 2:6] = 5
    lab[6:9, 0:2] = 2
    s = scan_rooms(sem, lab)
    assert s.ids.tolist() == [2, 5] and s.counts.tolist() == [6, 8]
    assert s.bbox.tolist() == [[6, 8, 0, 1], [1, 2, 2, 5]]
    assert s.row_mean.tolist() == [7.0, 1.5] and s.col_mean.tolist() == [0.5, 3.5]
    assert s.lut[5] == 1 and s.lut[2] == 0 and s.lut[3] == -1
    big = lab.copy()
    big[big == 5] = MAX_DIRECT_ID + 10
    with pytest.raises(ValueError, match="compact"):
        scan_rooms(sem, big)
    compact, original = compact_labels(big)
    assert original is not None and original.tolist() == [2, MAX_DIRECT_ID + 10]
    assert sorted(np.unique(compact).tolist()) == [0, 1, 2]
    assert compact_labels(lab)[1] is None
    ext = room_extents(sem, big, GraphConfig(), RES)
    np.testing.assert_array_equal(ext, big)  # explored map: extents = rooms, ids kept
