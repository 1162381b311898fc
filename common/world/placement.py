"""Seeded furniture placement: furnish a scene's rooms with the 15 object classes of
``OBJECT_CLASSES`` and plausible ``OTHER_OBJECT`` obstacles, by the spec of
:mod:`common.world.furniture` (what goes in which room type, sizes, heights, rules).

:func:`furnish` walks the rooms in id order; each room draws its objects from its own
``numpy`` Generator seeded by ``(seed, room id)``, so the result is a pure function of the scene
and the seed, and a change in one room does not reshuffle the others. For every object it draws
a count, then for each instance up to ``max_tries`` candidate poses by the entry's rule (see the
furniture module) with fresh sizes, and keeps the first candidate that passes every check:

1. **Door clearance**: the footprint stays out of every door's zone, on both sides of the door.
   ``door_zone="box"`` (default): a rectangle centred on the door, as wide as the opening
   along the wall (+ ``door_margin`` each end) and reaching ``min(width/2, 0.5 m) + agent
   diameter + door_margin`` to each side across it — the disc's reach in front of an ordinary
   0.8–1.0 m door, without barring the wall beside it, and capped for R2V's 1.7 m sliding
   doors. ``"disc"``: radius ``width/2 + agent diameter + door_margin`` around the centre.
2. **No collision**: no other object overlaps it in 3-D (footprints by the separating-axis
   test, z-ranges strictly overlapping), except its own support; floor-standing objects
   (blocking, not supported) keep ``object_gap`` between their footprints whatever their
   heights, since a floating table top stands for a table with legs.
3. **Inside its room**: every cell of its raster footprint (the rule of
   :func:`common.world.scene.object_footprint`) is a cell of the room, so it touches no wall,
   door opening or outdoors.
4. **Against the wall** where the rule says so: a point ``wall_gap + res/2`` behind the back
   face lies in a wall (or non-floor) cell.
5. **Connectivity**: for objects that block motion (``z_min < agent.height``), the navigable map
   ``scene.navigable_map(agent.radius, agent.height)`` is updated exactly on a crop around the
   object (distance transform of the new footprint: a cell stays navigable iff it is farther
   than the radius from it, as in ``navigable_map``), and within that crop (grown by 2 cells)
   every 4- and 8-connected navigable region must stay in one piece. This is sufficient for the
   whole house: paths leaving the crop cross its unchanged border. It is conservative: a split
   that the house would reconnect through another door is rejected too.
6. **Goal reachability**: every goal-class object (first six classes; placed or already in the
   scene and reachable) keeps a navigable cell of its own room within ``goal_reach`` (1.0 m, the
   success distance) straight-line of its footprint — the check runs for the new object and for
   every earlier one near it. Restricting to the object's room is stricter than asked, and keeps
   the cell on the object's side of the wall.
7. **Room fill**: floor-standing objects cover at most ``max_fill`` of the room's floor.

A supported object (rule ``on``) gets ``z_min`` equal to its support's ``z_max`` and a footprint
inside the support's. An instance with no passing candidate is skipped and counted in
``metadata["placement"]`` (``skipped``, by label, and the rejections by check). Classes in
``exclude`` are never added, and objects the scene already has (R2V toilets, sinks, bathtubs,
counters; matched by category, or by label through :data:`furniture.ALIASES`) are not added
twice; existing supports carry small objects.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass

import cv2
import numpy as np

from common.categories import NUM_GOAL_CLASSES, NUM_OBJECT_CLASSES, OTHER_OBJECT, ROOM_CLASSES
from common.config import AgentConfig, PlacementConfig
from common.world.furniture import ALIASES, FURNITURE, ROOM_TABLES, WALL_RULES, Entry, Furniture
from common.world.scene import ObjectInstance, Scene

PLACEMENT_VERSION = 1

#: Cap (m) of the width-dependent part of a box door zone's reach: a 1.75 m sliding door keeps
#: the reach of a 1.0 m door (0.5 m + agent diameter from the door centre line).
_BOX_REACH_CAP = 0.5

#: (d_row, d_col) of the four axis directions: +x, -x, +y, -y.
_DIRS: tuple[tuple[int, int], ...] = ((0, 1), (0, -1), (1, 0), (-1, 0))


# ---- geometry ---------------------------------------------------------------------------------


def rect_corners(cx: float, cy: float, sx: float, sy: float, yaw: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle, as :meth:`ObjectInstance.corners`."""
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = sx / 2.0, sy / 2.0
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def separation(a: np.ndarray, b: np.ndarray) -> float:
    """Separating-axis gap between two rectangles' corner arrays: the largest gap between their
    projections over the four edge normals (> 0: disjoint by at least that much)."""
    best = -math.inf
    for poly in (a, b):
        for k in (0, 1):
            e = poly[k + 1] - poly[k]
            n = np.array([-e[1], e[0]]) / math.hypot(e[0], e[1])
            pa, pb = a @ n, b @ n
            best = max(best, pb.min() - pa.max(), pa.min() - pb.max())
    return float(best)


