"""Decision states with privileged labels, for the warm start of π_θ (:mod:`.pretrain`).

Collection (:func:`collect_episode`): episode ``k`` resets an :class:`~common.world.sim.env.
ObjectNavEnv` of the TRAIN split (default noise) with seed ``(seed, k)`` and plays it to the end
with the ``ssag-ppo`` agent itself (:class:`~common.agents.policy_agent.PolicyAgent`, greedy):
in round 0 with a UNIFORM π_θ (actor weights zero, graph stream = the configured reasoner),
which is the ``ssag`` agent's PoE (``ssag-prior``'s with ``policy.use_graph_stream=false``,
Table 2's "w/o GAT"); in DAgger round ``r > 0`` with the policy trained on the rounds
before (so the states are the ones the learner visits). With ``driver="potential"`` the
``ssag-potential`` agent drives instead (:class:`~common.agents.potential_agent.
PotentialAgent` with the goal-distance network of the weights file: the DAgger rounds of
:mod:`common.potential`), and its decisions are the states. Every policy decision is a state: one
per graph rebuild (every ``graph_interval`` = 25 steps) while the goal is not on the map,
whatever the driving agent then does, i.e. exactly the states ``ssag-ppo`` decides in, in
order, so the GRU is trained on the sequences it sees. Between decisions, every
``PretrainConfig.state_every`` steps while no goal is on the map, an EXTRA state
(``decision`` false) records what the policy would decide there (the same input, PoE
experts and labels; the agent's own behaviour is unchanged, :meth:`~common.agents.modular.
ModularAgent.poe_selection_now`): about five times the states of an episode for 1.4× its
collection time. Each state keeps the policy input
(:class:`~common.policy.observation.PolicyObservation`), the PoE experts' log weight
``log w`` (Eq. 11, unmasked), the selectable blocks, the agent's map cell and the true
distances of every block (:func:`common.policy.labels.block_distances`).

Storage (:class:`DecisionSet`, compressed ``.npz``, ``allow_pickle=False``): per state
``maps`` uint8 (N, C, K, K), ``goal``, ``pose``, ``cell``, ``selectable`` (N, G²) bool,
``log_w``, ``d_agent``, ``d_goal`` (N, G²) float16 (inf kept), ``episode``, ``step``, ``scene``,
``decision`` (N,) bool; with ``PretrainConfig.all_goal_labels`` also ``d_goal_all`` (N, 6, G²)
float16, every goal category's ``d_goal`` (the episode's own row is ``d_goal``; NaN for a
category the scene lacks; None in sets collected without it);
graphs as concatenated node / edge arrays with offsets; ``meta`` JSON (version, grid, map
shape, key). :func:`cached_decision_set` writes chunks of ``chunk_episodes`` episodes under
``<cache_dir>/policy/`` named by a hash of everything that shapes them (config, reasoner and
driving-policy weights), so an interrupted build resumes at the first missing chunk, and a file
of another version, another grid or a truncated one is refused naming it
(:class:`PretrainDataError`; the cache regenerates such a chunk).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from common.agents.harness import EpisodeHooks, EpisodeRun
from common.categories import NUM_GOAL_CLASSES
from common.config import SSAGConfig
from common.ssag.edge_features import EDGE_DIM
from common.ssag.node_features import NODE_DIM

#: Bump when anything that changes stored decision sets changes (collection, labels, layout).
#: 3: the sampled episode of a seeded reset no longer depends on the env's history (the files
#: of 2 hold other episodes for the same (seed, k) wherever a worker had met an unusable scene).
DATA_VERSION = 3

#: The agents that can drive a collection: ``ssag-ppo`` (a policy file or the uniform π_θ)
#: and ``ssag-potential`` (a goal-distance network file).
DRIVERS = ("policy", "potential")

__all__ = ["DATA_VERSION", "DRIVERS", "DecisionSet", "PretrainDataError", "cached_decision_set",
           "collect_episode", "data_key", "seeded_decision_states"]


class PretrainDataError(ValueError):
    """A decision-set file that cannot be read or does not fit; the message names it."""


_STATE = ("maps", "goal", "pose", "cell", "selectable", "log_w", "d_agent", "d_goal",
          "episode", "step", "scene", "decision")
_GRAPH = ("x", "edge_index", "edge_attr", "node_ptr", "edge_ptr")


@dataclass(frozen=True, eq=False)
class DecisionSet:
    """Decision states with labels (module docstring for the fields)."""

    maps: np.ndarray
    goal: np.ndarray
    pose: np.ndarray
    cell: np.ndarray
    selectable: np.ndarray
    log_w: np.ndarray
    d_agent: np.ndarray
    d_goal: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    scene: np.ndarray
    decision: np.ndarray
    x: np.ndarray
    edge_index: np.ndarray
    edge_attr: np.ndarray
    node_ptr: np.ndarray
    edge_ptr: np.ndarray
    meta: str = "{}"
    d_goal_all: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.goal)
        if self.maps.ndim != 4 or self.maps.dtype != np.uint8 or len(self.maps) != n:
            raise PretrainDataError(f"maps: expected uint8 (N={n}, C, K, K), got "
                                    f"{self.maps.dtype} {self.maps.shape}")
        a = self.selectable.shape[1] if self.selectable.ndim == 2 else -1
        nodes = int(self.node_ptr[-1]) if len(self.node_ptr) else -1
        edges = int(self.edge_ptr[-1]) if len(self.edge_ptr) else -1
        checks = {"pose": (n, 4), "cell": (n, 2), "selectable": (n, a), "log_w": (n, a),
                  "d_agent": (n, a), "d_goal": (n, a), "episode": (n,), "step": (n,),
                  "scene": (n,), "decision": (n,), "x": (nodes, NODE_DIM), "edge_index": (2, edges),
                  "edge_attr": (edges, EDGE_DIM), "node_ptr": (n + 1,), "edge_ptr": (n + 1,)}
        for name, shape in checks.items():
            got = getattr(self, name).shape
            if got != shape:
                raise PretrainDataError(f"{name} has shape {got}, expected {shape}")
        for ptr in ("node_ptr", "edge_ptr"):
            p = getattr(self, ptr)
            if p[0] != 0 or (np.diff(p) < 0).any():
                raise PretrainDataError(f"{ptr} must start at 0 and not decrease")
        if self.d_goal_all is not None and self.d_goal_all.shape != (n, NUM_GOAL_CLASSES, a):
            raise PretrainDataError(f"d_goal_all has shape {self.d_goal_all.shape}, expected "
                                    f"{(n, NUM_GOAL_CLASSES, a)}")

    @property
    def size(self) -> int:
        return len(self.goal)

    @property
    def grid_size(self) -> int:
        return int(round(self.selectable.shape[1] ** 0.5))

    def graph(self, i: int) -> dict[str, np.ndarray]:
        a, b = int(self.node_ptr[i]), int(self.node_ptr[i + 1])
        c, d = int(self.edge_ptr[i]), int(self.edge_ptr[i + 1])
        return {"x": self.x[a:b], "edge_index": self.edge_index[:, c:d],
                "edge_attr": self.edge_attr[c:d]}

    def sequences(self) -> list[np.ndarray]:
        """State indices per episode, in step order (episodes in first-seen order)."""
        order: dict[int, list[int]] = {}
        for i, e in enumerate(self.episode.tolist()):
            order.setdefault(int(e), []).append(i)
        return [np.array(sorted(v, key=lambda i: int(self.step[i])), dtype=np.int64)
                for v in order.values()]

    @classmethod
    def concat(cls, parts: list[dict[str, Any]], meta: str = "{}",
               map_shape: tuple[int, ...] | None = None,
               grid: int | None = None) -> DecisionSet:
        """A set from per-state dicts (keys of the fields; ``x``, ``edge_index`` (local
        node indices), ``edge_attr`` per state); no dicts give an empty set of ``map_shape``
        and ``grid``."""
        if not parts:
            if map_shape is None or grid is None:
                raise PretrainDataError("no decision states to store")
            return cls._empty(map_shape, grid, meta)
        nn_ = [len(p["x"]) for p in parts]
        ne = [p["edge_index"].shape[1] for p in parts]

        def stack(name: str, dtype) -> np.ndarray:
            return np.stack([np.asarray(p[name], dtype) for p in parts])

        return cls(
            maps=stack("maps", np.uint8), goal=stack("goal", np.int64),
            pose=stack("pose", np.float32), cell=stack("cell", np.int64),
            selectable=stack("selectable", bool), log_w=stack("log_w", np.float16),
            d_agent=stack("d_agent", np.float16), d_goal=stack("d_goal", np.float16),
            episode=stack("episode", np.int64), step=stack("step", np.int64),
            scene=np.array([str(p["scene"]) for p in parts], dtype=np.str_),
            decision=stack("decision", bool),
            x=np.concatenate([np.asarray(p["x"], np.float32).reshape(-1, NODE_DIM)
                              for p in parts]),
            edge_index=np.concatenate([np.asarray(p["edge_index"], np.int64).reshape(2, -1)
                                       for p in parts], axis=1),
            edge_attr=np.concatenate([np.asarray(p["edge_attr"], np.float32).reshape(-1, EDGE_DIM)
                                      for p in parts]),
            node_ptr=np.concatenate([[0], np.cumsum(nn_)]).astype(np.int64),
            edge_ptr=np.concatenate([[0], np.cumsum(ne)]).astype(np.int64), meta=meta,
            d_goal_all=_all_goal_labels(parts))

    @classmethod
    def _empty(cls, map_shape: tuple[int, ...], grid: int, meta: str) -> DecisionSet:
        a = grid * grid
        z = np.zeros
        return cls(maps=z((0, *map_shape), np.uint8), goal=z(0, np.int64),
                   pose=z((0, 4), np.float32), cell=z((0, 2), np.int64),
                   selectable=z((0, a), bool), log_w=z((0, a), np.float16),
                   d_agent=z((0, a), np.float16), d_goal=z((0, a), np.float16),
                   episode=z(0, np.int64), step=z(0, np.int64), scene=np.array([], np.str_),
                   decision=z(0, bool),
                   x=z((0, NODE_DIM), np.float32), edge_index=z((2, 0), np.int64),
                   edge_attr=z((0, EDGE_DIM), np.float32), node_ptr=z(1, np.int64),
                   edge_ptr=z(1, np.int64), meta=meta)

    @classmethod
    def join(cls, sets: list[DecisionSet], meta: str = "{}",
             maps_file: str | os.PathLike[str] | None = None) -> DecisionSet:
        """The states of ``sets`` one after the other. With ``maps_file`` the joined maps (by
        far the largest array) are written to that ``.npy`` file and read back memory-mapped,
        read-only, so that a set larger than the memory can be trained on (the page cache
        holds what fits); an existing file is replaced."""
        if not sets:
            raise PretrainDataError("no decision sets to join")
        arrays: dict[str, np.ndarray] = {}
        for name in (*_STATE, "x", "edge_attr"):
            if name == "maps" and maps_file is not None:
                arrays[name] = _maps_on_disk([s.maps for s in sets], Path(maps_file))
                continue
            arrays[name] = np.concatenate([getattr(s, name) for s in sets])
        arrays["edge_index"] = np.concatenate([s.edge_index for s in sets], axis=1)
        for ptr in ("node_ptr", "edge_ptr"):
            offs = np.cumsum([0] + [int(getattr(s, ptr)[-1]) for s in sets[:-1]])
            arrays[ptr] = np.concatenate([[0]] + [getattr(s, ptr)[1:] + o
                                                  for s, o in zip(sets, offs, strict=True)])
        if any(s.d_goal_all is not None for s in sets):  # unlabelled states: NaN (no label)
            a = sets[0].selectable.shape[1]
            arrays["d_goal_all"] = np.concatenate([
                s.d_goal_all if s.d_goal_all is not None
                else np.full((s.size, NUM_GOAL_CLASSES, a), np.nan, np.float16) for s in sets])
        return cls(**arrays, meta=meta)

    def renumbered(self, offset: int) -> DecisionSet:
        """The same states with ``offset`` added to every episode id (so that sets collected
        with different seeds, whose ids both start at 0, stay apart when joined)."""
        return replace(self, episode=self.episode + np.int64(offset))

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write atomically as compressed ``.npz`` (no pickled objects)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self, name) for name in (*_STATE, *_GRAPH)}
        if self.d_goal_all is not None:
            arrays["d_goal_all"] = self.d_goal_all
        arrays["meta"] = np.array(self.meta)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez_compressed(f, **arrays)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)

    @classmethod
    def load(cls, path: str | os.PathLike[str], grid_size: int | None = None,
             map_shape: tuple[int, int, int] | None = None) -> DecisionSet:
        """Read :meth:`save`'s file; refuse (:class:`PretrainDataError` naming the file) one
        that is unreadable or truncated, of another :data:`DATA_VERSION`, or (when given) of
        another goal grid size or map shape."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [n for n in (*_STATE, *_GRAPH, "meta") if n not in z.files]
                if missing:
                    raise PretrainDataError(f"decision set {path}: missing arrays {missing}")
                meta = json.loads(str(z["meta"]))
                if meta.get("version") != DATA_VERSION:
                    raise PretrainDataError(
                        f"decision set {path}: version {meta.get('version')!r}, expected "
                        f"{DATA_VERSION} (written by another code version)")
                arrays = {n: z[n] for n in (*_STATE, *_GRAPH)}
                if "d_goal_all" in z.files:
                    arrays["d_goal_all"] = z["d_goal_all"]
        except PretrainDataError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as e:
            raise PretrainDataError(f"decision set {path} cannot be read (truncated or not "
                                    f"a decision set): {e}") from None
        try:
            ds = cls(**arrays, meta=json.dumps(meta))
        except PretrainDataError as e:
            raise PretrainDataError(f"decision set {path}: {e}") from None
        if grid_size is not None and ds.grid_size != grid_size:
            raise PretrainDataError(f"decision set {path}: goal grid {ds.grid_size}, expected "
                                    f"{grid_size} (goals.goal_grid_size)")
        if map_shape is not None and tuple(ds.maps.shape[1:]) != tuple(map_shape):
            raise PretrainDataError(f"decision set {path}: maps {tuple(ds.maps.shape[1:])}, "
                                    f"expected {tuple(map_shape)} (policy map settings)")
        return ds


