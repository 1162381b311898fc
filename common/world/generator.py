"""Seeded procedural multi-room houses (unfurnished), the third scene source beside R2V plans
and ProcTHOR houses; :func:`generate_furnished_house` adds furniture by
:func:`common.world.placement.furnish`.

Layout (all sizes drawn from :class:`common.config.GeneratorConfig`, interiors in metres):

* Room count ``n`` uniform over ``[min_rooms, max_rooms]`` (4–12), corridor included.
* Most houses (all with ``n >= 6``, half of those with 5) have a *spine*: a corridor
  (1.0–1.6 m wide) runs along ``x``; a strip of rooms (2.8–4.0 m deep) lies on each side of it.
  The public end holds the living room (full depth, or stacked with the kitchen or dining
  room), sometimes a west column with kitchen and dining room stacked, and kitchen/dining rooms
  may take the first slots of the strips next to the living room (variants A1/A2 without,
  B1–B4 with a dining room, in ``metadata["generator"]["layout"]``). Bedrooms, bathrooms and a
  storage room (type ``None``) fill the strips, so each of them borders the corridor. The two
  strips are equalised by widening/narrowing bedrooms, kitchens and dining rooms within their
  area limits, or, in ``l_shape_prob`` of houses, made unequal on purpose: an L-shaped outline
  (≈ 30 % of houses are L-shaped in the end).
* Small houses without a corridor (*compact*): kitchen (and dining room) column, a full-depth
  living room, and a column of private rooms that all border the living room.
* Room types follow plausible rules: living room at the entrance (the front door opens into it
  in most houses) and at the corridor's start, kitchen adjacent to the living or dining room,
  bedrooms and bathrooms off the corridor, at least one bathroom, a dining room with
  probability ``dining_prob`` where the count allows (the generator is the only source of
  dining rooms). Areas: bedroom 8–16 m², bathroom 3–7, living 15–35, kitchen 6–15, dining 8–16.
* Doors (0.8–1.0 m, never closer than 0.1 m to a corner): a minimum spanning tree over the
  adjacent room pairs, with costs that prefer corridor and public-room doors (bathrooms hang
  off the corridor), plus extra doors between adjacent public rooms (loops) and occasional
  en-suite doors.

Geometry on the grid (cells of ``world.resolution``): every room is an axis-aligned rectangle on
a lattice of wall centre lines; each rectangle edge is a wall band ``world.wall_thickness``
thick (rounded to whole cells) straddling its line, so room interiors are exact rectangles,
walls between rooms are one band, and the rectangles' outer edges close the house. A door is an
opening cut through one band. Finally the whole grid is flipped/transposed at random (one of the
8 symmetries of the square). ``room_map`` is ``-1`` on walls, door openings and outdoors;
``floor`` is the rooms plus the door openings; at least ``outdoor_margin`` (≥ 0.5 m) of outdoors
surrounds the outer walls. ``metadata["generator"]`` records each room's interior rectangle.
Same seed and config → identical :meth:`Scene.content_hash`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.categories import room_index
from common.config import AgentConfig, GeneratorConfig, WorldConfig
from common.world.scene import Door, Room, Scene

GENERATOR_VERSION = 1

_ROOM_TYPE = {
    "living": room_index("living room"), "kitchen": room_index("kitchen"),
    "dining": room_index("dining room"), "corridor": room_index("corridor"),
    "bedroom": room_index("bedroom"), "bathroom": room_index("bathroom"),
    "storage": room_index("None"),
}
_PUBLIC = frozenset({"living", "kitchen", "dining", "corridor"})
#: Interior width limits (m) of rooms in a strip/column, beside their area limits.
_WIDTH = {"bedroom": (2.5, 5.0), "bathroom": (1.5, 2.6), "storage": (1.2, 2.0),
          "kitchen": (2.2, 5.0), "dining": (2.6, 5.0), "living": (3.2, 6.5)}
_STRETCHABLE = frozenset({"bedroom", "kitchen", "dining"})
_DOOR_MARGIN_M = 0.1  # m of wall kept between a door and the nearest corner

_COSTS: dict[frozenset[str], float] = {
    frozenset(k): v for k, v in {
        ("corridor", "living"): 0.5, ("corridor", "bedroom"): 1.0,
        ("corridor", "bathroom"): 1.0, ("corridor", "storage"): 1.0,
        ("corridor", "kitchen"): 2.0, ("corridor", "dining"): 2.0,
        ("living", "kitchen"): 1.0, ("living", "dining"): 1.0, ("kitchen", "dining"): 1.0,
        ("living", "bedroom"): 3.0, ("living", "storage"): 3.0, ("living", "bathroom"): 4.0,
        ("bedroom", "storage"): 5.0, ("kitchen", "storage"): 5.0, ("dining", "storage"): 6.0,
        ("bedroom", "bathroom"): 6.0, ("kitchen", "bedroom"): 8.0, ("dining", "bedroom"): 8.0,
        ("kitchen", "bathroom"): 9.0, ("dining", "bathroom"): 9.0,
        ("bedroom",): 9.0, ("bathroom", "storage"): 10.0, ("storage",): 10.0,
        ("bathroom",): 12.0,
    }.items()
}


@dataclass
class _Rect:
    """A room's rectangle ``[x0, x1) × [y0, y1)`` on the wall-line lattice (cells)."""

    kind: str
    x0: int
    x1: int
    y0: int
    y1: int


