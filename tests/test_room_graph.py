"""The RoomGraph value and build_room_graph: a hand-made three-room map worked out by hand,
degenerate maps, PyG export, invariances, and real ProcTHOR houses against their doors."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES, object_index
from common.config import GraphConfig, WorldConfig
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE, semantic_channel
from common.ssag.room_graph import RoomGraph, build_room_graph

RES = 0.05
UNIFORM = np.full((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), 1.0 / NUM_ROOM_CLASSES)
DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()
SQRT2 = math.sqrt(2.0)


def three_rooms() -> tuple[np.ndarray, np.ndarray]:
    """Room 1: rows 5..24 × cols 5..24 (400 cells). Room 2: rows 5..24 × cols 26..45 plus its
    doorway cells rows 12..17 of the wall column 25 (406 cells). Room 3: rows 26..45 × cols
    5..24 plus its doorway cells cols 10..13 of the wall row 25 (404 cells). Every other cell
    of the house box is wall (explored obstacle); the whole map is explored."""
    h = w = 50
    lab = np.zeros((h, w), np.int32)
    lab[5:25, 5:25] = 1
    lab[5:25, 26:46] = 2
    lab[12:18, 25] = 2
    lab[26:46, 5:25] = 3
    lab[25, 10:14] = 3
    sem = np.zeros((NUM_CHANNELS, h, w), np.float32)
    sem[EXPLORED] = 1.0
    sem[OBSTACLE, 4:47, 4:47] = 1.0
    sem[OBSTACLE][lab > 0] = 0.0
    return sem, lab


@pytest.fixture(scope="module")
def g3() -> RoomGraph:
    sem, lab = three_rooms()
    return build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES)


def test_three_rooms_nodes(g3: RoomGraph) -> None:
    assert g3.room_ids.tolist() == [1, 2, 3] and g3.num_nodes == 3
    np.testing.assert_allclose(g3.areas, np.array([400, 406, 404]) * RES**2)
    # centroids: room 1 cols/rows 5..24 → mean 14.5 → (14.5 + 0.5)·0.05 = 0.75 m;
    # room 2 col mean (400·35.5 + 6·25) / 406; room 3 row mean (400·35.5 + 4·25) / 404,
    # col mean (400·14.5 + 4·11.5) / 404
    c2x = (14350 / 406 + 0.5) * RES
    c3 = ((5846 / 404 + 0.5) * RES, (14300 / 404 + 0.5) * RES)
    np.testing.assert_allclose(g3.centroids, [[0.75, 0.75], [c2x, 0.75], c3], atol=1e-12)
    geo = g3.node_features[:, RoomGraph.GEO]
    # room 1, a 1 m square: area 1/50, perimeter 4 m / 30, aspect 1, convex, π/4, 0
    np.testing.assert_allclose(geo[0], [1 / 50, 4 / 30, 1, 1, math.pi / 4, 0], atol=1e-6)
    # room 2: P = 82 − 2(2 − √2) cells (two reflex corners), hull 413 cells with perimeter
    # 66 + 2√50, minimum rectangle 20 × 21
    p2 = 82 - 2 * (2 - SQRT2)
    np.testing.assert_allclose(
        geo[1], [406 * RES**2 / 50, p2 * RES / 30, 20 / 21, 406 / 413,
                 4 * math.pi * 406 / p2**2, 1 - (66 + 2 * math.sqrt(50)) / p2], atol=1e-6)
    # room 3: a 4-cell bump: P = 82 − 2(2 − √2); hull 400 + (20 + 4)/2 = 412, perimeter
    # 60 + 4 + √26 + √122
    np.testing.assert_allclose(
        geo[2], [404 * RES**2 / 50, p2 * RES / 30, 20 / 21, 404 / 412,
                 4 * math.pi * 404 / p2**2, 1 - (64 + math.sqrt(26) + math.sqrt(122)) / p2],
        atol=1e-6)
    # fully explored, walls all round: Eq. (2)-(4) = 1, 1, 0
    np.testing.assert_allclose(g3.node_features[:, RoomGraph.EXP], [[1, 1, 0]] * 3)
    np.testing.assert_allclose(g3.prior, 1 / 7, rtol=1e-6)


def test_three_rooms_edges(g3: RoomGraph) -> None:
    assert g3.edge_index.tolist() == [[0, 0, 1, 2], [1, 2, 0, 0]]
    assert g3.num_edges == 4 and g3.neighbors(0).tolist() == [1, 2]
    assert g3.neighbors(1).tolist() == [0]
    f = g3.edge_features
    c1 = np.array([0.75, 0.75])
    c2 = np.array([(14350 / 406 + 0.5) * RES, 0.75])
    c3 = np.array([(5846 / 404 + 0.5) * RES, (14300 / 404 + 0.5) * RES])
    # edge 1→2: contact = cols 24 (room 1) and 25 (room 2), rows 12..17: 12 cells, 6 long
    # → width 0.30 m; door centre ((24.5 + 0.5)·0.05, (14.5 + 0.5)·0.05) = (1.25, 0.75)
    d12 = np.array([1.25, 0.75])
    np.testing.assert_allclose(g3.door_centers[0], d12)
    np.testing.assert_allclose(f[0], [
        0.30 / 2.0, 0.5 / 24, (c2[0] - 1.25) / 24, (c2[0] - 0.75) / 24,
        0.0,  # room 2 lies along +x
        1.0, 0.0,  # uniform priors: cosine 1; no objects: cosine 0 by convention
        12 / 40], atol=1e-6)
    # reverse 2→1: door distances swapped, azimuth 0 + 1 = 1
    np.testing.assert_allclose(f[2], f[0][[0, 2, 1, 3, 4, 5, 6, 7]] + [0, 0, 0, 0, 1, 0, 0, 0],
                               atol=1e-6)
    # edge 1→3: contact = row 24 (room 1) and row 25 (room 3), cols 10..13: 8 cells, width
    # 0.20 m; door centre ((11.5 + 0.5)·0.05, (24.5 + 0.5)·0.05) = (0.6, 1.25)
    d13 = np.array([0.6, 1.25])
    np.testing.assert_allclose(g3.door_centers[1], d13)
    az = math.atan2(c3[1] - 0.75, c3[0] - 0.75) / math.pi  # ≈ 0.50045 (room 3 along +y)
    np.testing.assert_allclose(f[1], [
        0.20 / 2.0, np.hypot(*(d13 - c1)) / 24, np.hypot(*(d13 - c3)) / 24,
        np.hypot(*(c3 - c1)) / 24, az, 1.0, 0.0, 8 / 40], atol=1e-6)
    assert f[3, 4] == pytest.approx(az - 1.0, abs=1e-6)  # ≈ −0.49955
    assert f[3, 1] == pytest.approx(f[1, 2]) and f[3, 2] == pytest.approx(f[1, 1])


def test_object_similarity_on_edges() -> None:
    sem, lab = three_rooms()
    bed, chair = semantic_channel(object_index("bed")), semantic_channel(object_index("chair"))
    sem[bed, 5:15, 5:25] = 1.0  # room 1: S_bed = 200/400 = 0.5
    sem[bed, 5:25, 26:46] = 1.0  # room 2: S_bed = 400/406
    sem[chair, 26:46, 5:25] = 1.0  # room 3: S_chair = 400/404
    g = build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES)
    assert g.edge_features[0, 6] == pytest.approx(1.0)  # parallel object vectors
    assert g.edge_features[1, 6] == pytest.approx(0.0)  # bed vs chair: orthogonal
    # the uniform M gives every room the uniform prior (u_c all equal), cosine 1
    assert g.edge_features[:, 5] == pytest.approx(1.0)


def test_corridor_aspect() -> None:
    sem = np.zeros((NUM_CHANNELS, 30, 120), np.float32)
    sem[EXPLORED] = 1
    lab = np.zeros((30, 120), np.int32)
    lab[10:22, 5:115] = 4  # 12 × 110 cells = 0.6 × 5.5 m
    g = build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES)
    assert g.node_features[0, 2] == pytest.approx(12 / 110)
    assert g.node_features[0, 4] == pytest.approx(4 * math.pi * 1320 / 244**2)
    assert g.num_edges == 0 and g.edge_features.shape == (0, 8)


def test_empty_map_and_single_room() -> None:
    sem = np.zeros((NUM_CHANNELS, 16, 16), np.float32)
    g = build_room_graph(sem, np.zeros((16, 16), np.int32), UNIFORM, GraphConfig(), RES)
    assert (g.num_nodes, g.num_edges) == (0, 0)
    shapes = [g.room_ids.shape, g.node_features.shape, g.edge_index.shape,
              g.edge_features.shape, g.centroids.shape, g.prior.shape, g.object_scores.shape]
    assert shapes == [(0,), (0, 31), (2, 0), (0, 8), (0, 2), (0, 7), (0, 15)]
    d = g.to_pyg()
    assert d.num_nodes == 0 and tuple(d.x.shape) == (0, 31)
    assert tuple(d.edge_index.shape) == (2, 0) and tuple(d.edge_attr.shape) == (0, 8)
    lab = np.zeros((16, 16), np.int32)
    lab[2:6, 3:9] = 9
    g = build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES)
    assert g.room_ids.tolist() == [9] and g.num_edges == 0
    assert g.node_of_room(9) == 0
    with pytest.raises(KeyError):
        g.node_of_room(3)
    np.testing.assert_array_equal(g.mask(0), lab == 9)
    with pytest.raises(IndexError):
        g.mask(1)


def test_to_pyg_and_read_only(g3: RoomGraph) -> None:
    import torch
    from torch_geometric.utils import is_undirected

    d = g3.to_pyg()
    assert tuple(d.x.shape) == (3, 31) and d.x.dtype == torch.float32
    assert tuple(d.edge_index.shape) == (2, 4) and d.edge_index.dtype == torch.long
    assert tuple(d.edge_attr.shape) == (4, 8) and tuple(d.pos.shape) == (3, 2)
    assert d.num_nodes == 3 and d.room_ids.tolist() == [1, 2, 3]
    assert is_undirected(d.edge_index)  # both directions (edge_attr is not symmetric)
    with pytest.raises(ValueError):
        g3.node_features[0, 0] = 5.0


def test_labels_are_copied_and_large_ids_kept() -> None:
    sem, lab = three_rooms()
    big = lab.astype(np.int64) * 1_000_003  # persistent ids beyond the direct-index range
    g = build_room_graph(sem, big, UNIFORM, GraphConfig(), RES)
    ref = build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES)
    assert g.room_ids.tolist() == [1_000_003, 2_000_006, 3_000_009]
    np.testing.assert_array_equal(g.node_features, ref.node_features)
    np.testing.assert_array_equal(g.edge_features, ref.edge_features)
    np.testing.assert_array_equal(g.labels, big)
    lab[0, 0] = 7
    assert ref.labels[0, 0] == 0  # the graph holds its own copy


@pytest.mark.parametrize("kwargs,match", [
    (dict(semantic_map=np.zeros((18, 8, 8), np.float32)), "semantic_map"),
    (dict(semantic_map=np.zeros((19, 8, 8), np.int32)), "floating"),
    (dict(rooms=np.zeros((8, 9), np.int32)), "rooms"),
    (dict(rooms=np.full((8, 8), -1, np.int32)), ">= 0"),
    (dict(rooms=np.zeros((8, 8), np.float32)), "integer"),
    (dict(cooccurrence=np.zeros((7, 15))), "cooccurrence"),
    (dict(cooccurrence=np.full((15, 7), np.nan)), "finite"),
    (dict(resolution=0.0), "resolution"),
])
def test_bad_input_names_the_argument(kwargs: dict, match: str) -> None:
    args = dict(semantic_map=np.zeros((19, 8, 8), np.float32), rooms=np.zeros((8, 8), np.int32),
                cooccurrence=UNIFORM, config=GraphConfig(), resolution=RES)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        build_room_graph(**args)


def test_non_finite_semantics_are_reported() -> None:
    sem, lab = three_rooms()
    sem[semantic_channel(2), 30, 10] = np.nan
    with pytest.raises(ValueError, match=r"rooms \[3\]"):
        build_room_graph(sem, lab, UNIFORM, GraphConfig(), RES)


@st.composite
def scenes(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """Random rooms, semantics, obstacles and unknown patches inside a 10-cell explored,
    obstacle-free margin (so that nothing reaches the map edge)."""
    h, w = draw(st.integers(10, 30)), draw(st.integers(10, 30))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    lab = np.zeros((h, w), np.int32)
    for rid in range(1, draw(st.integers(1, 5)) + 1):
        r0, c0 = int(rng.integers(0, h - 1)), int(rng.integers(0, w - 1))
        lab[r0:r0 + int(rng.integers(2, h)), c0:c0 + int(rng.integers(2, w))] = rid
    sem = np.zeros((NUM_CHANNELS, h, w), np.float32)
    sem[EXPLORED] = rng.random((h, w)) > 0.3
    sem[OBSTACLE] = (rng.random((h, w)) > 0.85) & (lab == 0)
    sem[4:] = rng.random((NUM_OBJECT_CLASSES, h, w)) * (rng.random((NUM_OBJECT_CLASSES, 1, 1))
                                                         > 0.6)
    m = 10
    big = np.zeros((NUM_CHANNELS, h + 2 * m, w + 2 * m), np.float32)
    big[EXPLORED] = 1.0
    big[:, m:m + h, m:m + w] = sem
    lab_big = np.zeros((h + 2 * m, w + 2 * m), np.int32)
    lab_big[m:m + h, m:m + w] = lab
    return big, lab_big


CFG = GraphConfig(extent_distance=0.25)  # 5 cells: stays inside the 10-cell margin


@settings(max_examples=40, deadline=None)
@given(scenes(), st.integers(0, 9), st.integers(0, 9))
def test_translation_changes_only_positions(sc: tuple[np.ndarray, np.ndarray], dy: int,
                                            dx: int) -> None:
    sem, lab = sc
    m = np.random.default_rng(0).random((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES))
    m /= m.sum(axis=1, keepdims=True)
    g = build_room_graph(sem, lab, m, CFG, RES)
    x = g.node_features
    assert np.all((x >= 0) & (x <= 1 + 1e-6))
    np.testing.assert_allclose(g.prior.sum(axis=1), 1.0, rtol=1e-5)
    h, w = lab.shape
    sem2 = np.zeros((NUM_CHANNELS, h + 9, w + 9), np.float32)
    sem2[EXPLORED] = 1.0
    sem2[:, dy:dy + h, dx:dx + w] = sem
    lab2 = np.zeros((h + 9, w + 9), np.int32)
    lab2[dy:dy + h, dx:dx + w] = lab
    g2 = build_room_graph(sem2, lab2, m, CFG, RES)
    np.testing.assert_array_equal(g2.room_ids, g.room_ids)
    np.testing.assert_array_equal(g2.edge_index, g.edge_index)
    np.testing.assert_allclose(g2.node_features, g.node_features, atol=1e-6)
    np.testing.assert_allclose(g2.edge_features, g.edge_features, atol=1e-6)
    np.testing.assert_allclose(g2.centroids, g.centroids + np.array([dx, dy]) * RES, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(scenes())
def test_transposition_keeps_node_features(sc: tuple[np.ndarray, np.ndarray]) -> None:
    sem, lab = sc
    g = build_room_graph(sem, lab, UNIFORM, CFG, RES)
    gt = build_room_graph(np.ascontiguousarray(sem.transpose(0, 2, 1)),
                          np.ascontiguousarray(lab.T), UNIFORM, CFG, RES)
    np.testing.assert_allclose(gt.node_features, g.node_features, atol=1e-5)
    np.testing.assert_allclose(gt.centroids, g.centroids[:, ::-1], atol=1e-9)


@pytest.mark.skipif(not (DATA / "procthor").is_dir(), reason=f"no ProcTHOR data at {DATA}")
def test_procthor_houses_edges_match_their_doors() -> None:
    """Ground-truth rooms grown over their door openings (as the segmentation's dilation does):
    every door between two rooms is an edge, no edge lacks a door, and single doors narrower
    than door_width_norm have the width and centre of the annotated door to ~2 cells."""
    from common.world.sources.procthor import load_procthor

    houses = sorted((DATA / "procthor").glob("house_*.json"))[:8]
    if not houses:
        pytest.skip(f"no house_*.json in {DATA / 'procthor'}")
    checked = 0
    for path in houses:
        s = load_procthor(path, WorldConfig())
        rm = s.room_map.astype(np.int32) + 1
        free = s.floor & ~s.walls
        for _ in range(6):
            grown = cv2.dilate(rm.astype(np.float32), np.ones((3, 3), np.uint8)).astype(np.int32)
            rm = np.where((rm == 0) & free, grown, rm)
        sem = np.zeros((NUM_CHANNELS, *s.shape), np.float32)
        sem[EXPLORED] = 1.0
        sem[OBSTACLE] = s.walls
        g = build_room_graph(sem, rm, UNIFORM, GraphConfig(), s.resolution)
        edges = {(int(g.room_ids[a]), int(g.room_ids[b])): e
                 for e, (a, b) in enumerate(g.edge_index.T)}
        inner = [d for d in s.doors if min(d.rooms) >= 0]
        doors = {(a + 1, b + 1) for d in inner for a, b in [d.rooms]}
        assert {tuple(sorted(p)) for p in edges} == {tuple(sorted(p)) for p in doors}, path.name
        for d in inner:
            key = (d.rooms[0] + 1, d.rooms[1] + 1)
            single = sum(1 for o in inner if set(o.rooms) == set(d.rooms)) == 1
            if single and d.width < 1.9:
                e = edges[key]
                assert g.edge_features[e, 0] * 2.0 == pytest.approx(d.width, abs=0.1), path.name
                assert np.hypot(*(g.door_centers[e] - d.center)) < 0.1, path.name
                checked += 1
    assert checked >= 8