def _all_goal_labels(parts: list[dict[str, Any]]) -> np.ndarray | None:
    """The stacked ``d_goal_all`` of per-state dicts: all or none of them must have it."""
    have = ["d_goal_all" in p for p in parts]
    if not any(have):
        return None
    if not all(have):
        raise PretrainDataError("d_goal_all: some decision states have it and some not")
    return np.stack([np.asarray(p["d_goal_all"], np.float16) for p in parts])


# ---- collection -------------------------------------------------------------------------------


class _DecisionStates(EpisodeHooks):
    """The collector's part of the episode loop: each policy decision's state is kept with its
    labels, the true geodesics from the agent and the goal (module docstring)."""

    def __init__(self, config: SSAGConfig, k: int) -> None:
        self.config, self.k = config, k
        self.poe_only = config.policy.model_copy(update={"use_poe": True,
                                                         "mask_unselectable": False})
        self.out: list[dict[str, Any]] = []

    def begin(self, run: EpisodeRun) -> None:
        from common.mapping.frames import map_from_world
        from common.world.sim.noise import Pose

        super().begin(run)
        m = self.config.perception.mapping
        self.frame = map_from_world(Pose(*run.episode.start), m.map_size_cells, m.resolution)
        self.to_success: list[np.ndarray | None] = []
        if self.config.policy.pretrain.all_goal_labels:
            from common.policy.labels import snapped_to_success

            snap = self.config.policy.pretrain.snap
            for c in range(NUM_GOAL_CLASSES):
                f = run.env.goal_field_of(c)  # a category absent from the scene: no labels
                self.to_success.append(snapped_to_success(f, snap)
                                       if f.success_region.any() else None)

    def act(self, run: EpisodeRun):
        from common.policy.observation import observation_from_perception

        agent, config = run.agent, self.config
        agent.last_decision = None
        true_xy = run.info["pose"][:2]
        action = super().act(run)
        d = agent.last_decision
        every = config.policy.pretrain.state_every
        if d is not None:
            self._keep(run, d.obs, d.selection, d.retired, true_xy, decision=True)
        elif every and agent.searching and run.steps % every == 0:
            # what the policy would decide if it decided here (not an agent decision: the
            # agent's behaviour is the same with or without these states)
            sel = agent.poe_selection_now()
            obs = observation_from_perception(agent.perception, agent.goal, config.policy)
            self._keep(run, obs, sel, agent._retired_explored(), true_xy, decision=False)
        return action

    def _keep(self, run: EpisodeRun, obs, selection, retired, true_xy, decision: bool) -> None:
        from common.policy.actions import expert_log_prior
        from common.policy.labels import block_cells, block_distances

        per, config = run.agent.perception, self.config
        cells = block_cells(per.map.grid, selection, per.map.pose, per.resolution,
                            config.goals, retired)
        da, dg = block_distances(cells, self.frame, run.env.goal_field, true_xy,
                                 config.policy.pretrain.snap)
        g = obs.graph
        row, col = per.map.agent_cell
        extra = {}
        if self.to_success:
            from common.policy.labels import cell_values

            present = [c for c, f in enumerate(self.to_success) if f is not None]
            d_all = np.full((NUM_GOAL_CLASSES, len(cells)), np.nan, np.float32)
            d_all[present] = cell_values(cells, self.frame,
                                         [self.to_success[c] for c in present],
                                         run.env.goal_field.resolution)
            extra["d_goal_all"] = d_all
        self.out.append({**extra,
            "maps": obs.maps, "goal": obs.goal, "pose": obs.pose,
            "cell": (row, col), "selectable": selection.selectable.ravel(),
            "log_w": expert_log_prior(selection, config.goals.eps, self.poe_only),
            "d_agent": da, "d_goal": dg, "episode": self.k, "step": run.steps,
            "scene": run.env.scene.name, "decision": decision, "x": g.x.numpy(),
            "edge_index": g.edge_index.numpy(), "edge_attr": g.edge_attr.numpy(),
        })


