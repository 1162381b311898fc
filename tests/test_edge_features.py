"""Adjacency, contact regions and the 8-d edge features (§3.2.3) on hand-made label maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES
from common.config import GraphConfig
from common.mapping.channels import EXPLORED, NUM_CHANNELS
from common.ssag.edge_features import (
    EDGE_DIM,
    EDGE_FEATURE_NAMES,
    azimuth,
    cosine_similarity,
    disk_offsets,
    door_width_cells,
    find_contacts,
    reverse_azimuth,
)
from common.ssag.node_features import scan_rooms
from common.ssag.room_graph import build_room_graph

RES = 0.05
UNIFORM = np.full((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), 1.0 / NUM_ROOM_CLASSES)


def graph(lab: np.ndarray, cfg: GraphConfig | None = None):
    sem = np.zeros((NUM_CHANNELS, *lab.shape), dtype=np.float32)
    sem[EXPLORED] = 1.0
    return build_room_graph(sem, lab.astype(np.int32), UNIFORM, cfg or GraphConfig(), RES)


def contacts(lab: np.ndarray, radius: int = 1):
    lab = lab.astype(np.int32)
    s = scan_rooms(np.zeros((NUM_CHANNELS, *lab.shape), np.float32), lab)
    return find_contacts(lab, s.lut, s.num_rooms, radius)


def test_names_and_disk() -> None:
    assert EDGE_DIM == 8 and EDGE_FEATURE_NAMES[4] == "azimuth"
    assert sorted(map(tuple, disk_offsets(1).tolist())) == [(-1, 0), (0, -1), (0, 1), (1, 0)]
    # radius 2: 4 offsets at distance 1, 4 at √2, 4 at 2 (√5 and √8 are outside)
    assert len(disk_offsets(2)) == 12
    with pytest.raises(ValueError):
        disk_offsets(0)


def test_cosine_similarity_by_hand() -> None:
    u = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 0.0], [2.0, 0.0]])
    v = np.array([[1.0, 1.0], [2.0, 2.0], [1.0, 0.0], [0.0, 3.0]])
    np.testing.assert_allclose(cosine_similarity(u, v), [1 / math.sqrt(2), 1.0, 0.0, 0.0])


def test_azimuth_wraps_into_half_open_interval() -> None:
    dx = np.array([1.0, 0.0, -1.0, -1.0, 0.0, 1.0, -1.0])
    dy = np.array([0.0, 1.0, 0.0, -0.0, -1.0, 1.0, -1.0])
    a = azimuth(dx, dy)
    # +x: 0; +y (next rows): 1/2; −x: 1 (never −1, even for dy = −0.0); −y: −1/2
    np.testing.assert_allclose(a, [0.0, 0.5, 1.0, 1.0, -0.5, 0.25, -0.75])
    r = reverse_azimuth(a)
    np.testing.assert_allclose(r, [1.0, -0.5, 0.0, 0.0, 0.5, -0.75, 0.25])
    np.testing.assert_allclose(r, azimuth(-dx, -dy))
    assert np.all((r > -1) & (r <= 1))


def test_door_width_is_the_long_side_of_the_contact() -> None:
    rows, cols = np.meshgrid(np.arange(12, 18), np.arange(24, 26), indexing="ij")
    assert door_width_cells(rows.ravel(), cols.ravel()) == pytest.approx(6.0)  # 6 × 2 cells
    assert door_width_cells(np.array([3, 3]), np.array([4, 5])) == pytest.approx(2.0)
    # 5 cells on a 45° line, as unit squares: the long side lies between 5√2 and 6√2
    d = np.arange(5)
    w = door_width_cells(d, d)
    assert 5 * math.sqrt(2) - 0.01 < w < 5 * math.sqrt(2) + math.sqrt(2)


def test_rooms_touching_at_a_corner_or_behind_a_wall_are_not_adjacent() -> None:
    lab = np.zeros((20, 20), np.int32)
    lab[2:8, 2:8] = 1
    lab[8:14, 8:14] = 2  # touches room 1 only diagonally at (7, 7)-(8, 8)
    lab[2:7, 9:15] = 3  # an empty (wall) column 8 from room 1, an empty row 7 from room 2
    g = graph(lab)
    assert g.num_edges == 0
    # radius 2: the one-cell walls are bridged (distance 2); the corner (√2 ≤ 2) too
    g2 = graph(lab, GraphConfig(adjacency_radius=2))
    pairs = {tuple(g2.room_ids[e].tolist()) for e in g2.edge_index.T}
    assert pairs == {(1, 2), (2, 1), (1, 3), (3, 1), (2, 3), (3, 2)}


def test_contact_region_is_the_union_of_both_sides() -> None:
    lab = np.zeros((10, 12), np.int32)
    lab[2:8, 1:6] = 1
    lab[2:8, 6:11] = 2  # a straight shared side of 6 cells
    c = contacts(lab)
    assert c.pairs.tolist() == [[0, 1]]
    rr, cc = c.cells(0)
    cells = sorted(zip(rr.tolist(), cc.tolist(), strict=True))
    # A_12 = column 6 of room 2, A_21 = column 5 of room 1, rows 2..7
    assert cells == sorted([(r, 5) for r in range(2, 8)] + [(r, 6) for r in range(2, 8)])
    c2 = contacts(lab, radius=2)  # 2 cells deep on each side, still 6 long
    rr, cc = c2.cells(0)
    assert len(rr) == 24 and set(cc.tolist()) == {4, 5, 6, 7}
    g = graph(lab)
    assert g.edge_features[0, 7] == pytest.approx(12 / 40)  # contact size / contact_norm
    assert g.edge_features[0, 0] == pytest.approx(6 * RES / 2.0)  # width 0.30 m / 2 m


def test_two_openings_between_the_same_rooms_make_one_edge() -> None:
    lab = np.zeros((30, 20), np.int32)
    lab[1:29, 1:9] = 1
    lab[1:29, 10:19] = 2
    lab[4:8, 9] = 2  # two 4-cell openings in the wall column 9, rows 4..7 and 20..23
    lab[20:24, 9] = 2
    g = graph(lab)
    assert g.num_edges == 2
    # the contact spans both openings: rows 4..23 → 20 cells long; centre at row 13.5
    assert g.edge_features[0, 0] * 2.0 == pytest.approx(20 * RES)
    assert g.door_centers[0, 1] == pytest.approx((13.5 + 0.5) * RES)
    assert g.edge_features[0, 7] == pytest.approx(16 / 40)


@st.composite
def label_maps(draw: st.DrawFn) -> np.ndarray:
    h = draw(st.integers(8, 28))
    w = draw(st.integers(8, 28))
    lab = np.zeros((h, w), np.int32)
    for rid in range(1, draw(st.integers(1, 6)) + 1):
        r0, c0 = draw(st.integers(0, h - 2)), draw(st.integers(0, w - 2))
        lab[r0:r0 + draw(st.integers(1, h)), c0:c0 + draw(st.integers(1, w))] = rid
    return lab


@settings(max_examples=60, deadline=None)
@given(label_maps(), st.integers(1, 2))
def test_edges_come_in_reversed_pairs(lab: np.ndarray, radius: int) -> None:
    g = graph(lab, GraphConfig(adjacency_radius=radius))
    ei, f = g.edge_index, g.edge_features
    # coalesced order, no self loops, features in range
    keys = ei[0] * 100 + ei[1]
    assert np.all(np.diff(keys) > 0) and np.all(ei[0] != ei[1])
    assert np.all((f[:, [0, 1, 2, 3, 5, 6, 7]] >= 0) & (f[:, [0, 1, 2, 3, 5, 6, 7]] <= 1))
    assert np.all((f[:, 4] > -1) & (f[:, 4] <= 1))
    index = {(int(s), int(t)): e for e, (s, t) in enumerate(ei.T)}
    for (s, t), e in index.items():
        r = index[(t, s)]
        np.testing.assert_allclose(f[r, [0, 3, 5, 6, 7]], f[e, [0, 3, 5, 6, 7]])
        np.testing.assert_allclose(f[r, [1, 2]], f[e, [2, 1]])
        np.testing.assert_allclose(f[r, 4], reverse_azimuth(f[e, 4]), atol=1e-6)
        np.testing.assert_allclose(g.door_centers[r], g.door_centers[e])
    # brute-force adjacency: (R_i ⊕ K) ∩ R_j ≠ ∅
    off = disk_offsets(radius)
    expect = set()
    h, w = lab.shape
    for r, c in zip(*np.nonzero(lab), strict=True):
        for dr, dc in off:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and lab[rr, cc] > 0 and lab[rr, cc] != lab[r, c]:
                expect.add((int(lab[r, c]), int(lab[rr, cc])))
    got = {(int(g.room_ids[s]), int(g.room_ids[t])) for s, t in ei.T}
    assert got == expect


@settings(max_examples=40, deadline=None)
@given(label_maps())
def test_transposing_the_map_reflects_the_azimuth(lab: np.ndarray) -> None:
    g, gt = graph(lab), graph(np.ascontiguousarray(lab.T))
    np.testing.assert_array_equal(g.edge_index, gt.edge_index)
    # x ↔ y: atan2(Δx, Δy) = π/2 − atan2(Δy, Δx), so a' = 0.5 − a (wrapped)
    # (coincident centroids — a room wrapped around another — have no direction: skipped)
    apart = g.edge_features[:, 3] > 1e-9
    a = g.edge_features[apart, 4].astype(float)
    at = gt.edge_features[apart, 4].astype(float)
    expect = np.pi * (0.5 - a)
    np.testing.assert_allclose(np.cos(np.pi * at), np.cos(expect), atol=1e-5)
    np.testing.assert_allclose(np.sin(np.pi * at), np.sin(expect), atol=1e-5)
    others = [0, 1, 2, 3, 5, 6, 7]
    np.testing.assert_allclose(gt.edge_features[:, others], g.edge_features[:, others],
                               atol=1e-5)
