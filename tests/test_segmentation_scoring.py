"""Bormann precision/recall on hand-computed cases (the ipa loader: tests/test_ipa_maps.py)."""

from __future__ import annotations

import numpy as np
import pytest

from common.ssag.segmentation_scoring import score_segmentation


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