def collect_episode(env, agent, config: SSAGConfig, seed: int, k: int) -> list[dict[str, Any]]:
    """Play episode ``k`` with ``agent`` (a greedy PolicyAgent, or a PotentialAgent recording
    its decisions) through the benchmark's episode loop and return its decision states with
    labels (module docstring)."""
    hooks = _DecisionStates(config, k)
    run = EpisodeRun(env, agent, keep_trajectory=False, hooks=hooks,
                     seed=int(np.random.SeedSequence([seed, k]).generate_state(1)[0]))
    while not run.step():
        pass
    return hooks.out


def driver_network(config: SSAGConfig, weights: str | None):
    """The collecting agent's network: the configured reasoner (``reasoning.checkpoint``,
    default the packaged one) as graph stream, or none with ``policy.use_graph_stream=false``
    (the PoE's room types are then the heuristic prior: Table 2's "w/o GAT"), and a uniform
    π_θ (actor zero) when ``weights`` is None, else the policy file ``weights``."""
    import torch

    from common.policy.network import PolicyNetwork
    from common.policy.ppo import load_policy
    from common.reasoning import load_reasoner

    cfg = config.policy.model_copy(update={"use_poe": True})
    net = PolicyNetwork(cfg, config.reasoning, config.goals.goal_grid_size)
    if weights is None:
        if net.gat is not None:
            net.gat.load_state_dict(load_reasoner(config.reasoning.checkpoint).state_dict())
        with torch.no_grad():
            net.actor.weight.zero_()
            net.actor.bias.zero_()
    else:
        load_policy(weights, net, expert_pooling=config.policy.expert_pooling)
    net.eval()
    return net


