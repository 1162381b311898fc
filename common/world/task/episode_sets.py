"""Standard episode sets: start-distance protocols, stratified selection and file checks.

A *protocol* is a rule set for drawing ObjectNav episodes from a split (:data:`PROTOCOLS`):

``semexp``
    SemExp's Gibson val protocol (Chaplot et al. 2020, v1.1 episodes; figures in
    ``../shared/reference/NOTES.md``): starts at least 1.5 m (geodesic) from the success region,
    and the start-distance distribution matched to SemExp's by stratification over 1 m bins
    (:data:`SEMEXP_START_CDF`). Straight-line episodes are thinned by Habitat's rule (below).
``habitat``
    Habitat's generators: 1–30 m, starts uniform over the navigable cells in that range (the
    scene's own distance distribution), straight-line episodes thinned.
``long``
    1-decision-is-not-enough episodes: start ≥ 5 m and no instance of the goal category in the
    start room (the room-reasoning regime, issue 9), straight-line episodes thinned.

Straight-line thinning (habitat-lab ``pointnav_generator``): with ``r`` = geodesic / Euclidean
distance from the start to the nearest goal instance, an episode with ``r < 1.05`` (the
ObjectNav lineages' threshold) is kept only with probability ``20 (r - 0.98)²`` (0.8 % at
``r = 1``, 9.8 % at 1.05).

Selection (:func:`select_episodes`) is deterministic in the seed. Candidates are drawn per
(scene, goal) pair; the target count of each distance bin comes from the protocol's CDF
(largest remainder); within a bin, goal categories are taken round-robin, least-used first
(balanced goals), and for a category the least-used scene first (spread over scenes). The set
is then shuffled, so its first ``n`` episodes are a representative subsample. Episode ids are
``<scene>:<protocol>-<k>``.

Files carry a ``meta`` header (:func:`episode_set_meta`): the protocol, split, sources, seed,
the geodesic code version, the agent and success settings and the content hash of every scene
used. :func:`check_episode_set` refuses a file whose header does not match the scenes and
settings it is about to be played on, naming the file and the field.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from common.config import SSAGConfig
from common.world.scene import Scene
from common.world.task.episodes import Episode, EpisodeFileError
from common.world.task.geodesic import GEODESIC_VERSION, GoalField, goal_field, goal_footprints
from common.world.task.motion import can_move

#: SemExp Gibson val (v1.1, 999 episodes): start distance (m) → cumulative share. Measured points
#: min 1.54, p10 1.90, 34 % under 3 m, median 4.12, p90 9.22, 8 % over 10 m, max 16.4; the
#: knot (5.8, 0.75) is ours, placed so that the piecewise-linear CDF has SemExp's mean
#: 4.93 m (it gives 4.95).
SEMEXP_START_CDF: tuple[tuple[float, float], ...] = (
    (1.54, 0.0), (1.90, 0.10), (3.0, 0.34), (4.12, 0.50), (5.8, 0.75), (9.22, 0.90),
    (10.0, 0.92), (16.4, 1.0))
#: SemExp's summary figures, for reports (mean, median, p10, p90, min, max, share < 3 m, > 10 m).
SEMEXP_STATS = {"mean": 4.93, "median": 4.12, "p10": 1.90, "p90": 9.22, "min": 1.54,
                "max": 16.4, "share_under_3m": 0.34, "share_over_10m": 0.08}

#: Habitat's straight-line threshold for ObjectNav and its keep-probability 20 (r - 0.98)².
STRAIGHT_RATIO = 1.05
#: Candidate starts drawn per (scene, goal, distance bin).
CANDIDATES_PER_BIN = 8
#: Start-distance bins of stratification (m): 1 m wide up to 10 m, then one to 30 m.
STRATA_EDGES: tuple[float, ...] = (1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5, 9.5, 10.5, 30.0)


@dataclass(frozen=True)
class Protocol:
    """One rule set (module docstring). ``cdf`` None: no stratification (uniform over cells)."""

    name: str
    min_distance: float
    max_distance: float
    cdf: tuple[tuple[float, float], ...] | None
    goal_outside_start_room: bool


PROTOCOLS: dict[str, Protocol] = {
    "semexp": Protocol("semexp", 1.5, 16.4, SEMEXP_START_CDF, False),
    "habitat": Protocol("habitat", 1.0, 30.0, None, False),
    "long": Protocol("long", 5.0, 30.0, None, True),
}


def get_protocol(name: str) -> Protocol:
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise ValueError(f"unknown episode protocol {name!r}; choose from "
                         f"{sorted(PROTOCOLS)}") from None


def straight_keep_probability(ratio: float) -> float:
    """Habitat's keep-probability of an episode with geodesic/Euclidean ratio ``ratio``."""
    if not ratio < STRAIGHT_RATIO:
        return 1.0
    return min(1.0, 20.0 * (ratio - 0.98) ** 2)


