"""R2V real floor plans as unfurnished :class:`~common.world.scene.Scene` objects.

``load_r2v(path, world)`` reads a plan (:mod:`common.world.sources.r2v_parse`), estimates its metres
per pixel from several cues and rejects inconsistent ones (:mod:`common.world.sources.r2v_scale`),
and builds the scene: walls, door openings, rooms, doors and the plan's own fixtures. The
furniture placement model adds beds, chairs, etc. later. Any plan that cannot become a usable
scene raises :class:`~common.world.scene.SceneRejected`; no half-built scene is returned.

Frame: world ``x`` = image ``x``, world ``y`` = image ``y`` (rows grow downwards), scaled by
``m_per_px`` and translated so that the plan plus a ``R2VConfig.margin_m`` outdoor band beyond
the walls starts at 0 (``metadata["origin_px"]``, ``metadata["offset_m"]``: world = (px −
origin) · m_per_px + offset). This is the image's frame, the mirror of a top view, which does
not matter for navigation.

Geometry
  Walls (centre lines) are drawn ``WorldConfig.wall_thickness`` thick, ends extended by half
  the thickness; wall ends within ``gap_close_m`` (10 cm) of another wall/door segment are
  joined to it (see :mod:`~common.world.sources.r2v_parse`). Each door segment's rectangle (its
  length × the wall thickness) is cut out of the walls, and so are the wall cells just beyond it
  while a cell-deep strip there is at least half wall (a second wall line drawn beside the
  door's, up to 0.3 m): those cells are floor with ``room_map`` −1. No door leaf is drawn.
Rooms
  Walls plus door rectangles are barriers; the 4-connected components of the remaining cells
  are regions; regions touching the grid border are outdoors. A room label picks the region
  under its box centre (else the one under most of its box). Labels map to ROOM_CLASSES by
  :data:`LABEL_TO_ROOM`. A region with several labels takes the type of highest priority in
  :data:`ROOM_PRIORITY` (living room > bedroom > kitchen > bathroom > corridor > None: the
  region's main use, e.g. an LDK labelled kitchen+living_room is a living room, a studio with
  a bedroom and a kitchen label a bedroom) and keeps the sorted source labels joined by
  ``+`` in ``Room.label``. Balcony-only regions are outdoors (README; ``balcony_outdoors``).
  Unlabelled regions of at least ``min_room_area_m2`` (1 m²) are rooms of type None
  (``label`` ``"unlabelled"``); smaller ones (slivers: pipe shafts, gaps between double wall
  lines) join the largest room they open to through a door, else become wall. Room ids run
  0..n−1 in raster order.
Doors
  ``Door(center, width, yaw, rooms)``: ``width`` = segment length × ``m_per_px``, ``yaw`` the
  segment's direction (x1,y1)→(x2,y2), ``rooms`` = (room on the −n side, room on the +n side)
  with n = (−sin yaw, cos yaw). Each side is the region found first when stepping away from
  the door along ±n, voted over three points along the door. R2V's door class is its
  "opening" primitive and also holds windows (a quarter of all door segments lie on the
  envelope), and the outdoors is not modelled: as in the ProcTHOR loader, an opening with the
  outdoors (or a balcony) on one side stays a closed wall and is listed in
  ``metadata["exterior_doors"]`` (with ``rooms`` holding −1), unless
  ``R2VConfig.open_exterior_doors``. Openings with no room on either side (drawn outside the
  flat) are walled and dropped.
Fixtures (``ObjectInstance`` ids from 1 in file order, ``room`` = the room under the centre)
  ``toilet`` → toilet (0–0.75 m); ``washing_basin`` → sink (0–0.88 m; washbasins, and kitchen
  sinks lying inside a counter box, whose top is thus visible); ``bathtub`` → other obstacle
  (0–0.55 m); ``cooking_counter`` → other obstacle (0–0.85 m); ``special`` → other obstacle
  (0–1.0 m): its boxes (0.4–1.9 × 0.2–0.9 m) sit by entrances, in bedrooms, closets and on
  balconies, i.e. built-in equipment such as shoe cabinets, washing-machine places, storage
  units and outdoor AC units. ``PS`` (pipe space, 0.2–0.8 m boxes nearly always in their own
  walled sliver) → full-height wall on the cells it covers inside a room. ``point`` (wall
  junction markers) → nothing. Boxes are clipped to the cells of their room (they usually
  reach the wall centre line); a fixture with less than ``min_fixture_inside`` (half) of its
  box on that room — one on a balcony or outdoors — is dropped (counted in the metadata).
Usability
  A plan is rejected when a label of a named room type (not closet, balcony or stairs: those
  also occur outside, as outdoor storage and external stairs) lies in an outdoor region
  (``"open_envelope"``: the walls leave the room open to the outside), when it has no room
  (``"no_rooms"``), or when its largest door-connected group of rooms holds less than
  ``min_main_group_fraction`` (60 %) of the room area (``"disconnected"``: two floors of a
  maisonette, or missing door annotations cutting off much of the flat). Smaller groups
  (mostly closets and bathrooms whose door the annotation lacks) are kept, enclosed by walls
  and unreachable, and listed in ``metadata["components"]`` (room ids per group, largest
  first); ``metadata["main_group_fraction"]`` is the main group's share of the room area.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.categories import OTHER_OBJECT, ROOM_CLASSES, object_index, room_index
from common.config import R2VConfig, WorldConfig
from common.world.raster import fill_polygon
from common.world.scene import Door, ObjectInstance, Room, Scene, SceneRejected
from common.world.sources.r2v_parse import (
    ROOM_LABELS,
    PlanRaster,
    R2VItem,
    parse_r2v,
    rasterise_plan,
)
from common.world.sources.r2v_scale import estimate_scale, region_labels

SOURCE = "r2v"

#: R2V room label → ROOM_CLASSES name (restroom = toilet room, washing_room = washroom;
#: entrance = the genkan hall, a corridor; closets, balconies and stairs are no named type).
LABEL_TO_ROOM: dict[str, str] = {
    "bedroom": "bedroom", "bathroom": "bathroom", "restroom": "bathroom",
    "washing_room": "bathroom", "kitchen": "kitchen", "living_room": "living room",
    "corridor": "corridor", "entrance": "corridor", "closet": "None", "balcony": "None",
    "stairs": "None",
}
assert set(LABEL_TO_ROOM) == set(ROOM_LABELS)
#: Room types in decreasing priority for regions carrying several labels.
ROOM_PRIORITY: tuple[str, ...] = ("living room", "bedroom", "kitchen", "bathroom", "corridor",
                                  "None")
assert set(ROOM_PRIORITY) == set(LABEL_TO_ROOM.values()) | {"None"}
assert set(ROOM_PRIORITY) <= set(ROOM_CLASSES)


def room_type_of(labels: list[str]) -> int:
    """ROOM_CLASSES index of a region carrying ``labels`` (priority rule above)."""
    types = {LABEL_TO_ROOM[lab] for lab in labels}
    for t in ROOM_PRIORITY:
        if t in types:
            return room_index(t)
    return room_index("None")


def _fixture_specs(cfg: R2VConfig) -> dict[str, tuple[int, float]]:
    return {
        "toilet": (object_index("toilet"), cfg.toilet_height),
        "washing_basin": (object_index("sink"), cfg.sink_height),
        "bathtub": (OTHER_OBJECT, cfg.bathtub_height),
        "cooking_counter": (OTHER_OBJECT, cfg.counter_height),
        "special": (OTHER_OBJECT, cfg.special_height),
    }


def _door_sides(raster: PlanRaster, door: R2VItem, thickness: float) -> tuple[int, int]:
    """Region ids on the −n and +n sides of a door (0: none found)."""
    f = raster.frame
    p0 = np.array(f.to_world(door.x1, door.y1))
    p1 = np.array(f.to_world(door.x2, door.y2))
    d = p1 - p0
    length = float(np.hypot(*d))
    u = d / length if length > 1e-9 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    res = f.resolution
    offsets = thickness / 2 + res * (np.arange(8) + 0.75)
    h, w = f.shape
    sides = []
    for sign in (-1.0, 1.0):
        votes: dict[int, int] = {}
        for frac in (0.25, 0.5, 0.75):
            for o in offsets:
                x, y = p0 + frac * d + sign * o * n
                r, c = int(y // res), int(x // res)
                if not (0 <= r < h and 0 <= c < w):
                    break
                rid = int(raster.regions[r, c])
                if rid:
                    votes[rid] = votes.get(rid, 0) + 1
                    break
        sides.append(max(votes, key=lambda k: (votes[k], -k)) if votes else 0)
    return sides[0], sides[1]


def _through_wall(raster: PlanRaster, door: R2VItem, walls: np.ndarray,
                  thickness: float, max_depth: float = 0.3) -> np.ndarray:
    """Wall cells to cut beyond a door's rectangle so that the opening goes through: strips one
    cell deep, as long as the door, on each side, cut while at least half their cells are wall
    (a second wall line drawn just beside the door's, up to ``max_depth``)."""
    f = raster.frame
    p0 = np.array(f.to_world(door.x1, door.y1))
    p1 = np.array(f.to_world(door.x2, door.y2))
    d = p1 - p0
    length = float(np.hypot(*d))
    out = np.zeros(walls.shape, dtype=bool)
    if length < f.resolution:
        return out
    n = np.array([-d[1], d[0]]) / length
    res = f.resolution
    for sign in (-1.0, 1.0):
        depth = thickness / 2
        while depth < thickness / 2 + max_depth:
            a, b = depth, depth + res
            poly = np.array([p0 + sign * a * n, p1 + sign * a * n, p1 + sign * b * n,
                             p0 + sign * b * n])
            m = np.zeros(walls.shape, dtype=np.uint8)
            fill_polygon(m, poly, res)
            strip = m.astype(bool)
            if not strip.any() or walls[strip].mean() < 0.5:
                break
            out |= strip & walls
            depth = b
    return out


def _shrink_to(mask: np.ndarray, r0: int, r1: int, c0: int, c1: int):
    """Greedily shrink the cell rectangle [r0..r1]×[c0..c1] until every cell is in ``mask``;
    ``None`` if nothing is left."""
    while r0 <= r1 and c0 <= c1:
        sub = mask[r0 : r1 + 1, c0 : c1 + 1]
        if sub.all():
            return r0, r1, c0, c1
        bad = {"top": (~sub[0]).sum(), "bottom": (~sub[-1]).sum(),
               "left": (~sub[:, 0]).sum(), "right": (~sub[:, -1]).sum()}
        side = max(bad, key=lambda k: bad[k])
        if side == "top":
            r0 += 1
        elif side == "bottom":
            r1 -= 1
        elif side == "left":
            c0 += 1
        else:
            c1 -= 1
    return None


def _box_cells(raster: PlanRaster, it: R2VItem) -> np.ndarray:
    f = raster.frame
    x0, y0 = f.to_world(min(it.x1, it.x2), min(it.y1, it.y2))
    x1, y1 = f.to_world(max(it.x1, it.x2), max(it.y1, it.y2))
    m = np.zeros(f.shape, dtype=np.uint8)
    fill_polygon(m, np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), f.resolution)
    return m.astype(bool)


