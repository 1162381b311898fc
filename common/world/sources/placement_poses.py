"""Candidate poses by placement rule, for :func:`common.world.sources.placement.furnish`.

Each proposer draws fresh sizes and a pose for one furniture entry from the room's own
``numpy`` Generator, in a fixed order of draws (the scene is a pure function of the seed):
``wall``/``corner``/``wall_or_corner`` against a wall cell or into a corner, ``centre`` at a
cell far enough from the walls, ``around``/``front``/``beside`` relative to a parent object,
``on`` on top of a support. :func:`_place` and :func:`_place_dependent` keep the first candidate
that :func:`common.world.sources.placement_state._try` accepts.
"""

from __future__ import annotations

import math

import numpy as np

from common.world.scene import ObjectInstance
from common.world.sources.furniture import FURNITURE, Entry, Furniture
from common.world.sources.placement_state import (
    _DIRS,
    _Cand,
    _Obj,
    _RoomCtx,
    _State,
    _try,
    canonical_label,
)


def _sizes(rng: np.random.Generator, f: Furniture) -> tuple[float, float, float, float]:
    width = float(rng.uniform(*f.width))
    depth = width if f.square else float(rng.uniform(*f.depth))
    z0 = float(rng.uniform(*f.z_min))
    return width, depth, z0, z0 + float(rng.uniform(*f.height))


def _wall_pose(st: _State, room: _RoomCtx, rng: np.random.Generator, depth: float,
               width: float, corner: bool) -> tuple[float, float, float] | None:
    res, gap = st.res, st.cfg.wall_gap
    if corner:
        if not len(room.corner_cells):
            return None
        r, c, d1, d2 = room.corner_cells[int(rng.integers(len(room.corner_cells)))]
        if rng.random() < 0.5:
            d1, d2 = d2, d1
        (dr1, dc1), (dr2, dc2) = _DIRS[d1], _DIRS[d2]
        x = (c + 0.5 + 0.5 * dc1 + 0.5 * dc2) * res - dc1 * (gap + depth / 2) \
            - dc2 * (gap + width / 2)
        y = (r + 0.5 + 0.5 * dr1 + 0.5 * dr2) * res - dr1 * (gap + depth / 2) \
            - dr2 * (gap + width / 2)
        return x, y, math.atan2(-dr1, -dc1)
    if not len(room.wall_cells):
        return None
    r, c, d = room.wall_cells[int(rng.integers(len(room.wall_cells)))]
    dr, dc = _DIRS[d]
    x = (c + 0.5 + 0.5 * dc) * res - dc * (gap + depth / 2)
    y = (r + 0.5 + 0.5 * dr) * res - dr * (gap + depth / 2)
    return x, y, math.atan2(-dr, -dc)


def _centre_pose(st: _State, room: _RoomCtx, rng: np.random.Generator, depth: float,
                 width: float) -> tuple[float, float, float]:
    need = (math.hypot(depth, width) / 2 + 0.6) / st.res
    dist = room.dist
    ok = dist >= min(need, 0.8 * float(dist.max()))
    rows, cols = np.nonzero(ok)
    k = int(rng.integers(rows.size))
    along_x = room.long_axis_x if rng.random() < 0.8 else not room.long_axis_x
    x = (cols[k] + room.j0 + 0.5) * st.res
    y = (rows[k] + room.i0 + 0.5) * st.res
    return x, y, 0.0 if along_x else math.pi / 2