_WORKER: dict[str, Any] = {}


def driving_agent(config: SSAGConfig, weights: str | None, driver: str = "policy"):
    """The collecting agent (:data:`DRIVERS`): a greedy ``ssag-ppo`` on
    :func:`driver_network`, or ``ssag-potential`` on the goal-distance network file
    ``weights`` recording its decisions."""
    from common.agents.policy_agent import PolicyAgent
    from common.ssag.cooccurrence import load_cooccurrence

    if driver == "policy":
        return PolicyAgent(config, load_cooccurrence(), network=driver_network(config, weights),
                           sample=False)
    if driver != "potential":
        raise ValueError(f"driver: unknown {driver!r}; expected one of {DRIVERS}")
    if weights is None:
        raise ValueError("driver 'potential' needs a goal-distance network file")
    from common.agents.potential_agent import PotentialAgent
    from common.agents.room_types import GATRoomTypes
    from common.potential.checkpoint import load_potential

    net = load_potential(weights, config.goals.goal_grid_size)
    return PotentialAgent(config, load_cooccurrence(), "poe", GATRoomTypes.from_config(config),
                          network=net, record_decisions=True)


def _make_runner(config: SSAGConfig, weights: str | None,
                 driver: str = "policy") -> dict[str, Any]:
    from common.compute_threads import limit_compute_threads
    from common.world.sim.env import ObjectNavEnv

    limit_compute_threads(1)
    cfg = config.model_copy(update={"policy": config.policy.model_copy(
        update={"use_poe": True})})
    env = ObjectNavEnv(cfg, split="train")
    return {"config": cfg, "env": env, "agent": driving_agent(cfg, weights, driver)}


