"""Room-segmentation scoring against ground truth: Bormann et al.'s overlap matrix (ICRA 2016).

Given a predicted segmentation and ground-truth rooms (integer label grids of one shape, labels
``<= 0`` meaning "no segment / no room"), the overlap matrix counts for every segment ``s`` and
every ground-truth room ``g`` the cells they share. Then, as in ipa_room_segmentation's
``EvaluationSegmentation::computePrecisionRecall`` (NOTES.md, "Room segmentation peers"):

* precision of segment ``s`` = max_g overlap(s, g) / |s|;
* recall of room ``g`` = max_s overlap(s, g) / |g|;
* **per-room** averages (each segment / each room counts once; ipa's "micro" values, our
  headline) and **pixel-pooled** averages (sum of the max overlaps / sum of the areas; ipa's
  "macro" values, i.e. area-weighted).

Which cells count (ipa's rule, kept so that numbers compare with the published ones):

* a segment's area ``|s|`` is ALL of its cells, including cells outside every ground-truth room
  (door lines, furniture the ground truth leaves out, unknown space): segmenting space that is
  not room costs precision;
* a room's area ``|g|`` is its ground-truth cells;
* segments and rooms of at most ``min_cells`` cells (100 = 0.25 m² at 5 cm, ipa's value) are
  left out of both the matrix and the averages, as specks.

With no ground-truth room the score is undefined (:class:`ValueError`); with no segment the
precision and recall are 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_SCORED_CELLS = 100  #: ipa's evaluation drops segments and gt rooms of <= 100 pixels


@dataclass(frozen=True)
class SegmentationScore:
    """Precision/recall of one segmentation (see the module docstring for the definitions).

    ``segment_precision[i]`` / ``room_recall[j]`` are the individual values, ordered by
    increasing segment / room label.
    """

    precision: float  # per-segment average (headline)
    recall: float  # per-room average (headline)
    precision_pooled: float  # sum of max overlaps / sum of segment areas
    recall_pooled: float  # sum of max overlaps / sum of gt room areas
    n_segments: int
    n_gt_rooms: int
    segment_precision: np.ndarray
    room_recall: np.ndarray

    def summary(self) -> str:
        return (
            f"P={self.precision:.3f} R={self.recall:.3f} (pooled P={self.precision_pooled:.3f} "
            f"R={self.recall_pooled:.3f}) segments={self.n_segments} rooms={self.n_gt_rooms}"
        )


def _check_labels(arr: object, name: str) -> np.ndarray:
    if not isinstance(arr, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(arr).__name__}")
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D label grid, got shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.integer) or arr.dtype == np.bool_):
        raise ValueError(f"{name} must hold integer labels, got dtype {arr.dtype}")
    return arr


def _compact(labels: np.ndarray, min_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Map labels > 0 with more than ``min_cells`` cells to 1..k (by increasing label), others
    to 0. Returns (compact labels, areas of 1..k)."""
    flat = labels.ravel().astype(np.int64)
    pos = flat > 0
    ids, inverse, counts = np.unique(flat[pos], return_inverse=True, return_counts=True)
    keep = counts > min_cells
    new_id = np.zeros(len(ids), dtype=np.int64)
    new_id[keep] = np.arange(1, int(keep.sum()) + 1)
    out = np.zeros(flat.shape, dtype=np.int64)
    out[pos] = new_id[inverse]
    return out, counts[keep].astype(np.int64)


def overlap_matrix(pred: np.ndarray, gt: np.ndarray, min_cells: int = MIN_SCORED_CELLS
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(overlap[segment, room], segment areas, room areas) after dropping specks."""
    p, p_area = _compact(pred, min_cells)
    g, g_area = _compact(gt, min_cells)
    ns, ng = len(p_area), len(g_area)
    both = (p > 0) & (g > 0)
    pair = (p[both] - 1) * ng + (g[both] - 1)
    ov = np.bincount(pair, minlength=ns * ng).reshape(ns, ng) if ns and ng else np.zeros(
        (ns, ng), dtype=np.int64)
    return ov, p_area, g_area


def score_segmentation(pred: np.ndarray, gt: np.ndarray,
                       min_cells: int = MIN_SCORED_CELLS) -> SegmentationScore:
    """Score ``pred`` against ``gt`` (integer label grids of one shape; labels <= 0 = none).

    Raises :class:`ValueError` naming the argument on a wrong type/shape, or if ``gt`` has no
    room of more than ``min_cells`` cells.
    """
    _check_labels(pred, "pred")
    _check_labels(gt, "gt")
    if pred.shape != gt.shape:
        raise ValueError(f"pred shape {pred.shape} differs from gt shape {gt.shape}")
    if min_cells < 0:
        raise ValueError(f"min_cells must be >= 0, got {min_cells}")
    ov, p_area, g_area = overlap_matrix(pred, gt, min_cells)
    ns, ng = len(p_area), len(g_area)
    if ng == 0:
        raise ValueError(f"gt has no room of more than {min_cells} cells; nothing to score")
    if ns == 0:
        return SegmentationScore(0.0, 0.0, 0.0, 0.0, 0, ng, np.zeros(0), np.zeros(ng))
    best_for_seg = ov.max(axis=1)
    best_for_room = ov.max(axis=0)
    seg_p = best_for_seg / p_area
    room_r = best_for_room / g_area
    return SegmentationScore(
        precision=float(seg_p.mean()),
        recall=float(room_r.mean()),
        precision_pooled=float(best_for_seg.sum() / p_area.sum()),
        recall_pooled=float(best_for_room.sum() / g_area.sum()),
        n_segments=ns,
        n_gt_rooms=ng,
        segment_precision=seg_p,
        room_recall=room_r,
    )