def _around_slots(rng: np.random.Generator, p: ObjectInstance, desk: bool
                  ) -> list[tuple[float, float, float, float]]:
    """(local x, local y, facing yaw offset, gap) of chair slots around a table / at a desk."""
    sx, sy = p.size
    gap = float(rng.uniform(0.05, 0.15))
    if desk:
        return [(sx / 2, 0.0, math.pi, gap)]
    slots = []
    n_side = max(1, int(sx // 0.6))
    for k in range(n_side):
        lx = -sx / 2 + (k + 0.5) * sx / n_side
        slots += [(lx, sy / 2, -math.pi / 2, gap), (lx, -sy / 2, math.pi / 2, gap)]
    if sy >= 0.75:
        slots += [(sx / 2, 0.0, math.pi, gap), (-sx / 2, 0.0, 0.0, gap)]
    return slots


def _place_dependent(st: _State, room: _RoomCtx, rng: np.random.Generator, e: Entry,
                     parent: _Obj, count: int) -> tuple[int, int]:
    """Place ``count`` instances of an around/front/beside entry for one parent."""
    f, p = FURNITURE[e.label], parent.inst
    cs, sn = math.cos(p.yaw), math.sin(p.yaw)
    placed = 0
    if e.rule == "around":
        slots = _around_slots(rng, p, desk=p.label == "desk")
        order = [int(i) for i in rng.permutation(len(slots))]
        for _ in range(count):
            while order:
                lx, ly, face, gap = slots[order.pop()]
                width, depth, z0, z1 = _sizes(rng, f)
                # push the chair out from the table edge along the slot's outward normal
                nx, ny = -math.cos(face), -math.sin(face)
                lx2, ly2 = lx + nx * (gap + depth / 2), ly + ny * (gap + depth / 2)
                c = _Cand(f, e.rule, p.center[0] + lx2 * cs - ly2 * sn,
                          p.center[1] + lx2 * sn + ly2 * cs, depth, width, p.yaw + face, z0, z1)
                if _try(st, room, c):
                    placed += 1
                    break
        return placed, count - placed
    sides = [1.0, -1.0] if rng.random() < 0.5 else [-1.0, 1.0]
    for k in range(count):
        for _ in range(min(st.cfg.max_tries, 8)):
            width, depth, z0, z1 = _sizes(rng, f)
            if e.rule == "front":
                width = min(width, 0.8 * p.size[1])
                off = p.size[0] / 2 + float(rng.uniform(0.3, 0.45)) + depth / 2
                lx, ly = off, 0.0
            else:  # beside: backs aligned, at one side of the parent
                lx = -p.size[0] / 2 + depth / 2
                ly = sides[k % 2] * (p.size[1] / 2 + float(rng.uniform(0.02, 0.1)) + width / 2)
            c = _Cand(f, e.rule, p.center[0] + lx * cs - ly * sn, p.center[1] + lx * sn + ly * cs,
                      depth, width, p.yaw, z0, z1)
            if _try(st, room, c):
                placed += 1
                break
    return placed, count - placed


def _on_pose(rng: np.random.Generator, f: Furniture, sup: _Obj, e: Entry) -> _Cand | None:
    s = sup.inst
    width, depth, _, _ = _sizes(rng, f)
    height = float(rng.uniform(*f.height))
    aligned = e.label in ("tv", "microwave")
    if aligned:
        width = min(width, s.size[1] - 0.04)
        rel = 0.0
    else:
        rel = float(rng.integers(4)) * math.pi / 2 + float(rng.uniform(-0.3, 0.3))
    ca, sa = abs(math.cos(rel)), abs(math.sin(rel))
    ex, ey = ca * depth / 2 + sa * width / 2, sa * depth / 2 + ca * width / 2
    fx, fy = s.size[0] / 2 - ex - 0.01, s.size[1] / 2 - ey - 0.01
    if fx < 0 or fy < 0 or width < f.width[0]:
        return None
    lx = -fx + float(rng.uniform(0, min(0.05, 2 * fx))) if aligned else float(rng.uniform(-fx, fx))
    ly = float(rng.uniform(-fy, fy))
    cs, sn = math.cos(s.yaw), math.sin(s.yaw)
    return _Cand(f, "on", s.center[0] + lx * cs - ly * sn, s.center[1] + lx * sn + ly * cs,
                 depth, width, s.yaw + rel, s.z_max, s.z_max + height, support=sup)


def _place(st: _State, room: _RoomCtx, rng: np.random.Generator, e: Entry, count: int
           ) -> tuple[int, int]:
    f = FURNITURE[e.label]
    placed = 0
    supports = [o for o in room.objects if canonical_label(o.inst) in e.parents]
    for _ in range(count):
        for _ in range(st.cfg.max_tries):
            if e.rule == "on":
                c = _on_pose(rng, f, supports[int(rng.integers(len(supports)))], e)
            else:
                width, depth, z0, z1 = _sizes(rng, f)
                if e.rule == "centre":
                    pose = _centre_pose(st, room, rng, depth, width)
                else:
                    corner = e.rule == "corner" or (e.rule == "wall_or_corner"
                                                    and rng.random() < 0.5)
                    pose = _wall_pose(st, room, rng, depth, width, corner)
                c = None if pose is None else _Cand(f, e.rule, *pose[:2], depth, width,
                                                    pose[2], z0, z1)
            if c is not None and _try(st, room, c):
                placed += 1
                break
    return placed, count - placed