def _worker_init(config_json: str, weights: str | None, driver: str) -> None:
    _WORKER.clear()
    _WORKER.update(_make_runner(SSAGConfig.model_validate_json(config_json), weights, driver))


def _worker_episode(args: tuple[int, int]) -> list[dict[str, Any]]:
    seed, k = args
    w = _WORKER
    w["agent"].seed = k
    return collect_episode(w["env"], w["agent"], w["config"], seed, k)


def _file_digest(path: str | os.PathLike[str]) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def data_key(config: SSAGConfig, seed: int, weights: str | None,
             driver: str = "policy") -> str:
    """Hash of everything that shapes collected states (not how many are collected)."""
    from common.reasoning.checkpoint import reasoner_digest

    h = hashlib.sha256()
    # what the policy input and decision schedule are made of (the driving network itself is
    # the packaged reasoner + a uniform actor, or the weights file hashed below)
    # and the driver's PoE pooling (expert_pooling, not goals.pooling: a PolicyAgent drives)
    pol = config.policy.model_dump_json(include={"map_input_size", "local_view", "local_crop",
                                                 "mask_unselectable", "decide_at_interval",
                                                 "expert_pooling"})
    for part in (str(DATA_VERSION), str(seed), config.world.model_dump_json(),
                 config.env.model_dump_json(), config.perception.model_dump_json(),
                 config.goals.model_dump_json(), config.planning.model_dump_json(),
                 config.reasoning.model_dump_json(exclude={"dataset", "training"}), pol,
                 str(config.policy.pretrain.snap), str(config.policy.pretrain.state_every),
                 reasoner_digest(config.reasoning.checkpoint),
                 _file_digest(weights) if weights else "uniform"):
        h.update(part.encode())
        h.update(b"\0")
    if not config.policy.use_graph_stream:  # PoE experts from the heuristic prior, not the GAT
        h.update(b"prior-room-types\0")
    if config.policy.pretrain.all_goal_labels:  # (keys of files without them stay valid)
        h.update(b"all-goal-labels\0")
    if driver != "policy":  # (the policy driver's keys stay those of the files already cached)
        h.update(f"driver={driver}\0".encode())
        h.update(config.potential.model_dump_json(include=_POTENTIAL_DRIVING).encode())
        if config.potential.symmetries != 1:  # (keys of files collected before it stay valid)
            h.update(f"symmetries={config.potential.symmetries}\0".encode())
    return h.hexdigest()[:16]


