"""Room type given room area, counted over the training houses (ours).

How often a room of each floor area is each room type: rooms are binned by area at
:data:`AREA_EDGES_M2` (m²) and counted per true type in the scenes of a split (never
``test``). ``P(type | area bin)`` is the Laplace-smoothed row. A 1.5 m² room is mostly a
closet ("None") or a bathroom, a 9 m² room mostly a bedroom, a 20 m² one mostly a living room:
on world 2's training houses the bin's most common type is the true type of 65 % of the rooms,
against 31 % for the most common type overall.

It is the type knowledge ``oracle-room-search`` uses with ``agents.oracle_room_search.room_types
= "area"``: the true places and sizes of all rooms, their types only as their size predicts.

The packaged file (``common/ssag/data/room_type_by_area.json``) is written by ``python -m
common.ssag room-sizes --write --split train``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from common.categories import NUM_ROOM_CLASSES, ROOM_CLASSES
from common.world.scene import Scene

#: bin edges of room floor area (m²); the last bin is open
AREA_EDGES_M2: tuple[float, ...] = (0.0, 2.0, 4.0, 7.0, 11.0, 16.0, 25.0, math.inf)
NUM_AREA_BINS = len(AREA_EDGES_M2) - 1
DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "room_type_by_area.json"
SCHEMA = "ssag.room_type_by_area/1"


class RoomSizesError(ValueError):
    """A room-size file that is missing, unreadable or inconsistent (names the file)."""


def area_bin(area_m2: float) -> int:
    """The bin of :data:`AREA_EDGES_M2` holding ``area_m2`` (>= 0)."""
    if not (math.isfinite(area_m2) and area_m2 >= 0):
        raise ValueError(f"area_m2: expected a finite area >= 0, got {area_m2}")
    return int(np.searchsorted(AREA_EDGES_M2, area_m2, side="right") - 1)


def count_room_types_by_area(scenes: Iterable[Scene]) -> np.ndarray:
    """int64 (bins, 7): rooms of each type per area bin (area = the room's cells of
    ``room_map`` times the cell area); rooms without a cell are skipped."""
    counts = np.zeros((NUM_AREA_BINS, NUM_ROOM_CLASSES), dtype=np.int64)
    for scene in scenes:
        ids, cells = np.unique(scene.room_map, return_counts=True)
        area = dict(zip(ids.tolist(), (cells * scene.resolution ** 2).tolist(), strict=True))
        for room in scene.rooms:
            if area.get(room.id, 0.0) > 0:
                counts[area_bin(area[room.id]), room.room_type] += 1
    return counts


def type_given_area(counts: np.ndarray, area_m2: float, smoothing: float = 1.0) -> np.ndarray:
    """``P(room type | the area bin of area_m2)`` (7,) float64, Laplace-smoothed by
    ``smoothing``."""
    row = np.asarray(counts, dtype=np.float64)[area_bin(area_m2)] + smoothing
    return row / row.sum()


def write_room_sizes(path: str | os.PathLike[str], counts: np.ndarray, split: str,
                     scenes: int) -> Path:
    """Write the counts as JSON at ``path`` atomically (temporary file, then renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"schema": SCHEMA, "split": split, "scenes": int(scenes),
           "area_edges_m2": [e if math.isfinite(e) else None for e in AREA_EDGES_M2],
           "room_types": list(ROOM_CLASSES), "counts": np.asarray(counts).tolist()}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_room_sizes(path: str | os.PathLike[str] | None = None) -> np.ndarray:
    """The counts (bins, 7) int64 of a room-size file (default: the packaged one)."""
    path = Path(path) if path is not None else DEFAULT_PATH
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RoomSizesError(f"room-size file {path} not found; write it with python -m "
                             "common.ssag room-sizes --write --split train") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RoomSizesError(f"cannot read room-size file {path}: {e}") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise RoomSizesError(f"room-size file {path}: field 'schema' is not {SCHEMA!r}")
    edges = [math.inf if e is None else e for e in doc.get("area_edges_m2", [])]
    if tuple(edges) != AREA_EDGES_M2 or doc.get("room_types") != list(ROOM_CLASSES):
        raise RoomSizesError(f"room-size file {path}: fields 'area_edges_m2' / 'room_types' "
                             "differ from this code's; write the file again")
    try:
        counts = np.array(doc.get("counts"), dtype=np.float64)
    except (TypeError, ValueError):
        raise RoomSizesError(f"room-size file {path}: field 'counts' is not numeric") from None
    if counts.shape != (NUM_AREA_BINS, NUM_ROOM_CLASSES) or not np.isfinite(counts).all() \
            or (counts < 0).any() or not np.array_equal(counts, np.round(counts)):
        raise RoomSizesError(f"room-size file {path}: field 'counts' must be "
                             f"{NUM_AREA_BINS}×{NUM_ROOM_CLASSES} integer counts >= 0")
    return counts.astype(np.int64)


__all__ = ["AREA_EDGES_M2", "DEFAULT_PATH", "NUM_AREA_BINS", "RoomSizesError", "area_bin",
           "count_room_types_by_area", "load_room_sizes", "type_given_area", "write_room_sizes"]