def _fixture(raster: PlanRaster, it: R2VItem, room_map: np.ndarray, oid: int, category: int,
             height: float, min_inside: float) -> ObjectInstance | None:
    """The fixture's box clipped to its room's cells, or ``None`` if too little is inside."""
    cells = _box_cells(raster, it)
    if not cells.any():
        return None
    rr, cc = raster.frame.to_cell(*it.center)
    room = int(room_map[rr, cc])
    if room < 0:
        ids = room_map[cells]
        ids = ids[ids >= 0]
        if ids.size == 0:
            return None
        vals, counts = np.unique(ids, return_counts=True)
        room = int(vals[np.argmax(counts)])
    inside = cells & (room_map == room)
    if inside.sum() < min_inside * cells.sum():
        return None
    rows, cols = np.nonzero(inside)
    rect = _shrink_to(room_map == room, rows.min(), rows.max(), cols.min(), cols.max())
    if rect is None:
        return None
    r0, r1, c0, c1 = rect
    box_rows, box_cols = np.nonzero(cells)
    f = raster.frame
    res = f.resolution
    bx0, by0 = f.to_world(min(it.x1, it.x2), min(it.y1, it.y2))
    bx1, by1 = f.to_world(max(it.x1, it.x2), max(it.y1, it.y2))
    # a side keeps the box's own edge unless cells had to be cut there
    x0 = bx0 if c0 == box_cols.min() else c0 * res
    x1 = bx1 if c1 == box_cols.max() else (c1 + 1) * res
    y0 = by0 if r0 == box_rows.min() else r0 * res
    y1 = by1 if r1 == box_rows.max() else (r1 + 1) * res
    # 1 µm inwards: a kept box edge lying exactly on a cell centre must not pull in the cell
    # beyond (object_footprint counts centres on the edge as inside, the box cells did not)
    x0, y0, x1, y1 = x0 + 1e-6, y0 + 1e-6, x1 - 1e-6, y1 - 1e-6
    if not (x1 > x0 and y1 > y0):
        return None
    return ObjectInstance(id=oid, category=category, center=((x0 + x1) / 2, (y0 + y1) / 2),
                          size=(x1 - x0, y1 - y0), yaw=0.0, z_min=0.0, z_max=height,
                          room=room, label=f"{it.category} (line {it.line})")


