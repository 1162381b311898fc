"""Persistent room identities across the online segmentations of one episode (§3.2.1, Eq. 9).

:func:`~common.ssag.segmentation.segment_rooms` numbers rooms afresh on every map; the room graph
(§3.2.2–3.2.3) and the room reward of Eq. (9) ("if R_i first visit") need a room to keep its
identity while the map grows. :class:`RoomTracker` relabels each new segmentation with
persistent ids by overlap with the previous one:

* a previous room j and a new region i are *candidates* when they overlap and either
  IoU(i, j) >= ``match_min_iou`` or the overlap holds at least ``match_min_containment`` of
  room j (a room that grows as it is explored has a small IoU with its earlier, smaller self);
* every previous room picks as its successor the candidate region it overlaps most (so when a
  room splits, the larger part keeps the id);
* every new region takes the OLDEST id (earliest ``first_seen``, then smallest id) among the
  previous rooms that picked it (so when rooms merge, the older id survives and the others are
  retired); a region no previous room picked gets a fresh id.

This is a deterministic greedy rule (not a Hungarian assignment): each decision depends only
on the overlaps of one room or one region. Ids start at 1, increase, and are never reused; 0
means "no room". Per id the tracker keeps the step it was first seen and last seen, the id it
split off from, the ids merged into it, and whether the agent has visited it
(:meth:`RoomTracker.visit`, for Eq. 9): a merged room counts as visited if any of its parts
was; the new part of a split starts unvisited.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.config import SegmentationConfig


@dataclass
class RoomRecord:
    """The history of one persistent room id."""

    id: int
    first_seen: int
    last_seen: int
    split_from: int | None = None  # the id whose room this one split off from
    merged: list[int] = field(default_factory=list)  # ids retired into this one
    retired_into: int | None = None  # the id this one merged into (then it is gone)
    visited: bool = False


class RoomTracker:
    """Relabels successive segmentations of one growing map with persistent room ids."""

    def __init__(self, config: SegmentationConfig | None = None) -> None:
        cfg = config if config is not None else SegmentationConfig()
        self.min_iou = float(cfg.match_min_iou)
        self.min_containment = float(cfg.match_min_containment)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new episode); ids restart at 1."""
        self._prev: np.ndarray | None = None
        self._next_id = 1
        self._step = -1
        self.records: dict[int, RoomRecord] = {}
        self.history: list[tuple[int, ...]] = []  # ids present after each update, by step

    @property
    def step(self) -> int:
        """Index of the last update (0 for the first), -1 before any."""
        return self._step

    @property
    def current_ids(self) -> tuple[int, ...]:
        return self.history[-1] if self.history else ()

    def first_seen(self, room_id: int) -> int:
        """Step at which ``room_id`` first appeared (KeyError for an unknown id)."""
        return self.records[room_id].first_seen

    def visit(self, room_id: int) -> bool:
        """Mark ``room_id`` visited by the agent; True only the first time (Eq. 9)."""
        rec = self.records[room_id]
        if rec.visited:
            return False
        rec.visited = True
        return True

    def _new_id(self, split_from: int | None = None) -> int:
        rid = self._next_id
        self._next_id += 1
        self.records[rid] = RoomRecord(rid, self._step, self._step, split_from=split_from)
        return rid

    def update(self, labels: np.ndarray) -> np.ndarray:
        """Persistent-id version (int32) of ``labels`` (non-negative ints, 0 = no room, same
        shape as every earlier call). Raises ValueError naming the argument otherwise."""
        if not isinstance(labels, np.ndarray) or labels.ndim != 2:
            raise ValueError(f"labels must be a 2-D numpy array, got "
                             f"{getattr(labels, 'shape', type(labels).__name__)}")
        if not np.issubdtype(labels.dtype, np.integer):
            raise ValueError(f"labels must hold integers, got dtype {labels.dtype}")
        if self._prev is not None and labels.shape != self._prev.shape:
            raise ValueError(f"labels shape {labels.shape} differs from the tracked map's "
                             f"{self._prev.shape}; call reset() for a new map")
        if labels.size and int(labels.min()) < 0:
            raise ValueError("labels must be >= 0 (0 = no room)")
        self._step += 1
        new = labels.astype(np.int64, copy=False)
        prev = self._prev if self._prev is not None else np.zeros(labels.shape, np.int32)
        n_new = int(new.max(initial=0))
        n_old = int(prev.max(initial=0))
        ov = np.bincount((new * (n_old + 1) + prev).ravel(),
                         minlength=(n_new + 1) * (n_old + 1)).reshape(n_new + 1, n_old + 1)
        area_new, area_old = ov.sum(axis=1), ov.sum(axis=0)
        inter = ov[1:, 1:].astype(np.float64)
        union = area_new[1:, None] + area_old[None, 1:] - inter
        with np.errstate(divide="ignore", invalid="ignore"):
            iou = np.where(union > 0, inter / union, 0.0)
            contain = np.where(area_old[None, 1:] > 0, inter / area_old[None, 1:], 0.0)
        cand = (inter > 0) & ((iou >= self.min_iou) | (contain >= self.min_containment))
        # every previous room picks the candidate region it overlaps most
        picked_by: dict[int, list[int]] = {}
        successor: dict[int, int] = {}
        for j in np.flatnonzero(cand.any(axis=0)):
            old_id = int(j) + 1
            i = int(np.argmax(np.where(cand[:, j], inter[:, j], -1.0)))
            successor[old_id] = i + 1
            picked_by.setdefault(i + 1, []).append(old_id)
        lut = np.zeros(n_new + 1, dtype=np.int32)
        present = np.flatnonzero(area_new[1:] > 0) + 1
        for i in present:
            olds = picked_by.get(int(i), [])
            if olds:
                keep = min(olds, key=lambda r: (self.records[r].first_seen, r))
                rec = self.records[keep]
                for r in olds:
                    if r != keep:
                        rec.merged.append(r)
                        self.records[r].retired_into = keep
                        rec.visited = rec.visited or self.records[r].visited
                lut[i] = keep
            else:
                # a region no previous room picked: if it lies mostly in one previous room, it
                # split off from it
                j = int(np.argmax(inter[i - 1])) if n_old else -1
                parent = j + 1 if n_old and inter[i - 1, j] > 0 else None
                lut[i] = self._new_id(split_from=parent)
        for rid in lut[present]:
            self.records[int(rid)].last_seen = self._step
        out = lut[new]
        self._prev = out
        self.history.append(tuple(sorted(int(r) for r in lut[present])))
        return out
