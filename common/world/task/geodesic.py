"""Geodesic distances on the scene grid by the Fast Marching Method, and the goal field of an
ObjectNav episode: the success region and the distance to it.

Distances (:func:`geodesic_distance`)
    The eikonal equation ``|∇d| = 1`` is solved by scikit-fmm's second-order march (our numba
    port, :mod:`common.world.task.fast_marching`, identical to ``skfmm.distance``) on the
    traversable cells, so distances follow straight lines in open space instead of the 4- or
    8-neighbour staircases of a graph search. Non-traversable cells are masked: the front never
    enters them, and it moves between 4-neighbours only, so two obstacles touching at a corner
    block the diagonal between them.

    Zero-level convention and its correction. ``phi = -1`` on source cells and ``+1`` elsewhere;
    skfmm places the zero level where ``phi``, linearly interpolated between neighbouring cell
    centres, changes sign, i.e. half-way between a source cell centre and its non-source
    neighbour's centre: on the *edges* of the source cells. Its raw output is therefore the
    distance to the source region's boundary, half a cell (``res/2``) short of the distance
    between cell centres along the axes (and negative inside the sources). We report
    ``d = d_fmm + res/2`` outside the sources and exactly ``0`` on them, so a 4-neighbour of a
    source is at ``res`` and a cell ``k`` cells straight away from a flat source edge at exactly
    ``k·res``. Measured against the exact Euclidean distance between cell centres in open space
    (points, disks, rectangles, half-planes at 0°/30°/45°; 201×201 grids) the corrected second
    order result is within 0.33 cell (mean error ≤ +0.17 cell; the point source is the worst case,
    where the front is curved most); the first-order scheme would be 3–5 times worse.

    ``inf`` marks cells the front cannot reach from any source. Sources outside the traversable
    cells are allowed and count as part of the domain (an object's footprint is a source, though
    the agent cannot stand on it).

Goal field (:class:`GoalField`, :func:`goal_field`)
    For a scene, a goal category and the agent/task settings:

    * ``object_distance``: geodesic distance from the footprints of *all* instances of the goal
      category through the non-obstacle space ``~scene.obstacle_map(agent.height)`` plus the
      footprints themselves plus their *supports*, metres between cell centres. A support is a
      blocking object (other than a goal instance) whose footprint overlaps a goal instance's
      footprint: the furniture it stands on or in (a plant on a shelf, a TV on its stand). Its
      cells, except walls and outdoors, are crossable by this front only, so the distance to a
      plant on a shelf is measured across the shelf. Without supports the front is trapped inside
      the furniture: on the 14 ProcTHOR houses 9 of 158 goal instances (8 plants on shelves or
      tables, 1 wall TV) had an empty success region; with supports 1 has (the wall TV above a
      counter, 1.4 m from the nearest navigable cell). Walls, outdoors and every other object
      still block it;
    * ``navigable``: ``scene.navigable_map(agent.radius, agent.height)``;
    * ``success_region``: navigable cells with ``object_distance <= task.success_distance``
      (1.0 m, §4.1; a 0.1 mm tolerance absorbs float rounding on cells that lie exactly on the
      threshold);
    * ``distance_to_success``: geodesic distance over the navigable cells from the success
      region, ``0`` inside it, ``inf`` where unreachable. This is ``d0`` of SPL and the DTS
      metric (Anderson et al. 2018; habitat-lab ``DistanceToGoal``).

    A world point is looked up in the cell containing it (``floor(x/res)``, ``floor(y/res)``, the
    scene's rule), not interpolated. Fields are cached on disk (``.npz``, no pickle, atomic
    write) under a key of the scene's content hash, the goal, the agent radius/height, the success
    distance and :data:`GEODESIC_VERSION`; a cache file that cannot be read or fails its checks is
    recomputed and overwritten. An in-process LRU keeps the most recent fields.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import re
import tempfile
import threading
import weakref
import zipfile
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.categories import GOAL_CLASSES, check_goal_index
from common.config import AgentConfig, TaskConfig
from common.world.scene import Scene, object_footprint
from common.world.task.fast_marching import march_from_sources

log = logging.getLogger(__name__)

#: Bump when anything that changes a stored goal field changes (algorithm, conventions).
GEODESIC_VERSION = 2

#: Slack (m) on the success threshold so that cells exactly on it are not lost to rounding.
SUCCESS_TOLERANCE = 1e-4

#: How many goal fields the in-process LRU keeps (a 480×480 field is ≈ 2.3 MB).
LRU_SIZE = 24

_FIELD_ARRAYS = ("object_distance", "navigable", "success_region", "distance_to_success")


def geodesic_distance(traversable: np.ndarray, sources: np.ndarray, res: float,
                      max_distance: float | None = None) -> np.ndarray:
    """Geodesic distance (m, float32) from the nearest source cell through traversable cells.

    ``traversable`` and ``sources`` are bool grids of one shape; sources count as traversable.
    Source cells are ``0``; other cells hold the distance between cell centres (see the module
    docstring for the half-cell correction); cells no source reaches are ``inf``. No sources, or
    an empty grid, gives all ``inf`` (an empty array for an empty grid).

    ``max_distance`` (m) stops the march there (skfmm's narrow band): cells farther than it are
    ``inf`` and the cost grows with the cells inside it, not with the grid; inside it the values
    are those of the unbounded march.
    """
    trav = np.asarray(traversable)
    src = np.asarray(sources)
    if trav.shape != src.shape:
        raise ValueError(f"traversable shape {trav.shape} != sources shape {src.shape}")
    if trav.ndim != 2:
        raise ValueError(f"geodesic_distance needs 2-D grids, got shape {trav.shape}")
    if trav.dtype != bool or src.dtype != bool:
        raise ValueError(f"traversable and sources must be bool, got {trav.dtype}, {src.dtype}")
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"resolution must be a finite positive number, got {res}")
    if max_distance is not None and not (math.isfinite(max_distance) and max_distance > 0):
        raise ValueError(f"max_distance must be a finite positive number of metres or None, "
                         f"got {max_distance}")
    out = np.full(trav.shape, np.inf, dtype=np.float32)
    if trav.size == 0 or not src.any():
        return out
    out[src] = 0.0
    domain = trav | src
    if not _has_front(src, domain & ~src):
        return out  # no traversable non-source cell touches a source: nothing to march
    # scikit-fmm's march, bit for bit, outside the sources (common/world/task/fast_marching.py);
    # the narrow band is in cells of the raw (uncorrected) distance, 0 means "none"
    narrow = 0.0 if max_distance is None else max(max_distance / res - 0.5, 1.0)
    d = march_from_sources(domain, src, narrow)  # in cells, inf where not reached
    reached = np.isfinite(d)
    out[reached] = ((d[reached] + 0.5) * res).astype(np.float32)
    if max_distance is not None:
        out[out > max_distance] = np.inf
    return out


def _has_front(src: np.ndarray, free: np.ndarray) -> bool:
    """True if some source cell has a 4-neighbour in ``free`` (so skfmm finds a zero level)."""
    return bool(
        (src[1:, :] & free[:-1, :]).any()
        or (src[:-1, :] & free[1:, :]).any()
        or (src[:, 1:] & free[:, :-1]).any()
        or (src[:, :-1] & free[:, 1:]).any()
    )


@dataclass(frozen=True, eq=False)
class GoalField:
    """Distances and the success region of one goal category in one scene (module docstring).

    Arrays are read-only (they are shared through the cache). World points are looked up in the
    cell that contains them; points off the grid are at ``inf`` and never a success.
    """

    scene_name: str
    goal: int
    resolution: float
    object_distance: np.ndarray
    navigable: np.ndarray
    success_region: np.ndarray
    distance_to_success: np.ndarray

    @property
    def goal_name(self) -> str:
        return GOAL_CLASSES[self.goal]

    @property
    def shape(self) -> tuple[int, int]:
        return self.navigable.shape  # type: ignore[return-value]

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        """(row, col) of the cell containing (x, y), or ``None`` off the grid."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"goal field {self.scene_name}/{self.goal_name}: point ({x}, {y}) "
                             "is not finite")
        r = int(math.floor(y / self.resolution))
        c = int(math.floor(x / self.resolution))
        h, w = self.shape
        return (r, c) if 0 <= r < h and 0 <= c < w else None

    def at(self, x: float, y: float) -> float:
        """Geodesic distance (m) from (x, y) to the success region: ``distance_to_success`` of the
        containing cell; ``inf`` off the grid, on non-navigable cells or where unreachable."""
        rc = self.cell(x, y)
        return math.inf if rc is None else float(self.distance_to_success[rc])

    def is_success(self, x: float, y: float) -> bool:
        """True if the cell containing (x, y) is in the success region."""
        rc = self.cell(x, y)
        return rc is not None and bool(self.success_region[rc])