class _Grid:
    """Metres ↔ cells and the wall band: a wall on lattice line ``b`` covers ``[b-lo, b+hi)``."""

    def __init__(self, world: WorldConfig) -> None:
        self.res = world.resolution
        self.t = max(1, round(world.wall_thickness / self.res))
        self.lo = self.t // 2
        self.hi = self.t - self.lo

    def c(self, metres: float) -> int:
        return max(1, round(metres / self.res))


def _uniform(rng: np.random.Generator, rng_range: tuple[float, float]) -> float:
    return float(rng.uniform(rng_range[0], rng_range[1]))


def _fit(rng: np.random.Generator, g: _Grid, area: tuple[float, float], depth_c: int,
         width_m: tuple[float, float]) -> int | None:
    """An interior width (cells) giving an area in ``area`` (m²) at interior depth ``depth_c``
    cells and a width in ``width_m``; None where the two ranges do not meet."""
    cell_area = g.res * g.res
    a_lo = math.ceil(area[0] / cell_area / depth_c - 1e-9)
    a_hi = math.floor(area[1] / cell_area / depth_c + 1e-9)
    w_lo = max(a_lo, math.ceil(width_m[0] / g.res - 1e-9))
    w_hi = min(a_hi, math.floor(width_m[1] / g.res + 1e-9))
    if w_lo > w_hi:
        return None
    return int(rng.integers(w_lo, w_hi + 1))


def _area_range(cfg: GeneratorConfig, kind: str) -> tuple[float, float]:
    return getattr(cfg, f"{kind}_area")


def _slot_width_range(cfg: GeneratorConfig, kind: str) -> tuple[float, float]:
    """Interior width limits (m) of a room in a strip/column: its kind's limits, and never too
    narrow for the widest door with its corner margins on the side it shares."""
    lo, hi = _WIDTH[kind]
    lo = max(lo, cfg.door_width[1] + 2 * _DOOR_MARGIN_M)
    return lo, max(lo, hi)


def _compose(rng: np.random.Generator, cfg: GeneratorConfig, n: int
             ) -> tuple[bool, bool, list[str]]:
    """(corridor?, dining?, private room kinds) of an ``n``-room house."""
    corridor = n >= 6 or (n == 5 and bool(rng.random() < cfg.small_corridor_prob))
    m = n - 2 - int(corridor)  # rooms besides living, kitchen (and corridor)
    dining = m - 1 >= 2 and bool(rng.random() < cfg.dining_prob)
    m -= int(dining)
    n_bath = 1 + int(m >= 4 and rng.random() < 0.6) + int(m >= 8 and rng.random() < 0.4)
    n_store = int(m >= 4 and rng.random() < cfg.storage_prob)
    private = (["bathroom"] * n_bath + ["storage"] * n_store
               + ["bedroom"] * (m - n_bath - n_store))
    rng.shuffle(private)
    return corridor, dining, private


# ---- spine layout ----------------------------------------------------------------------------


