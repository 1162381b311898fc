"""Room layout of the procedural houses (:mod:`common.world.sources.generator`): which rooms a house
has (:func:`_compose`) and their rectangles on the wall-line lattice, either a corridor *spine*
with a strip of rooms on each side (:func:`_spine`, variants A1/A2/B1–B4) or a *compact* house
without a corridor (:func:`_compact`). The rules and size ranges are in the generator module's
docstring; every size is drawn from :class:`common.config.GeneratorConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.config import GeneratorConfig, WorldConfig

#: Interior width limits (m) of rooms in a strip/column, beside their area limits.
_WIDTH = {"bedroom": (2.5, 5.0), "bathroom": (1.5, 2.6), "storage": (1.2, 2.0),
          "kitchen": (2.2, 5.0), "dining": (2.6, 5.0), "living": (3.2, 6.5)}
_STRETCHABLE = frozenset({"bedroom", "kitchen", "dining"})
_DOOR_MARGIN_M = 0.1  # m of wall kept between a door and the nearest corner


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
    rects, first, x, chosen = _public_wing(rng, g, cfg, dining, dep, band, full,
                                           (y_n1, y_c1, y_s1))
    x_wing = x
    strips, widths = _private_strips(rng, g, cfg, private, first, dep)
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


def _public_wing(rng: np.random.Generator, g: _Grid, cfg: GeneratorConfig, dining: bool,
                 dep: dict[str, int], band: dict[str, tuple[int, int]], full: int,
                 ys: tuple[int, int, int]
                 ) -> tuple[list[_Rect], dict[str, list[str]], int, str]:
    """The public rooms at the corridor's west end by the first feasible variant of a random
    order (A1/A2 without a dining room, B1-B4 with one; A1 or B3 always fits): their
    rectangles, the public rooms that open each strip (``first``), the x where the private
    wing starts and the variant chosen."""
    t = g.t
    y_n1, y_c1, y_s1 = ys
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
    return rects, first, x, chosen


def _private_strips(rng: np.random.Generator, g: _Grid, cfg: GeneratorConfig,
                    private: list[str], first: dict[str, list[str]], dep: dict[str, int]
                    ) -> tuple[dict[str, list[str]], dict[str, list[int]]]:
    """The rooms of the north and south strips (the public ones of ``first``, then the
    private rooms: an L-shaped wing, or each to the shorter strip) and their widths in cells,
    balanced (the shorter strip's rooms widened, then the longer one's narrowed) unless
    L-shaped."""
    t = g.t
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
    return strips, widths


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
