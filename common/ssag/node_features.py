"""Room node features of the SSAG (§3.2.2): ``v = [v_geo 6, v_obj 15, v_exp 3, p^h 7]`` ∈ R^31.

Inputs are the semantic map (``(19, H, W)`` float32, layout of :mod:`common.mapping.channels`)
and a room label map (int32 ``H×W``, 0 = no room, positive = room ids). Cells are ``(row,
col)``; a room ``R_i`` is the set of cells holding its id.

``v_geo`` (6): :mod:`common.ssag.shape_features`.

``v_obj`` (15), Eq. (1) exactly: ``S^k = min(1, Σ_{(x,y)∈R_i} P_sem^k[x,y] / |R_i|)``, the mean
of class ``k``'s map channel over the room's cells. ``Σ_{R_i} P_sem^k`` (in cells) is kept as the
class's MASS.

``v_exp`` (3), Eq. (2)–(4). Rooms are segmented from ``F = traversable ∩ explored`` (§3.2.1),
so a room's own cells are (nearly) all explored: Eq. (2) on them would be identically 1 and
Eq. (4) identically 0. Eq. (2)–(4) are therefore evaluated on the room's EXTENT ``X_i``:

* ``X_i`` = the room's cells plus the UNKNOWN cells it plausibly covers: cells that are
  unexplored (explored channel ≤ 0.5), not obstacle (obstacle channel ≤ 0.5) and in no room,
  reachable from ``R_i`` through such cells within ``GraphConfig.extent_distance`` (default
  1 m = 20 cells at 5 cm). Distance is the octagonal geodesic distance (a breadth-first
  expansion alternating 4- and 8-neighbour steps; in free space ``max(|dr|, |dc|, ⌈2(|dr| +
  |dc|)/3⌉)``, exact along the axes and 0.89–1 times the Euclidean distance elsewhere).
  A cell several rooms reach goes to the nearest one; equal distances go to the smallest
  room id. Explored free cells outside every room (a doorway the erosion cut) are not
  crossed: unknown space beyond a doorway belongs to the room behind it.
* Eq. (2): ``ρ_exp = |X_i ∩ E_exp| / |X_i|``.
* Eq. (3): ``∂X_i`` = the outer boundary ring of the extent, the cells outside ``X_i`` with one
  of their 8 neighbours in it (``(X_i ⊕ 3×3) \\ X_i``; cells beyond the map edge do not exist and
  are not counted). Seen walls, obstacles and neighbouring rooms are explored; an unknown cell
  just beyond the extent (the distance bound was hit, or another room's unknown part) is not.
  ``ρ_bnd = |∂X_i ∩ E_exp| / |∂X_i|`` (1 for an empty ring: the extent fills the map).
* Eq. (4): ``ρ_frt = |X_i ∩ Ē_exp ∩ (E_exp ⊕ K)| / |X_i|`` with ``K`` the
  ``frontier_kernel × frontier_kernel`` square (default 3: unknown cells of the extent with an
  explored 8-neighbour). Values are small by construction: an 80-cell open side of a 4 × 4 m
  room gives about 80 / 8000 = 0.01.

``p^h`` (7), Eq. (5)–(6): ``u = β Σ_k W_k M[k, :]``, ``p^h = softmax(u)`` with ``M`` the
object-room co-occurrence matrix (:mod:`common.ssag.cooccurrence`, rows ``P(room c | object
k)``) and ``β = GraphConfig.prior_scale``. ``W_k`` (``GraphConfig.prior_evidence``):

* ``"eq1"``: ``W_k = S^k`` of Eq. (1) literally (with ``β = 1``: the paper's form).
* ``"saturating"`` (default): ``W_k = 1 − exp(−mass_k / a_k)``, derived from Eq. (1)'s
  numerator ``mass_k = S^k·|R_i|`` (unclipped), with ``a_k`` the typical top-down footprint of
  one class-``k`` object in cells (:data:`TYPICAL_FOOTPRINT_M2` / res²): the probability-like
  evidence that at least one such object has been seen in the room, independent of the room's
  size.

Why "saturating" is the default, worked with a bed row ``M[bed] = (0.80, 0.02, 0.03, 0.03,
0.05, 0.03, 0.04)``: a 4 × 4 m bedroom (6400 cells) whose 2 × 1.5 m bed is fully seen (1200
cells at P_sem = 1). Eq. (1): ``S = 1200/6400 = 0.1875``; ``eq1`` with ``β = 1`` gives
``u = 0.1875·M[bed]``, ``p(bedroom) = e^0.150 / (e^0.150 + Σ_others) = 0.161`` against the
uniform 0.143: the prior says almost nothing, and says less the bigger the room. Saturating:
``W = 1 − e^{−1200/1200} = 0.632``; ``β = 5`` gives ``u = 3.16·M[bed]``, ``p(bedroom) = 0.65``
(half the bed seen: W = 0.39, p = 0.43). Chairs and books, spread over many room types,
raise every ``u_c`` alike and barely move the prior. Several classes add up (a bed and a
clock: u sums two rows), so a room full of kitchen objects gets a confident kitchen prior.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES, OBJECT_CLASSES, ROOM_CLASSES
from common.config import GraphConfig
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE, SEMANTIC_START
from common.ssag.shape_features import GEO_NAMES, NUM_GEO

#: Feature blocks of the 31-d node vector (§3.2.2).
GEO = slice(0, NUM_GEO)
OBJ = slice(GEO.stop, GEO.stop + NUM_OBJECT_CLASSES)
EXP = slice(OBJ.stop, OBJ.stop + 3)
PRIOR = slice(EXP.stop, EXP.stop + NUM_ROOM_CLASSES)
NODE_DIM = PRIOR.stop  # 31

EXP_NAMES: tuple[str, ...] = ("exploration_rate", "boundary_coverage", "frontier_ratio")
NODE_FEATURE_NAMES: tuple[str, ...] = (
    GEO_NAMES
    + tuple(f"obj_{c.replace(' ', '_')}" for c in OBJECT_CLASSES)
    + EXP_NAMES
    + tuple(f"prior_{c.replace(' ', '_').lower()}" for c in ROOM_CLASSES)
)

#: A map cell counts as explored / obstacle when its channel exceeds this (channels are 0/1
#: counts clipped to [0, 1] in SemExp's map; 0.5 splits them whatever the pooling).
EXPLORED_THRESHOLD = 0.5
OBSTACLE_THRESHOLD = 0.5

#: Typical top-down footprint (m²) of one object of each class, in OBJECT_CLASSES order: what
#: the semantic map marks when the object is fully seen. Sizes of common products and
#: Neufert's *Architects' Data* furniture tables: chair 0.5×0.5; couch 2.0×0.85; potted plant
#: 0.4×0.4; bed 2.0×1.5 (double); toilet 0.7×0.4; tv 1.0×0.15 (screen seen from above);
#: dining table 1.5×0.8; oven 0.6×0.6; sink 0.5×0.5; refrigerator 0.7×0.65; book 0.24×0.17;
#: clock 0.3×0.1; vase 0.15×0.15; cup 0.09×0.09; bottle 0.08×0.08.
TYPICAL_FOOTPRINT_M2 = np.array(
    [0.25, 1.7, 0.16, 3.0, 0.28, 0.15, 1.2, 0.36, 0.25, 0.45, 0.04, 0.03, 0.0225, 0.0081,
     0.0064],
    dtype=np.float64,
)
assert TYPICAL_FOOTPRINT_M2.shape == (NUM_OBJECT_CLASSES,)

_SQUARE3 = np.ones((3, 3), dtype=np.uint8)



def check_inputs(semantic_map: np.ndarray, rooms: np.ndarray,
                 resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Validate the map and label inputs; returns (float32 map, int32 labels), contiguous."""
    if not isinstance(semantic_map, np.ndarray) or semantic_map.ndim != 3 or \
            semantic_map.shape[0] != NUM_CHANNELS:
        shape = getattr(semantic_map, "shape", type(semantic_map).__name__)
        raise ValueError(f"semantic_map: expected a float32 array ({NUM_CHANNELS}, H, W), got "
                         f"shape {shape}")
    if not np.issubdtype(semantic_map.dtype, np.floating):
        raise ValueError(f"semantic_map: expected floating values, got dtype "
                         f"{semantic_map.dtype}")
    if not isinstance(rooms, np.ndarray) or rooms.shape != semantic_map.shape[1:]:
        shape = getattr(rooms, "shape", type(rooms).__name__)
        raise ValueError(f"rooms: expected an int32 label map of shape "
                         f"{semantic_map.shape[1:]} (the semantic map's), got {shape}")
    if not np.issubdtype(rooms.dtype, np.integer):
        raise ValueError(f"rooms: expected integer room ids, got dtype {rooms.dtype}")
    if rooms.size:
        lo, hi = int(rooms.min()), int(rooms.max())
        if lo < 0:
            raise ValueError(f"rooms: ids must be >= 0 (0 = no room), found {lo}")
        if hi > np.iinfo(np.int32).max:
            raise ValueError(f"rooms: ids must fit int32, found {hi}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive number of m per cell, got {resolution}")
    sem = np.ascontiguousarray(semantic_map, dtype=np.float32)
    labels = np.ascontiguousarray(rooms, dtype=np.int32)
    return sem, labels