def _stack_split(rng: np.random.Generator, g: _Grid, cfg: GeneratorConfig, kinds: list[str],
                 depth_c: int, width_m: tuple[float, float]) -> tuple[int, int] | None:
    """Width ``w`` and first interior depth ``d0`` of two rooms stacked in one column whose two
    rects together are ``depth_c + t`` cells deep (so ``d0 + d1 = depth_c - t``)."""
    total = depth_c - g.t
    cell_area = g.res * g.res
    for _ in range(12):
        w = g.c(_uniform(rng, width_m))
        a0, a1 = _area_range(cfg, kinds[0]), _area_range(cfg, kinds[1])
        lo = max(math.ceil(a0[0] / cell_area / w), total - math.floor(a1[1] / cell_area / w),
                 g.c(1.8))
        hi = min(math.floor(a0[1] / cell_area / w), total - math.ceil(a1[0] / cell_area / w),
                 total - g.c(1.8))
        if lo <= hi:
            return w, int(rng.integers(lo, hi + 1))
    return None


def _spine(rng: np.random.Generator, g: _Grid, cfg: GeneratorConfig, dining: bool,
           private: list[str]) -> tuple[list[_Rect], str]:
    t = g.t
    cw = g.c(_uniform(rng, cfg.corridor_width))
    dep = {"N": g.c(_uniform(rng, cfg.strip_depth)), "S": g.c(_uniform(rng, cfg.strip_depth))}
    y_n1 = dep["N"] + t
    y_c1 = y_n1 + cw + t
    y_s1 = y_c1 + dep["S"] + t
    band = {"N": (0, y_n1), "S": (y_c1, y_s1)}
    full = y_s1 - t  # interior depth of a full-depth room
    variants = ["B1", "B2", "B3", "B4"] if dining else ["A1", "A2"]
    order = [str(v) for v in rng.permutation(variants)]
    order.append("B3" if dining else "A1")  # always feasible
    rects: list[_Rect] = []
    first: dict[str, list[str]] = {"N": [], "S": []}
    x = 0
    chosen = order[-1]
    for k_var, var in enumerate(order):
        rects, first, x = [], {"N": [], "S": []}, 0
        side = "N" if rng.random() < 0.5 else "S"
        other = "S" if side == "N" else "N"
        if var == "B1":
            kinds = ["kitchen", "dining"] if rng.random() < 0.5 else ["dining", "kitchen"]
            split = _stack_split(rng, g, cfg, kinds, full, (2.5, 4.5))
            if split is None:
                continue
            w, d0 = split
            rects += [_Rect(kinds[0], 0, w + t, 0, d0 + t), _Rect(kinds[1], 0, w + t, d0 + t, y_s1)]
            x = w + t
        if var in ("A1", "B1", "B3"):
            wl = _fit(rng, g, cfg.living_area, full, _WIDTH["living"])
            if wl is None and k_var < len(order) - 1:
                continue
            if wl is None:  # the fallback: honour the area, not the width limits
                wl = max(1, round(sum(cfg.living_area) / 2 / g.res**2 / full))
            rects.append(_Rect("living", x, x + wl + t, 0, y_s1))
            x += wl + t
            if var == "A1":
                first[side].append("kitchen")
            elif var == "B3":
                if rng.random() < 0.5:
                    first[side] += ["kitchen"]
                    first[other] += ["dining"]
                else:
                    first[side] += (["kitchen", "dining"] if rng.random() < 0.5
                                    else ["dining", "kitchen"])
        else:  # A2, B2, B4: living stacked with another public room on `side`
            stacked = "dining" if var == "B4" else "kitchen"
            d_st = dep[side]
            d_liv = y_s1 - (d_st + t) - t
            lo_w = max(math.ceil(cfg.living_area[0] / g.res**2 / d_liv),
                       math.ceil(_area_range(cfg, stacked)[0] / g.res**2 / d_st),
                       g.c(3.0))
            hi_w = min(math.floor(cfg.living_area[1] / g.res**2 / d_liv),
                       math.floor(_area_range(cfg, stacked)[1] / g.res**2 / d_st),
                       g.c(6.0))
            if lo_w > hi_w:
                continue
            wl = int(rng.integers(lo_w, hi_w + 1))
            y0, y1 = band[side]
            rects.append(_Rect(stacked, 0, wl + t, y0, y1))
            ly0, ly1 = (y_n1, y_s1) if side == "N" else (0, y_c1)
            rects.append(_Rect("living", 0, wl + t, ly0, ly1))
            x = wl + t
            if var == "B2":
                first["N" if rng.random() < 0.5 else "S"].append("dining")
            elif var == "B4":
                first[side].append("kitchen")
        chosen = var
        break
    x_wing = x
    # assign private rooms to the strips
    strips = {"N": list(first["N"]), "S": list(first["S"])}
    widths: dict[str, list[int]] = {"N": [], "S": []}

    def slot_width(kind: str, s: str) -> int:
        wr = _slot_width_range(cfg, kind)
        w = _fit(rng, g, _area_range(cfg, kind), dep[s], wr)
        return w if w is not None else g.c(wr[0])

    for s in ("N", "S"):
        widths[s] = [slot_width(k, s) for k in strips[s]]
    l_shape = len(private) >= 3 and bool(rng.random() < cfg.l_shape_prob)
    long_side = "N" if rng.random() < 0.5 else "S"
    n_long = math.ceil(0.65 * len(private))
    for i, kind in enumerate(private):
        if l_shape:
            s = long_side if i < n_long else ("S" if long_side == "N" else "N")
        else:
            length = {k: sum(v) + t * len(v) for k, v in widths.items()}
            s = ("N" if length["N"] < length["S"] else "S") if length["N"] != length["S"] \
                else ("N" if not strips["N"] else "S")
        strips[s].append(kind)
        widths[s].append(slot_width(kind, s))
    if not l_shape:  # widen rooms of the shorter strip, then narrow the longer one's
        lens = {k: sum(v) + t * len(v) for k, v in widths.items()}
        short = "N" if lens["N"] < lens["S"] else "S"
        long_ = "S" if short == "N" else "N"
        diff = abs(lens["N"] - lens["S"])
        for s, sign in ((short, 1), (long_, -1)):
            for i in (int(k) for k in rng.permutation(len(strips[s]))):
                kind = strips[s][i]
                if diff <= 0 or kind not in _STRETCHABLE:
                    continue
                area, wr = _area_range(cfg, kind), _slot_width_range(cfg, kind)
                if sign > 0:
                    room = min(math.floor(area[1] / g.res**2 / dep[s]),
                               math.floor(wr[1] / g.res)) - widths[s][i]
                else:
                    room = widths[s][i] - max(math.ceil(area[0] / g.res**2 / dep[s]),
                                              math.ceil(wr[0] / g.res))
                step = max(0, min(diff, room))
                widths[s][i] += sign * step
                diff -= step
    wing = 0
    for s in ("N", "S"):
        xs = x_wing
        y0, y1 = band[s]
        for kind, w in zip(strips[s], widths[s], strict=True):
            rects.append(_Rect(kind, xs, xs + w + t, y0, y1))
            xs += w + t
        wing = max(wing, xs - x_wing)
    rects.append(_Rect("corridor", x_wing, x_wing + wing, y_n1, y_c1))
    return rects, chosen