def goal_footprints(scene: Scene, goal: int) -> np.ndarray:
    """Bool ``scene.shape``: the footprint cells of every instance of category ``goal``."""
    out = np.zeros(scene.shape, dtype=bool)
    for obj in scene.objects:
        if obj.category == goal:
            out |= object_footprint(obj, scene.shape, scene.resolution)
    return out


def compute_goal_field(scene: Scene, goal: int, agent: AgentConfig, task: TaskConfig) -> GoalField:
    """Compute a goal field from scratch (no cache); see the module docstring."""
    check_goal_index(goal)
    res = scene.resolution
    footprints = goal_footprints(scene, goal)
    supports = np.zeros(scene.shape, dtype=bool)
    if footprints.any():
        for obj in scene.blocking_objects(agent.height):
            if obj.category != goal:
                fp = object_footprint(obj, scene.shape, res)
                if (fp & footprints).any():
                    supports |= fp
    free = ~scene.obstacle_map(agent.height)
    crossable = free | footprints | (supports & scene.floor & ~scene.walls)
    object_distance = geodesic_distance(crossable, footprints, res)
    navigable = scene.navigable_map(agent.radius, agent.height)
    success = navigable & (object_distance <= task.success_distance + SUCCESS_TOLERANCE)
    to_success = geodesic_distance(navigable, success, res)
    return _make_field(scene.name, goal, res, object_distance, navigable, success, to_success)