def _groups(n_rooms: int, doors: list[Door], area: np.ndarray) -> list[list[int]]:
    """Door-connected groups of room ids, largest area first."""
    parent = list(range(n_rooms))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for d in doors:
        a, b = d.rooms
        if a >= 0 and b >= 0:
            parent[find(a)] = find(b)
    groups: dict[int, list[int]] = {}
    for i in range(n_rooms):
        groups.setdefault(find(i), []).append(i)
    return sorted(groups.values(), key=lambda g: (-float(area[g].sum()), g[0]))


def load_r2v(path: str | Path, world: WorldConfig) -> Scene:
    """The unfurnished scene of an R2V plan file (module docstring); raises
    :class:`SceneRejected` with a reason code for any plan that cannot be made usable."""
    path = Path(path)
    cfg = world.r2v
    plan = parse_r2v(path)
    est = estimate_scale(plan, world)
    if not est.consistent:
        raise SceneRejected(est.reason, est.detail)
    s = est.m_per_px
    res, thick = world.resolution, world.wall_thickness
    raster = rasterise_plan(plan, s, res, thick, cfg.margin_m, cfg.gap_close_m)
    labels = region_labels(plan, raster)
    outdoor_labels = [lab for r, labs in labels.items() if r in raster.outdoor for lab in labs]
    named = sorted({lab for lab in outdoor_labels if LABEL_TO_ROOM[lab] != "None"})
    if named:
        raise SceneRejected("open_envelope", f"{path}: room label(s) {named} lie in a region "
                            f"open to the outside (the walls leave a gap)")
    cell_area = res * res
    kind = _classify_regions(raster, labels, cfg, cell_area)
    door_sides = [_door_sides(raster, d, thick) for d in plan.doors]
    rr = _room_regions(plan, raster, kind, door_sides)
    if not rr.room_regions:
        raise SceneRejected("no_rooms", f"{path}: no enclosed room at {s * 1000:.2f} mm/px")
    walls, room_map, merge, ps, room_regions = (rr.walls, rr.room_map, rr.merge, rr.pipe_space,
                                                rr.room_regions)
    dr = _place_doors(plan, raster, door_sides, rr.region_room, walls, room_map, cfg, s,
                      res, thick)
    walls, doors, door_open = dr.walls, dr.doors, dr.door_open
    objects, dropped = _place_fixtures(plan, raster, room_map, cfg)
    # ---- rooms, connectivity ----------------------------------------------------------------
    rooms = []
    for i, r in enumerate(room_regions):
        labs = labels.get(r, [])
        rooms.append(Room(id=i, room_type=room_type_of(labs) if labs else room_index("None"),
                          label="+".join(sorted(labs)) if labs else "unlabelled"))
    area = np.bincount(room_map[room_map >= 0].ravel(), minlength=len(rooms)) * cell_area
    groups = _groups(len(rooms), doors, area)
    main_frac = float(area[groups[0]].sum() / area.sum())
    if main_frac < cfg.min_main_group_fraction:
        raise SceneRejected("disconnected", f"{path}: the largest door-connected group of rooms "
                            f"holds {main_frac:.0%} of the room area (< "
                            f"{cfg.min_main_group_fraction:.0%}); groups {groups}")
    floor = (room_map >= 0) | door_open
    metadata = {
        "m_per_px": s,
        "scale": est.to_metadata(),
        "origin_px": list(raster.frame.origin_px),
        "offset_m": raster.frame.offset_m,
        "components": groups,
        "main_group_fraction": main_frac,
        "room_area_m2": [float(a) for a in area],
        "gaps_closed": raster.gaps_closed,
        "slivers_merged": len(merge),
        "slivers_walled": sum(1 for r, k in kind.items() if k == "sliver" and r not in merge),
        "balcony_regions": sum(1 for k in kind.values() if k == "balcony"),
        "labels_on_walls": len(labels.get(0, [])),
        "labels_outdoors": len(outdoor_labels),
        "exterior_doors": dr.exterior,
        "doors_dropped": dr.dropped,
        "fixtures_dropped": dropped,
        "pipe_space_cells": int(ps.sum()),
    }
    return Scene(name=path.stem, source=SOURCE, resolution=res, walls=walls, floor=floor,
                 room_map=room_map.astype(np.int16), rooms=tuple(rooms), doors=tuple(doors),
                 objects=tuple(objects), ceiling_height=world.ceiling_height, metadata=metadata)