# ---- compact layout (no corridor) --------------------------------------------------------------


def _compact(rng: np.random.Generator, g: _Grid, cfg: GeneratorConfig, dining: bool,
             private: list[str]) -> tuple[list[_Rect], str]:
    """West column (kitchen, or kitchen and dining stacked), full-depth living room, and a
    column of private rooms that all border the living room. A public room that does not fit
    the west column at the depth the private column sets joins the private column."""
    t = g.t
    wp = g.c(_uniform(rng, (2.8, 4.0)))
    column = list(private)
    west_kinds = ["kitchen", "dining"] if dining else ["kitchen"]
    if rng.random() < 0.5:
        west_kinds.reverse()
    while True:
        ext = []
        for k in column:
            wr = _slot_width_range(cfg, k)
            e = _fit(rng, g, _area_range(cfg, k), wp, wr)
            ext.append(e if e is not None else g.c(wr[0]))
        y_tot = sum(ext) + t * len(ext)
        full = y_tot - t
        west: list[_Rect] = []
        if len(west_kinds) == 2:
            split = _stack_split(rng, g, cfg, west_kinds, full, (2.5, 4.5))
            if split is None:
                west_kinds.remove("dining")
                column.insert(int(rng.integers(len(column) + 1)), "dining")
                continue
            w, d0 = split
            west = [_Rect(west_kinds[0], 0, w + t, 0, d0 + t),
                    _Rect(west_kinds[1], 0, w + t, d0 + t, y_tot)]
        elif west_kinds:
            wk = _fit(rng, g, cfg.kitchen_area, full, (1.8, 3.5))
            if wk is None:
                west_kinds = []
                column.insert(int(rng.integers(len(column) + 1)), "kitchen")
                continue
            west = [_Rect("kitchen", 0, wk + t, 0, y_tot)]
        break
    x = west[0].x1 if west else 0
    wl = _fit(rng, g, cfg.living_area, full, _WIDTH["living"])
    if wl is None:
        wl = math.ceil(cfg.living_area[0] / g.res**2 / full)
    rects = west + [_Rect("living", x, x + wl + t, 0, y_tot)]
    x += wl + t
    y = 0
    for kind, e in zip(column, ext, strict=True):
        rects.append(_Rect(kind, x, x + wp + t, y, y + e + t))
        y += e + t
    return rects, "compact"


