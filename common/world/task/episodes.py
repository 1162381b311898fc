"""ObjectNav episodes: generation from a scene and the episode file format.

An :class:`Episode` is a scene, a goal category (index into ``GOAL_CLASSES``), a start pose
``(x, y, yaw)`` in the scene's world frame and the geodesic distance ``start_distance`` from the
start to the goal's success region (the ``d0`` of SPL, :mod:`common.world.task.metrics`).

Generation (:func:`generate_episodes`), §4.1 "the agent is randomly placed in a navigable area":

* the valid goals of a scene (:func:`scene_goals`) are the goal categories with an instance in
  the scene whose success region is non-empty and has at least one navigable cell at a distance
  within ``[task.min_start_distance, task.max_start_distance]`` (1–30 m), i.e. a possible start;
* episode ``k`` takes goal ``goals[k mod len(goals)]`` (round-robin over the valid goals in
  index order, so counts differ by at most one);
* its start is the *centre* of a cell drawn uniformly from the navigable cells whose
  ``distance_to_success`` lies in that range (centres, not jittered points, so the stored
  ``start_distance`` is exactly the field's value at the start) and from which a FORWARD is
  free for some heading (:func:`~common.world.task.motion.can_move`; an immobile draw is
  drawn again, :func:`draw_start`), and its yaw is uniform in ``[-π, π)``;
* episode ``k`` draws from its own ``numpy`` Generator seeded by ``(seed, crc32(scene name,
  split), k)``: the same arguments give the same episodes, and the first ``n`` episodes do not
  depend on ``count``. Its ``seed`` field (for the environment's noise) comes from the same
  stream. Ids are ``f"{scene}:{k:04d}"``.

Episode files are JSON ``{"schema": "ssag.episodes/2", "meta": {...}, "episodes": [...]}``:
``meta`` is an object describing how the set was made (for standard sets, the protocol, the
scenes' content hashes and the settings they were generated with:
:mod:`common.world.task.episode_sets`; may be empty), then one object per episode: ``episode_id``,
``scene``, ``source``, ``split``, ``goal`` (the category *name*, e.g. ``"bed"``), ``start``
(``[x, y, yaw]``), ``start_distance``, ``seed``. They are written atomically and read strictly:
any problem raises :class:`EpisodeFileError` naming the file, the episode index and the field;
a file is never returned in part.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.categories import (
    GOAL_CLASSES,
    NUM_GOAL_CLASSES,
    UnknownCategoryError,
    check_goal_index,
    goal_index,
)
from common.config import AgentConfig, TaskConfig
from common.world.scene import Scene
from common.world.task.geodesic import goal_field
from common.world.task.motion import can_move

EPISODE_SCHEMA = "ssag.episodes/2"

_FIELDS = ("episode_id", "scene", "source", "split", "goal", "start", "start_distance", "seed")


class EpisodeFileError(ValueError):
    """An episode file that cannot be read; the message names the file, episode and field."""


@dataclass(frozen=True)
class Episode:
    """One ObjectNav episode (module docstring). ``goal`` indexes ``GOAL_CLASSES``; ``start`` is
    ``(x, y, yaw)`` in metres/radians; ``start_distance`` is metres to the success region."""

    episode_id: str
    scene: str
    source: str
    split: str
    goal: int
    start: tuple[float, float, float]
    start_distance: float
    seed: int

    def __post_init__(self) -> None:
        for name in ("episode_id", "scene", "source", "split"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"episode {self.episode_id!r}: {name} must be a non-empty string")
        check_goal_index(self.goal)
        if len(self.start) != 3 or not all(math.isfinite(v) for v in self.start):
            raise ValueError(f"episode {self.episode_id}: start must be 3 finite numbers, "
                             f"got {self.start}")
        if not (math.isfinite(self.start_distance) and self.start_distance >= 0):
            raise ValueError(f"episode {self.episode_id}: start_distance must be finite and "
                             f">= 0, got {self.start_distance}")
        if self.seed < 0:
            raise ValueError(f"episode {self.episode_id}: seed must be >= 0, got {self.seed}")

    @property
    def goal_name(self) -> str:
        return GOAL_CLASSES[self.goal]


# ---- generation ---------------------------------------------------------------------------


def _start_cells(dist: np.ndarray, navigable: np.ndarray, task: TaskConfig) -> np.ndarray:
    """Flat indices of navigable cells whose distance to success is within the start range."""
    lo, hi = task.min_start_distance, task.max_start_distance
    return np.flatnonzero(navigable & (dist >= lo) & (dist <= hi))


#: Uniform draws of a start cell before the candidates are searched in a random order.
MAX_START_DRAWS = 64


class NoMobileStart(ValueError):
    """No start cell of a (scene, goal) lets the agent move (:func:`draw_start`)."""


def draw_start(rng: np.random.Generator, cells: np.ndarray, mobile: Callable[[int], bool],
               what: str) -> int:
    """A start cell (flat index) drawn uniformly from ``cells`` among those where ``mobile``
    holds: up to :data:`MAX_START_DRAWS` uniform draws, then the candidates in a random
    permutation. A first draw that is mobile consumes one integer of ``rng``, so episodes whose
    start was mobile are the ones generated before mobility was checked. Raises
    :class:`NoMobileStart` naming ``what`` when no candidate is mobile."""
    for _ in range(MAX_START_DRAWS):
        flat = int(cells[rng.integers(cells.size)])
        if mobile(flat):
            return flat
    for flat in cells[rng.permutation(cells.size)]:
        if mobile(int(flat)):
            return int(flat)
    raise NoMobileStart(f"{what}: none of the {cells.size} start cells in range lets the agent "
                     "move (common.world.task.motion.can_move)")


def scene_goals(
    scene: Scene, agent: AgentConfig, task: TaskConfig, cache_dir: Path | None = None
) -> list[int]:
    """Goal categories (ascending) with an instance in ``scene``, a non-empty success region and
    at least one possible start (a navigable cell within the start-distance range)."""
    present = {o.category for o in scene.objects if 0 <= o.category < NUM_GOAL_CLASSES}
    goals = []
    for g in sorted(present):
        f = goal_field(scene, g, agent, task, cache_dir)
        if f.success_region.any() and _start_cells(f.distance_to_success, f.navigable,
                                                   task).size:
            goals.append(g)
    return goals


def _stream_key(scene_name: str, split: str) -> int:
    return zlib.crc32(f"{scene_name}\0{split}".encode())


def generate_episodes(
    scene: Scene,
    split: str,
    count: int,
    seed: int,
    agent: AgentConfig,
    task: TaskConfig,
    cache_dir: Path | None = None,
) -> list[Episode]:
    """``count`` episodes of ``scene`` (module docstring); ``[]`` if the scene has no valid goal."""
    if count < 0:
        raise ValueError(f"episode count must be >= 0, got {count}")
    if seed < 0:
        raise ValueError(f"episode seed must be >= 0, got {seed}")
    goals = scene_goals(scene, agent, task, cache_dir) if count else []
    if not goals:
        return []
    fields = {g: goal_field(scene, g, agent, task, cache_dir) for g in goals}
    cells = {g: _start_cells(f.distance_to_success, f.navigable, task) for g, f in fields.items()}
    width = scene.shape[1]
    key = _stream_key(scene.name, split)
    episodes = []
    for k in range(count):
        g = goals[k % len(goals)]
        rng = np.random.default_rng([seed, key, k])
        nav = fields[g].navigable

        def mobile(flat: int, nav: np.ndarray = nav) -> bool:
            x, y = scene.cell_center(*divmod(flat, width))
            return can_move(nav, scene.resolution, x, y, agent.forward_step)

        flat = draw_start(rng, cells[g], mobile, f"{scene.name}/{GOAL_CLASSES[g]}")
        row, col = divmod(flat, width)
        x, y = scene.cell_center(row, col)
        yaw = float(rng.uniform(-math.pi, math.pi))
        episodes.append(
            Episode(
                episode_id=f"{scene.name}:{k:04d}",
                scene=scene.name,
                source=scene.source,
                split=split,
                goal=g,
                start=(float(x), float(y), yaw),
                start_distance=float(fields[g].distance_to_success[row, col]),
                seed=int(rng.integers(2**31)),
            )
        )
    return episodes


# ---- files --------------------------------------------------------------------------------


def _episode_json(e: Episode) -> dict[str, Any]:
    return {
        "episode_id": e.episode_id,
        "scene": e.scene,
        "source": e.source,
        "split": e.split,
        "goal": GOAL_CLASSES[e.goal],
        "start": list(e.start),
        "start_distance": e.start_distance,
        "seed": e.seed,
    }


def save_episodes(path: str | Path, episodes: Sequence[Episode],
                  meta: dict[str, Any] | None = None) -> None:
    """Write episodes (and the ``meta`` header, default empty) as JSON atomically (temp file in
    the same folder, then rename)."""
    path = Path(path)
    ids = [e.episode_id for e in episodes]
    if len(set(ids)) != len(ids):
        raise ValueError(f"episode file {path}: duplicate episode ids")
    text = json.dumps({"schema": EPISODE_SCHEMA, "meta": dict(meta or {}),
                       "episodes": [_episode_json(e) for e in episodes]},
                      indent=1, allow_nan=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text + "\n")
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would make a shared episode set private
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _parse_episode(raw: Any, where: str) -> Episode:
    if not isinstance(raw, dict):
        raise EpisodeFileError(f"{where}: must be an object, got {type(raw).__name__}")
    missing = [k for k in _FIELDS if k not in raw]
    if missing:
        raise EpisodeFileError(f"{where}: missing field(s) {missing}")
    extra = sorted(set(raw) - set(_FIELDS))
    if extra:
        raise EpisodeFileError(f"{where}: unknown field(s) {extra}")
    for name in ("episode_id", "scene", "source", "split"):
        if not isinstance(raw[name], str) or not raw[name]:
            raise EpisodeFileError(f"{where}: field '{name}' must be a non-empty string, got "
                                   f"{raw[name]!r}")
    if not isinstance(raw["goal"], str):
        raise EpisodeFileError(f"{where}: field 'goal' must be a goal category name, got "
                               f"{raw['goal']!r}")
    try:
        goal = goal_index(raw["goal"])
    except UnknownCategoryError as e:
        raise EpisodeFileError(f"{where}: field 'goal': {e}") from None
    start = raw["start"]
    if not (isinstance(start, list) and len(start) == 3 and all(_is_number(v) for v in start)):
        raise EpisodeFileError(f"{where}: field 'start' must be [x, y, yaw] (3 finite numbers), "
                               f"got {start!r}")
    sd = raw["start_distance"]
    if not (_is_number(sd) and sd >= 0):
        raise EpisodeFileError(f"{where}: field 'start_distance' must be a finite number >= 0, "
                               f"got {sd!r}")
    seed = raw["seed"]
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise EpisodeFileError(f"{where}: field 'seed' must be an integer >= 0, got {seed!r}")
    return Episode(
        episode_id=raw["episode_id"],
        scene=raw["scene"],
        source=raw["source"],
        split=raw["split"],
        goal=goal,
        start=(float(start[0]), float(start[1]), float(start[2])),
        start_distance=float(sd),
        seed=seed,
    )


def load_episodes(path: str | Path) -> list[Episode]:
    """Read an episode file written by :func:`save_episodes`; any problem raises
    :class:`EpisodeFileError` naming the file (and episode index and field)."""
    return load_episode_file(path)[0]


def load_episode_file(path: str | Path) -> tuple[list[Episode], dict[str, Any]]:
    """``(episodes, meta)`` of an episode file (:func:`load_episodes`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise EpisodeFileError(f"cannot read episode file {path}: {e}") from e
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise EpisodeFileError(f"episode file {path}: invalid JSON at line {e.lineno} column "
                               f"{e.colno}: {e.msg}") from None
    except ValueError as e:
        raise EpisodeFileError(f"episode file {path}: {e}") from None
    if not isinstance(data, dict):
        raise EpisodeFileError(f"episode file {path}: top level must be an object")
    if data.get("schema") != EPISODE_SCHEMA:
        raise EpisodeFileError(f"episode file {path}: field 'schema' is {data.get('schema')!r}, "
                               f"expected {EPISODE_SCHEMA!r}")
    extra = sorted(set(data) - {"schema", "meta", "episodes"})
    if extra:
        raise EpisodeFileError(f"episode file {path}: unknown top-level field(s) {extra}")
    meta = data.get("meta")
    if not isinstance(meta, dict):
        raise EpisodeFileError(f"episode file {path}: field 'meta' must be an object")
    raw_eps = data.get("episodes")
    if not isinstance(raw_eps, list):
        raise EpisodeFileError(f"episode file {path}: field 'episodes' must be a list")
    episodes = []
    seen: dict[str, int] = {}
    for i, raw in enumerate(raw_eps):
        where = f"episode file {path}: episode {i}"
        ep = _parse_episode(raw, where)
        if ep.episode_id in seen:
            raise EpisodeFileError(f"{where}: field 'episode_id' {ep.episode_id!r} repeats "
                                   f"episode {seen[ep.episode_id]}")
        seen[ep.episode_id] = i
        episodes.append(ep)
    return episodes, meta