def _make_field(name: str, goal: int, res: float, *arrays: np.ndarray) -> GoalField:
    for a in arrays:
        a.setflags(write=False)
    return GoalField(name, goal, res, *arrays)


# ---- caching ------------------------------------------------------------------------------

_lru: OrderedDict[str, GoalField] = OrderedDict()
_lru_lock = threading.Lock()
# Scene.content_hash per Scene object (scenes are immutable by convention): hashing a 480×480
# scene costs ~2 ms, which would otherwise dominate an LRU hit.
_scene_hashes: weakref.WeakKeyDictionary[Scene, str] = weakref.WeakKeyDictionary()


def _content_hash(scene: Scene) -> str:
    with _lru_lock:
        h = _scene_hashes.get(scene)
    if h is None:
        h = scene.content_hash()
        with _lru_lock:
            _scene_hashes[scene] = h
    return h


def clear_memory_cache() -> None:
    """Forget every goal field (and scene hash) held in this process; disk caches stay."""
    with _lru_lock:
        _lru.clear()
        _scene_hashes.clear()


def goal_field_key(scene: Scene, goal: int, agent: AgentConfig, task: TaskConfig) -> str:
    """The cache key (sha256 hex) of a goal field."""
    spec = {
        "scene": _content_hash(scene),
        "goal": int(goal),
        "agent_radius": float(agent.radius),
        "agent_height": float(agent.height),
        "success_distance": float(task.success_distance),
        "version": GEODESIC_VERSION,
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def goal_field_path(cache_dir: Path, scene: Scene, goal: int, key: str) -> Path:
    """Where a goal field is cached: ``cache_dir/<scene name>-<goal>-<key prefix>.npz``."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "_", scene.name)[:80] or "scene"
    return Path(cache_dir) / f"{safe}-{goal}-{key[:24]}.npz"


def goal_field(
    scene: Scene,
    goal: int,
    agent: AgentConfig,
    task: TaskConfig,
    cache_dir: Path | None = None,
) -> GoalField:
    """The goal field of ``goal`` in ``scene``: from the in-process LRU, else from the disk cache
    under ``cache_dir`` (if given), else computed and stored in both."""
    check_goal_index(goal)
    key = goal_field_key(scene, goal, agent, task)
    with _lru_lock:
        hit = _lru.get(key)
        if hit is not None:
            _lru.move_to_end(key)
            return hit
    field: GoalField | None = None
    path = goal_field_path(cache_dir, scene, goal, key) if cache_dir is not None else None
    if path is not None and path.exists():
        field = _read_cached(path, scene, goal, key)
    if field is None:
        field = compute_goal_field(scene, goal, agent, task)
        if path is not None:
            _write_cached(path, field, key)
    with _lru_lock:
        _lru[key] = field
        _lru.move_to_end(key)
        while len(_lru) > LRU_SIZE:
            _lru.popitem(last=False)
    return field


def _write_cached(path: Path, field: GoalField, key: str) -> None:
    """Write atomically: a temp file in the same folder, then rename over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(
                f,
                key=np.frombuffer(key.encode(), dtype=np.uint8),
                version=np.array(GEODESIC_VERSION, dtype=np.int64),
                **{name: getattr(field, name) for name in _FIELD_ARRAYS},
            )
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def _read_cached(path: Path, scene: Scene, goal: int, key: str) -> GoalField | None:
    """The cached field, or ``None`` (with a warning) if the file is unreadable or wrong."""
    try:
        with np.load(path, allow_pickle=False) as z:
            stored = {name: z[name] for name in ("key", "version", *_FIELD_ARRAYS)}
        problem = _check_cached(stored, scene.shape, key)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        problem = f"unreadable ({type(e).__name__}: {e})"
    if problem is not None:
        log.warning("goal field cache %s is invalid (%s); recomputing", path, problem)
        return None
    return _make_field(scene.name, goal, scene.resolution,
                       *(np.array(stored[name]) for name in _FIELD_ARRAYS))


def _check_cached(stored: dict[str, np.ndarray], shape: tuple[int, int], key: str) -> str | None:
    """What is wrong with a loaded cache entry, or ``None``."""
    if bytes(stored["key"].astype(np.uint8)).decode(errors="replace") != key:
        return "key mismatch"
    if int(stored["version"]) != GEODESIC_VERSION:
        return f"version {int(stored['version'])} != {GEODESIC_VERSION}"
    for name, dtype in zip(_FIELD_ARRAYS, (np.float32, bool, bool, np.float32), strict=True):
        a = stored[name]
        if a.shape != shape:
            return f"{name} shape {a.shape} != scene {shape}"
        if a.dtype != dtype:
            return f"{name} dtype {a.dtype} != {np.dtype(dtype)}"
    od, nav, succ, dts = (stored[n] for n in _FIELD_ARRAYS)
    if np.isnan(od).any() or np.isnan(dts).any() or (od < 0).any() or (dts < 0).any():
        return "negative or NaN distances"
    if (succ & ~nav).any() or (dts[succ] != 0).any() or (dts[~succ] == 0).any():
        return "success region inconsistent with the distances"
    return None
