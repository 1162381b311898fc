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

:func:`pair_merges` asks the converse of a segmentation: of the pairs of true rooms joined by
a door opening or an open line, which does it merge, and are the merged rooms as narrow as a
doorway (then no width-based cut can find the doorway).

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


#: m, a room no wider than this (inscribed diameter of all its cells) is as narrow as a doorway
NARROW_MAX = DOOR_MAX


def _opening_widths(room_map: np.ndarray, free: np.ndarray, ids: list[int],
                    resolution: float) -> dict[tuple[int, int], float]:
    """Pairs of true rooms joined through free cells outside every room (a door opening or an
    open line), or touching directly: {(a, b): widest such opening in m}. The width of an
    opening is the fewer of the cells it shares with either room (8-adjacent), in metres."""
    band = (free & (room_map < 0)).astype(np.uint8)
    _, comp = cv2.connectedComponents(band, connectivity=4)
    k = np.ones((3, 3), np.uint8)
    touch: dict[int, dict[int, int]] = {}
    grown: dict[int, np.ndarray] = {}
    for i in ids:
        grown[i] = cv2.dilate((room_map == i).astype(np.uint8), k) > 0
        c, n = np.unique(comp[grown[i] & (band > 0)], return_counts=True)
        touch[i] = dict(zip(c.tolist(), n.tolist(), strict=True))
    widths: dict[tuple[int, int], float] = {}
    for x, a in enumerate(ids):
        for b in ids[x + 1:]:
            shared = set(touch[a]) & set(touch[b])
            cells = max((min(touch[a][c], touch[b][c]) for c in shared), default=0)
            cells = max(cells, int((grown[a] & (room_map == b) & free).sum()))
            if cells:
                widths[(a, b)] = cells * resolution
    return widths


def _inscribed_diameter(room: np.ndarray, resolution: float) -> float:
    """m, twice the largest distance from a cell of ``room`` to the nearest cell outside it."""
    dt = cv2.distanceTransform(np.pad(room, 1).astype(np.uint8), cv2.DIST_L2,
                               cv2.DIST_MASK_PRECISE)
    return 2.0 * float(dt.max()) * resolution


def pair_merges(room_map: np.ndarray, free: np.ndarray, labels: np.ndarray, resolution: float,
                door_max: float = DOOR_MAX, narrow_max: float = NARROW_MAX,
                min_cells: int = 100) -> dict:
    """What a segmentation merges, by what joins the two rooms it merges.

    Every pair of true rooms (``room_map`` ids >= 0 with more than ``min_cells`` free cells)
    joined by an opening (:func:`_opening_widths`) is a ``door`` pair (widest opening <=
    ``door_max`` m) or an ``open`` pair. The pair is *merged* when the segment holding most of
    one room's free cells (``labels`` > 0) also holds most of the other's. A merged pair is
    ``narrow`` when the narrower room's inscribed diameter (of all its cells in ``room_map``,
    furniture and unexplored parts included: the room's architecture) is at most
    ``narrow_max`` m: a room no wider than a doorway, which no erosion or narrowing of the free
    space tells from the doorway itself (a closet, a toilet room, a corridor). Returns {kind:
    {pairs, merged, merged_narrow}} for kind in door / open, and ``rooms`` / ``narrow_rooms``:
    the true rooms counted and how many of them are that narrow."""
    if not (room_map.shape == free.shape == labels.shape) or room_map.ndim != 2:
        raise ValueError(f"room_map {room_map.shape}, free {free.shape} and labels "
                         f"{labels.shape} must be one 2-D shape")
    if free.dtype != np.bool_:
        raise ValueError(f"free must be a bool grid, got dtype {free.dtype}")
    for name, arr in (("room_map", room_map), ("labels", labels)):
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name} must hold integer ids, got dtype {arr.dtype}")
    out = {k: {"pairs": 0, "merged": 0, "merged_narrow": 0} for k in ("door", "open")}
    ids = [int(i) for i in np.unique(room_map[free]) if i >= 0
           and int(((room_map == i) & free).sum()) > min_cells]
    major, diam = {}, {}
    for i in ids:
        cells = free & (room_map == i)
        v = labels[cells]
        v = v[v > 0]
        major[i] = int(np.bincount(v).argmax()) if v.size else 0
        diam[i] = _inscribed_diameter(room_map == i, resolution)
    out["rooms"] = len(ids)
    out["narrow_rooms"] = sum(d <= narrow_max + 1e-9 for d in diam.values())
    for (a, b), width in _opening_widths(room_map, free, ids, resolution).items():
        kind = out["door" if width <= door_max + 1e-9 else "open"]
        kind["pairs"] += 1
        if major[a] and major[a] == major[b]:
            kind["merged"] += 1
            kind["merged_narrow"] += int(min(diam[a], diam[b]) <= narrow_max + 1e-9)
    return out


def merge_shares(per_scene: list[dict]) -> dict:
    """:func:`pair_merges` summed over scenes, with the merged share of each kind and the
    share of merged door pairs that are narrow."""
    out: dict = {k: sum(s[k] for s in per_scene) for k in ("rooms", "narrow_rooms")}
    for kind in ("door", "open"):
        t = {k: sum(s[kind][k] for s in per_scene) for k in ("pairs", "merged", "merged_narrow")}
        t["merged_share"] = round(t["merged"] / t["pairs"], 4) if t["pairs"] else None
        t["narrow_share_of_merged"] = (round(t["merged_narrow"] / t["merged"], 4)
                                       if t["merged"] else None)
        out[kind] = t
    return out
