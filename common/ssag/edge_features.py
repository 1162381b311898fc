"""Room adjacency and the 8-d edge features of the SSAG (§3.2.3).

Adjacency: rooms ``R_i`` and ``R_j`` (cell sets of the label map) are adjacent when
``(R_i ⊕ K) ∩ R_j ≠ ∅`` with ``K`` the disk of radius ``r = GraphConfig.adjacency_radius`` cells,
``K = {(dr, dc) : dr² + dc² ≤ r²}`` (r = 1: the 4-neighbour cross, so rooms touching only at
a corner, or separated by a one-cell wall, are not adjacent). ``K`` is symmetric, so adjacency
is too. The CONTACT REGION of an edge is the union ``A = A_ij ∪ A_ji`` with
``A_ij = (R_i ⊕ K) ∩ R_j`` (cells of ``R_j`` within ``r`` of ``R_i``): both sides of the
doorway, ``2r`` cells thick across a straight interface. Every feature of the pair is computed
from ``A``, so it is the same region for both directions.

Edge ``e = (s, t)`` (``edge_index[:, e]``, PyG's source → target) describes the move from room
``s`` to room ``t``; both directions of each undirected edge are present, sorted by
``(s, t)`` (PyG's coalesced order). Features (``res`` m per cell, centroids ``c`` in metres of
the map frame: x = column, y = row, cell centres at +½; normalised values clipped to [0, 1]
except the azimuth):

0. door width: the longer side of the minimum-area rectangle (``min_area_rect_sides``) of the
   cells of ``A`` taken as unit squares, × res, / ``door_width_norm``. Exact for a straight
   axis-aligned passage ``w ≥ 2r`` cells wide (``A`` is ``w × 2r``); narrower ones read
   ``2r`` cells. Several openings between the same two rooms read as one spanning them all.
1. door centre → centroid of ``s`` (the door centre is the mean of ``A``'s cell centres), m /
   ``distance_norm``.
2. door centre → centroid of ``t``, m / ``distance_norm``.
3. centroid distance ``|c_t − c_s|``, m / ``distance_norm``.
4. azimuth of ``c_t − c_s`` in the GLOBAL map frame, ``atan2(Δy, Δx) / π`` ∈ (−1, 1]
   (0: ``t`` lies along +x, i.e. to the right on the grid; 0.5: along +y, the next rows).
   The reverse edge holds the angle + π wrapped into (−1, 1]: ``a + 1`` if ``a ≤ 0`` else
   ``a − 1``. Coincident centroids give 0 (and 1 for the reverse).
5. cosine similarity of the room-type priors ``p^h`` (Eq. 6) of ``s`` and ``t``.
6. cosine similarity of the object vectors ``v_obj`` (Eq. 1).
   Cosines are of non-negative vectors, so in [0, 1]; 0 when either vector is all zero.
7. contact size ``|A|`` (cells) / ``contact_norm``.

The reverse edge swaps features 1 and 2 and flips 4; the others are symmetric.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from common.config import GraphConfig
from common.ssag.shape_features import min_area_rect_sides

EDGE_FEATURE_NAMES: tuple[str, ...] = (
    "door_width", "door_to_source", "door_to_target", "centroid_distance", "azimuth",
    "room_type_similarity", "object_similarity", "contact_size",
)
EDGE_DIM = len(EDGE_FEATURE_NAMES)

_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]], dtype=np.float32)


def disk_offsets(radius: int) -> np.ndarray:
    """Offsets ``(dr, dc)`` of the disk ``dr² + dc² ≤ radius²`` without (0, 0), int64 (K, 2)."""
    if radius < 1:
        raise ValueError(f"adjacency radius must be >= 1 cell, got {radius}")
    d = np.arange(-radius, radius + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    keep = (dr * dr + dc * dc <= radius * radius) & ~((dr == 0) & (dc == 0))
    return np.stack([dr[keep], dc[keep]], axis=1).astype(np.int64)


@njit(cache=True)
def _contact_kernel(labels, lut, offsets, cap):  # pragma: no cover - numba
    """Records (own node, other node, row, col): cell (row, col) of room ``own`` lies within
    the disk of room ``other``, i.e. belongs to A_{other → own}. Returns the number of
    records found, which may exceed ``cap`` (then only ``cap`` were written)."""
    h, w = labels.shape
    k = offsets.shape[0]
    own = np.empty(cap, np.int32)
    other = np.empty(cap, np.int32)
    rows = np.empty(cap, np.int32)
    cols = np.empty(cap, np.int32)
    seen = np.empty(k, np.int64)
    cross = k == 4  # the radius-1 disk: the 4-neighbour cross
    n = 0
    for r in range(h):
        for c in range(w):
            a = labels[r, c]
            if a <= 0:
                continue
            if (cross and 0 < r < h - 1 and 0 < c < w - 1 and labels[r - 1, c] == a
                    and labels[r + 1, c] == a and labels[r, c - 1] == a
                    and labels[r, c + 1] == a):
                continue  # radius 1: an interior cell (the usual case) has no contact
            m = 0
            for q in range(k):
                rr = r + offsets[q, 0]
                cc = c + offsets[q, 1]
                if rr < 0 or rr >= h or cc < 0 or cc >= w:
                    continue
                b = labels[rr, cc]
                if b <= 0 or b == a:
                    continue
                dup = False
                for s in range(m):
                    if seen[s] == b:
                        dup = True
                if dup:
                    continue
                seen[m] = b
                m += 1
                if n < cap:
                    own[n] = lut[a]
                    other[n] = lut[b]
                    rows[n] = r
                    cols[n] = c
                n += 1
    return own, other, rows, cols, n


@dataclass(frozen=True)
class Contacts:
    """Adjacent room pairs and their contact regions ``A`` (module docstring)."""

    pairs: np.ndarray  #: int64 (P, 2) node indices, i < j, sorted
    rows: np.ndarray  #: int32 (C,) rows of the contact cells, grouped by pair
    cols: np.ndarray  #: int32 (C,) columns
    starts: np.ndarray  #: int64 (P + 1,) pair p's cells are rows[starts[p]:starts[p+1]]

    @property
    def num_pairs(self) -> int:
        return int(self.pairs.shape[0])

    def cells(self, p: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of pair ``p``'s contact region."""
        s, e = int(self.starts[p]), int(self.starts[p + 1])
        return self.rows[s:e], self.cols[s:e]


