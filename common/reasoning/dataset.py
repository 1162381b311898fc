"""Data sets of room graphs with true room types, from partially explored scenes.

Generation (:func:`generate_graph_set`): episode ``k`` of a split resets an
:class:`~common.world.sim.env.ObjectNavEnv` of that split (default noise: actuation, odometry and
detector) with seed ``(seed, k)``, drives it for ``ReasoningDatasetConfig.episode_steps`` steps
with the privileged :class:`~common.reasoning.driver.WaypointFollower` (through the
benchmark's episode loop, :class:`~common.agents.harness.EpisodeRun`), feeds every observation
to :class:`~common.ssag.perception.SSAGPerception`, and keeps the room graph at every
``snapshot_every``-th graph update (one per 25 steps by default), with the per-node truth of
:func:`~common.reasoning.labels.node_truth`. Graphs with no node are skipped. Episodes run in
``workers`` spawned processes (one env each) behind a tqdm bar. Episode ``k`` depends on
``(seed, k)`` only, except that an env skips scenes it has already found unusable (rejected, no
valid goal), which depends on what that worker ran before.

Storage (:class:`GraphSet`, ``.npz``, loaded with ``allow_pickle=False``): node arrays
concatenated over graphs (``x`` (N, 31), ``y`` (N,) label or −1, ``observed`` (N,) observed
fraction of the true room, ``room`` (N,) true ``Room.id``), edge arrays with per-graph node
indices (``edge_index`` (2, E), ``edge_attr`` (E, 8)), offsets ``node_ptr`` / ``edge_ptr``
(G + 1,), per graph ``scene`` (str), ``episode`` and ``step``, and ``meta`` (a JSON string:
split, seed, config). :func:`cached_graph_set` keys files by a hash of everything that shapes
them.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from common.agents.harness import EpisodeHooks, EpisodeRun
from common.config import SSAGConfig
from common.ssag.edge_features import EDGE_DIM
from common.ssag.node_features import NODE_DIM
from common.world.task.episodes import Episode

#: Bump when anything that changes stored graph sets changes (driver, labels, layout).
#: 2: a seeded reset's episode no longer depends on the env's history, so "episode k depends
#: only on (seed, k)" holds across workers (files of 1 may hold other episodes).
DATASET_VERSION = 2

SPLITS = ("train", "val", "test")

__all__ = ["DATASET_VERSION", "DatasetError", "GraphSet", "cached_graph_set",
           "generate_graph_set", "run_episode"]


class DatasetError(ValueError):
    """A graph-set file that cannot be read or fails its checks."""


_NODE = ("x", "y", "observed", "room")
_EDGE = ("edge_index", "edge_attr")
_GRAPH = ("scene", "episode", "step")


@dataclass(frozen=True)
class GraphSet:
    """Room graphs with per-node truth (module docstring for the fields)."""

    x: np.ndarray
    y: np.ndarray
    observed: np.ndarray
    room: np.ndarray
    edge_index: np.ndarray
    edge_attr: np.ndarray
    node_ptr: np.ndarray
    edge_ptr: np.ndarray
    scene: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    meta: str = "{}"

    def __post_init__(self) -> None:
        g = len(self.node_ptr) - 1
        n = int(self.node_ptr[-1]) if g >= 0 else -1
        e = int(self.edge_ptr[-1]) if len(self.edge_ptr) else -1
        checks = {
            "x": (n, NODE_DIM), "y": (n,), "observed": (n,), "room": (n,),
            "edge_index": (2, e), "edge_attr": (e, EDGE_DIM), "edge_ptr": (g + 1,),
            "scene": (g,), "episode": (g,), "step": (g,),
        }
        if g < 0:
            raise DatasetError("node_ptr must hold at least one offset (0)")
        for name, shape in checks.items():
            got = getattr(self, name).shape
            if got != shape:
                raise DatasetError(f"graph set: {name} has shape {got}, expected {shape}")
        for ptr in ("node_ptr", "edge_ptr"):
            p = getattr(self, ptr)
            if p[0] != 0 or (np.diff(p) < 0).any():
                raise DatasetError(f"graph set: {ptr} must start at 0 and not decrease")
        for k in range(g):
            ei = self.edge_index[:, self.edge_ptr[k]:self.edge_ptr[k + 1]]
            if ei.size and (ei.min() < 0 or ei.max() >= self.node_ptr[k + 1] - self.node_ptr[k]):
                raise DatasetError(f"graph set: graph {k} has edges to nodes outside it")

    @property
    def num_graphs(self) -> int:
        return len(self.node_ptr) - 1

    @property
    def num_nodes(self) -> int:
        return int(self.node_ptr[-1])

    def graph(self, k: int) -> dict[str, np.ndarray]:
        """The arrays of graph ``k`` (node and edge arrays sliced, local node indices)."""
        a, b = int(self.node_ptr[k]), int(self.node_ptr[k + 1])
        c, d = int(self.edge_ptr[k]), int(self.edge_ptr[k + 1])
        out = {name: getattr(self, name)[a:b] for name in _NODE}
        out["edge_index"] = self.edge_index[:, c:d]
        out["edge_attr"] = self.edge_attr[c:d]
        return out

    def to_pyg(self) -> list:
        """One ``torch_geometric.data.Data`` per graph: ``x``, ``edge_index``, ``edge_attr``,
        ``y`` (−1 = ignore), ``observed``."""
        import torch
        from torch_geometric.data import Data

        out = []
        for k in range(self.num_graphs):
            g = self.graph(k)
            out.append(Data(
                x=torch.from_numpy(np.ascontiguousarray(g["x"], np.float32)),
                edge_index=torch.from_numpy(np.ascontiguousarray(g["edge_index"], np.int64)),
                edge_attr=torch.from_numpy(np.ascontiguousarray(g["edge_attr"], np.float32)),
                y=torch.from_numpy(np.ascontiguousarray(g["y"], np.int64)),
                observed=torch.from_numpy(np.ascontiguousarray(g["observed"], np.float32)),
                num_nodes=len(g["y"]),
            ))
        return out

    @classmethod
    def concat(cls, parts: list[dict[str, np.ndarray]], meta: str = "{}") -> GraphSet:
        """A set from per-graph dicts (keys of :meth:`graph` plus ``scene``, ``episode``,
        ``step``)."""
        nn_ = [len(p["y"]) for p in parts]
        ne = [p["edge_index"].shape[1] for p in parts]

        def cat(name: str, width: tuple[int, ...], dtype) -> np.ndarray:
            if not parts:
                return np.zeros((0, *width), dtype)
            return np.concatenate([np.asarray(p[name], dtype) for p in parts]).reshape(-1, *width)

        ei = (np.concatenate([p["edge_index"] for p in parts], axis=1).astype(np.int64)
              if parts else np.zeros((2, 0), np.int64))
        return cls(
            x=cat("x", (NODE_DIM,), np.float32), y=cat("y", (), np.int64),
            observed=cat("observed", (), np.float32), room=cat("room", (), np.int64),
            edge_index=ei, edge_attr=cat("edge_attr", (EDGE_DIM,), np.float32),
            node_ptr=np.concatenate([[0], np.cumsum(nn_)]).astype(np.int64),
            edge_ptr=np.concatenate([[0], np.cumsum(ne)]).astype(np.int64),
            scene=np.array([str(p["scene"]) for p in parts], dtype=np.str_).reshape(-1),
            episode=np.array([int(p["episode"]) for p in parts], np.int64),
            step=np.array([int(p["step"]) for p in parts], np.int64), meta=meta,
        )

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write atomically as compressed ``.npz`` (no pickled objects)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self, name) for name in (*_NODE, *_EDGE, "node_ptr",
                                                         "edge_ptr", *_GRAPH)}
        arrays["meta"] = np.array(self.meta)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:  # a file object: numpy adds no ".npz" suffix
                np.savez_compressed(f, **arrays)
            os.chmod(tmp, 0o644)  # mkstemp makes 0600
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GraphSet:
        """Read a file written by :meth:`save`; :class:`DatasetError` on any problem."""
        path = Path(path)
        names = (*_NODE, *_EDGE, "node_ptr", "edge_ptr", *_GRAPH)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [n for n in (*names, "meta") if n not in z.files]
                if missing:
                    raise DatasetError(f"graph set {path}: missing arrays {missing}")
                arrays = {n: z[n] for n in names}
                meta = str(z["meta"])
        except DatasetError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
            raise DatasetError(f"graph set {path} cannot be read: {e}") from None
        try:
            return cls(**arrays, meta=meta)
        except DatasetError as e:
            raise DatasetError(f"graph set {path}: {e}") from None


# ---- generation -------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _worker_init(config_json: str, split: str) -> None:
    import torch

    torch.set_num_threads(1)
    config = SSAGConfig.model_validate_json(config_json)
    _WORKER.clear()
    _WORKER.update(_make_runner(config, split))


def _make_runner(config: SSAGConfig, split: str) -> dict[str, Any]:
    from common.ssag.cooccurrence import load_cooccurrence
    from common.ssag.perception import SSAGPerception
    from common.world.sim.env import ObjectNavEnv

    env = ObjectNavEnv(config, split=split)
    perception = SSAGPerception(config.perception, config.env.sensor,
                                load_cooccurrence().matrix)
    return {"config": config, "env": env, "perception": perception}


class _Snapshots(EpisodeHooks):
    """The data collector's part of the episode loop: every observation goes to the perception
    stage, and every ``snapshot_every``-th graph update is kept with its per-node truth."""

    def __init__(self, perception, config: SSAGConfig, k: int) -> None:
        self.perception, self.config, self.k = perception, config, k
        self.out: list[dict[str, Any]] = []
        self.updates = 0

    def begin(self, run: EpisodeRun) -> None:
        from common.mapping.frames import map_from_world
        from common.world.sim.noise import Pose

        super().begin(run)
        self.perception.reset(run.obs)
        m = self.config.perception.mapping
        self.frame = map_from_world(Pose(*run.episode.start), m.map_size_cells, m.resolution)

    def stepped(self, run: EpisodeRun) -> None:
        from common.reasoning.labels import node_truth

        per, dcfg = self.perception, self.config.reasoning.dataset
        if not per.step(run.obs):
            return
        self.updates += 1
        g = per.graph
        if self.updates % dcfg.snapshot_every == 0 and g.num_nodes:
            scene = run.env.scene
            truth = node_truth(g, per.map.grid, scene, self.frame, dcfg.min_room_share)
            self.out.append({
                "x": g.node_features.copy(), "edge_index": g.edge_index.copy(),
                "edge_attr": g.edge_features.copy(), "y": truth.label,
                "observed": truth.observed, "room": truth.room,
                "scene": scene.name, "episode": self.k, "step": run.steps,
            })


def run_episode(env, perception, config: SSAGConfig, seed: int, k: int,
                episode: Episode | None = None) -> list[dict[str, Any]]:
    """One data-generation episode (module docstring): the graph snapshots with truth. The
    episode is the env's next (or ``episode``), reset with a seed drawn from ``(seed, k)``;
    the privileged :class:`~common.reasoning.driver.WaypointAgent` drives it through the
    benchmark's episode loop for at most ``episode_steps`` steps."""
    from common.reasoning.driver import WaypointAgent

    driver = WaypointAgent(config.env.agent, config.reasoning.dataset,
                           np.random.default_rng([seed, k, 1]))
    hooks = _Snapshots(perception, config, k)
    run = EpisodeRun(env, driver, episode, keep_trajectory=False, hooks=hooks,
                     seed=int(np.random.SeedSequence([seed, k]).generate_state(1)[0]))
    while run.steps < config.reasoning.dataset.episode_steps and not run.step():
        pass
    return hooks.out