@dataclass(frozen=True)
class RoomScan:
    """Per-room sums of one pass over the label map; rooms in increasing id order."""

    ids: np.ndarray  #: int64 (N,) room ids
    counts: np.ndarray  #: int64 (N,) cells |R_i|
    row_mean: np.ndarray  #: float64 (N,) mean row index of the room's cells
    col_mean: np.ndarray  #: float64 (N,) mean column index
    bbox: np.ndarray  #: int64 (N, 4) inclusive (row0, row1, col0, col1)
    mass: np.ndarray  #: float64 (N, 15) Σ_{R_i} P_sem^k (cells), Eq. (1)'s numerator
    lut: np.ndarray  #: int32 (max_id + 1,) room id → node index (−1: absent)

    @property
    def num_rooms(self) -> int:
        return int(self.ids.shape[0])


@njit(cache=True, fastmath=True)
def _scan_kernel(labels, sem, max_id, sem_start, num_classes):  # pragma: no cover - numba
    # Row runs of one label: per-run sums are contiguous (vectorised) loops.
    h, w = labels.shape
    n = max_id + 1
    count = np.zeros(n, np.int64)
    sr = np.zeros(n, np.float64)
    sc = np.zeros(n, np.float64)
    box = np.empty((n, 4), np.int64)
    box[:, 0] = h
    box[:, 1] = -1
    box[:, 2] = w
    box[:, 3] = -1
    mass = np.zeros((n, num_classes), np.float64)
    for r in range(h):
        c = 0
        while c < w:
            lab = labels[r, c]
            if lab <= 0:
                c += 1
                continue
            e = c + 1
            while e < w and labels[r, e] == lab:
                e += 1
            m = e - c
            count[lab] += m
            sr[lab] += r * m
            sc[lab] += 0.5 * (c + e - 1) * m
            box[lab, 0] = min(box[lab, 0], r)
            box[lab, 1] = max(box[lab, 1], r)
            box[lab, 2] = min(box[lab, 2], c)
            box[lab, 3] = max(box[lab, 3], e - 1)
            for k in range(num_classes):
                acc = 0.0
                for cc in range(c, e):
                    acc += sem[sem_start + k, r, cc]
                mass[lab, k] += acc
            c = e
    return count, sr, sc, box, mass


