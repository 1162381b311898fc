"""ProcTHOR houses (``house_N.json`` + ``assets.json``) as :class:`~common.world.scene.Scene`.

Format: ``../shared/data/README.md`` (ProcTHOR's house schema 1.0.0). Conventions, each checked
against the shipped houses by ``tests/test_procthor.py``:

* **Frame.** ProcTHOR (Unity) is left-handed with ``y`` up; floor coordinates are ``(x, z)`` in
  metres. World ``x`` = ProcTHOR ``x``, world ``y`` = ProcTHOR ``z``, world ``z`` = ProcTHOR
  ``y``: swapping two axes turns Unity's left-handed frame into our right-handed one, so nothing
  is mirrored. The house is translated by ``metadata["offset"]`` (world = ProcTHOR + offset) so
  that a ``ProcTHORConfig.margin`` (≥ 0.5 m) band of outdoors surrounds the floor polygons.
* **Yaw.** Unity's ``rotation.y = θ`` (degrees) maps local ``+x`` to ``(cos θ, 0, −sin θ)``, i.e.
  world yaw ``−θ``. Data check: chairs near 0°/180° (where ``±θ`` agree) face their dining
  table along local ``+z``; the 21 chairs near ±90° face it under ``−θ`` and all face away
  under ``+θ``.
* **Objects.** ``position`` is the centre of the asset's ``boundingBox`` (floor furniture has
  ``position.y == boundingBox.y / 2``). The footprint is ``(bb.x, bb.z)`` rotated by the yaw;
  the vertical range is ``position.y ± bb.y/2`` clamped at 0. Tilted objects (``rotation.x/z``,
  Unity order z, x, then y) use the extents of the tilted box in the yaw-aligned frame.
  ``children`` are flattened depth-first, parents first; ids run from 1. An object's room is
  the floor polygon containing its centre (the nearest one within 0.3 m for wall hangings).
* **Walls.** Every wall line appears twice in ``walls[]`` (the two rooms, or a room and
  ``exterior``); each line is drawn once, ``WorldConfig.wall_thickness`` thick and centred on it,
  from ``polygon``'s two floor points. Walls flagged ``empty`` (open-plan kitchen/living room
  boundaries) are not drawn; each maximal collinear run of them is recorded as a :class:`Door`
  (a passage) so that room adjacency is complete. Walls win over rooms: ``room_map`` is ``-1``
  on wall cells.
* **Doors.** ``holePolygon`` x is measured along ``wall0``'s polygon from its first point
  (``polygon[0]``), *not* from the start written in the wall's id (the two differ on 28 of the
  50 shipped doors; measured from the id's start, furniture covers 945 cells within 0.4 m of 8
  of the 36 interior openings, from ``polygon[0]`` none). An interior door cuts its wall line
  (only that line, never a crossing wall) over its x-range through the whole thickness; the cut
  cells are floor with ``room_map`` ``-1``. Exterior doors (``room0 == room1``, ``wall1`` an
  exterior wall) stay closed, since the outdoors is not modelled; they are listed in
  ``metadata["exterior_doors"]``.
* **Ceiling.** The walls' common height when their heights agree within
  ``ProcTHORConfig.ceiling_tolerance``, else ``WorldConfig.ceiling_height``.

Bad input raises :class:`SceneRejected` naming the file and the JSON path of the field
(``house_3.json: rooms[2].floorPolygon[1].x: ...``); a scene is never returned half-built.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from common.categories import OTHER_OBJECT, ROOM_NONE, object_index, room_index
from common.config import WorldConfig
from common.world.raster import draw_segment, fill_polygon, segment_polygon
from common.world.scene import Door, ObjectInstance, Room, Scene, SceneError, SceneRejected

SOURCE = "procthor"

#: ProcTHOR ``objectType`` → index into OBJECT_CLASSES (COCO semantics, as a COCO-trained Mask
#: R-CNN would label them). ArmChair → chair: COCO has no armchair class and its "chair"
#: covers single-seat upholstered chairs (MP3D's mpcat40 also files armchairs under chair);
#: Stool → chair: COCO's "chair" instances include bar stools, the only stools ProcTHOR places.
#: Not mapped: Footstool/DogBed (no seat or bed for a person), CoffeeTable/Desk/SideTable (the
#: goal "dining table" means the dining table), Laptop/Microwave/Toaster (not among the 15).
#: Oven, Stove and SinkBasin do not occur in the shipped houses but are ProcTHOR types.
OBJECT_TYPE_TO_CLASS: dict[str, int] = {
    t: object_index(c) for t, c in {
        "Chair": "chair", "ArmChair": "chair", "Stool": "chair", "Sofa": "couch",
        "HousePlant": "potted plant", "Bed": "bed", "Toilet": "toilet", "Television": "tv",
        "DiningTable": "dining table", "Oven": "oven", "Stove": "oven", "Sink": "sink",
        "SinkBasin": "sink", "Fridge": "refrigerator", "Book": "book", "AlarmClock": "clock",
        "Vase": "vase", "Cup": "cup", "Mug": "cup", "Bottle": "bottle", "WineBottle": "bottle",
    }.items()
}

#: ProcTHOR ``roomType`` → index into ROOM_CLASSES; other types get ``ROOM_NONE``.
ROOM_TYPE_TO_CLASS: dict[str, int] = {
    "Bedroom": room_index("bedroom"),
    "Bathroom": room_index("bathroom"),
    "Kitchen": room_index("kitchen"),
    "LivingRoom": room_index("living room"),
}

_ROOM_SNAP_M = 0.3  # an object centre this close to a floor polygon counts as in that room
_KEY_MM = 1e-3  # wall lines are matched with their endpoints rounded to 1 mm


@dataclass(frozen=True)
class AssetInfo:
    """One ProcTHOR asset: its ``objectType`` and axis-aligned bounding box ``(x, y, z)`` in
    metres, in the asset's own (unrotated, Unity) frame."""

    object_type: str
    bbox: tuple[float, float, float]


