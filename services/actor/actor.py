"""The actor's loop without any transport: K environments, each played by a recording
:class:`~common.agents.policy_agent.PolicyAgent`, cut into :class:`TrajectoryChunk` s of
``services.chunk_length`` global decisions (the PPO rollout of §4.2).

* :class:`TrainingAgent` adds what only a training actor has: the true room type of every
  graph node at decision time (privileged, for the room-type auxiliary loss of §3.2.4 /
  ``ppo.aux_coef``), the policy version of each chunk, and weight swaps only at chunk
  boundaries (decision ``k·T``), so every decision of a chunk was taken by one version.
* :func:`chunk_from_decisions` packs T decisions (+ the bootstrap value V(s_T)) into a chunk.
* :class:`ActorLoop` steps every environment once per :meth:`ActorLoop.step` (each an
  :class:`~common.agents.harness.EpisodeStream`: the benchmark's episode loop, with the
  actor's :class:`TrainingHooks`) and returns the chunks that became complete;
  :meth:`ActorLoop.offer_weights` hands new weights to every agent (each loads them at its
  next chunk boundary). It keeps the newest
  ``services.episode_history`` finished episodes (:attr:`ActorLoop.episodes`) and exact
  totals over all of them (:attr:`ActorLoop.totals`).

The bootstrap value of a chunk is the critic's value recorded with the decision that follows
its last one (that decision is already taken when the last one closes), i.e. V(s_T) with the
same weights and GRU state as during the rollout; it is unused when the chunk ends an episode.
"""

from __future__ import annotations

import collections
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from common.agents.harness import EpisodeHooks, EpisodeRun, EpisodeStream
from common.agents.policy_agent import Decision, PolicyAgent
from common.config import SSAGConfig
from common.mapping.frames import map_from_world
from common.policy.network import PolicyNetwork
from common.policy.observation import CRITIC_DIM
from common.reasoning.labels import node_truth
from common.ssag.cooccurrence import Cooccurrence, load_cooccurrence
from common.transport.messages import TrajectoryChunk, Weights, pack_graphs, state_spec
from common.world.scene import Scene
from common.world.sim.actions import Action
from common.world.sim.env import ObjectNavEnv
from common.world.sim.noise import Pose

log = logging.getLogger(__name__)

#: Builds the actor's environments: (config, count, seed) -> envs.
EnvFactory = Callable[[SSAGConfig, int, int], list[ObjectNavEnv]]


def train_envs(config: SSAGConfig, count: int, seed: int) -> list[ObjectNavEnv]:
    """``count`` environments sampling episodes of the TRAIN split (one shared catalog),
    without the colour image: nothing an actor runs reads ``obs["rgb"]`` (the detector works
    from the instance image and depth), and it costs about 1 ms of a ~12 ms step; the
    trajectories are the same (rendering draws no random numbers)."""
    from common.world.catalog import SceneCatalog

    catalog = SceneCatalog(config.world, config.env.agent)
    cfg = config.model_copy(update={"env": config.env.model_copy(update={"render_rgb": False})})
    return [ObjectNavEnv(cfg, catalog=catalog, split="train") for _ in range(count)]


class TrainingAgent(PolicyAgent):
    """A recording :class:`PolicyAgent` for the actor (module docstring)."""

    def __init__(self, config: SSAGConfig, cooccurrence: Cooccurrence, seed: int,
                 network: PolicyNetwork | None = None) -> None:
        super().__init__(config, cooccurrence, network=network, seed=seed, sample=True,
                         record=True)
        self.chunk_length = config.services.chunk_length
        self.label_rooms = config.services.label_rooms
        self.version: int | None = None
        self.incarnation = 0  # of the learner that made the weights acting now
        self.decisions_made = 0
        #: policy (incarnation, version) of each chunk begun (decision k·T), oldest first
        self.chunk_versions: collections.deque[tuple[int, int]] = collections.deque()
        self._next: tuple[int, int, dict[str, torch.Tensor]] | None = None
        self._scene: Scene | None = None
        self._frame = None

    def offer_weights(self, version: int, state: Mapping[str, torch.Tensor],
                      incarnation: int = 0) -> None:
        """Weights to load at the next chunk boundary (the first decision if none yet); a
        later offer replaces one not yet loaded."""
        self._next = (int(incarnation), int(version), dict(state))

    def begin_episode(self, obs: Mapping[str, Any], info: Mapping[str, Any], scene: Scene,
                      start: tuple[float, float, float]) -> None:
        """``reset`` plus the privileged scene and true start pose for the node labels."""
        self.reset(obs, None, info)
        self._scene = scene
        m = self.config.perception.mapping
        self._frame = map_from_world(Pose(*start), m.map_size_cells, m.resolution)

    @property
    def open_decision(self) -> Decision | None:
        """The decision taken last, whose interval is still running (reward not yet known)."""
        return self._open

    def _decide(self, truth: Any) -> tuple[int, int] | None:
        if self.decisions_made % self.chunk_length == 0:
            if self._next is not None:
                incarnation, version, state = self._next
                self.set_state_dict(state)
                self.incarnation, self.version, self._next = incarnation, version, None
            if self.version is None:
                raise RuntimeError("TrainingAgent: no policy weights before the first decision")
            self.chunk_versions.append((self.incarnation, self.version))
        cell = super()._decide(truth)
        self.decisions_made += 1
        if self.label_rooms and self._open is not None and self._scene is not None:
            per = self.perception
            graph = per.graph
            if graph.num_nodes:
                labels = node_truth(graph, per.map.grid, self._scene, self._frame).label
                self._open.obs.graph.y = torch.from_numpy(labels.astype(np.int64))
        return cell