#: The ``potential.*`` settings that shape what a ``potential`` driver does (the network
#: itself is hashed as its file); a new one that does must be added here or as above.
_POTENTIAL_DRIVING = {"width", "dilations", "distance_cap", "interval_distance",
                      "expert_weight", "commitment", "decide_at_interval"}


def cached_decision_set(config: SSAGConfig, episodes: int, seed: int = 0, round_: int = 0,
                        weights: str | None = None,
                        cache_dir: str | os.PathLike[str] | None = None,
                        workers: int | None = None, progress: bool = True,
                        driver: str = "policy", channels: int | None = None) -> DecisionSet:
    """Episodes ``0 .. episodes − 1`` of round ``round_`` (driven by ``driver`` on
    ``weights``, None = uniform π_θ), read from / written to ``<cache_dir>/policy/
    train-r<round>-s<seed>-e<first>-<last>-<key>.npz`` chunks (module docstring); episode ids
    in the set are ``round_ · 10⁶ + k``. ``channels``: keep only the first ``channels`` map
    channels in memory (the files keep all; the goal-distance network reads the 19 of the
    global map, half the memory)."""
    from common.policy.observation import map_channels

    pcfg = config.policy.pretrain
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    root = Path(cache_dir) if cache_dir is not None else config.world.cache_dir
    if driver not in DRIVERS:
        raise ValueError(f"driver: unknown {driver!r}; expected one of {DRIVERS}")
    key = data_key(config, seed, weights, driver)
    g = config.goals.goal_grid_size
    k_ = config.policy.map_input_size
    shape = (map_channels(config.policy), k_, k_)
    step = pcfg.chunk_episodes
    paths = {}
    sets: dict[int, DecisionSet] = {}
    for first in range(0, episodes, step):
        last = min(first + step, episodes) - 1
        paths[first] = root / "policy" / f"train-r{round_}-s{seed}-e{first}-{last}-{key}.npz"
        if paths[first].exists():
            try:
                sets[first] = _first_channels(DecisionSet.load(paths[first], g, shape),
                                              channels)
            except PretrainDataError as e:
                tqdm.write(f"regenerating: {e}")
    todo = [f for f in paths if f not in sets]
    jobs = [(seed, k) for f in todo for k in range(f, min(f + step, episodes))]
    bar = tqdm(total=episodes, initial=episodes - len(jobs), unit="ep",
               desc=f"decision states[round {round_}]", disable=not progress)
    workers = pcfg.workers if workers is None else workers
    pending: dict[int, list[dict[str, Any]]] = {f: [] for f in todo}
    done: dict[int, int] = {f: 0 for f in todo}

    def take(k: int, states: list[dict[str, Any]]) -> None:
        f = (k // step) * step
        for s in states:
            s["episode"] = round_ * 1_000_000 + k
        pending[f].extend(states)
        done[f] += 1
        bar.update(1)
        if done[f] == min(f + step, episodes) - f:
            meta = json.dumps({"version": DATA_VERSION, "grid": g, "key": key,
                               "round": round_, "first": f, "seed": seed})
            full = DecisionSet.concat(pending.pop(f), meta=meta, map_shape=shape, grid=g)
            full.save(paths[f])
            sets[f] = _first_channels(full, channels)

    if jobs and workers <= 1:
        runner = _make_runner(config, weights, driver)
        for s, k in jobs:
            runner["agent"].seed = k
            take(k, collect_episode(runner["env"], runner["agent"], runner["config"], s, k))
    elif jobs:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn"),
                                 initializer=_worker_init,
                                 initargs=(config.model_dump_json(), weights,
                                           driver)) as pool:
            for (_, k), states in zip(jobs, pool.map(_worker_episode, jobs), strict=True):
                take(k, states)
    bar.close()
    parts = [sets[f] for f in sorted(sets) if sets[f].size]
    if not parts:
        raise PretrainDataError(f"round {round_}: {episodes} episodes gave no decision state")
    return parts[0] if len(parts) == 1 else DecisionSet.join(
        parts, meta=json.dumps({"version": DATA_VERSION, "grid": g}))


