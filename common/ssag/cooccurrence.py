"""The object–room co-occurrence matrix M ∈ R^{15×7} of §3.2.2 (Eq. 5, 9), estimated from scene
annotations, and its versioned data file.

Estimation (:func:`estimate_cooccurrence`) over scenes (:class:`common.world.scene.Scene`):

* Every object instance of one of the 15 classes (``category >= 0``; ``OTHER_OBJECT`` obstacles
  are not counted) is counted once in the room type of its room: ``obj.room`` when it is
  ``>= 0`` (it must name a room of the scene, else :class:`SceneError`); when it is ``-1``, the
  room under the object's centre cell (``scene.room_map``); an object whose centre lies on no
  room (a wall, a doorway, outdoors) is SKIPPED and counted in ``objects_skipped``.
* ``n[k, c]`` = instances of class ``k`` in rooms of type ``c``; with Laplace smoothing ``α``
  (default 1, §3.2.2): ``M[k, c] = P(room type c | object k) = (n[k, c] + α) / (Σ_c n[k, c] +
  7α)``. Rows sum to 1; a class never seen gets the uniform row.
* Also kept, for the Product-of-Experts stage (Eq. 12, ``P(o_goal | room_c)``): ``P(object k
  present | room type c) = (r[k, c] + α) / (R[c] + 2α)`` with ``R[c]`` the number of rooms of
  type ``c`` and ``r[k, c]`` those holding at least one class-``k`` instance (a Beta(α, α)
  smoothed frequency; α = 1 gives the brief's ``(r + 1)/(R + 2)``). Columns need not sum to 1.

Data file (:data:`DEFAULT_PATH`, ``common/ssag/data/cooccurrence.json``; JSON)::

    {"schema": "ssag.cooccurrence", "version": 1,
     "object_classes": [...15], "room_classes": [...7], "smoothing": 1.0,
     "source": {"split": "train", "num_scenes": n, "scenes": ["procthor/house_0", ...]},
     "counts": {"instances": 15×7, "rooms_per_type": 7, "rooms_with_object": 15×7,
                "objects_by_centre": int, "objects_skipped": int},
     "matrices": {"room_given_object": 15×7, "object_present_given_room": 15×7},
     "content_hash": sha256 of the canonical JSON of everything else}

written atomically by :func:`write_cooccurrence` and checked field by field by
:func:`load_cooccurrence` (schema, version, class lists, shapes, counts, the matrices against
the counts, rows summing to 1, the hash); any problem raises :class:`CooccurrenceError` naming
the file and the field. To generate the packaged file from the training scenes::

    from common.world.catalog import SceneCatalog
    from common.ssag.cooccurrence import DEFAULT_PATH, estimate_cooccurrence, write_cooccurrence
    catalog = SceneCatalog()
    scenes, rejected = catalog.load_many(catalog.refs("train"))
    write_cooccurrence(DEFAULT_PATH, estimate_cooccurrence(scenes, split="train"))
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES, OBJECT_CLASSES, ROOM_CLASSES
from common.world.scene import Scene, SceneError

SCHEMA = "ssag.cooccurrence"
SCHEMA_VERSION = 1
#: The packaged data file.
DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "cooccurrence.json"

_ROW_SUM_TOL = 1e-6
_GENERATE_HINT = ("generate it with write_cooccurrence(DEFAULT_PATH, estimate_cooccurrence("
                  "scenes, split='train')) over the training scenes (common/ssag/cooccurrence.py)")


class CooccurrenceError(ValueError):
    """A co-occurrence file that is missing, unreadable or inconsistent (names the file)."""


@dataclass(frozen=True, eq=False)
class Cooccurrence:
    """Counts and the two smoothed matrices (module docstring). Arrays are read-only."""

    instances: np.ndarray  #: int64 (15, 7) object instances per (class, room type)
    rooms_per_type: np.ndarray  #: int64 (7,) rooms of each type
    rooms_with_object: np.ndarray  #: int64 (15, 7) rooms of type c holding class k
    smoothing: float = 1.0  #: Laplace α
    scenes: tuple[str, ...] = ()  #: "source/name" of each scene counted
    split: str = ""  #: the split the scenes came from ("train")
    objects_by_centre: int = 0  #: instances with room −1 placed by their centre cell
    objects_skipped: int = 0  #: instances with room −1 whose centre lies on no room

    def __post_init__(self) -> None:
        shapes = {"instances": (NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES),
                  "rooms_per_type": (NUM_ROOM_CLASSES,),
                  "rooms_with_object": (NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES)}
        for name, shape in shapes.items():
            arr = np.asarray(getattr(self, name))
            if arr.shape != shape:
                raise ValueError(f"Cooccurrence.{name}: shape {arr.shape}, expected {shape}")
            if not np.issubdtype(arr.dtype, np.integer) or (arr < 0).any():
                raise ValueError(f"Cooccurrence.{name}: counts must be integers >= 0")
            arr = arr.astype(np.int64, copy=True)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        if not (np.isfinite(self.smoothing) and self.smoothing > 0):
            raise ValueError(f"Cooccurrence.smoothing must be > 0, got {self.smoothing}")
        if (self.rooms_with_object > self.rooms_per_type[None, :]).any():
            raise ValueError("Cooccurrence.rooms_with_object exceeds rooms_per_type")

    @property
    def matrix(self) -> np.ndarray:
        """M (15, 7) float64: P(room type c | object k), rows summing to 1 (Eq. 5, 9)."""
        a = self.smoothing
        n = self.instances.astype(np.float64)
        return (n + a) / (n.sum(axis=1, keepdims=True) + NUM_ROOM_CLASSES * a)

    @property
    def presence(self) -> np.ndarray:
        """(15, 7) float64: P(object k present | room type c) (Eq. 12's P(o | room_c))."""
        a = self.smoothing
        return ((self.rooms_with_object + a) / (self.rooms_per_type[None, :] + 2.0 * a))

    def payload(self) -> dict[str, Any]:
        """The file content without ``content_hash``."""
        return {
            "schema": SCHEMA,
            "version": SCHEMA_VERSION,
            "object_classes": list(OBJECT_CLASSES),
            "room_classes": list(ROOM_CLASSES),
            "smoothing": float(self.smoothing),
            "source": {"split": self.split, "num_scenes": len(self.scenes),
                       "scenes": list(self.scenes)},
            "counts": {
                "instances": self.instances.tolist(),
                "rooms_per_type": self.rooms_per_type.tolist(),
                "rooms_with_object": self.rooms_with_object.tolist(),
                "objects_by_centre": int(self.objects_by_centre),
                "objects_skipped": int(self.objects_skipped),
            },
            "matrices": {"room_given_object": self.matrix.tolist(),
                         "object_present_given_room": self.presence.tolist()},
        }

    @property
    def content_hash(self) -> str:
        """sha256 (hex) of the canonical JSON of :meth:`payload`."""
        return _hash(self.payload())


def _hash(payload: dict[str, Any]) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


# ---- estimation ----------------------------------------------------------------------------


def estimate_cooccurrence(scenes: Iterable[Scene], *, smoothing: float = 1.0,
                          split: str = "") -> Cooccurrence:
    """Count object instances per room type over ``scenes`` (module docstring)."""
    inst = np.zeros((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), dtype=np.int64)
    rooms = np.zeros(NUM_ROOM_CLASSES, dtype=np.int64)
    holding = np.zeros((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), dtype=np.int64)
    names: list[str] = []
    by_centre = skipped = 0
    for scene in scenes:
        types = {r.id: r.room_type for r in scene.rooms}
        present: set[tuple[int, int]] = set()
        h, w = scene.shape
        for o in scene.objects:
            if o.category < 0:
                continue
            rid = o.room
            if rid < 0:
                row, col = scene.to_cell(*o.center)
                rid = int(scene.room_map[row, col]) if 0 <= row < h and 0 <= col < w else -1
                if rid < 0:
                    skipped += 1
                    continue
                by_centre += 1
            if rid not in types:
                raise SceneError(f"scene {scene.source}/{scene.name}: object {o.id} "
                                 f"({o.label or o.category_name}) is in room {rid}, which the "
                                 f"scene does not have (rooms {sorted(types)})")
            inst[o.category, types[rid]] += 1
            present.add((rid, o.category))
        for r in scene.rooms:
            rooms[r.room_type] += 1
        for rid, k in present:
            holding[k, types[rid]] += 1
        names.append(f"{scene.source}/{scene.name}")
    return Cooccurrence(inst, rooms, holding, float(smoothing), tuple(names), split,
                        by_centre, skipped)


# ---- file ----------------------------------------------------------------------------------


def write_cooccurrence(path: str | os.PathLike[str], cooc: Cooccurrence) -> Path:
    """Write ``cooc`` as the versioned JSON file at ``path`` atomically (a temporary file in the
    same folder, fsynced, then renamed over it). Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = cooc.payload()
    payload["content_hash"] = _hash(payload)
    text = json.dumps(payload, indent=1, sort_keys=True, allow_nan=False) + "\n"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _field(doc: dict[str, Any], dotted: str, path: Path) -> Any:
    node: Any = doc
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            raise CooccurrenceError(f"co-occurrence file {path}: missing field {dotted!r}")
        node = node[key]
    return node


def _array(doc: dict[str, Any], dotted: str, shape: tuple[int, ...], path: Path,
           integer: bool) -> np.ndarray:
    raw = _field(doc, dotted, path)
    try:
        arr = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise CooccurrenceError(f"co-occurrence file {path}: field {dotted!r} is not a numeric "
                                f"array: {e}") from None
    if arr.shape != shape:
        raise CooccurrenceError(f"co-occurrence file {path}: field {dotted!r} has shape "
                                f"{arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)) or (arr < 0).any():
        raise CooccurrenceError(f"co-occurrence file {path}: field {dotted!r} must be finite "
                                "and >= 0")
    if integer:
        if not np.array_equal(arr, np.round(arr)):
            raise CooccurrenceError(f"co-occurrence file {path}: field {dotted!r} must hold "
                                    "integer counts")
        return arr.astype(np.int64)
    return arr


def load_cooccurrence(path: str | os.PathLike[str] | None = None) -> Cooccurrence:
    """Read and check a co-occurrence file (default: the packaged :data:`DEFAULT_PATH`)."""
    path = Path(path) if path is not None else DEFAULT_PATH
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CooccurrenceError(f"co-occurrence file {path} not found; {_GENERATE_HINT}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CooccurrenceError(f"cannot read co-occurrence file {path}: {e}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise CooccurrenceError(f"co-occurrence file {path} is not valid JSON: line {e.lineno} "
                                f"column {e.colno}: {e.msg}") from None
    if not isinstance(doc, dict):
        raise CooccurrenceError(f"co-occurrence file {path}: top level must be an object")
    if _field(doc, "schema", path) != SCHEMA:
        raise CooccurrenceError(f"co-occurrence file {path}: schema {doc['schema']!r} is not "
                                f"{SCHEMA!r}")
    if _field(doc, "version", path) != SCHEMA_VERSION:
        raise CooccurrenceError(f"co-occurrence file {path}: version {doc['version']!r} is not "
                                f"{SCHEMA_VERSION}; regenerate it ({_GENERATE_HINT})")
    for key, expect in (("object_classes", OBJECT_CLASSES), ("room_classes", ROOM_CLASSES)):
        if _field(doc, key, path) != list(expect):
            raise CooccurrenceError(f"co-occurrence file {path}: {key} {doc[key]!r} differ from "
                                    f"common/categories.py {list(expect)}")
    k, c = NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES
    inst = _array(doc, "counts.instances", (k, c), path, integer=True)
    rooms = _array(doc, "counts.rooms_per_type", (c,), path, integer=True)
    holding = _array(doc, "counts.rooms_with_object", (k, c), path, integer=True)
    m = _array(doc, "matrices.room_given_object", (k, c), path, integer=False)
    pres = _array(doc, "matrices.object_present_given_room", (k, c), path, integer=False)
    rows = m.sum(axis=1)
    if np.abs(rows - 1.0).max() > _ROW_SUM_TOL:
        bad = [OBJECT_CLASSES[i] for i in np.flatnonzero(np.abs(rows - 1.0) > _ROW_SUM_TOL)]
        raise CooccurrenceError(f"co-occurrence file {path}: rows of matrices.room_given_object "
                                f"must sum to 1; rows {bad} sum to "
                                f"{rows[np.abs(rows - 1.0) > _ROW_SUM_TOL].round(6).tolist()}")
    if (m > 1).any() or (pres > 1).any():
        raise CooccurrenceError(f"co-occurrence file {path}: probabilities must be <= 1")
    source = _field(doc, "source", path)
    scenes = _field(doc, "source.scenes", path)
    if not isinstance(scenes, list) or not all(isinstance(s, str) for s in scenes):
        raise CooccurrenceError(f"co-occurrence file {path}: source.scenes must be a list of "
                                "scene names")
    try:
        cooc = Cooccurrence(
            inst, rooms, holding, float(_field(doc, "smoothing", path)), tuple(scenes),
            str(source.get("split", "")), int(_field(doc, "counts.objects_by_centre", path)),
            int(_field(doc, "counts.objects_skipped", path)))
    except (TypeError, ValueError) as e:
        raise CooccurrenceError(f"co-occurrence file {path}: {e}") from None
    if not (np.allclose(cooc.matrix, m, rtol=0, atol=1e-9)
            and np.allclose(cooc.presence, pres, rtol=0, atol=1e-9)):
        raise CooccurrenceError(f"co-occurrence file {path}: matrices do not follow from the "
                                "counts and smoothing (edited by hand?); regenerate it")
    stored = _field(doc, "content_hash", path)
    if stored != cooc.content_hash:
        raise CooccurrenceError(f"co-occurrence file {path}: content_hash {stored!r} does not "
                                f"match its content ({cooc.content_hash[:16]}…): the file was "
                                "changed after it was written")
    return cooc


# ---- display -------------------------------------------------------------------------------


def format_cooccurrence(cooc: Cooccurrence,
                        which: Literal["room_given_object", "presence"] = "room_given_object",
                        ) -> str:
    """A text table of M (``room_given_object``: rows = objects, P(room type | object)) or of
    ``presence`` (P(object present | room type)), with counts, for ``--show``."""
    if which == "room_given_object":
        values, title = cooc.matrix, "M[k, c] = P(room type c | object k)"
    elif which == "presence":
        values, title = cooc.presence, "P(object k present | room type c)"
    else:
        raise ValueError(f"unknown table {which!r}; expected 'room_given_object' or 'presence'")
    head = [f"{title}; split {cooc.split or '?'}, {len(cooc.scenes)} scenes, Laplace "
            f"α={cooc.smoothing:g}, sha256 {cooc.content_hash[:12]}"]
    width = max(len(n) for n in OBJECT_CLASSES) + 2
    cols = [n[:11] for n in ROOM_CLASSES]
    head.append(" " * width + "".join(f"{n:>12s}" for n in cols) + f"{'instances':>11s}")
    for k, name in enumerate(OBJECT_CLASSES):
        cells = "".join(f"{v:12.3f}" for v in values[k])
        head.append(f"{name:<{width}s}{cells}{int(cooc.instances[k].sum()):11d}")
    head.append(f"{'rooms':<{width}s}" + "".join(f"{int(v):12d}" for v in cooc.rooms_per_type))
    head.append(f"objects placed by their centre: {cooc.objects_by_centre}; skipped (centre on "
                f"no room): {cooc.objects_skipped}")
    return "\n".join(head)
