"""The one scene model every source produces and every consumer reads.

Frame and grid conventions (used everywhere in the project):

* World frame: metres, ``x`` along grid columns, ``y`` along grid rows, ``z`` up from the floor.
  Yaw is measured from ``+x`` towards ``+y``. Drawn with ``imshow(origin="lower")`` the frame is
  the usual right-handed one and a positive yaw turns counter-clockwise ("left").
* Grid: cell ``(row, col)`` covers ``x ∈ [col·res, (col+1)·res)``, ``y ∈ [row·res, (row+1)·res)``;
  its centre is ``((col+0.5)·res, (row+0.5)·res)``. ``res`` is 0.05 m (§4.1).

A :class:`Scene` holds

* ``walls``: full-height structure (to the ceiling), bool ``H×W``;
* ``floor``: cells inside the house (rooms and door openings), bool ``H×W``;
* ``room_map``: room instance id per cell, ``-1`` outside any room (walls, door openings,
  outdoors), int16 ``H×W``;
* ``rooms`` (id, type), ``doors`` (centre, width, the two rooms), ``objects`` (category,
  oriented footprint, z-range).

Derived grids (obstacles, navigable space) are computed on demand by :func:`object_footprint`,
:meth:`Scene.obstacle_map` and :meth:`Scene.navigable_map`.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from common.categories import (
    OBJECT_CLASSES,
    OTHER_OBJECT,
    ROOM_CLASSES,
    check_object_index,
    check_room_index,
)

SCENE_FORMAT_VERSION = 1


class SceneError(ValueError):
    """A scene that is inconsistent, or a scene file that cannot be read."""


class SceneRejected(Exception):
    """A source plan/house that cannot be made into a scene.

    ``reason`` is a short stable code counted by ``python -m common.world stats`` (e.g.
    ``"scale_inconsistent"``, ``"no_rooms"``, ``"malformed_line"``); ``detail`` says what was
    wrong, naming the file (and line) where it can.
    """

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Room:
    """A room instance: ``id`` matches ``Scene.room_map``; ``room_type`` indexes ROOM_CLASSES."""

    id: int
    room_type: int
    label: str = ""  # the source's own label (e.g. R2V "washing_room", ProcTHOR "LivingRoom")

    def __post_init__(self) -> None:
        check_room_index(self.room_type)
        if self.id < 0:
            raise SceneError(f"room id must be >= 0, got {self.id}")

    @property
    def type_name(self) -> str:
        return ROOM_CLASSES[self.room_type]


@dataclass(frozen=True)
class Door:
    """A doorway: an opening of ``width`` m centred at ``center`` (x, y) in a wall running along
    ``yaw``; ``rooms`` are the ids of the rooms on its two sides (``-1``: outdoors)."""

    center: tuple[float, float]
    width: float
    yaw: float
    rooms: tuple[int, int]

    def __post_init__(self) -> None:
        if not self.width > 0:
            raise SceneError(f"door width must be > 0, got {self.width}")


@dataclass(frozen=True)
class ObjectInstance:
    """A box-shaped object.

    ``center`` (x, y) and ``size`` (sx, sy) describe the footprint rectangle: ``sx`` along the
    object's local x axis, which points along ``yaw``. ``z_min``/``z_max`` bound it vertically
    (a table top floats: ``z_min`` 0.7). ``category`` indexes OBJECT_CLASSES, or is
    ``OTHER_OBJECT`` (-1) for obstacles that are none of the 15 classes. ``id`` >= 1 is the
    instance id written into rendered semantic images.
    """

    id: int
    category: int
    center: tuple[float, float]
    size: tuple[float, float]
    yaw: float
    z_min: float
    z_max: float
    room: int = -1
    label: str = ""

    def __post_init__(self) -> None:
        check_object_index(self.category)
        if self.id < 1:
            raise SceneError(f"object id must be >= 1, got {self.id}")
        if not (self.size[0] > 0 and self.size[1] > 0):
            raise SceneError(f"object {self.id} ({self.label}): size must be > 0, got {self.size}")
        if not self.z_max > self.z_min >= 0:
            raise SceneError(
                f"object {self.id} ({self.label}): need 0 <= z_min < z_max, got "
                f"{self.z_min}..{self.z_max}"
            )

    @property
    def category_name(self) -> str:
        return "other" if self.category == OTHER_OBJECT else OBJECT_CLASSES[self.category]

    def corners(self) -> np.ndarray:
        """The footprint's 4 corners (x, y), counter-clockwise, shape (4, 2)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.size[0] / 2.0, self.size[1] / 2.0
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)