def chunk_from_decisions(actor_id: str, seq: int, version: int, decisions: Sequence[Decision],
                         next_value: float, env_steps: int, policy_incarnation: int = 0,
                         actor_incarnation: int = 0) -> TrajectoryChunk:
    """The :class:`TrajectoryChunk` of T consecutive closed decisions of one environment."""
    if not decisions:
        raise ValueError("a chunk needs at least one decision")
    graphs = [(d.obs.graph.x.numpy(), d.obs.graph.edge_index.numpy(),
               d.obs.graph.edge_attr.numpy()) for d in decisions]
    nodes, node_off, edge_index, edges, edge_off = pack_graphs(graphs)
    labels = [np.asarray(d.obs.graph.y, dtype=np.int64).reshape(-1) for d in decisions]
    return TrajectoryChunk(
        actor_id=actor_id, policy_version=int(version), env_steps=int(env_steps), seq=int(seq),
        maps=np.stack([d.obs.maps for d in decisions]).astype(np.uint8, copy=False),
        node_features=nodes, node_offsets=node_off, edge_index=edge_index,
        edge_features=edges, edge_offsets=edge_off,
        goal_category=np.array([d.obs.goal for d in decisions], np.int64),
        pose=np.stack([d.obs.pose for d in decisions]).astype(np.float32),
        actions=np.array([d.action for d in decisions], np.int64),
        log_probs=np.array([d.log_prob for d in decisions], np.float32),
        values=np.array([d.value for d in decisions], np.float32),
        rewards=np.array([d.reward for d in decisions], np.float32),
        dones=np.array([d.done for d in decisions], bool),
        starts=np.array([d.start for d in decisions], bool),
        log_priors=np.stack([d.log_prior for d in decisions]).astype(np.float32),
        node_labels=np.concatenate(labels) if labels else np.zeros(0, np.int64),
        hidden=np.asarray(decisions[0].hidden, np.float32),
        critic_inputs=np.stack([np.zeros(CRITIC_DIM, np.float32) if d.obs.critic is None
                                else d.obs.critic for d in decisions]).astype(np.float32),
        next_value=0.0 if decisions[-1].done else float(next_value),
        policy_incarnation=int(policy_incarnation), actor_incarnation=int(actor_incarnation))


class TrainingHooks(EpisodeHooks):
    """The actor's part of the episode loop: the :class:`TrainingAgent` is told the privileged
    scene and start (node labels), sees the env's ``info`` (the reward of Eq. 9–10) and closes
    its last decision when the episode ends."""

    def begin(self, run: EpisodeRun) -> None:
        env = run.env
        assert env.scene is not None
        run.agent.begin_episode(run.obs, run.info, env.scene, run.episode.start)

    def act(self, run: EpisodeRun) -> Action:
        return run.agent.act(run.obs, None, run.collided, info=run.info)

    def end(self, run: EpisodeRun) -> None:
        run.agent.finish(run.info, success=run.info["metrics"]["success"] > 0.5)


@dataclass
class EnvSlot:
    """One environment, its agent, its episodes and its decisions not yet sent."""

    stream: EpisodeStream
    pending: list[Decision] = field(default_factory=list)
    steps_since_chunk: int = 0

    @property
    def env(self) -> ObjectNavEnv:
        return self.stream.env

    @property
    def agent(self) -> TrainingAgent:
        return self.stream.agent  # type: ignore[return-value]


@dataclass(frozen=True)
class EpisodeRecord:
    """A finished training episode (for the actor's log and learning curve)."""

    env: int
    scene: str
    goal: str
    steps: int
    success: float
    spl: float
    version: int
    time: float


@dataclass
class EpisodeTotals:
    """Exact counts over every training episode an actor finished (not only those kept)."""

    episodes: int = 0
    successes: int = 0  # episodes with success > 0.5 (the agent's own success flag)

    def add(self, record: EpisodeRecord) -> None:
        self.episodes += 1
        self.successes += int(record.success > 0.5)