def point_rect_distance(px: np.ndarray, py: np.ndarray, cx: float, cy: float, sx: float,
                        sy: float, yaw: float) -> np.ndarray:
    """Euclidean distance from points to a filled rectangle (0 inside)."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = np.asarray(px) - cx, np.asarray(py) - cy
    lx, ly = dx * c + dy * s, -dx * s + dy * c
    return np.hypot(np.maximum(np.abs(lx) - sx / 2, 0.0), np.maximum(np.abs(ly) - sy / 2, 0.0))


def footprint_crop(cx: float, cy: float, sx: float, sy: float, yaw: float, res: float,
                   shape: tuple[int, int]) -> tuple[int, int, np.ndarray]:
    """``(row0, col0, mask)``: the cells of :func:`object_footprint` on their bounding crop."""
    h, w = shape
    corners = rect_corners(cx, cy, sx, sy, yaw) / res
    j0 = max(int(np.floor(corners[:, 0].min())), 0)
    j1 = min(int(np.ceil(corners[:, 0].max())), w - 1)
    i0 = max(int(np.floor(corners[:, 1].min())), 0)
    i1 = min(int(np.ceil(corners[:, 1].max())), h - 1)
    if j1 < j0 or i1 < i0:
        return 0, 0, np.zeros((0, 0), dtype=bool)
    jj, ii = np.meshgrid(np.arange(j0, j1 + 1) + 0.5, np.arange(i0, i1 + 1) + 0.5)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = jj - cx / res, ii - cy / res
    mask = (np.abs(dx * c + dy * s) <= sx / res / 2.0) & (np.abs(-dx * s + dy * c)
                                                         <= sy / res / 2.0)
    ci, cj = int(cy / res), int(cx / res)
    if i0 <= ci <= i1 and j0 <= cj <= j1:
        mask[ci - i0, cj - j0] = True
    return i0, j0, mask


def canonical_label(obj: ObjectInstance) -> str:
    """Our furniture label of an object: a source's own label without a trailing
    ``" (...)"`` note (R2V: ``"cooking_counter (line 12)"``), mapped by ALIASES."""
    base = obj.label.split(" (", 1)[0]
    return ALIASES.get(base, base)


# ---- state ------------------------------------------------------------------------------------


@dataclass
class _Obj:
    inst: ObjectInstance
    corners: np.ndarray
    floor: bool  # stands on the floor and blocks (not supported, not wall-hung)
    support: int  # id of the support, -1 none
    rule: str
    existing: bool


@dataclass
class _Cand:
    furn: Furniture
    rule: str
    cx: float
    cy: float
    depth: float
    width: float
    yaw: float
    z_min: float
    z_max: float
    support: _Obj | None = None


@dataclass
class _Goal:
    window: tuple[int, int, int, int]  # r0, r1, c0, c1
    zone: np.ndarray


class _RoomCtx:
    """Cells of one room and where its walls are."""

    def __init__(self, scene: Scene, rid: int, wallish: np.ndarray) -> None:
        rows, cols = np.nonzero(scene.room_map == rid)
        self.rid = rid
        self.empty = rows.size == 0
        self.area = rows.size * scene.resolution ** 2
        self.fill = 0.0
        self.objects: list[_Obj] = []
        if self.empty:
            return
        i0, i1, j0, j1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        self.i0, self.j0 = int(i0), int(j0)
        mask = scene.room_map[i0:i1, j0:j1] == rid
        pad = np.pad(wallish, 1, constant_values=True)[i0:i1 + 2, j0:j1 + 2]
        nb = [pad[1 + dr:1 + dr + mask.shape[0], 1 + dc:1 + dc + mask.shape[1]] & mask
              for dr, dc in _DIRS]
        wc = [np.column_stack((*np.nonzero(nb[d]), np.full(nb[d].sum(), d))) for d in range(4)]
        self.wall_cells = np.concatenate(wc) + np.array([i0, j0, 0])
        cc = []
        for d1 in (0, 1):
            for d2 in (2, 3):
                r, c = np.nonzero(nb[d1] & nb[d2])
                cc.append(np.column_stack((r + i0, c + j0, np.full(r.size, d1),
                                           np.full(r.size, d2))))
        self.corner_cells = np.concatenate(cc)
        self.dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
        self.long_axis_x = mask.shape[1] >= mask.shape[0]


class _State:
    def __init__(self, scene: Scene, cfg: PlacementConfig, agent: AgentConfig) -> None:
        self.scene, self.cfg, self.agent = scene, cfg, agent
        self.res = scene.resolution
        self.shape = scene.shape
        self.room_map = scene.room_map
        self.wallish = scene.walls | ~scene.floor
        self.nav = scene.navigable_map(agent.radius, agent.height)
        d = scene.doors
        self.doors = np.array([[*x.center, x.width / 2 + 2 * agent.radius + cfg.door_margin]
                               for x in d]).reshape(-1, 3)
        # box zones: along the wall the opening (+ margin), across it the disc's reach, capped
        # for wide (sliding) doors
        self.door_boxes = [rect_corners(*x.center, x.width + 2 * cfg.door_margin,
                                        2 * (min(x.width / 2, _BOX_REACH_CAP) + 2 * agent.radius
                                             + cfg.door_margin), x.yaw) for x in d]
        self.door_aabbs = np.array([[*b.min(0), *b.max(0)] for b in self.door_boxes]
                                   ).reshape(-1, 4)
        self.objs: list[_Obj] = []
        self._boxes = np.zeros((0, 7))
        self.goals: list[_Goal] = []
        self.rejections: Counter[str] = Counter()
        self.unreachable_existing = 0
        self.next_id = max((o.id for o in scene.objects), default=0) + 1

    def add(self, rec: _Obj) -> None:
        """Record an object: its axis-aligned box, z-range and floor flag for collisions."""
        lo, hi = rec.corners.min(0), rec.corners.max(0)
        row = [lo[0], lo[1], hi[0], hi[1], rec.inst.z_min, rec.inst.z_max, float(rec.floor)]
        self.objs.append(rec)
        self._boxes = np.vstack((self._boxes, row))

    def boxes(self) -> np.ndarray:
        """(n, 7): x_min, y_min, x_max, y_max, z_min, z_max, floor flag of ``objs``."""
        return self._boxes

    def goal_zone(self, c: _Cand | ObjectInstance, room: int) -> _Goal:
        if isinstance(c, ObjectInstance):
            cx, cy, sx, sy, yaw = *c.center, *c.size, c.yaw
        else:
            cx, cy, sx, sy, yaw = c.cx, c.cy, c.depth, c.width, c.yaw
        reach = self.cfg.goal_reach
        corners = rect_corners(cx, cy, sx, sy, yaw)
        h, w = self.shape
        r0 = max(int((corners[:, 1].min() - reach) / self.res) - 1, 0)
        r1 = min(int((corners[:, 1].max() + reach) / self.res) + 2, h)
        c0 = max(int((corners[:, 0].min() - reach) / self.res) - 1, 0)
        c1 = min(int((corners[:, 0].max() + reach) / self.res) + 2, w)
        jj, ii = np.meshgrid((np.arange(c0, c1) + 0.5) * self.res,
                             (np.arange(r0, r1) + 0.5) * self.res)
        zone = point_rect_distance(jj, ii, cx, cy, sx, sy, yaw) <= reach
        if room >= 0:
            zone &= self.room_map[r0:r1, c0:c1] == room
        return _Goal((r0, r1, c0, c1), zone)

    def goal_ok(self, g: _Goal, win: tuple[int, int, int, int], new: np.ndarray | None) -> bool:
        r0, r1, c0, c1 = g.window
        sub = self.nav[r0:r1, c0:c1].copy()
        if new is not None:
            a0, a1, b0, b1 = win
            o0, o1, p0, p1 = max(r0, a0), min(r1, a1), max(c0, b0), min(c1, b1)
            if o0 < o1 and p0 < p1:
                sub[o0 - r0:o1 - r0, p0 - c0:p1 - c0] = new[o0 - a0:o1 - a0, p0 - b0:p1 - b0]
        return bool((sub & g.zone).any())


def _reject(st: _State, why: str) -> bool:
    st.rejections[why] += 1
    return False


def _split(n0: np.ndarray, n1: np.ndarray) -> bool:
    """Whether some 4- or 8-connected region of ``n0`` falls apart in ``n1`` (``n1 ⊂ n0``)."""
    for conn in (4, 8):
        _, l0 = cv2.connectedComponents(np.ascontiguousarray(n0, dtype=np.uint8),
                                        connectivity=conn)
        k1, l1 = cv2.connectedComponents(np.ascontiguousarray(n1, dtype=np.uint8),
                                         connectivity=conn)
        pairs = np.unique(l0[n1].astype(np.int64) * (k1 + 1) + l1[n1])
        if np.unique(pairs // (k1 + 1)).size != pairs.size:
            return True
    return False


def _back_on_wall(st: _State, c: _Cand) -> bool:
    cs, sn = math.cos(c.yaw), math.sin(c.yaw)
    probe = c.depth / 2 + st.cfg.wall_gap + st.res / 2
    for t in (-0.4, -0.2, 0.0, 0.2, 0.4):
        x = c.cx - probe * cs - t * c.width * sn
        y = c.cy - probe * sn + t * c.width * cs
        i, j = int(math.floor(y / st.res)), int(math.floor(x / st.res))
        if not (0 <= i < st.shape[0] and 0 <= j < st.shape[1]) or st.wallish[i, j]:
            return True
    return False


def _try(st: _State, room: _RoomCtx, c: _Cand) -> bool:
    """Run every check on a candidate; on success add it to the state and return True."""
    res, agent = st.res, st.agent
    corners = rect_corners(c.cx, c.cy, c.depth, c.width, c.yaw)
    lo, hi = corners.min(0), corners.max(0)
    if st.doors.size and st.cfg.door_zone == "disc":
        d = point_rect_distance(st.doors[:, 0], st.doors[:, 1], c.cx, c.cy, c.depth, c.width,
                                c.yaw)
        if (d <= st.doors[:, 2]).any():
            return _reject(st, "door")
    elif st.doors.size:
        bb = st.door_aabbs
        near = (bb[:, 0] <= hi[0]) & (bb[:, 1] <= hi[1]) & (bb[:, 2] >= lo[0]) & (bb[:, 3] >= lo[1])
        for k in np.flatnonzero(near):
            if separation(corners, st.door_boxes[k]) <= 0:
                return _reject(st, "door")
    floor = c.support is None and c.z_min < agent.height
    if floor and room.fill + c.depth * c.width > st.cfg.max_fill * room.area:
        return _reject(st, "fill")
    if st.objs:
        box = st.boxes()
        both_floor = floor & box[:, 6].astype(bool)
        gaps = np.where(both_floor, st.cfg.object_gap, 0.005)
        # floor-standing objects exclude each other at any height (a table top has legs)
        near = ((((c.z_min < box[:, 5]) & (box[:, 4] < c.z_max)) | both_floor)
                & (box[:, 0] <= hi[0] + gaps) & (box[:, 1] <= hi[1] + gaps)
                & (box[:, 2] >= lo[0] - gaps) & (box[:, 3] >= lo[1] - gaps))
        for k in np.flatnonzero(near):
            o = st.objs[k]
            if o is not c.support and separation(corners, o.corners) < gaps[k]:
                return _reject(st, "overlap")
    i0, j0, fp = footprint_crop(c.cx, c.cy, c.depth, c.width, c.yaw, res, st.shape)
    if fp.size == 0 or (st.room_map[i0:i0 + fp.shape[0], j0:j0 + fp.shape[1]][fp]
                        != room.rid).any():
        return _reject(st, "outside")
    if c.rule in WALL_RULES and not _back_on_wall(st, c):
        return _reject(st, "wall")
    win, new = (0, 0, 0, 0), None
    if c.z_min < agent.height:
        rad = int(math.ceil(agent.radius / res + 0.5)) + 1
        h, w = st.shape
        a0, b0 = max(i0 - rad, 0), max(j0 - rad, 0)
        a1, b1 = min(i0 + fp.shape[0] + rad, h), min(j0 + fp.shape[1] + rad, w)
        free = np.ones((a1 - a0, b1 - b0), dtype=np.uint8)
        free[i0 - a0:i0 - a0 + fp.shape[0], j0 - b0:j0 - b0 + fp.shape[1]][fp] = 0
        dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        old = st.nav[a0:a1, b0:b1]
        cand_new = old & ((dist - 0.5) * res >= agent.radius)
        if not np.array_equal(cand_new, old):
            p0, q0 = max(a0 - 2, 0), max(b0 - 2, 0)
            p1, q1 = min(a1 + 2, h), min(b1 + 2, w)
            n0 = st.nav[p0:p1, q0:q1]
            n1 = n0.copy()
            n1[a0 - p0:a1 - p0, b0 - q0:b1 - q0] = cand_new
            if _split(n0, n1):
                return _reject(st, "disconnect")
            win, new = (a0, a1, b0, b1), cand_new
            for g in st.goals:
                r0, r1, c0, c1 = g.window
                if r0 < a1 and a0 < r1 and c0 < b1 and b0 < c1 and not st.goal_ok(g, win, new):
                    return _reject(st, "goal_blocked")
    goal = None
    if 0 <= c.furn.category < NUM_GOAL_CLASSES:
        goal = st.goal_zone(c, room.rid)
        if not st.goal_ok(goal, win, new):
            return _reject(st, "unreachable")
    # commit
    if new is not None:
        a0, a1, b0, b1 = win
        st.nav[a0:a1, b0:b1] = new
    if goal is not None:
        st.goals.append(goal)
    inst = ObjectInstance(id=st.next_id, category=c.furn.category, center=(c.cx, c.cy),
                          size=(c.depth, c.width), yaw=c.yaw, z_min=c.z_min, z_max=c.z_max,
                          room=room.rid, label=c.furn.label)
    st.next_id += 1
    rec = _Obj(inst, corners, floor, c.support.inst.id if c.support else -1, c.rule, False)
    st.add(rec)
    room.objects.append(rec)
    if floor:
        room.fill += c.depth * c.width
    return True


# ---- candidate poses by rule ------------------------------------------------------------------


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


# ---- furnish ----------------------------------------------------------------------------------


def _register_existing(st: _State, rooms: dict[int, _RoomCtx]) -> None:
    """Add the scene's own objects: obstacles, supports, and goals to keep reachable."""
    scene = st.scene
    for o in scene.objects:
        rid = o.room
        if rid not in rooms:
            i, j = scene.to_cell(*o.center)
            inside = 0 <= i < scene.shape[0] and 0 <= j < scene.shape[1]
            rid = int(scene.room_map[i, j]) if inside else -1
        rec = _Obj(o, o.corners(), o.z_min < st.agent.height, -1, "existing", True)
        st.add(rec)
        if rid in rooms:
            rooms[rid].objects.append(rec)
        if 0 <= o.category < NUM_GOAL_CLASSES:
            g = st.goal_zone(o, rid if rid in rooms else -1)
            if st.goal_ok(g, (0, 0, 0, 0), None):
                st.goals.append(g)
            else:
                st.unreachable_existing += 1