# ---- doors ------------------------------------------------------------------------------------


@dataclass
class _Opening:
    rows: tuple[int, int]
    cols: tuple[int, int]
    rooms: tuple[int, int]  # rect indices, -1 outdoors


def _shared(a: _Rect, b: _Rect, g: _Grid) -> tuple[str, int, int, int] | None:
    """(orientation, line, span lo, span hi) of the usable boundary between two rects:
    ``"v"``: vertical line ``x = line``, span in rows; ``"h"``: horizontal, span in cols."""
    for p, q in ((a, b), (b, a)):
        if p.x1 == q.x0:
            lo, hi = max(p.y0, q.y0) + g.hi, min(p.y1, q.y1) - g.lo
            if hi > lo:
                return "v", p.x1, lo, hi
        if p.y1 == q.y0:
            lo, hi = max(p.x0, q.x0) + g.hi, min(p.x1, q.x1) - g.lo
            if hi > lo:
                return "h", p.y1, lo, hi
    return None


def _exterior_spans(rects: list[_Rect], i: int, g: _Grid) -> list[tuple[str, int, int, int]]:
    """Usable spans of rect ``i``'s edges that face outdoors."""
    r = rects[i]
    out = []
    edges = (("h", r.y0, r.x0, r.x1, "y1"), ("h", r.y1, r.x0, r.x1, "y0"),
             ("v", r.x0, r.y0, r.y1, "x1"), ("v", r.x1, r.y0, r.y1, "x0"))
    for orient, line, a, b, opp in edges:
        cover: list[tuple[int, int]] = []
        for j, q in enumerate(rects):
            if j == i or getattr(q, opp) != line:
                continue
            qa, qb = (q.x0, q.x1) if orient == "h" else (q.y0, q.y1)
            if qa < b and qb > a:
                cover.append((qa, qb))
        pos = a
        for qa, qb in sorted(cover) + [(b, b)]:
            if qa > pos:
                lo, hi = max(pos, a) + g.hi, min(qa, b) - g.lo
                if hi > lo:
                    out.append((orient, line, lo, hi))
            pos = max(pos, qb)
    return out


def _cut(rng: np.random.Generator, g: _Grid, cfg: GeneratorConfig,
         span: tuple[str, int, int, int], rooms: tuple[int, int]) -> _Opening | None:
    orient, line, lo, hi = span
    margin = math.ceil(_DOOR_MARGIN_M / g.res - 1e-9)
    d_lo = math.ceil(cfg.door_width[0] / g.res - 1e-9)
    d_hi = min(math.floor(cfg.door_width[1] / g.res + 1e-9), hi - lo - 2 * margin)
    if d_hi < d_lo:
        return None
    dw = int(rng.integers(d_lo, d_hi + 1))
    s = int(rng.integers(lo + margin, hi - margin - dw + 1))
    band = (line - g.lo, line + g.hi)
    if orient == "v":
        return _Opening(rows=(s, s + dw), cols=band, rooms=rooms)
    return _Opening(rows=band, cols=(s, s + dw), rooms=rooms)