# ---- typed JSON access naming the bad field ------------------------------------------------


class _Doc:
    """Reads fields of parsed JSON; every failure names ``file: json.path: problem``."""

    def __init__(self, fname: str, reason: str) -> None:
        self.fname = fname
        self.reason = reason

    def fail(self, path: str, msg: str, reason: str | None = None) -> NoReturn:
        raise SceneRejected(reason or self.reason, f"{self.fname}: {path or '<root>'}: {msg}")

    def dict_(self, v: Any, path: str) -> dict[str, Any]:
        if not isinstance(v, dict):
            self.fail(path, f"expected an object, got {type(v).__name__}")
        return v

    def get(self, d: dict[str, Any], key: str, path: str) -> Any:
        if key not in d:
            self.fail(_join(path, key), "missing")
        return d[key]

    def list_(self, d: dict[str, Any], key: str, path: str, optional: bool = False) -> list[Any]:
        if optional and d.get(key) is None:
            return []
        v = self.get(d, key, path)
        if not isinstance(v, list):
            self.fail(_join(path, key), f"expected a list, got {type(v).__name__}")
        return v

    def num(self, d: dict[str, Any], key: str, path: str) -> float:
        v = self.get(d, key, path)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(_join(path, key), f"expected a finite number, got {v!r}")
        return float(v)

    def str_(self, d: dict[str, Any], key: str, path: str) -> str:
        v = self.get(d, key, path)
        if not isinstance(v, str) or not v:
            self.fail(_join(path, key), f"expected a non-empty string, got {v!r}")
        return v

    def xyz(self, d: dict[str, Any], key: str, path: str) -> tuple[float, float, float]:
        p = _join(path, key)
        v = self.dict_(self.get(d, key, path), p)
        return self.num(v, "x", p), self.num(v, "y", p), self.num(v, "z", p)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except OSError as e:
        raise SceneRejected("unreadable", f"{path}: {e.strerror or e}") from e
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SceneRejected("unreadable", f"{path}: not valid JSON: {e}") from e


def load_assets(procthor_dir: str | Path) -> dict[str, AssetInfo]:
    """``assetId`` → :class:`AssetInfo` from ``<procthor_dir>/assets.json``.

    Raises ``SceneRejected("unreadable" | "malformed_assets", ...)`` naming the file and field.
    """
    path = Path(procthor_dir) / "assets.json"
    doc = _Doc(path.name, "malformed_assets")
    top = doc.dict_(_read_json(path), "")
    out: dict[str, AssetInfo] = {}
    for aid, entry in top.items():
        p = f"[{aid!r}]"
        entry = doc.dict_(entry, p)
        bb = doc.xyz(entry, "boundingBox", p)
        if min(bb) <= 0:
            doc.fail(f"{p}.boundingBox", f"extents must be > 0, got {bb}")
        out[aid] = AssetInfo(doc.str_(entry, "objectType", p), bb)
    return out