def find_contacts(labels: np.ndarray, lut: np.ndarray, num_nodes: int,
                  radius: int) -> Contacts:
    """Adjacent pairs of a label map (int32, 0 = none) and their contact cells; ``lut`` maps a
    room id to its node index."""
    offsets = disk_offsets(radius)
    cap = min(labels.size, 1 << 16)
    own, other, rows, cols, n = _contact_kernel(labels, lut, offsets, cap)
    if n > cap:
        own, other, rows, cols, n = _contact_kernel(labels, lut, offsets, n)
    own, other, rows, cols = own[:n], other[:n], rows[:n], cols[:n]
    lo = np.minimum(own, other).astype(np.int64)
    hi = np.maximum(own, other).astype(np.int64)
    key = lo * max(num_nodes, 1) + hi
    order = np.argsort(key, kind="stable")
    key = key[order]
    if n:
        first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    else:
        first = np.zeros(0, dtype=np.int64)
    starts = np.append(first, n).astype(np.int64)
    pairs = np.stack([lo[order][first], hi[order][first]], axis=1) if n else np.zeros(
        (0, 2), dtype=np.int64)
    return Contacts(pairs=pairs.astype(np.int64), rows=rows[order], cols=cols[order],
                    starts=starts)


def cosine_similarity(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise cosine of two (E, D) arrays; 0 where either row is all zero."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    nu = np.linalg.norm(u, axis=-1)
    nv = np.linalg.norm(v, axis=-1)
    den = nu * nv
    dot = np.sum(u * v, axis=-1)
    return np.where(den > 0, dot / np.where(den > 0, den, 1.0), 0.0)


def azimuth(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """``atan2(dy, dx) / π`` wrapped into (−1, 1] (x = column, y = row of the map frame)."""
    a = np.arctan2(np.asarray(dy, dtype=np.float64) + 0.0, np.asarray(dx, np.float64) + 0.0)
    a = a / np.pi
    return np.where(a <= -1.0, a + 2.0, a)


def reverse_azimuth(a: np.ndarray) -> np.ndarray:
    """The azimuth of the opposite direction: ``a + 1`` wrapped into (−1, 1]."""
    a = np.asarray(a, dtype=np.float64)
    return np.where(a <= 0.0, a + 1.0, a - 1.0)


def door_width_cells(rows: np.ndarray, cols: np.ndarray) -> float:
    """Longer side (cells) of the minimum-area rectangle of the cells as unit squares."""
    pts = np.stack([cols, rows], axis=1).astype(np.float32).reshape(-1, 1, 2)
    hull = cv2.convexHull(pts).reshape(-1, 1, 2)
    corners = (hull + _CORNERS[None, :, :]).reshape(-1, 2)
    return min_area_rect_sides(cv2.convexHull(corners).reshape(-1, 2))[1]


@dataclass(frozen=True)
class EdgeSet:
    """Both directions of every edge, in coalesced (source, target) order."""

    edge_index: np.ndarray  #: int64 (2, E)
    features: np.ndarray  #: float32 (E, 8)
    door_centers: np.ndarray  #: float64 (E, 2) door centre (x, y) in metres


def empty_edges() -> EdgeSet:
    return EdgeSet(np.zeros((2, 0), np.int64), np.zeros((0, EDGE_DIM), np.float32),
                   np.zeros((0, 2), np.float64))


def edge_features(contacts: Contacts, centroids: np.ndarray, prior: np.ndarray,
                  objects: np.ndarray, config: GraphConfig, resolution: float) -> EdgeSet:
    """The 8-d features of both directions of every adjacent pair (module docstring).

    ``centroids`` (N, 2) metres (x, y); ``prior`` (N, 7) p^h; ``objects`` (N, 15) v_obj.
    """
    p = contacts.num_pairs
    if p == 0:
        return empty_edges()
    i, j = contacts.pairs[:, 0], contacts.pairs[:, 1]
    size = np.diff(contacts.starts).astype(np.float64)
    width = np.array([door_width_cells(*contacts.cells(e)) for e in range(p)]) * resolution
    first = contacts.starts[:-1]
    door = np.stack([np.add.reduceat(contacts.cols.astype(np.float64), first),
                     np.add.reduceat(contacts.rows.astype(np.float64), first)], axis=1)
    door = (door / size[:, None] + 0.5) * resolution
    ci, cj = centroids[i], centroids[j]
    d_i = np.linalg.norm(door - ci, axis=1)
    d_j = np.linalg.norm(door - cj, axis=1)
    delta = cj - ci
    dist = np.linalg.norm(delta, axis=1)
    az = azimuth(delta[:, 0], delta[:, 1])
    cos_t = cosine_similarity(prior[i], prior[j])
    cos_o = cosine_similarity(objects[i], objects[j])
    dn = config.distance_norm
    fwd = np.stack([
        np.minimum(1.0, width / config.door_width_norm),
        np.minimum(1.0, d_i / dn),
        np.minimum(1.0, d_j / dn),
        np.minimum(1.0, dist / dn),
        az,
        np.clip(cos_t, 0.0, 1.0),
        np.clip(cos_o, 0.0, 1.0),
        np.minimum(1.0, size / config.contact_norm),
    ], axis=1)
    rev = fwd.copy()
    rev[:, 1], rev[:, 2] = fwd[:, 2], fwd[:, 1]
    rev[:, 4] = reverse_azimuth(fwd[:, 4])
    src = np.concatenate([i, j])
    dst = np.concatenate([j, i])
    feats = np.concatenate([fwd, rev])
    doors = np.concatenate([door, door])
    order = np.lexsort((dst, src))
    return EdgeSet(np.stack([src[order], dst[order]]).astype(np.int64),
                   feats[order].astype(np.float32), doors[order])