def furnish(scene: Scene, seed: int, config: PlacementConfig, agent: AgentConfig,
            exclude: frozenset[int] = frozenset()) -> Scene:
    """A new scene: ``scene``'s objects plus furniture placed by the spec (module docstring)."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"furnish({scene.name}): seed must be an integer >= 0, got {seed!r}")
    bad = [k for k in exclude if not 0 <= k < NUM_OBJECT_CLASSES]
    if bad:
        raise ValueError(f"furnish({scene.name}): exclude holds {bad}, not object class indices "
                         f"0..{NUM_OBJECT_CLASSES - 1}")
    st = _State(scene, config, agent)
    rooms = {r.id: _RoomCtx(scene, r.id, st.wallish) for r in scene.rooms}
    _register_existing(st, rooms)
    attempted: Counter[str] = Counter()
    skipped: Counter[str] = Counter()
    for r in sorted(scene.rooms, key=lambda r: r.id):
        room = rooms[r.id]
        if room.empty:
            continue
        rng = np.random.default_rng([int(seed), r.id])
        existing = [o.inst for o in room.objects]
        for e in ROOM_TABLES[ROOM_CLASSES[r.room_type]]:
            f = FURNITURE[e.label]
            n = int(rng.choice(len(e.counts), p=e.counts))  # drawn first: stable streams
            if f.category in exclude or room.area < e.min_area:
                continue
            labels = {canonical_label(o.inst) for o in room.objects}
            if any(u in labels for u in e.unless):
                continue
            if e.rule in ("around", "front", "beside"):
                parents = [o for o in room.objects if canonical_label(o.inst) in e.parents]
                for p in parents:
                    k = n if p is parents[0] else int(rng.choice(len(e.counts), p=e.counts))
                    if k:
                        ok, fail = _place_dependent(st, room, rng, e, p, k)
                        attempted[e.label] += k
                        skipped[e.label] += fail
                continue
            if e.rule == "on" and not any(canonical_label(o.inst) in e.parents
                                          for o in room.objects):
                continue
            if f.category != OTHER_OBJECT:
                have = sum(o.category == f.category for o in existing)
            else:
                have = sum(canonical_label(o) == e.label for o in existing)
            n = max(0, n - have)
            if n:
                ok, fail = _place(st, room, rng, e, n)
                attempted[e.label] += n
                skipped[e.label] += fail
    new = [o for o in st.objs if not o.existing]
    meta = {
        "version": PLACEMENT_VERSION, "seed": int(seed), "placed": len(new),
        "attempted": sum(attempted.values()), "skipped": sum(skipped.values()),
        "skipped_by_label": {k: v for k, v in sorted(skipped.items()) if v},
        "rejections": dict(sorted(st.rejections.items())),
        "unreachable_existing_goals": st.unreachable_existing,
        "excluded": sorted(int(k) for k in exclude),
        "objects": [[o.inst.id, o.rule, o.support] for o in new],
    }
    return dataclasses.replace(scene, objects=tuple(scene.objects) + tuple(o.inst for o in new),
                               metadata={**scene.metadata, "placement": meta})
