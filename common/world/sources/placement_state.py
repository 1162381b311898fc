"""Placement state and candidate testing for :func:`common.world.sources.placement.furnish`.

:class:`_State` holds what the checks run on (the navigable map, updated crop-wise; door zones;
every object's box; the goal zones to keep reachable) and :class:`_RoomCtx` one room's cells,
wall cells and corner cells. :func:`_try` runs checks 1–7 of the placement module's docstring on
one candidate (:class:`_Cand`) and commits it on success; rejections are counted by check.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import cv2
import numpy as np

from common.categories import NUM_GOAL_CLASSES
from common.config import AgentConfig, PlacementConfig
from common.world.scene import ObjectInstance, Scene
from common.world.sources.furniture import ALIASES, WALL_RULES, Furniture
from common.world.sources.placement_geometry import (
    footprint_crop,
    point_rect_distance,
    rect_corners,
    separation,
)

#: Cap (m) of the width-dependent part of a box door zone's reach: a 1.75 m sliding door keeps
#: the reach of a 1.0 m door (0.5 m + agent diameter from the door centre line).
_BOX_REACH_CAP = 0.5

#: (d_row, d_col) of the four axis directions: +x, -x, +y, -y.
_DIRS: tuple[tuple[int, int], ...] = ((0, 1), (0, -1), (1, 0), (-1, 0))


def canonical_label(obj: ObjectInstance) -> str:
    """Our furniture label of an object: a source's own label without a trailing
    ``" (...)"`` note (R2V: ``"cooking_counter (line 12)"``), mapped by ALIASES."""
    base = obj.label.split(" (", 1)[0]
    return ALIASES.get(base, base)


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
        #: the disk radius of the connectivity and goal checks (checks 5, 6): the agent's, or a
        #: wider walkway (``cfg.walkway_radius``)
        self.walk = agent.radius if cfg.walkway_radius is None else cfg.walkway_radius
        self.nav = scene.navigable_map(self.walk, agent.height)
        #: the agent's own navigable map where the walkway is wider: its regions must stay
        #: whole too (check 5), so furniture never cuts off floor the agent could reach
        self.agent_nav = (None if self.walk == agent.radius
                          else scene.navigable_map(agent.radius, agent.height))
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


def _in_door_zone(st: _State, c: _Cand, corners: np.ndarray) -> bool:
    """Check 1 (door clearance): the footprint reaches into a door's zone (``door_zone``
    "disc": within a door's radius of its centre; "box": overlapping its rectangle)."""
    if not st.doors.size:
        return False
    if st.cfg.door_zone == "disc":
        d = point_rect_distance(st.doors[:, 0], st.doors[:, 1], c.cx, c.cy, c.depth, c.width,
                                c.yaw)
        return bool((d <= st.doors[:, 2]).any())
    lo, hi = corners.min(0), corners.max(0)
    bb = st.door_aabbs
    near = (bb[:, 0] <= hi[0]) & (bb[:, 1] <= hi[1]) & (bb[:, 2] >= lo[0]) & (bb[:, 3] >= lo[1])
    return any(separation(corners, st.door_boxes[k]) <= 0 for k in np.flatnonzero(near))


def _overlaps(st: _State, c: _Cand, corners: np.ndarray, floor: bool) -> bool:
    """Check 2 (no collision): another object (not the candidate's support) overlaps it in
    3-D, or, both standing on the floor, lies closer than ``object_gap``."""
    if not st.objs:
        return False
    lo, hi = corners.min(0), corners.max(0)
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
            return True
    return False


def _connected_update(st: _State, nav: np.ndarray, radius: float, i0: int, j0: int,
                      fp: np.ndarray) -> tuple[tuple[int, int, int, int], np.ndarray | None] | None:
    """Check 5 for one navigable map (of a disk of ``radius``): the crop of ``nav`` around the
    footprint ``fp`` (top-left cell ``i0, j0``) with the object added, as ``(window, cells)``
    (cells None if the object changes nothing), or None if it splits a navigable region."""
    res = st.res
    rad = int(math.ceil(radius / res + 0.5)) + 1
    h, w = st.shape
    a0, b0 = max(i0 - rad, 0), max(j0 - rad, 0)
    a1, b1 = min(i0 + fp.shape[0] + rad, h), min(j0 + fp.shape[1] + rad, w)
    free = np.ones((a1 - a0, b1 - b0), dtype=np.uint8)
    free[i0 - a0:i0 - a0 + fp.shape[0], j0 - b0:j0 - b0 + fp.shape[1]][fp] = 0
    dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    old = nav[a0:a1, b0:b1]
    cand_new = old & ((dist - 0.5) * res >= radius)
    if np.array_equal(cand_new, old):
        return (a0, a1, b0, b1), None
    p0, q0 = max(a0 - 2, 0), max(b0 - 2, 0)
    p1, q1 = min(a1 + 2, h), min(b1 + 2, w)
    n0 = nav[p0:p1, q0:q1]
    n1 = n0.copy()
    n1[a0 - p0:a1 - p0, b0 - q0:b1 - q0] = cand_new
    if _split(n0, n1):
        return None
    return (a0, a1, b0, b1), cand_new


def _try(st: _State, room: _RoomCtx, c: _Cand) -> bool:
    """Run every check on a candidate; on success add it to the state and return True."""
    res, agent = st.res, st.agent
    corners = rect_corners(c.cx, c.cy, c.depth, c.width, c.yaw)
    if _in_door_zone(st, c, corners):
        return _reject(st, "door")
    floor = c.support is None and c.z_min < agent.height
    if floor and room.fill + c.depth * c.width > st.cfg.max_fill * room.area:
        return _reject(st, "fill")
    if _overlaps(st, c, corners, floor):
        return _reject(st, "overlap")
    i0, j0, fp = footprint_crop(c.cx, c.cy, c.depth, c.width, c.yaw, res, st.shape)
    if fp.size == 0 or (st.room_map[i0:i0 + fp.shape[0], j0:j0 + fp.shape[1]][fp]
                        != room.rid).any():
        return _reject(st, "outside")
    if c.rule in WALL_RULES and not _back_on_wall(st, c):
        return _reject(st, "wall")
    win, new, agent_new = (0, 0, 0, 0), None, None
    if c.z_min < agent.height:
        update = _connected_update(st, st.nav, st.walk, i0, j0, fp)
        if update is None:
            return _reject(st, "disconnect")
        if st.agent_nav is not None:
            agent_update = _connected_update(st, st.agent_nav, agent.radius, i0, j0, fp)
            if agent_update is None:
                return _reject(st, "disconnect")
            agent_new = agent_update if agent_update[1] is not None else None
        win, new = update
        if new is not None:
            a0, a1, b0, b1 = win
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
    if agent_new is not None:
        (a0, a1, b0, b1), cells = agent_new
        st.agent_nav[a0:a1, b0:b1] = cells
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