def _classify_regions(raster, labels: dict[int, list[str]], cfg, cell_area: float
                      ) -> dict[int, str]:
    """Each enclosed region (not outdoors) as ``"room"`` (labelled, or at least
    ``min_room_area_m2``), ``"balcony"`` (labelled only balcony, when balconies count as
    outdoors) or ``"sliver"`` (a small unlabelled region)."""
    kind: dict[int, str] = {}
    for r in range(1, raster.n_regions):
        if r in raster.outdoor:
            continue
        labs = labels.get(r, [])
        if labs and cfg.balcony_outdoors and set(labs) == {"balcony"}:
            kind[r] = "balcony"
        elif labs or raster.area_cells[r] * cell_area >= cfg.min_room_area_m2:
            kind[r] = "room"
        else:
            kind[r] = "sliver"
    return kind


@dataclass(frozen=True)
class _RoomRegions:
    """The regions that become rooms: ``walls`` with walled slivers and pipe spaces,
    ``room_map`` (room index per cell, -1 elsewhere), ``region_room`` (room index per region),
    ``merge`` (sliver -> the room region it joins), ``pipe_space`` cells and ``room_regions``
    (regions in room-index order; empty: no room)."""

    walls: np.ndarray
    room_map: np.ndarray
    region_room: np.ndarray
    merge: dict[int, int]
    pipe_space: np.ndarray
    room_regions: list[int]