#: Largest room id used directly as a table index; larger ids are compacted first.
MAX_DIRECT_ID = 1 << 16


def compact_labels(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Labels with ids renumbered 1..n in increasing order when some id exceeds
    :data:`MAX_DIRECT_ID` (0 stays 0), and the original id of each new id (``None``: the
    labels were returned unchanged). Order-preserving, so "smaller id" rules still hold."""
    if not labels.size or int(labels.max()) <= MAX_DIRECT_ID:
        return labels, None
    uniq, inv = np.unique(labels, return_inverse=True)
    shift = 0 if uniq[0] == 0 else 1
    compact = (inv.reshape(labels.shape) + shift).astype(np.int32)
    return compact, uniq[uniq > 0].astype(np.int64)


def scan_rooms(semantic_map: np.ndarray, labels: np.ndarray) -> RoomScan:
    """Cell counts, mean positions, bounding boxes and Eq. (1) masses of every room.

    ``labels`` int32 ``H×W`` (0 = none, ids ≥ 1), ``semantic_map`` float32 ``(19, H, W)``;
    both validated by the caller (:func:`common.ssag.room_graph.build_room_graph`).
    """
    max_id = int(labels.max()) if labels.size else 0
    if max_id > MAX_DIRECT_ID:
        raise ValueError(f"room ids up to {max_id}: scan_rooms indexes per-id tables, so ids "
                         f"must be <= {MAX_DIRECT_ID}; compact them first (compact_labels)")
    count, sr, sc, box, mass = _scan_kernel(labels, semantic_map, max_id, SEMANTIC_START,
                                            NUM_OBJECT_CLASSES)
    ids = np.flatnonzero(count).astype(np.int64)
    lut = np.full(max_id + 1, -1, dtype=np.int32)
    lut[ids] = np.arange(ids.shape[0], dtype=np.int32)
    n = count[ids]
    return RoomScan(ids=ids, counts=n, row_mean=sr[ids] / np.maximum(n, 1),
                    col_mean=sc[ids] / np.maximum(n, 1), bbox=box[ids], mass=mass[ids], lut=lut)


# ---- Eq. (1), (5), (6) ---------------------------------------------------------------------


def object_scores(mass: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Eq. (1): ``S^k = min(1, mass_k / |R_i|)``, (N, 15) float64."""
    return np.minimum(1.0, mass / np.maximum(counts, 1)[:, None])


def footprint_cells(resolution: float) -> np.ndarray:
    """``a_k``: :data:`TYPICAL_FOOTPRINT_M2` in cells of ``resolution`` m (at least 1 cell)."""
    return np.maximum(1.0, TYPICAL_FOOTPRINT_M2 / (resolution * resolution))


def prior_evidence(mass: np.ndarray, counts: np.ndarray, resolution: float,
                   mode: str) -> np.ndarray:
    """``W_k`` of Eq. (5), (N, 15) in [0, 1]: ``"eq1"`` = S^k, ``"saturating"`` =
    ``1 − exp(−mass_k / a_k)`` (module docstring)."""
    if mode == "eq1":
        return object_scores(mass, counts)
    if mode == "saturating":
        return -np.expm1(-mass / footprint_cells(resolution)[None, :])
    raise ValueError(f"GraphConfig.prior_evidence: unknown mode {mode!r}; expected 'eq1' or "
                     "'saturating'")


def room_type_prior(evidence: np.ndarray, cooccurrence: np.ndarray,
                    scale: float = 1.0) -> np.ndarray:
    """Eq. (5)–(6): ``softmax(scale · evidence @ M)``, (N, 7) rows summing to 1."""
    u = scale * (np.asarray(evidence, dtype=np.float64) @ np.asarray(cooccurrence, np.float64))
    u -= u.max(axis=1, keepdims=True) if u.shape[0] else 0.0
    e = np.exp(u)
    return e / e.sum(axis=1, keepdims=True)


# ---- Eq. (2)-(4): room extents and exploration ratios ---------------------------------------


@njit(cache=True)
def _extent_kernel(labels, lut, passable, near_passable, bbox, steps,
                   capacity):  # pragma: no cover - numba
    # ext: the room id of the extent holding each cell (0: none); starts as the label map.
    # During a breadth-first layer, cells claimed in that layer hold −id (no full-map stamp
    # array: fresh large allocations cost page faults); they turn positive when it ends.
    h, w = labels.shape
    ext = labels.copy()
    ebox = bbox.copy()
    cur = np.empty(capacity, np.int64)
    nxt = np.empty(capacity, np.int64)
    n_cur = 0
    if steps > 0:
        for r in range(h):
            for c in range(w):
                if labels[r, c] > 0 and near_passable[r, c]:
                    cur[n_cur] = r * w + c
                    n_cur += 1
    for layer in range(1, steps + 1):
        diag = layer % 2 == 0  # octagonal distance: 4-neighbour, then 8-neighbour steps
        n_nxt = 0
        for q in range(n_cur):
            r = cur[q] // w
            c = cur[q] % w
            tag = ext[r, c]
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    if (dr == 0 and dc == 0) or (not diag and dr != 0 and dc != 0):
                        continue
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < h and 0 <= cc < w):
                        continue
                    old = ext[rr, cc]
                    claim = False
                    if old == 0:
                        if passable[rr, cc]:
                            claim = True
                            nxt[n_nxt] = rr * w + cc
                            n_nxt += 1
                    elif old < 0 and tag < -old:
                        claim = True  # same distance from a smaller room id: it wins
                    if claim:
                        ext[rr, cc] = -tag
                        i = lut[tag]
                        ebox[i, 0] = min(ebox[i, 0], rr)
                        ebox[i, 1] = max(ebox[i, 1], rr)
                        ebox[i, 2] = min(ebox[i, 2], cc)
                        ebox[i, 3] = max(ebox[i, 3], cc)
        for q in range(n_nxt):
            r = nxt[q] // w
            c = nxt[q] % w
            ext[r, c] = -ext[r, c]
        cur, nxt = nxt, cur
        n_cur = n_nxt
        if n_cur == 0:
            break
    return ext, ebox


