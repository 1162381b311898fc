"""The geometric ceiling of room segmentation: what separates two true rooms of a scene.

A segmentation that only sees geometry can cut two rooms apart where a wall or a doorway-sized
opening separates them; where nothing does (open-plan kitchen / living / dining) geometry has
nothing to cut. :func:`boundary_lengths` measures, for one scene, how long each kind of
boundary between true rooms is:

1. In our scenes rooms never touch: a band of cells outside every room (``room_map == -1``)
   separates them — wall cells, door-opening cells, or the open line of an open plan. A cell
   of that band belongs to the boundary of rooms A and B when A and B are its two nearest
   rooms, both within ``max_wall`` m, and the cell lies on the straight segment between its
   nearest A cell and its nearest B cell (d_A + d_B <= |p_A − p_B| + 1.5 cells: this drops
   the outer-wall cells beyond the end of an inner wall).
2. Length = the cells of the band's MIDLINE (|d_A − d_B| <= 1 cell) times the cell size.
3. A midline cell on a wall cell is ``wall``; the others are gaps, grouped into connected
   openings (8-connected, per pair of rooms): an opening of length <= ``door_max`` m is a
   ``door``, a longer one is ``open`` (``open_over_2m``: the part of ``open`` in openings
   over 2 m, e.g. a whole missing wall).

``door_max`` = 1.2 m: the widest single doors (0.6–1.0 m) and sliding doors of R2V plans are
below it; an opening wider than that is part of an open plan for a walking person. Both are
reported so that another threshold can be read off: ``gap_lengths`` lists every opening.
"""

from __future__ import annotations

import cv2
import numpy as np

DOOR_MAX = 1.2  #: m, longest opening still counted as a door (module docstring)
MAX_WALL = 0.5  #: m, farthest a room may be from a boundary cell (thickest wall ~0.4 m)


def _nearest(room: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distance in cells, row, col of the nearest cell) of ``room`` for every cell."""
    src = np.where(room, 0, 255).astype(np.uint8)
    dist, idx = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    rr, cc = np.nonzero(room)
    lut_r = np.zeros(int(idx.max()) + 1, np.int32)
    lut_c = np.zeros_like(lut_r)
    lut_r[idx[room]], lut_c[idx[room]] = rr, cc
    return dist, lut_r[idx], lut_c[idx]


def boundary_lengths(room_map: np.ndarray, walls: np.ndarray, resolution: float,
                     door_max: float = DOOR_MAX, max_wall: float = MAX_WALL) -> dict:
    """Metres of boundary between true rooms that are ``wall``, ``door`` and ``open`` (module
    docstring), plus ``open_over_2m`` and ``gap_lengths`` (m, every opening)."""
    if room_map.shape != walls.shape or room_map.ndim != 2:
        raise ValueError(f"room_map {room_map.shape} and walls {walls.shape} must be one 2-D "
                         "shape")
    ids = [int(i) for i in np.unique(room_map) if i >= 0]
    out = {"wall": 0.0, "door": 0.0, "open": 0.0, "open_over_2m": 0.0, "gap_lengths": []}
    if len(ids) < 2:
        return out
    t = max_wall / resolution
    d = np.empty((len(ids), *room_map.shape), np.float32)
    pr = np.empty(d.shape, np.int32)
    pc = np.empty(d.shape, np.int32)
    for k, i in enumerate(ids):
        d[k], pr[k], pc[k] = _nearest(room_map == i)
    cand = (room_map < 0) & (np.partition(d, 1, axis=0)[1] <= t)
    rr, cc = np.nonzero(cand)
    if not len(rr):
        return out
    dc = d[:, rr, cc]  # (n, m)
    order = np.argsort(dc, axis=0)[:2]
    a, b = order[0], order[1]
    m = np.arange(len(rr))
    da, db = dc[a, m], dc[b, m]
    gap = np.hypot(pr[a, rr, cc] - pr[b, rr, cc], pc[a, rr, cc] - pc[b, rr, cc])
    on_line = (da + db <= gap + 1.5) & (np.abs(da - db) <= 1.0)
    rr, cc, a, b = rr[on_line], cc[on_line], a[on_line], b[on_line]
    is_wall = walls[rr, cc]
    out["wall"] = float(is_wall.sum()) * resolution
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    for pair in np.unique(lo * len(ids) + hi):
        sel = (lo * len(ids) + hi == pair) & ~is_wall
        if not sel.any():
            continue
        mask = np.zeros(room_map.shape, np.uint8)
        mask[rr[sel], cc[sel]] = 1
        n, lab = cv2.connectedComponents(mask, connectivity=8)
        sizes = np.bincount(lab[rr[sel], cc[sel]], minlength=n)[1:]
        for cells in sizes:
            length = float(cells) * resolution
            out["gap_lengths"].append(round(length, 3))
            if length <= door_max:
                out["door"] += length
            else:
                out["open"] += length
                if length > 2.0:
                    out["open_over_2m"] += length
    return out


def boundary_shares(per_scene: list[dict]) -> dict:
    """Shares (of total boundary length) summed over scenes: wall / door / open."""
    tot = {k: sum(s[k] for s in per_scene) for k in ("wall", "door", "open", "open_over_2m")}
    length = tot["wall"] + tot["door"] + tot["open"]
    gaps = [g for s in per_scene for g in s["gap_lengths"]]
    return {
        "scenes": len(per_scene),
        "boundary_m": round(length, 1),
        **{f"{k}_share": (round(v / length, 4) if length else None) for k, v in tot.items()},
        "openings": len(gaps),
        "opening_m_median": round(float(np.median(gaps)), 3) if gaps else None,
        "scenes_with_open": sum(s["open"] > 0 for s in per_scene),
    }