def _maps_on_disk(parts: list[np.ndarray], path: Path) -> np.ndarray:
    """``parts`` concatenated into the ``.npy`` file ``path`` (written beside it, then moved
    over it), returned memory-mapped read-only."""
    shape = (sum(len(p) for p in parts), *parts[0].shape[1:])
    if any(p.shape[1:] != parts[0].shape[1:] or p.dtype != np.uint8 for p in parts):
        raise PretrainDataError("maps to join must all be uint8 of one shape")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    out = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.uint8, shape=shape)
    row = 0
    for p in parts:
        out[row:row + len(p)] = p
        row += len(p)
    out.flush()
    del out
    os.replace(tmp, path)
    return np.load(path, mmap_mode="r")


def _first_channels(ds: DecisionSet, channels: int | None) -> DecisionSet:
    if channels is None or channels >= ds.maps.shape[1]:
        return ds
    return replace(ds, maps=np.ascontiguousarray(ds.maps[:, :channels]))


def seeded_decision_states(config: SSAGConfig, episodes: int, seeds: list[int],
                           cache_dir: str | os.PathLike[str] | None = None,
                           workers: int | None = None, progress: bool = True,
                           round_: int = 0, weights: str | None = None,
                           driver: str = "policy",
                           channels: int | None = None) -> DecisionSet:
    """Round ``round_``'s states (driven by ``driver`` on ``weights``; round 0: the uniform
    π_θ) of ``episodes`` episodes for each collection seed of ``seeds``
    (:func:`cached_decision_set`), the i-th seed's episode ids moved up by i · episodes so
    that none collide (rounds start at multiples of 10⁶, which 9 seeds × 10⁵ episodes stay
    below)."""
    if not seeds:
        raise ValueError("seeds: at least one collection seed")
    sets = [cached_decision_set(config, episodes, s, round_, weights, cache_dir, workers,
                                progress=progress, driver=driver,
                                channels=channels).renumbered(i * episodes)
            for i, s in enumerate(seeds)]
    return sets[0] if len(sets) == 1 else DecisionSet.join(sets, meta=sets[0].meta)