@njit(cache=True)
def _exploration_kernel(ext, ids, explored, near, ebox):  # pragma: no cover - numba
    # Per room, over its extent's bounding box grown by one cell: counts of the extent, its
    # explored and frontier cells, and of its 8-neighbour ring (a separable 3×3 dilation).
    h, w = ext.shape
    n = ids.shape[0]
    out = np.zeros((n, 5), np.int64)  # |X|, |X ∩ E|, frontier, |∂X|, |∂X ∩ E|
    for i in range(n):
        tag = ids[i]
        r0, r1 = max(ebox[i, 0] - 1, 0), min(ebox[i, 1] + 1, h - 1)
        c0, c1 = max(ebox[i, 2] - 1, 0), min(ebox[i, 3] + 1, w - 1)
        bh, bw = r1 - r0 + 1, c1 - c0 + 1
        hor = np.zeros((bh, bw), np.uint8)  # a cell of X in the same row within ±1 column
        for r in range(bh):
            for c in range(bw):
                if ext[r0 + r, c0 + c] == tag:
                    hor[r, c] = 1
                    if c > 0:
                        hor[r, c - 1] = 1
                    if c + 1 < bw:
                        hor[r, c + 1] = 1
        for r in range(bh):
            for c in range(bw):
                rr, cc = r0 + r, c0 + c
                e = explored[rr, cc] != 0
                if ext[rr, cc] == tag:
                    out[i, 0] += 1
                    if e:
                        out[i, 1] += 1
                    elif near[rr, cc]:
                        out[i, 2] += 1
                elif hor[r, c] or (r > 0 and hor[r - 1, c]) or (r + 1 < bh and hor[r + 1, c]):
                    out[i, 3] += 1
                    if e:
                        out[i, 4] += 1
    return out