def _doors(rng: np.random.Generator, g: _Grid, cfg: GeneratorConfig, rects: list[_Rect]
           ) -> list[_Opening]:
    n = len(rects)
    edges = []
    for i in range(n):
        for j in range(i + 1, n):
            sp = _shared(rects[i], rects[j], g)
            if sp is None:
                continue
            need = 2 * math.ceil(_DOOR_MARGIN_M / g.res - 1e-9) + math.ceil(
                cfg.door_width[0] / g.res - 1e-9)
            if sp[3] - sp[2] < need:
                continue
            key = frozenset((rects[i].kind, rects[j].kind))
            cost = _COSTS.get(key, 10.0) + float(rng.uniform(0.0, 0.5))
            edges.append((cost, i, j, sp))
    edges.sort(key=lambda e: e[0])
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    openings: list[_Opening] = []
    extra = []
    for _cost, i, j, sp in edges:
        ri, rj = find(i), find(j)
        if ri != rj:
            op = _cut(rng, g, cfg, sp, (i, j))
            if op is not None:
                parent[ri] = rj
                openings.append(op)
                continue
        extra.append((i, j, sp))
    for i, j, sp in extra:
        kinds = {rects[i].kind, rects[j].kind}
        if kinds == {"bedroom", "bathroom"}:
            p = cfg.ensuite_prob
        elif kinds <= _PUBLIC:
            p = cfg.extra_door_prob
        else:
            p = 0.0
        if p > 0 and rng.random() < p:
            op = _cut(rng, g, cfg, sp, (i, j))
            if op is not None:
                openings.append(op)
    roots = {find(i) for i in range(n)}
    if len(roots) != 1:  # cannot happen for the layouts above; fail loudly if it does
        raise RuntimeError(f"generator: rooms not connected ({len(roots)} groups)")
    if cfg.front_door:
        living = [i for i, r in enumerate(rects) if r.kind == "living"]
        corridor = [i for i, r in enumerate(rects) if r.kind == "corridor"]
        prefer = living + corridor if rng.random() < 0.75 or not corridor else corridor + living
        for i in prefer:
            spans = _exterior_spans(rects, i, g)
            for k in rng.permutation(len(spans)):
                sp = spans[int(k)]
                op = _cut(rng, g, cfg, sp, (i, -1))
                if op is not None:
                    openings.append(op)
                    break
            else:
                continue
            break
    return openings


# ---- raster -----------------------------------------------------------------------------------


def _box_transform(box: tuple[int, int, int, int], shape: tuple[int, int], flip_r: bool,
                   flip_c: bool, transpose: bool) -> tuple[int, int, int, int]:
    r0, r1, c0, c1 = box
    h, w = shape
    if flip_r:
        r0, r1 = h - r1, h - r0
    if flip_c:
        c0, c1 = w - c1, w - c0
    if transpose:
        r0, r1, c0, c1 = c0, c1, r0, r1
    return r0, r1, c0, c1