def _room_regions(plan, raster, kind: dict[int, str],
                  door_sides: list[tuple[int, int]]) -> _RoomRegions:
    """Slivers join the largest room they open to through a door (else become wall); pipe
    spaces are full-height walls, and a room they cover entirely is no room."""
    regions = raster.regions
    merge: dict[int, int] = {}
    for r in [r for r, k in kind.items() if k == "sliver"]:
        nbrs = {b if a == r else a for a, b in door_sides if r in (a, b)}
        nbrs = [q for q in nbrs if kind.get(q) == "room"]
        if nbrs:
            merge[r] = max(nbrs, key=lambda q: (raster.area_cells[q], -q))
    walled = np.zeros(raster.n_regions, dtype=bool)
    walled[[r for r, k in kind.items() if k == "sliver" and r not in merge]] = True
    walls = raster.walls | walled[regions]
    ps = np.zeros(walls.shape, dtype=bool)
    for it in plan.of("PS"):
        ps |= _box_cells(raster, it)
    ps &= ~walls & (regions > 0)
    walls |= ps
    free = np.bincount(regions[~walls].ravel(), minlength=raster.n_regions)
    room_regions = [r for r in sorted(kind) if kind[r] == "room" and free[r] > 0]
    region_room = np.full(raster.n_regions, -1, dtype=np.int64)
    if not room_regions:
        return _RoomRegions(walls, region_room[regions], region_room, merge, ps, room_regions)
    for i, r in enumerate(room_regions):
        region_room[r] = i
    for r, q in merge.items():
        region_room[r] = region_room[q]
        if region_room[q] < 0:  # merged into a room that pipe space covered: wall as well
            walls |= regions == r
    room_map = region_room[regions]
    room_map[walls] = -1
    return _RoomRegions(walls, room_map, region_room, merge, ps, room_regions)