def extent_steps(config: GraphConfig, resolution: float) -> int:
    """Breadth-first layers of the extent: ``round(extent_distance / resolution)``."""
    return int(round(config.extent_distance / resolution))


def extent_map(semantic_map: np.ndarray, labels: np.ndarray, scan: RoomScan,
               config: GraphConfig, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The extent of every room as a room-id map (int32 ``H×W``, 0 = none) and the extents'
    inclusive bounding boxes (N, 4), rows in node order."""
    unknown = semantic_map[EXPLORED] <= EXPLORED_THRESHOLD
    passable = (unknown & (semantic_map[OBSTACLE] <= OBSTACLE_THRESHOLD)
                & (labels == 0)).view(np.uint8)
    near_passable = cv2.dilate(passable, _SQUARE3)
    # layer 0 holds room cells, every later layer passable cells
    capacity = max(1, min(labels.size, int(scan.counts.sum()) + cv2.countNonZero(passable)))
    return _extent_kernel(labels, scan.lut, passable, near_passable, scan.bbox,
                          extent_steps(config, resolution), capacity)


def exploration_features(semantic_map: np.ndarray, ext: np.ndarray, ebox: np.ndarray,
                         scan: RoomScan, config: GraphConfig) -> np.ndarray:
    """v_exp (N, 3) = [ρ_exp, ρ_bnd, ρ_frt] of Eq. (2)–(4) on the extents ``ext``."""
    explored = (semantic_map[EXPLORED] > EXPLORED_THRESHOLD).view(np.uint8)
    k = config.frontier_kernel
    near = cv2.dilate(explored, np.ones((k, k), np.uint8))  # E_exp ⊕ K
    cnt = _exploration_kernel(ext, scan.ids, explored, near,
                              np.ascontiguousarray(ebox)).astype(np.float64)
    out = np.empty((cnt.shape[0], 3), dtype=np.float64)
    size = np.maximum(cnt[:, 0], 1.0)
    out[:, 0] = cnt[:, 1] / size
    out[:, 1] = np.where(cnt[:, 3] > 0, cnt[:, 4] / np.maximum(cnt[:, 3], 1.0), 1.0)
    out[:, 2] = cnt[:, 2] / size
    return out


def room_extents(semantic_map: np.ndarray, rooms: np.ndarray, config: GraphConfig,
                 resolution: float) -> np.ndarray:
    """The extent ``X_i`` of every room as a room-id map (int32 ``H×W``, 0 = none): for
    drawing and checking what Eq. (2)–(4) measured."""
    sem, labels = check_inputs(semantic_map, rooms, resolution)
    compact, original = compact_labels(labels)
    ext, _ = extent_map(sem, compact, scan_rooms(sem, compact), config, resolution)
    if original is None:
        return ext
    return np.concatenate([[0], original]).astype(np.int32)[ext]


__all__ = [
    "EXP", "EXP_NAMES", "GEO", "MAX_DIRECT_ID", "NODE_DIM", "NODE_FEATURE_NAMES", "OBJ", "PRIOR",
    "RoomScan", "TYPICAL_FOOTPRINT_M2", "compact_labels", "exploration_features", "extent_map",
    "footprint_cells", "object_scores", "prior_evidence", "room_extents", "room_type_prior",
    "scan_rooms",
]