# ---- parsed house ---------------------------------------------------------------------------


@dataclass
class _Wall:
    pid: str
    room: str  # ProcTHOR room id of this side ("room|4"); the exterior side's roomId too
    a: np.ndarray  # ProcTHOR (x, z) of polygon[0]
    b: np.ndarray  # the polygon's other floor point
    height: float
    empty: bool
    key: tuple[int, ...]  # the geometric line, orientation-free


def _line_key(a: np.ndarray, b: np.ndarray) -> tuple[int, ...]:
    pa = tuple(int(round(v / _KEY_MM)) for v in a)
    pb = tuple(int(round(v / _KEY_MM)) for v in b)
    return min(pa, pb) + max(pa, pb)


def _points(doc: _Doc, d: dict[str, Any], key: str, path: str) -> list[tuple[float, ...]]:
    out = []
    for k, v in enumerate(doc.list_(d, key, path)):
        q = f"{path}.{key}[{k}]"
        v = doc.dict_(v, q)
        out.append((doc.num(v, "x", q), doc.num(v, "y", q), doc.num(v, "z", q)))
    return out


def _parse_room(doc: _Doc, r: Any, path: str) -> tuple[str, str, np.ndarray]:
    r = doc.dict_(r, path)
    pid, rtype = doc.str_(r, "id", path), doc.str_(r, "roomType", path)
    poly = np.array([(x, z) for x, _, z in _points(doc, r, "floorPolygon", path)]).reshape(-1, 2)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))
    if len(poly) < 3 or area < 1e-6:
        doc.fail(f"{path}.floorPolygon", f"needs >= 3 vertices enclosing an area, got "
                 f"{len(poly)} vertices, area {area:.3g} m^2", "bad_geometry")
    return pid, rtype, poly


def _parse_wall(doc: _Doc, w: Any, path: str) -> _Wall:
    w = doc.dict_(w, path)
    pid, room = doc.str_(w, "id", path), doc.str_(w, "roomId", path)
    pts = _points(doc, w, "polygon", path)
    xz = [np.array((x, z)) for x, _, z in pts]
    far = [q for q in xz[1:] if float(np.linalg.norm(q - xz[0])) > 1e-6]
    if not far:
        doc.fail(f"{path}.polygon", "has no two distinct floor points", "bad_geometry")
    empty = w.get("empty", False)
    if not isinstance(empty, bool):
        doc.fail(_join(path, "empty"), f"expected true/false, got {empty!r}")
    return _Wall(pid, room, xz[0], far[0], max(y for _, y, _ in pts), empty,
                 _line_key(xz[0], far[0]))


@dataclass
class _Obj:
    pid: str
    path: str
    asset: AssetInfo
    pos: tuple[float, float, float]
    rot: tuple[float, float, float]


def _parse_objects(doc: _Doc, objs: list[Any], path: str, assets: dict[str, AssetInfo],
                   out: list[_Obj]) -> None:
    for k, o in enumerate(objs):
        p = f"{path}[{k}]"
        o = doc.dict_(o, p)
        aid = doc.str_(o, "assetId", p)
        if aid not in assets:
            doc.fail(_join(p, "assetId"), f"unknown asset {aid!r} (not in assets.json)",
                     "unknown_asset")
        out.append(_Obj(doc.str_(o, "id", p), p, assets[aid], doc.xyz(o, "position", p),
                        doc.xyz(o, "rotation", p)))
        _parse_objects(doc, doc.list_(o, "children", p, optional=True), f"{p}.children",
                       assets, out)


# ---- geometry helpers -----------------------------------------------------------------------


def object_extents(bbox: tuple[float, float, float],
                   rot_deg: tuple[float, float, float]) -> tuple[float, float, float]:
    """Extents ``(along local x, vertical, along local z)`` of the box ``bbox`` tilted by Unity
    Euler angles ``rotation.x`` then ``rotation.z`` (Unity applies z, x, then y), measured in
    the frame turned by ``rotation.y`` alone. Exact for upright boxes and 90° tilts."""
    ax, az = math.radians(rot_deg[0]), math.radians(rot_deg[2])
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    ext = np.abs(rx @ rz) @ np.asarray(bbox, dtype=np.float64)
    return float(ext[0]), float(ext[1]), float(ext[2])


def unity_yaw_to_world(rotation_y_deg: float) -> float:
    """World yaw (radians, in (−π, π]) of a ProcTHOR ``rotation.y``: ``−θ`` (module docstring)."""
    yaw = -math.radians(rotation_y_deg) % (2 * math.pi)
    return yaw - 2 * math.pi if yaw > math.pi else yaw


