"""The semantic expert ``P(o_goal | R_g)`` of Eq. (12) (§3.4), painted over each room's cells.

``P(o_goal | R_g) = Σ_c P(o_goal | room_c) · P(room_c | R_g)`` for the room ``R_g`` holding
cell ``g``:

* ``P(room_c | R_g)`` (``room_probs``, ``n × 7``, rows on the simplex): whatever the caller
  has — the heuristic prior ``p^h`` of Eq. (6) (``RoomGraph.prior``), the GAT fusion of Eq. (8)
  or oracle one-hot room types; this module does not care which.
* ``P(o_goal | room_c)`` (``object_given_room``, ``15 × 7``, entries in ``[0, 1]``) from the
  co-occurrence statistics of :mod:`common.ssag.cooccurrence` by :func:`object_given_room`:
  ``"presence"`` (default) = ``P(object k present | room type c) = (r[k,c] + α)/(R[c] + 2α)``,
  the probability that a room of type ``c`` holds at least one class-``k`` object — Eq. (12)'s
  factor read literally, NOT normalised over ``c`` (a chair can be likely in every room type);
  ``"room_given_object"`` = the row ``M[o_goal, :]`` of M (rows ``P(room c | object k)``,
  summing to 1 over ``c``) as §3.4 uses it. By Bayes ``M[k, c] ∝ P(k | c)·P(c)``: the row
  favours room types that are common in the training scenes, not only those that hold ``k``.
* Cells in no room (label 0: unknown space, doorways the segmentation cut) get ``outside``:
  ``"marginal"`` = Eq. (12) with a uniform room type distribution, ``mean_c P(o_goal |
  room_c)``; ``"eps"`` = ``ε``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES
from common.config import ObjectGivenRoom, OutsideRoomValue
from common.goals.checks import check_goal
from common.ssag.cooccurrence import Cooccurrence

if TYPE_CHECKING:
    from common.ssag.room_graph import RoomGraph

#: Rows of ``room_probs`` must sum to 1 within this (float32 softmax outputs pass).
ROW_SUM_TOL = 1e-4
_LUT_MAX_ID = 1 << 24


def object_given_room(cooccurrence: Cooccurrence,
                      source: ObjectGivenRoom = "presence") -> np.ndarray:
    """``P(o_k | room_c)`` (15, 7) float64 for Eq. (12) (module docstring for ``source``)."""
    if not isinstance(cooccurrence, Cooccurrence):
        raise ValueError(f"cooccurrence: expected a common.ssag.cooccurrence.Cooccurrence, got "
                         f"{type(cooccurrence).__name__}")
    if source == "presence":
        return np.array(cooccurrence.presence, dtype=np.float64)
    if source == "room_given_object":
        return np.array(cooccurrence.matrix, dtype=np.float64)
    raise ValueError(f"source: unknown {source!r}; expected 'presence' or 'room_given_object'")


def check_object_given_room(table: np.ndarray) -> np.ndarray:
    """A (15, 7) table of probabilities in [0, 1]; returned as float64."""
    arr = np.asarray(table, dtype=np.float64) if isinstance(table, np.ndarray) else None
    shape = (NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES)
    if arr is None or arr.shape != shape:
        got = getattr(table, "shape", type(table).__name__)
        raise ValueError(f"object_given_room: expected an array {shape} (objects × room "
                         f"types) of P(o | room_c), got {got}")
    if not np.isfinite(arr).all() or (arr < 0).any() or (arr > 1).any():
        raise ValueError("object_given_room: entries must be finite probabilities in [0, 1]")
    return arr


def check_room_probs(room_probs: np.ndarray) -> np.ndarray:
    """``P(room_c | R_i)`` (n, 7): finite, >= 0, rows summing to 1; returned as float64."""
    if not isinstance(room_probs, np.ndarray) or room_probs.ndim != 2 \
            or room_probs.shape[1] != NUM_ROOM_CLASSES:
        got = getattr(room_probs, "shape", type(room_probs).__name__)
        raise ValueError(f"room_probs: expected an array (n_rooms, {NUM_ROOM_CLASSES}), got "
                         f"{got}")
    p = room_probs.astype(np.float64)
    if not np.isfinite(p).all():
        rows = np.flatnonzero(~np.isfinite(p).all(axis=1)).tolist()
        raise ValueError(f"room_probs: rows {rows} hold NaN or infinite values")
    if (p < 0).any():
        rows = np.flatnonzero((p < 0).any(axis=1)).tolist()
        raise ValueError(f"room_probs: rows {rows} hold negative probabilities")
    sums = p.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOL)
    if bad.size:
        raise ValueError(f"room_probs: rows must sum to 1; rows {bad.tolist()} sum to "
                         f"{sums[bad].round(6).tolist()}")
    return p


def room_goal_probability(room_probs: np.ndarray, object_given_room: np.ndarray,
                          goal: int) -> np.ndarray:
    """Eq. (12) per room: ``Σ_c P(o_goal | room_c)·P(room_c | R_i)``, float64 (n,)."""
    p = check_room_probs(room_probs)
    table = check_object_given_room(object_given_room)
    return p @ table[check_goal(goal)]


def outside_value(object_given_room: np.ndarray, goal: int, outside: OutsideRoomValue,
                  eps: float) -> float:
    """Heatmap value of cells in no room (module docstring)."""
    if outside == "marginal":
        return float(check_object_given_room(object_given_room)[check_goal(goal)].mean())
    if outside == "eps":
        if not (math.isfinite(eps) and 0 < eps <= 1):
            raise ValueError(f"eps: must be in (0, 1], got {eps}")
        return float(eps)
    raise ValueError(f"outside: unknown {outside!r}; expected 'marginal' or 'eps'")


def _check_labels(labels: np.ndarray) -> np.ndarray:
    if not isinstance(labels, np.ndarray) or labels.ndim != 2:
        got = getattr(labels, "shape", type(labels).__name__)
        raise ValueError(f"labels: expected a 2-D int room label map, got {got}")
    if not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"labels: expected integer room ids, got dtype {labels.dtype}")
    if labels.size and int(labels.min()) < 0:
        raise ValueError(f"labels: ids must be >= 0 (0 = no room), found {int(labels.min())}")
    return labels


def _check_room_ids(room_ids: np.ndarray | None, n: int) -> np.ndarray:
    if room_ids is None:
        return np.arange(1, n + 1, dtype=np.int64)
    ids = np.asarray(room_ids)
    if ids.shape != (n,) or not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"room_ids: expected {n} integer ids (one per room_probs row), got "
                         f"shape {ids.shape} dtype {ids.dtype}")
    if n and int(ids.min()) <= 0:
        raise ValueError("room_ids: ids must be > 0 (0 = no room)")
    if np.unique(ids).size != n:
        raise ValueError(f"room_ids: ids must be distinct, got {ids.tolist()}")
    return ids.astype(np.int64)


def semantic_heatmap(labels: np.ndarray, room_probs: np.ndarray,
                     object_given_room: np.ndarray, goal: int, *,
                     room_ids: np.ndarray | None = None, outside: OutsideRoomValue = "marginal",
                     eps: float = 1e-3) -> np.ndarray:
    """Eq. (12) painted over each room's cells: float32 ``H×W``.

    ``labels`` int ``H×W`` (0 = no room); row ``i`` of ``room_probs`` belongs to room id
    ``room_ids[i]`` (default ``i + 1``). Every room id in ``labels`` needs a row (else
    ``ValueError`` naming the ids); rows of rooms absent from ``labels`` are ignored.
    """
    labels = _check_labels(labels)
    values = room_goal_probability(room_probs, object_given_room, goal)
    ids = _check_room_ids(room_ids, values.shape[0])
    fill = outside_value(object_given_room, goal, outside, eps)
    top = int(labels.max()) if labels.size else 0
    if top <= _LUT_MAX_ID:
        lut = np.full(top + 1, np.nan, dtype=np.float32)
        lut[0] = fill
        inside = ids <= top
        lut[ids[inside]] = values[inside]
        out = lut[labels]
    else:  # huge persistent ids: look them up by sorting instead of a table
        out = np.full(labels.shape, np.nan, dtype=np.float32)
        out[labels == 0] = fill
        if ids.size:
            order = np.argsort(ids)
            sorted_ids = ids[order]
            k = np.searchsorted(sorted_ids, labels).clip(0, ids.size - 1)
            hit = (sorted_ids[k] == labels) & (labels > 0)
            out[hit] = values[order][k[hit]]
    missing = np.isnan(out)
    if missing.any():
        raise ValueError(f"labels: rooms {np.unique(labels[missing]).tolist()} have no row in "
                         f"room_probs (room_ids {ids.tolist()})")
    return out


def semantic_heatmap_for_graph(graph: RoomGraph, room_probs: np.ndarray,
                               object_given_room: np.ndarray, goal: int, *,
                               outside: OutsideRoomValue = "marginal",
                               eps: float = 1e-3) -> np.ndarray:
    """:func:`semantic_heatmap` on a :class:`~common.ssag.room_graph.RoomGraph`'s label map,
    row ``i`` of ``room_probs`` being node ``i`` (e.g. ``graph.prior`` for the heuristic)."""
    return semantic_heatmap(graph.labels, room_probs, object_given_room, goal,
                            room_ids=graph.room_ids, outside=outside, eps=eps)
