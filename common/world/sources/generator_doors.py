"""Doors of the procedural houses (:mod:`common.world.sources.generator`): a minimum spanning tree
over the adjacent room pairs with costs that prefer corridor and public-room doors, extra doors
between adjacent public rooms (loops) and occasional en-suite doors, and a front door from the
living room or the corridor. Each door is an opening cut through one wall band, never closer
than ``_DOOR_MARGIN_M`` to a corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.config import GeneratorConfig
from common.world.sources.generator_layout import _DOOR_MARGIN_M, _Grid, _Rect

_PUBLIC = frozenset({"living", "kitchen", "dining", "corridor"})

#: Spanning-tree edge cost of a door between two room kinds (lower: preferred; 10 otherwise).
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