def _point_in_polygon(pt: tuple[float, float], poly: np.ndarray) -> bool:
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    cross = (np.minimum(y0, y1) <= pt[1]) & (pt[1] < np.maximum(y0, y1))
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x0 + (pt[1] - y0) * (x1 - x0) / (y1 - y0)
    return bool(np.count_nonzero(cross & (xs > pt[0])) % 2)


def _polygon_distance(pt: tuple[float, float], poly: np.ndarray) -> float:
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(((pt - a) * d).sum(1) / np.maximum((d * d).sum(1), 1e-12), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + d * t[:, None] - pt).T)))


def _room_of(pt: tuple[float, float], polys: list[np.ndarray]) -> int:
    for i, poly in enumerate(polys):
        if _point_in_polygon(pt, poly):
            return i
    dists = [_polygon_distance(pt, poly) for poly in polys]
    i = int(np.argmin(dists))
    return i if dists[i] <= _ROOM_SNAP_M else -1


def _merge_two(s: tuple[np.ndarray, np.ndarray],
               r: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """The union of two segments if they lie on one line and touch or overlap, else None."""
    a, b = s
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length
    n = np.array([-u[1], u[0]])
    if max(abs(float((q - a) @ n)) for q in r) > _KEY_MM:
        return None
    tr = sorted(float((q - a) @ u) for q in r)
    if tr[0] > length + _KEY_MM or tr[1] < -_KEY_MM:
        return None
    return a + u * min(0.0, tr[0]), a + u * max(length, tr[1])


def _merge_runs(segs: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Merge collinear segments that touch end to end into maximal runs."""
    runs = list(segs)
    i = 0
    while i < len(runs):
        for j in range(i + 1, len(runs)):
            m = _merge_two(runs[i], runs[j])
            if m is not None:
                runs[i] = m
                del runs[j]
                break
        else:
            i += 1
    return runs


# ---- the loader -----------------------------------------------------------------------------


@dataclass
class _DoorIn:
    pid: str
    rooms: tuple[int, int] | None  # room indices; None for a door to the outdoors
    wall: _Wall
    t0: float  # hole x-range along the wall from wall.a, metres
    t1: float


def _parse_door(doc: _Doc, d: Any, p: str, room_idx: dict[str, int],
                wall_by_id: dict[str, _Wall]) -> _DoorIn:
    d = doc.dict_(d, p)
    r0, r1 = doc.str_(d, "room0", p), doc.str_(d, "room1", p)
    w0id, w1id = doc.str_(d, "wall0", p), doc.str_(d, "wall1", p)
    for key, rid in (("room0", r0), ("room1", r1)):
        if rid not in room_idx and rid != "exterior":
            doc.fail(f"{p}.{key}", f"unknown room {rid!r}")
    for key, wid in (("wall0", w0id), ("wall1", w1id)):
        if wid not in wall_by_id:
            doc.fail(f"{p}.{key}", f"unknown wall {wid!r}")
    w0 = wall_by_id[w0id]
    if wall_by_id[w1id].key != w0.key:
        doc.fail(f"{p}.wall1", f"{w1id!r} is not the other side of {w0id!r}")
    hole = doc.list_(d, "holePolygon", p)
    if len(hole) < 2:
        doc.fail(f"{p}.holePolygon", f"needs 2 corners, got {len(hole)}")
    xs = sorted(doc.num(doc.dict_(hole[k], f"{p}.holePolygon[{k}]"), "x", f"{p}.holePolygon[{k}]")
                for k in range(2))
    length = float(np.linalg.norm(w0.b - w0.a))
    if not (-0.01 <= xs[0] < xs[1] <= length + 0.01):
        doc.fail(f"{p}.holePolygon", f"x-range {xs[0]:.3f}..{xs[1]:.3f} m does not lie on "
                 f"{w0id!r} (length {length:.3f} m)", "bad_geometry")
    inside = r0 != r1 and "exterior" not in (r0, r1)
    return _DoorIn(doc.str_(d, "id", p), (room_idx[r0], room_idx[r1]) if inside else None, w0,
                   max(xs[0], 0.0), min(xs[1], length))


def _passages(walls: list[_Wall], room_idx: dict[str, int], offset: np.ndarray,
              room_names: list[str]) -> list[tuple[Door, str]]:
    """One :class:`Door` per maximal collinear run of open (``empty``) wall between two rooms."""
    sides: dict[tuple[int, ...], list[_Wall]] = {}
    for w in walls:
        sides.setdefault(w.key, []).append(w)
    pairs: dict[tuple[int, int], list[tuple[np.ndarray, np.ndarray]]] = {}
    for line in sides.values():
        ids = sorted({room_idx[w.room] for w in line if w.room in room_idx})
        if all(w.empty for w in line) and len(ids) == 2:
            pairs.setdefault((ids[0], ids[1]), []).append((line[0].a, line[0].b))
    out = []
    for (ra, rb), segs in sorted(pairs.items()):
        for a, b in _merge_runs(segs):
            c = (a + b) / 2 + offset
            yaw = math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))
            out.append((Door((float(c[0]), float(c[1])), float(np.linalg.norm(b - a)), yaw,
                             (ra, rb)), f"open_wall|{room_names[ra]}|{room_names[rb]}"))
    return out


def _wall_grids(walls: list[_Wall], doors: list[_DoorIn], shape: tuple[int, int],
                offset: np.ndarray, world: WorldConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(walls, openings)``: each drawn wall line, then every interior door's cut through its
    own line only (a crossing wall keeps its cells)."""
    res, thick = world.resolution, world.wall_thickness
    lines: dict[tuple[int, ...], np.ndarray] = {}
    for w in walls:
        if not w.empty and w.key not in lines:
            m = np.zeros(shape, dtype=np.uint8)
            draw_segment(m, tuple(w.a + offset), tuple(w.b + offset), thick, res)
            lines[w.key] = m
    before = np.any([m.astype(bool) for m in lines.values()], axis=0) if lines else \
        np.zeros(shape, dtype=bool)
    for d in doors:
        if d.rooms is None or d.wall.key not in lines:
            continue
        a, u = d.wall.a + offset, (d.wall.b - d.wall.a) / np.linalg.norm(d.wall.b - d.wall.a)
        cut = np.zeros(shape, dtype=np.uint8)
        band = max(thick, res) + 2 * res  # wider than the drawn wall, limited to this line
        fill_polygon(cut, segment_polygon(tuple(a + u * d.t0), tuple(a + u * d.t1), band, 0.0), res)
        lines[d.wall.key][cut.astype(bool)] = 0
    after = np.any([m.astype(bool) for m in lines.values()], axis=0) if lines else before
    return after, before & ~after


def _door_record(d: _DoorIn, offset: np.ndarray) -> tuple[tuple[float, float], float, float]:
    u = (d.wall.b - d.wall.a) / np.linalg.norm(d.wall.b - d.wall.a)
    c = d.wall.a + offset + u * (d.t0 + d.t1) / 2
    return (float(c[0]), float(c[1])), d.t1 - d.t0, math.atan2(float(u[1]), float(u[0]))


def _instance(doc: _Doc, k: int, o: _Obj, offset: np.ndarray,
              polys: list[np.ndarray]) -> ObjectInstance:
    ex, ey, ez = object_extents(o.asset.bbox, o.rot)
    z_min, z_max = max(o.pos[1] - ey / 2, 0.0), o.pos[1] + ey / 2
    if z_max <= z_min:
        doc.fail(f"{o.path}.position.y", f"object lies below the floor (top {z_max:.3f} m)",
                 "bad_geometry")
    centre = (o.pos[0] + float(offset[0]), o.pos[2] + float(offset[1]))
    try:
        return ObjectInstance(
            id=k, category=OBJECT_TYPE_TO_CLASS.get(o.asset.object_type, OTHER_OBJECT),
            center=centre, size=(ex, ez), yaw=unity_yaw_to_world(o.rot[1]), z_min=z_min,
            z_max=z_max, room=_room_of(centre, polys), label=o.asset.object_type)
    except SceneError as e:
        doc.fail(o.path, str(e), "bad_geometry")


def load_procthor(path: str | Path, world: WorldConfig,
                  assets: dict[str, AssetInfo] | None = None) -> Scene:
    """Load one ProcTHOR house as a :class:`Scene` (source ``"procthor"``, name = file stem).

    ``assets`` defaults to ``assets.json`` beside the file. Raises :class:`SceneRejected`
    (``unreadable``, ``malformed_house``, ``unknown_asset``, ``no_rooms``, ``bad_geometry``,
    ``too_large``) naming the file and the JSON path of the bad field.
    """
    path = Path(path)
    if assets is None:
        assets = load_assets(path.parent)
    doc = _Doc(path.name, "malformed_house")
    top = doc.dict_(_read_json(path), "")
    cfg, res = world.procthor, world.resolution

    rooms = [_parse_room(doc, r, f"rooms[{i}]") for i, r in enumerate(doc.list_(top, "rooms", ""))]
    if not rooms:
        doc.fail("rooms", "the house has no rooms", "no_rooms")
    room_idx: dict[str, int] = {}
    for i, (pid, _, _) in enumerate(rooms):
        if pid in room_idx:
            doc.fail(f"rooms[{i}].id", f"duplicate room id {pid!r}")
        room_idx[pid] = i
    walls = [_parse_wall(doc, w, f"walls[{i}]") for i, w in enumerate(doc.list_(top, "walls", ""))]
    wall_by_id = {w.pid: w for w in walls}
    doors = [_parse_door(doc, d, f"doors[{i}]", room_idx, wall_by_id)
             for i, d in enumerate(doc.list_(top, "doors", ""))]
    objs: list[_Obj] = []
    _parse_objects(doc, doc.list_(top, "objects", ""), "objects", assets, objs)

    # frame: world = ProcTHOR (x, z) + offset, with the margin of outdoors on every side
    pts = np.concatenate([poly for _, _, poly in rooms] + [np.stack([w.a, w.b]) for w in walls])
    lo, hi = pts.min(0), pts.max(0)
    if float((hi - lo).max()) > cfg.max_extent:
        doc.fail("rooms", f"house spans {hi - lo} m, more than procthor.max_extent "
                 f"{cfg.max_extent} m", "too_large")
    offset = np.ceil((cfg.margin - lo) / res - 1e-9) * res  # a whole number of cells
    shape = tuple(int(math.ceil((hi[k] + offset[k] + cfg.margin) / res)) for k in (1, 0))

    room_map = np.full(shape, -1, dtype=np.int16)
    polys = [poly + offset for _, _, poly in rooms]
    for i, poly in enumerate(polys):
        fill_polygon(room_map, poly, res, i)
    wall_map, openings = _wall_grids(walls, doors, shape, offset, world)
    room_map[wall_map | openings] = -1
    if not (room_map >= 0).any():
        doc.fail("rooms", "no room covers a single grid cell", "no_rooms")

    interior = [(Door(*_door_record(d, offset), d.rooms), d.pid) for d in doors if d.rooms]
    passages = _passages(walls, room_idx, offset, [pid for pid, _, _ in rooms])
    exterior = [dict(zip(("center", "width", "yaw"), _door_record(d, offset), strict=True),
                     id=d.pid) for d in doors if d.rooms is None]
    heights = [w.height for w in walls if not w.empty]
    consistent = bool(heights) and max(heights) - min(heights) <= cfg.ceiling_tolerance
    ceiling = max(heights) if consistent and 1.0 < max(heights) <= 6.0 else None
    metadata = {
        "offset": [float(offset[0]), float(offset[1])],
        "frame": "world (x, y, z) = ProcTHOR (x + offset[0], z + offset[1], y)",
        "room_ids": [pid for pid, _, _ in rooms],
        "object_ids": [o.pid for o in objs],
        "door_sources": [src for _, src in interior + passages],
        "exterior_doors": exterior,
        "windows": len(top.get("windows") or []),
        "ceiling_source": "walls" if ceiling is not None else "config",
    }
    try:
        return Scene(
            name=path.stem, source=SOURCE, resolution=res, walls=wall_map,
            floor=(room_map >= 0) | openings, room_map=room_map,
            rooms=tuple(Room(i, ROOM_TYPE_TO_CLASS.get(t, ROOM_NONE), t)
                        for i, (_, t, _) in enumerate(rooms)),
            doors=tuple(d for d, _ in interior + passages),
            objects=tuple(_instance(doc, k, o, offset, polys) for k, o in enumerate(objs, 1)),
            ceiling_height=float(ceiling if ceiling is not None else world.ceiling_height),
            metadata=metadata)
    except SceneError as e:
        raise SceneRejected("bad_geometry", f"{path.name}: {e}") from e


def house_paths(procthor_dir: str | Path) -> list[Path]:
    """The ``house_*.json`` files of a folder, in numeric order (house_2 before house_10)."""
    return sorted(Path(procthor_dir).glob("house_*.json"), key=lambda q: (len(q.stem), q.stem))