def object_footprint(obj: ObjectInstance, shape: tuple[int, int], res: float) -> np.ndarray:
    """Cells whose centre lies inside the object's footprint rectangle (bool ``shape``).

    Objects thinner than a cell still mark the cell holding their centre, so nothing solid
    is lost by rasterisation.
    """
    h, w = shape
    corners = obj.corners() / res  # in cell units, cell centres at k + 0.5
    j0 = max(int(np.floor(corners[:, 0].min())), 0)
    j1 = min(int(np.ceil(corners[:, 0].max())), w - 1)
    i0 = max(int(np.floor(corners[:, 1].min())), 0)
    i1 = min(int(np.ceil(corners[:, 1].max())), h - 1)
    out = np.zeros(shape, dtype=bool)
    if j1 < j0 or i1 < i0:
        return out
    jj, ii = np.meshgrid(np.arange(j0, j1 + 1) + 0.5, np.arange(i0, i1 + 1) + 0.5)
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    dx = jj - obj.center[0] / res
    dy = ii - obj.center[1] / res
    lx = dx * c + dy * s
    ly = -dx * s + dy * c
    inside = (np.abs(lx) <= obj.size[0] / res / 2.0) & (np.abs(ly) <= obj.size[1] / res / 2.0)
    out[i0 : i1 + 1, j0 : j1 + 1] = inside
    ci, cj = int(obj.center[1] / res), int(obj.center[0] / res)
    if 0 <= ci < h and 0 <= cj < w:
        out[ci, cj] = True
    return out