class ActorLoop:
    """K environments stepped in turn (module docstring). Pure: no transport."""

    def __init__(self, config: SSAGConfig, actor_id: str, envs: Sequence[ObjectNavEnv],
                 seed: int = 0, cooccurrence: Cooccurrence | None = None) -> None:
        if not envs:
            raise ValueError("an actor needs at least one environment")
        self.config = config
        self.actor_id = actor_id
        cooc = cooccurrence if cooccurrence is not None else load_cooccurrence()
        hooks = TrainingHooks()
        stride = config.services.env_seed_stride
        self.slots = [EnvSlot(EpisodeStream(env, TrainingAgent(config, cooc, seed + stride * i),
                                            seed + stride * i, hooks))
                      for i, env in enumerate(envs)]
        self.seq = 0
        self.env_steps = 0
        self.decisions = 0
        #: the newest ``services.episode_history`` finished episodes, oldest first
        self.episodes: collections.deque[EpisodeRecord] = collections.deque(
            maxlen=config.services.episode_history)
        self.totals = EpisodeTotals()
        self.version: int | None = None  # version of the newest weights offered
        self.key: tuple[int, int] | None = None  # (incarnation, version) of those weights
        #: this actor's start (ms since the epoch): tells its chunks from a predecessor's
        #: of the same id, whose sequence numbers also start at 0
        self.incarnation = int(time.time() * 1000)
        #: name → (dtype, shape) of the network's state: received weights must match it
        self.spec = state_spec(self.slots[0].agent.network.state_dict())
        #: env steps that raised (the episode was abandoned, its unsent decisions dropped)
        self.failed_steps = 0
        self.dropped_decisions = 0

    @property
    def has_weights(self) -> bool:
        return self.version is not None

    def offer_weights(self, weights: Weights) -> bool:
        """Hand ``weights`` (hash already verified by :meth:`Weights.decode`) to every agent if
        they come after the newest taken so far in ``(incarnation, version)`` order
        (:attr:`Weights.key`); True if taken, :class:`BadValue` if they do not fit the network.

        A restarted learner has a higher incarnation, so its weights take the actors back to
        its own (possibly lower) version number; repeats and late replies of older weights
        are ignored. The sender's clock (``created``) plays no part."""
        if self.key is not None and weights.key <= self.key:
            return False
        weights.check_fits(self.spec)  # BadValue: not this network's tensors
        state = {k: torch.from_numpy(np.array(v)) for k, v in weights.state.items()}
        for s in self.slots:
            s.agent.offer_weights(weights.version, state, weights.incarnation)
        self.version, self.key = weights.version, weights.key
        return True

    def episodes_since(self, finished: int) -> list[EpisodeRecord]:
        """The episodes finished after the first ``finished`` (``totals.episodes`` read
        earlier), oldest first; a :class:`ValueError` if some of them are no longer kept."""
        new = self.totals.episodes - finished
        if new < 0 or new > len(self.episodes):
            raise ValueError(f"episodes after the first {finished} of {self.totals.episodes} "
                             f"are not all kept (history {self.episodes.maxlen})")
        return list(self.episodes)[len(self.episodes) - new:]

    def step(self) -> list[TrajectoryChunk]:
        """One env step in every environment; the chunks completed by it."""
        if self.version is None:
            raise RuntimeError("ActorLoop.step before any weights were offered")
        out: list[TrajectoryChunk] = []
        for i, s in enumerate(self.slots):
            try:
                out += self._step_slot(i, s)
            except Exception as e:  # noqa: BLE001 - one failed env step must not end the actor
                self._abandon(s, e)
        return out

    def _abandon(self, s: EnvSlot, error: Exception) -> None:
        """Give up the slot's episode after a failed step: its decisions not yet sent are
        dropped (counted), the next decision opens a new episode and a new chunk."""
        self.failed_steps += 1
        dropped = len(s.pending) + len(s.agent.decisions)
        self.dropped_decisions += dropped
        log.warning("actor %s: env step failed (%s: %s); episode abandoned, %d decisions "
                    "dropped", self.actor_id, type(error).__name__, error, dropped)
        s.pending.clear()
        s.agent.decisions.clear()
        s.agent.decisions_made = 0
        s.agent.chunk_versions.clear()
        s.stream.abandon()
        s.steps_since_chunk = 0

    def _step_slot(self, i: int, s: EnvSlot) -> list[TrajectoryChunk]:
        """One env step of slot ``i``; the chunks it completed."""
        result = s.stream.step()
        self.env_steps += 1
        s.steps_since_chunk += 1
        if result is not None:
            m = result.metrics
            record = EpisodeRecord(
                i, result.scene, result.goal, int(m["steps"]), m["success"], m["spl"],
                int(s.agent.version if s.agent.version is not None else -1), time.time())
            self.episodes.append(record)
            self.totals.add(record)
        s.pending += s.agent.decisions
        s.agent.decisions.clear()
        return self._emit(s)

    def _emit(self, s: EnvSlot) -> list[TrajectoryChunk]:
        t = self.config.services.chunk_length
        out = []
        while len(s.pending) >= t:
            part = s.pending[:t]
            if part[-1].done:
                next_value = 0.0
            elif len(s.pending) > t:
                next_value = s.pending[t].value
            elif s.agent.open_decision is not None:
                next_value = s.agent.open_decision.value
            else:  # pragma: no cover - a closed, not-done decision always has a successor
                break
            incarnation, version = s.agent.chunk_versions.popleft()
            out.append(chunk_from_decisions(self.actor_id, self.seq, version, part, next_value,
                                            s.steps_since_chunk, incarnation, self.incarnation))
            self.seq += 1
            self.decisions += t
            s.steps_since_chunk = 0
            del s.pending[:t]
        return out
