"""Bormann precision/recall on hand-computed cases, and the ipa map loader."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from common.ssag.ipa_maps import IpaMapError, label_gt_rooms, list_ipa_maps, load_ipa_map
from common.ssag.segmentation_scoring import score_segmentation

DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()
IPA_DIR = DATA / "ipa_room_maps"


def grid(*blocks: tuple[slice, slice, int], shape: tuple[int, int] = (40, 60)) -> np.ndarray:
    out = np.zeros(shape, dtype=np.int32)
    for rs, cs, v in blocks:
        out[rs, cs] = v
    return out


def test_perfect_segmentation():
    gt = grid((slice(0, 20), slice(0, 30), 1), (slice(0, 20), slice(30, 60), 2))
    s = score_segmentation(gt * 7, gt)  # label values do not matter
    assert (s.precision, s.recall, s.precision_pooled, s.recall_pooled) == (1.0, 1.0, 1.0, 1.0)
    assert (s.n_segments, s.n_gt_rooms) == (2, 2)


def test_merged_rooms_cost_precision_only():
    # gt rooms of 200 and 400 cells, one segment covering both
    gt = grid((slice(0, 10), slice(0, 20), 1), (slice(10, 30), slice(0, 20), 2))
    pred = grid((slice(0, 30), slice(0, 20), 5))
    s = score_segmentation(pred, gt)
    assert s.n_segments == 1 and s.n_gt_rooms == 2
    assert s.precision == pytest.approx(400 / 600)
    assert s.recall == 1.0 and s.recall_pooled == 1.0
    assert s.precision_pooled == pytest.approx(400 / 600)


def test_split_room_costs_recall_per_room_and_pooled_differently():
    # gt: room 1 of 600 cells split 150/450 by the prediction; room 2 of 200 cells exact
    gt = grid((slice(0, 20), slice(0, 30), 1), (slice(20, 30), slice(0, 20), 2))
    pred = grid((slice(0, 5), slice(0, 30), 1), (slice(5, 20), slice(0, 30), 2),
                (slice(20, 30), slice(0, 20), 3))
    s = score_segmentation(pred, gt)
    assert s.precision == 1.0 and s.precision_pooled == 1.0
    assert s.room_recall.tolist() == pytest.approx([450 / 600, 1.0])
    assert s.recall == pytest.approx((0.75 + 1.0) / 2)  # each room once
    assert s.recall_pooled == pytest.approx((450 + 200) / (600 + 200))  # area-weighted


def test_segment_cells_outside_gt_rooms_count_against_precision():
    gt = grid((slice(0, 10), slice(0, 15), 1))  # 150 cells
    pred = grid((slice(0, 10), slice(0, 20), 1))  # 200 cells, 50 outside any gt room
    s = score_segmentation(pred, gt)
    assert s.precision == pytest.approx(0.75) and s.recall == 1.0


def test_specks_and_non_positive_labels_are_ignored():
    gt = grid((slice(0, 20), slice(0, 20), 1), (slice(30, 40), slice(50, 60), 2))  # 400, 100
    pred = grid((slice(0, 20), slice(0, 20), 1), (slice(30, 40), slice(0, 10), 9))  # 400, 100
    pred[25:28, 25:28] = 4  # 9-cell speck
    pred[35:40, 20:40] = -1  # "outside" as Scene.room_map writes it
    s = score_segmentation(pred, gt)
    assert s.n_gt_rooms == 1 and s.n_segments == 1  # 100-cell blocks are <= 100: specks
    assert s.precision == 1.0 and s.recall == 1.0
    s0 = score_segmentation(pred, gt, min_cells=0)
    assert s0.n_gt_rooms == 2 and s0.n_segments == 3
    assert s0.recall == pytest.approx(0.5) and s0.precision == pytest.approx(1 / 3)


def test_empty_prediction_and_errors():
    gt = grid((slice(0, 20), slice(0, 20), 1))
    s = score_segmentation(np.zeros_like(gt), gt)
    assert (s.precision, s.recall, s.n_segments) == (0.0, 0.0, 0)
    with pytest.raises(ValueError, match="gt has no room"):
        score_segmentation(gt, np.zeros_like(gt))
    with pytest.raises(ValueError, match="shape"):
        score_segmentation(gt[:, :10], gt)
    with pytest.raises(ValueError, match="pred"):
        score_segmentation(gt.astype(np.float32), gt)
    with pytest.raises(ValueError, match="gt"):
        score_segmentation(gt, gt[None])


# --------------------------------------------------------------------------------------------
# ipa loader
# --------------------------------------------------------------------------------------------


def test_label_gt_rooms_uses_4_connectivity_and_drops_specks():
    g = np.zeros((30, 30), np.uint8)
    g[1:14, 1:14] = 255
    g[14:28, 14:28] = 255  # touches the first block only diagonally
    g[20:25, 2:6] = 255  # 20 px speck
    lab = label_gt_rooms(g)
    assert lab.max() == 2 and lab[5, 5] == 1 and lab[20, 20] == 2 and lab[22, 3] == 0
    g[5, 5] = 240  # not > 250: not free in the ground truth
    assert label_gt_rooms(g)[5, 5] == 0


def write_map(d: Path, name: str, shape=(40, 50), gt_shape=None) -> None:
    img = np.full(shape, 205, np.uint8)
    img[5:35, 5:45] = 254
    img[5:35, 24:26] = 0
    img[15:25, 24:26] = 254  # door
    cv2.imwrite(str(d / f"{name}.png"), img)
    cv2.imwrite(str(d / f"{name}_furnitures.png"), img)
    gt = img.copy()
    gt[15:25, 24] = 0  # the door closed by a 1-pixel line
    if gt_shape is not None:
        gt = np.full(gt_shape, 205, np.uint8)
    cv2.imwrite(str(d / f"{name}_gt_segmentation.png"), gt)


def test_load_ipa_map_on_a_synthetic_map(tmp_path):
    write_map(tmp_path, "tiny")
    (tmp_path / "orphan.png").write_bytes(b"")  # no ground truth: not listed
    assert list_ipa_maps(tmp_path) == ["tiny"]
    m = load_ipa_map(tmp_path, "tiny")
    assert m.shape == (40, 50) and m.resolution == 0.05 and not m.furniture
    assert m.free.sum() == 30 * 40 - 30 * 2 + 10 * 2
    assert (m.free ^ m.unknown ^ m.obstacle).all() and not (m.free & m.unknown).any()
    assert m.n_gt_rooms == 2
    assert load_ipa_map(tmp_path, "tiny", furniture=True).furniture


def test_load_ipa_map_errors_name_the_file(tmp_path):
    with pytest.raises(IpaMapError, match="not found"):
        list_ipa_maps(tmp_path / "nope")
    with pytest.raises(IpaMapError, match="missing_map.png"):
        load_ipa_map(tmp_path, "missing_map")
    write_map(tmp_path, "bad")
    (tmp_path / "bad_gt_segmentation.png").write_bytes(b"not a png at all")
    with pytest.raises(IpaMapError, match="bad_gt_segmentation.png"):
        load_ipa_map(tmp_path, "bad")
    write_map(tmp_path, "skew", gt_shape=(41, 50))
    with pytest.raises(IpaMapError, match="shape"):
        load_ipa_map(tmp_path, "skew")


def test_real_ipa_maps_load_with_known_room_counts():
    if not IPA_DIR.is_dir():
        pytest.skip(f"ipa room maps not found at {IPA_DIR}")
    counts = {"Freiburg52_scan": 10, "lab_a_scan": 46, "lab_d_scan": 15}  # counted by hand
    assert list_ipa_maps(IPA_DIR) == sorted(counts)
    for name, n in counts.items():
        plain = load_ipa_map(IPA_DIR, name)
        furn = load_ipa_map(IPA_DIR, name, furniture=True)
        assert plain.n_gt_rooms == furn.n_gt_rooms == n
        assert plain.shape == furn.shape == plain.gt_rooms.shape
        # furniture removes free space (the drawings differ by < 1 % elsewhere); gt rooms lie
        # in the plain map's free space
        assert (furn.free & ~plain.free).sum() < 0.01 * plain.free.sum()
        assert (plain.free & ~furn.free).sum() > 5000
        assert (plain.free[plain.gt_rooms > 0]).all()
        # the perfect segmentation scores 1 against itself
        s = score_segmentation(plain.gt_rooms, plain.gt_rooms)
        assert s.precision == s.recall == 1.0