@dataclass(frozen=True, eq=False)
class Scene:
    """A rasterised house. See the module docstring for frames and fields."""

    name: str
    source: str
    resolution: float
    walls: np.ndarray
    floor: np.ndarray
    room_map: np.ndarray
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...] = ()
    objects: tuple[ObjectInstance, ...] = ()
    ceiling_height: float = 2.6
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = self.walls.shape
        if len(shape) != 2 or shape[0] < 2 or shape[1] < 2:
            raise SceneError(f"scene {self.name}: walls must be a 2-D grid, got shape {shape}")
        for name in ("floor", "room_map"):
            arr = getattr(self, name)
            if arr.shape != shape:
                raise SceneError(f"scene {self.name}: {name} shape {arr.shape} != walls {shape}")
        if self.walls.dtype != bool or self.floor.dtype != bool:
            raise SceneError(f"scene {self.name}: walls and floor must be bool grids")
        if not np.issubdtype(self.room_map.dtype, np.integer):
            raise SceneError(f"scene {self.name}: room_map must be an integer grid")
        ids = [r.id for r in self.rooms]
        if len(set(ids)) != len(ids):
            raise SceneError(f"scene {self.name}: duplicate room ids {ids}")
        present = set(np.unique(self.room_map).tolist()) - {-1}
        missing = present - set(ids)
        if missing:
            raise SceneError(
                f"scene {self.name}: room_map holds ids {sorted(missing)} with no Room"
            )
        oids = [o.id for o in self.objects]
        if len(set(oids)) != len(oids):
            raise SceneError(f"scene {self.name}: duplicate object ids")
        if not self.resolution > 0:
            raise SceneError(f"scene {self.name}: resolution must be > 0")

    # ---- geometry -------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        return self.walls.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float]:
        """(width along x, height along y) in metres."""
        return self.shape[1] * self.resolution, self.shape[0] * self.resolution

    def to_cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell containing world point (x, y)."""
        return int(math.floor(y / self.resolution)), int(math.floor(x / self.resolution))

    def cell_center(self, row: int, col: int) -> tuple[float, float]:
        """World (x, y) of a cell's centre."""
        return (col + 0.5) * self.resolution, (row + 0.5) * self.resolution

    def room(self, room_id: int) -> Room:
        for r in self.rooms:
            if r.id == room_id:
                return r
        raise KeyError(f"scene {self.name} has no room {room_id}")

    def room_type_map(self) -> np.ndarray:
        """Room class per cell (int8), ``-1`` outside any room."""
        lut = np.full(max([r.id for r in self.rooms], default=-1) + 2, -1, dtype=np.int8)
        for r in self.rooms:
            lut[r.id] = r.room_type
        return lut[self.room_map.astype(np.int64)]  # -1 indexes the final -1 entry

    def blocking_objects(self, agent_height: float) -> list[ObjectInstance]:
        """Objects the agent cannot pass: those starting below ``agent_height``."""
        return [o for o in self.objects if o.z_min < agent_height]

    def object_map(self, agent_height: float) -> np.ndarray:
        """Cells covered by blocking objects (bool)."""
        out = np.zeros(self.shape, dtype=bool)
        for o in self.blocking_objects(agent_height):
            out |= object_footprint(o, self.shape, self.resolution)
        return out

    def obstacle_map(self, agent_height: float) -> np.ndarray:
        """Cells the agent's body cannot overlap: walls, blocking objects and outdoors."""
        return self.walls | ~self.floor | self.object_map(agent_height)

    def navigable_map(self, agent_radius: float, agent_height: float) -> np.ndarray:
        """Cells where the agent's centre may stand: farther than ``agent_radius`` from every
        obstacle cell (Euclidean distance between cell centres, exact by ``cv2``)."""
        free = (~self.obstacle_map(agent_height)).astype(np.uint8)
        free[0, :] = free[-1, :] = 0
        free[:, 0] = free[:, -1] = 0
        dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        # distance from a free cell centre to the nearest obstacle cell centre; the obstacle
        # cell's own extent starts half a cell closer.
        return (dist - 0.5) * self.resolution >= agent_radius

    # ---- persistence ----------------------------------------------------------------------

    def content_hash(self) -> str:
        """sha256 over every field, for cache keys and tests of determinism."""
        h = hashlib.sha256()
        for arr in (self.walls, self.floor, self.room_map):
            h.update(np.ascontiguousarray(arr).tobytes())
        h.update(self._meta_json().encode())
        return h.hexdigest()

    def _meta_json(self) -> str:
        return json.dumps(
            {
                "format": SCENE_FORMAT_VERSION,
                "name": self.name,
                "source": self.source,
                "resolution": self.resolution,
                "ceiling_height": self.ceiling_height,
                "rooms": [asdict(r) for r in self.rooms],
                "doors": [asdict(d) for d in self.doors],
                "objects": [asdict(o) for o in self.objects],
                "metadata": self.metadata,
            },
            sort_keys=True,
        )

    def save(self, path: str | Path) -> None:
        """Write an ``.npz`` (no pickle) atomically: a crash never leaves half a file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            walls=self.walls,
            floor=self.floor,
            room_map=self.room_map.astype(np.int16),
            meta=np.frombuffer(self._meta_json().encode(), dtype=np.uint8),
        )
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_bytes(buf.getvalue())
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        """Read a scene written by :meth:`save`; raises :class:`SceneError` naming the file."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                walls, floor, room_map = z["walls"], z["floor"], z["room_map"]
                meta = json.loads(bytes(z["meta"]).decode())
        except (OSError, KeyError, ValueError, EOFError) as e:
            raise SceneError(f"cannot read scene file {path}: {e}") from e
        if meta.get("format") != SCENE_FORMAT_VERSION:
            raise SceneError(f"scene file {path}: format {meta.get('format')} is not "
                             f"{SCENE_FORMAT_VERSION}")
        try:
            return cls(
                name=meta["name"],
                source=meta["source"],
                resolution=float(meta["resolution"]),
                walls=walls.astype(bool),
                floor=floor.astype(bool),
                room_map=room_map.astype(np.int16),
                rooms=tuple(Room(**r) for r in meta["rooms"]),
                doors=tuple(
                    Door(tuple(d["center"]), d["width"], d["yaw"], tuple(d["rooms"]))
                    for d in meta["doors"]
                ),
                objects=tuple(
                    ObjectInstance(**{**o, "center": tuple(o["center"]), "size": tuple(o["size"])})
                    for o in meta["objects"]
                ),
                ceiling_height=float(meta["ceiling_height"]),
                metadata=meta["metadata"],
            )
        except (KeyError, TypeError) as e:
            raise SceneError(f"scene file {path}: missing or malformed field {e}") from e