def _worker_episode(args: tuple[int, int]) -> list[dict[str, Any]]:
    seed, k = args
    w = _WORKER
    return run_episode(w["env"], w["perception"], w["config"], seed, k)


def generate_graph_set(config: SSAGConfig, split: str, episodes: int, seed: int = 0,
                       workers: int | None = None, progress: bool = True,
                       first: int = 0) -> GraphSet:
    """Run data-generation episodes ``first .. first + episodes - 1`` of ``split`` (module
    docstring); episode ``k`` depends only on ``(seed, k)``."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if episodes < 1 or first < 0:
        raise ValueError(f"episodes must be >= 1 and first >= 0, got {episodes}, {first}")
    workers = config.reasoning.dataset.workers if workers is None else workers
    jobs = [(seed, k) for k in range(first, first + episodes)]
    parts: list[dict[str, Any]] = []
    bar = tqdm(total=episodes, desc=f"graphs[{split} {first}-{first + episodes - 1}]",
               unit="ep", disable=not progress)
    if workers <= 1:
        runner = _make_runner(config, split)
        for s, k in jobs:
            parts.extend(run_episode(runner["env"], runner["perception"], config, s, k))
            bar.update(1)
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn"),
                                 initializer=_worker_init,
                                 initargs=(config.model_dump_json(), split)) as pool:
            for res in pool.map(_worker_episode, jobs):
                parts.extend(res)
                bar.update(1)
    bar.close()
    meta = json.dumps({"split": split, "first": first, "episodes": episodes, "seed": seed,
                       "version": DATASET_VERSION})
    return GraphSet.concat(parts, meta=meta)


def graph_set_key(config: SSAGConfig, split: str, seed: int) -> str:
    """Hash of everything that shapes generated episodes (not how many are generated)."""
    h = hashlib.sha256()
    exclude = {"workers", "train_episodes", "val_episodes"}
    for part in (str(DATASET_VERSION), split, str(seed),
                 config.world.model_dump_json(), config.env.model_dump_json(),
                 config.perception.model_dump_json(),
                 config.reasoning.dataset.model_dump_json(exclude=exclude)):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:16]


#: Episodes per cache file: a larger set reuses the files of a smaller one.
CHUNK_EPISODES = 40


def cached_graph_set(config: SSAGConfig, split: str, episodes: int, seed: int = 0,
                     cache_dir: str | os.PathLike[str] | None = None,
                     workers: int | None = None, progress: bool = True) -> GraphSet:
    """Episodes ``0 .. episodes - 1`` of :func:`generate_graph_set`, in chunks of
    :data:`CHUNK_EPISODES` read from / written to
    ``<cache_dir>/reasoning/<split>-s<seed>-e<first>-<last>-<key>.npz`` (default cache dir:
    ``WorldConfig.cache_dir``); an unreadable chunk is regenerated."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    root = Path(cache_dir) if cache_dir is not None else config.world.cache_dir
    key = graph_set_key(config, split, seed)
    chunks: list[GraphSet] = []
    for first in range(0, episodes, CHUNK_EPISODES):
        n = min(CHUNK_EPISODES, episodes - first)
        path = root / "reasoning" / f"{split}-s{seed}-e{first}-{first + n - 1}-{key}.npz"
        gs = None
        if path.exists():
            try:
                gs = GraphSet.load(path)
            except DatasetError as e:
                tqdm.write(f"regenerating: {e}")
        if gs is None:
            gs = generate_graph_set(config, split, n, seed, workers, progress, first=first)
            gs.save(path)
        chunks.append(gs)
    meta = json.dumps({"split": split, "episodes": episodes, "seed": seed,
                       "version": DATASET_VERSION})
    return chunks[0] if len(chunks) == 1 else GraphSet.concat(
        [dict(c.graph(k), scene=c.scene[k], episode=c.episode[k], step=c.step[k])
         for c in chunks for k in range(c.num_graphs)], meta=meta)