@dataclass(frozen=True)
class _Doors:
    """The doors kept (``doors``), their open cells (``door_open``), the walls with shut
    doors closed and open ones cut, ``exterior`` doors kept shut (metadata) and how many
    doors joined no room (``dropped``)."""

    walls: np.ndarray
    doors: list[Door]
    door_open: np.ndarray
    exterior: list[dict]
    dropped: int


def _place_doors(plan, raster, door_sides, region_room: np.ndarray, walls: np.ndarray,
                 room_map: np.ndarray, cfg, s: float, res: float, thick: float) -> _Doors:
    """Doors between rooms are cut open (through the wall's thickness); a door that joins no
    room, or leads outside (unless ``open_exterior_doors``), stays shut as wall. ``room_map``
    is cleared (-1) on door openings and walls, in place."""
    doors: list[Door] = []
    door_open = np.zeros(walls.shape, dtype=bool)
    dropped_doors = 0
    exterior: list[dict] = []
    closed = np.zeros(walls.shape, dtype=bool)  # doors kept shut become wall
    for it, cells, (ra, rb) in zip(plan.doors, raster.door_cells, door_sides, strict=True):
        a, b = int(region_room[ra]), int(region_room[rb])
        if a < 0 and b < 0:
            dropped_doors += 1
            closed |= cells
            continue
        (x0, y0), (x1, y1) = raster.frame.to_world(it.x1, it.y1), raster.frame.to_world(it.x2,
                                                                                         it.y2)
        door = Door(center=((x0 + x1) / 2, (y0 + y1) / 2), width=max(it.length * s, res),
                    yaw=math.atan2(y1 - y0, x1 - x0), rooms=(a, b))
        if min(a, b) < 0 and not cfg.open_exterior_doors:
            exterior.append({"center": list(door.center), "width": door.width, "yaw": door.yaw,
                             "rooms": [a, b], "line": it.line})
            closed |= cells
            continue
        door_open |= cells | _through_wall(raster, it, walls, thick)
        doors.append(door)
    walls = (walls | closed) & ~door_open
    room_map[door_open] = -1
    room_map[walls] = -1
    return _Doors(walls, doors, door_open, exterior, dropped_doors)


def _place_fixtures(plan, raster, room_map: np.ndarray, cfg
                    ) -> tuple[list[ObjectInstance], dict[str, int]]:
    """The plan's fixtures (toilets, sinks, bathtubs, counters) as objects inside their rooms,
    and how many of each category were dropped (not inside a room enough)."""
    specs = _fixture_specs(cfg)
    objects: list[ObjectInstance] = []
    dropped: dict[str, int] = {}
    for it in plan.of(*specs):
        cat, height = specs[it.category]
        obj = _fixture(raster, it, room_map, len(objects) + 1, cat, height,
                       cfg.min_fixture_inside)
        if obj is None:
            dropped[it.category] = dropped.get(it.category, 0) + 1
        else:
            objects.append(obj)
    return objects, dropped