def cdf_at(cdf: Sequence[tuple[float, float]], x: float) -> float:
    """The piecewise-linear CDF through ``cdf``'s knots at ``x`` (0 before, 1 after)."""
    xs = [k[0] for k in cdf]
    ps = [k[1] for k in cdf]
    return float(np.interp(x, xs, ps, left=0.0, right=1.0))


def bin_targets(protocol: Protocol, count: int) -> list[tuple[float, float, int]]:
    """``(lo, hi, n)`` per stratum of ``protocol``: counts summing to ``count`` by largest
    remainder of ``count × P(lo ≤ d < hi)`` (one bin over the whole range without a CDF)."""
    if count < 0:
        raise ValueError(f"episode count must be >= 0, got {count}")
    if protocol.cdf is None:
        return [(protocol.min_distance, protocol.max_distance, count)]
    edges = [e for e in STRATA_EDGES if protocol.min_distance < e < protocol.max_distance]
    edges = [protocol.min_distance, *edges, protocol.max_distance]
    shares = [cdf_at(protocol.cdf, hi) - cdf_at(protocol.cdf, lo)
              for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    total = sum(shares)
    raw = [count * s / total for s in shares]
    n = [math.floor(r) for r in raw]
    for i in sorted(range(len(raw)), key=lambda i: (n[i] - raw[i], i))[: count - sum(n)]:
        n[i] += 1
    return [(lo, hi, k) for lo, hi, k in zip(edges[:-1], edges[1:], n, strict=True)]


# ---- candidates ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    """A possible start of one (scene, goal) pair."""

    scene: Scene
    goal: int
    row: int
    col: int
    distance: float
    ratio: float


def _goal_cells(scene: Scene, goal: int) -> np.ndarray:
    """``(k, 2)`` world (x, y) centres of every footprint cell of the goal's instances."""
    rows, cols = np.nonzero(goal_footprints(scene, goal))
    return np.stack([(cols + 0.5) * scene.resolution, (rows + 0.5) * scene.resolution], axis=1)


def _goal_rooms(scene: Scene, goal: int) -> set[int]:
    return {o.room for o in scene.objects if o.category == goal and o.room >= 0}


def scene_candidates(scene: Scene, goal: int, field: GoalField, protocol: Protocol,
                     rng: np.random.Generator, step: float) -> dict[int, list[Candidate]]:
    """Per stratum index of ``protocol``: up to :data:`CANDIDATES_PER_BIN` starts of (scene,
    goal) that pass the protocol's rules (distance range, start room, straight-line thinning)
    and from which a forward ``step`` (m) is free for some heading (``can_move``, as the
    random episodes of :mod:`common.world.task.episodes` require; checked after the thinning
    draw, so it consumes no random numbers). Sets shipped before this check may hold an
    immobile start: ``val_std`` holds one (``03_26_cde2…_0001:semexp-001``)."""
    d = field.distance_to_success
    ok = field.navigable & np.isfinite(d) & (d >= protocol.min_distance) & \
        (d <= protocol.max_distance)
    if protocol.goal_outside_start_room:
        rooms = _goal_rooms(scene, goal)
        if rooms:
            ok &= ~np.isin(scene.room_map, list(rooms))
    targets = bin_targets(protocol, 0)
    goal_xy = _goal_cells(scene, goal)
    out: dict[int, list[Candidate]] = {}
    if not goal_xy.size:
        return out
    for b, (lo, hi, _) in enumerate(targets):
        flat = np.flatnonzero(ok & (d >= lo) & (d < hi if b < len(targets) - 1 else d <= hi))
        if not flat.size:
            continue
        picked: list[Candidate] = []
        for idx in rng.permutation(flat)[: 4 * CANDIDATES_PER_BIN]:
            row, col = divmod(int(idx), scene.shape[1])
            x, y = scene.cell_center(row, col)
            euclid = float(np.min(np.hypot(goal_xy[:, 0] - x, goal_xy[:, 1] - y)))
            geo = float(field.object_distance[row, col])
            ratio = geo / euclid if euclid > 0 else math.inf
            if rng.random() >= straight_keep_probability(ratio):
                continue
            if not can_move(field.navigable, scene.resolution, x, y, step):
                continue
            picked.append(Candidate(scene, goal, row, col, float(d[row, col]), ratio))
            if len(picked) >= CANDIDATES_PER_BIN:
                break
        if picked:
            out[b] = picked
    return out


# ---- selection ----------------------------------------------------------------------------


def _pair_rng(seed: int, scene: Scene, goal: int, protocol: Protocol) -> np.random.Generator:
    key = zlib.crc32(f"{scene.name}\0{scene.source}\0{protocol.name}".encode())
    return np.random.default_rng([seed, key, goal])


def select_episodes(scenes: Iterable[Scene], split: str, count: int, protocol: Protocol,
                    config: SSAGConfig, seed: int = 0, progress: bool = False) -> list[Episode]:
    """``count`` episodes of ``scenes`` under ``protocol`` (module docstring); fewer if the
    scenes do not hold enough candidates in some bin (the shortfall is not moved to other bins:
    a distribution that cannot be met shows as missing episodes, never as a skewed one)."""
    from tqdm import tqdm

    from common.world.task.episodes import scene_goals

    agent, task = config.env.agent, config.env.task
    cache = config.world.cache_dir / "geodesic"
    pool: dict[int, dict[int, dict[str, list[Candidate]]]] = {}  # bin → goal → scene → cands
    scenes = list(scenes)
    for scene in tqdm(scenes, desc=f"{protocol.name} candidates", unit="scene",
                      disable=not progress):
        for g in scene_goals(scene, agent, task, cache):
            field = goal_field(scene, g, agent, task, cache)
            found = scene_candidates(scene, g, field, protocol,
                                     _pair_rng(seed, scene, g, protocol), agent.forward_step)
            for b, cands in found.items():
                pool.setdefault(b, {}).setdefault(g, {})[scene.name] = cands
    goal_used: dict[int, int] = {}
    scene_used: dict[str, int] = {}
    episodes: list[Episode] = []
    rng = np.random.default_rng([seed, zlib.crc32(protocol.name.encode())])
    for b, (_, _, n) in enumerate(bin_targets(protocol, count)):
        by_goal = pool.get(b, {})
        taken = 0
        while taken < n and any(by_goal.values()):
            for g in sorted(by_goal, key=lambda g: (goal_used.get(g, 0), g)):
                if taken >= n:
                    break
                if not by_goal[g]:
                    continue
                name = min(by_goal[g], key=lambda s: (scene_used.get(s, 0), zlib.crc32(
                    f"{s}\0{seed}".encode())))
                cand = by_goal[g][name].pop(0)
                if not by_goal[g][name]:
                    del by_goal[g][name]
                episodes.append(_episode(cand, split, protocol, scene_used.get(name, 0), rng))
                goal_used[g] = goal_used.get(g, 0) + 1
                scene_used[name] = scene_used.get(name, 0) + 1
                taken += 1
    # shuffled, so that the first n of a file are a representative subsample of it
    return [episodes[i] for i in rng.permutation(len(episodes))]


def _episode(c: Candidate, split: str, protocol: Protocol, k: int,
             rng: np.random.Generator) -> Episode:
    x, y = c.scene.cell_center(c.row, c.col)
    return Episode(episode_id=f"{c.scene.name}:{protocol.name}-{k:03d}", scene=c.scene.name,
                   source=c.scene.source, split=split, goal=c.goal,
                   start=(float(x), float(y), float(rng.uniform(-math.pi, math.pi))),
                   start_distance=c.distance, seed=int(rng.integers(2**31)))


# ---- file header --------------------------------------------------------------------------


#: header fields a file may lack, with the value files written before them were made for:
#: ``walkway_radius`` None is world version 1 (before the placement kept walkways).
_OPTIONAL_SETTINGS = {"walkway_radius": None}


def _settings(config: SSAGConfig) -> dict[str, Any]:
    a, t = config.env.agent, config.env.task
    return {"geodesic_version": GEODESIC_VERSION, "agent_radius": a.radius,
            "agent_height": a.height, "success_distance": t.success_distance,
            "walkway_radius": config.world.placement.walkway_radius}


def episode_set_meta(protocol: Protocol, split: str, sources: Sequence[str], seed: int,
                     episodes: Sequence[Episode], scenes: Iterable[Scene],
                     config: SSAGConfig, command: str) -> dict[str, Any]:
    """The header of an episode-set file (module docstring)."""
    used = {e.scene for e in episodes}
    hashes = {s.name: s.content_hash() for s in scenes if s.name in used}
    return {"protocol": protocol.name, "split": split, "sources": list(sources), "seed": seed,
            "count": len(episodes), **_settings(config), "scenes": dict(sorted(hashes.items())),
            "command": command}


def check_episode_set(meta: dict[str, Any], path: str, episodes: Sequence[Episode],
                      load_scene, config: SSAGConfig) -> None:
    """Refuse (:class:`EpisodeFileError` naming ``path`` and the field) an episode set whose
    header does not match these settings and scenes. ``load_scene(name)`` returns the scene the
    run would play (``KeyError`` if it has none of that name)."""
    where = f"episode file {path}"
    for key in ("protocol", "scenes", *_settings(config)):
        if key not in meta and key not in _OPTIONAL_SETTINGS:
            raise EpisodeFileError(f"{where}: field 'meta.{key}' is missing (not a standard "
                                   "episode set; write one with python -m common.world "
                                   "episode-set)")
    if meta["protocol"] not in PROTOCOLS:
        raise EpisodeFileError(f"{where}: field 'meta.protocol' {meta['protocol']!r} is not one "
                               f"of {sorted(PROTOCOLS)}")
    for key, value in _settings(config).items():
        made_for = meta.get(key, _OPTIONAL_SETTINGS.get(key))
        if made_for != value:
            raise EpisodeFileError(f"{where}: field 'meta.{key}' is {made_for!r} but this run "
                                   f"uses {value!r}; run with the file's setting (e.g. --set "
                                   f"world.placement.walkway_radius=null for a world-1 file) or "
                                   f"regenerate the file ({meta.get('command')})")
    hashes = meta["scenes"]
    if not isinstance(hashes, dict):
        raise EpisodeFileError(f"{where}: field 'meta.scenes' must be an object")
    for e in episodes:
        if e.scene not in hashes:
            raise EpisodeFileError(f"{where}: episode {e.episode_id}: scene {e.scene!r} is not "
                                   "in field 'meta.scenes'")
    for name, digest in hashes.items():
        try:
            scene = load_scene(name)
        except KeyError:
            raise EpisodeFileError(f"{where}: field 'meta.scenes.{name}': no such scene in this "
                                   "run's scene set (other --r2v-dir/--sources/--split?)") from None
        if scene.content_hash() != digest:
            raise EpisodeFileError(f"{where}: field 'meta.scenes.{name}': the scene's content "
                                   "hash differs from the file's (the scene-building code or its "
                                   f"source changed); regenerate the file ({meta.get('command')})")


def start_distance_summary(episodes: Sequence[Episode]) -> dict[str, float]:
    """The figures of :data:`SEMEXP_STATS` for an episode set."""
    d = np.array([e.start_distance for e in episodes], dtype=np.float64)
    if not d.size:
        return {}
    return {"mean": float(d.mean()), "median": float(np.median(d)),
            "p10": float(np.quantile(d, 0.1)), "p90": float(np.quantile(d, 0.9)),
            "min": float(d.min()), "max": float(d.max()),
            "share_under_3m": float((d < 3.0).mean()), "share_over_10m": float((d > 10.0).mean())}


def save_distribution_png(episodes: Sequence[Episode], path, title: str):
    """Histogram of the set's start distances against SemExp's Gibson val distribution
    (density of :data:`SEMEXP_START_CDF`), and the goal-category counts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from common.categories import GOAL_CLASSES

    d = np.array([e.start_distance for e in episodes], dtype=np.float64)
    edges = np.arange(1.0, max(17.0, float(d.max(initial=0)) + 1.0), 1.0)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    ax.hist(d, bins=edges, density=True, alpha=0.6, label=f"this set ({d.size} episodes)")
    share = [cdf_at(SEMEXP_START_CDF, hi) - cdf_at(SEMEXP_START_CDF, lo)
             for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    ax.step(edges[:-1], share, where="post", color="k", label="SemExp Gibson val (999)")
    ax.set_xlabel("geodesic start distance to the success region (m)")
    ax.set_ylabel("share per 1 m")
    ax.legend()
    counts = [sum(1 for e in episodes if e.goal == g) for g in range(len(GOAL_CLASSES))]
    bx.bar(range(len(GOAL_CLASSES)), counts)
    bx.set_xticks(range(len(GOAL_CLASSES)), GOAL_CLASSES, rotation=30, fontsize=8)
    bx.set_ylabel("episodes")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