def generate_house(seed: int, world: WorldConfig) -> Scene:
    """An unfurnished procedural house ``gen_{seed:05d}`` (source ``"generated"``)."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"generate_house: seed must be an integer >= 0, got {seed!r}")
    cfg = world.generator
    rng = np.random.default_rng(int(seed))
    g = _Grid(world)
    n = int(rng.integers(cfg.min_rooms, cfg.max_rooms + 1))
    corridor, dining, private = _compose(rng, cfg, n)
    if corridor:
        rects, variant = _spine(rng, g, cfg, dining, private)
    else:
        rects, variant = _compact(rng, g, cfg, dining, private)
    openings = _doors(rng, g, cfg, rects)

    margin = math.ceil(cfg.outdoor_margin / g.res - 1e-9)
    o = margin + g.lo
    h = o + max(r.y1 for r in rects) + g.hi + margin
    w = o + max(r.x1 for r in rects) + g.hi + margin
    walls = np.zeros((h, w), dtype=bool)
    for r in rects:
        y0, y1, x0, x1 = r.y0 + o, r.y1 + o, r.x0 + o, r.x1 + o
        walls[y0 - g.lo:y0 + g.hi, x0 - g.lo:x1 + g.hi] = True
        walls[y1 - g.lo:y1 + g.hi, x0 - g.lo:x1 + g.hi] = True
        walls[y0 - g.lo:y1 + g.hi, x0 - g.lo:x0 + g.hi] = True
        walls[y0 - g.lo:y1 + g.hi, x1 - g.lo:x1 + g.hi] = True
    interiors = [(r.y0 + o + g.hi, r.y1 + o - g.lo, r.x0 + o + g.hi, r.x1 + o - g.lo)
                 for r in rects]
    door_boxes = [(op.rows[0] + o, op.rows[1] + o, op.cols[0] + o, op.cols[1] + o)
                  for op in openings]
    opening = np.zeros((h, w), dtype=bool)
    for r0, r1, c0, c1 in door_boxes:
        walls[r0:r1, c0:c1] = False
        opening[r0:r1, c0:c1] = True

    flip_r, flip_c, transpose = (bool(b) for b in rng.random(3) < 0.5)
    shape = (h, w)
    walls = np.flip(walls, 0) if flip_r else walls
    walls = np.flip(walls, 1) if flip_c else walls
    opening = np.flip(opening, 0) if flip_r else opening
    opening = np.flip(opening, 1) if flip_c else opening
    if transpose:
        walls, opening = walls.T, opening.T
    walls, opening = np.ascontiguousarray(walls), np.ascontiguousarray(opening)
    interiors = [_box_transform(b, shape, flip_r, flip_c, transpose) for b in interiors]
    door_boxes = [_box_transform(b, shape, flip_r, flip_c, transpose) for b in door_boxes]

    order = sorted(range(len(rects)), key=lambda i: (interiors[i][0], interiors[i][2]))
    new_id = {old: new for new, old in enumerate(order)}
    room_map = np.full(walls.shape, -1, dtype=np.int16)
    rooms, meta_rooms = [], []
    for old in order:
        rid = new_id[old]
        r0, r1, c0, c1 = interiors[old]
        if walls[r0:r1, c0:c1].any():
            raise RuntimeError(f"generator: room {rid} interior overlaps a wall (seed {seed})")
        room_map[r0:r1, c0:c1] = rid
        kind = rects[old].kind
        rooms.append(Room(rid, _ROOM_TYPE[kind], kind))
        res = g.res
        meta_rooms.append({"id": rid, "kind": kind, "cells": [r0, r1, c0, c1],
                           "rect": [c0 * res, r0 * res, c1 * res, r1 * res]})
    doors = []
    for (r0, r1, c0, c1), op in zip(door_boxes, openings, strict=True):
        along_x = (c1 - c0) > (r1 - r0)
        width = ((c1 - c0) if along_x else (r1 - r0)) * g.res
        a, b = op.rooms
        doors.append(Door(center=((c0 + c1) / 2 * g.res, (r0 + r1) / 2 * g.res),
                          width=round(width, 9), yaw=0.0 if along_x else math.pi / 2,
                          rooms=(new_id[a], new_id[b] if b >= 0 else -1)))
    floor = (room_map >= 0) | opening
    outline = sum((r.x1 - r.x0) * (r.y1 - r.y0) for r in rects)
    bbox = (max(r.x1 for r in rects) - min(r.x0 for r in rects)) * (
        max(r.y1 for r in rects) - min(r.y0 for r in rects))
    meta = {"generator": {
        "version": GENERATOR_VERSION, "seed": int(seed), "layout": variant,
        "corridor": corridor, "dining": dining, "l_shape": outline != bbox,
        "front_door": any(d.rooms[1] == -1 for d in doors), "rooms": meta_rooms,
    }}
    return Scene(name=f"gen_{int(seed):05d}", source="generated", resolution=g.res,
                 walls=walls, floor=floor, room_map=room_map, rooms=tuple(rooms),
                 doors=tuple(doors), objects=(), ceiling_height=world.ceiling_height,
                 metadata=meta)


def generate_furnished_house(seed: int, world: WorldConfig, agent: AgentConfig) -> Scene:
    """:func:`generate_house` furnished by the placement model with the same seed."""
    from common.world.placement import furnish

    return furnish(generate_house(seed, world), seed, world.placement, agent)
