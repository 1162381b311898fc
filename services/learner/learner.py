"""The learner's loop without any transport: admit chunks, update PPO, version the weights,
checkpoint, resume.

:class:`LearnerCore`:

1. :meth:`~LearnerCore.offer` decodes a received payload and filters it by policy lag
   (:class:`~common.transport.staleness.PolicyLagFilter`: decode failures, ``stale`` and
   ``future`` chunks are counted, never raised); chunks whose shapes do not fit this learner's
   network (rollout length T, map views, goal grid, GRU size) are counted as ``bad_shape``;
2. once ``services.batch_chunks`` chunks wait, :meth:`~LearnerCore.update` builds a
   :class:`~common.policy.rollout.RolloutBuffer` whose COLUMNS are the chunks (T ×
   batch_chunks), runs GAE (bootstrap V(s_T) = the chunk's ``next_value``, no bootstrap after
   an episode end) and one :meth:`PPOTrainer.update` (§4.2), then bumps the policy version;
   chunks still waiting that became older than the lag allows are dropped as ``stale``;
3. :meth:`~LearnerCore.weights` is the newest :class:`Weights` (cached per version, hashed);
4. :meth:`~LearnerCore.checkpoint` saves model + optimizer + counters atomically and returns
   the :class:`CheckpointNotice`; ``resume=True`` continues from the newest checkpoint.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch_geometric.data import Data

from common.config import ConfigError, SSAGConfig
from common.policy.network import PolicyNetwork
from common.policy.observation import PolicyObservation
from common.policy.ppo import PPOTrainer, load_policy
from common.policy.rollout import RolloutBuffer
from common.transport.accounting import Ledger
from common.transport.codec import MessageError, Reason
from common.transport.messages import CheckpointNotice, TrajectoryChunk, Weights
from common.transport.staleness import (
    DUPLICATE,
    STALE,
    UPDATE_FAILED,
    PolicyLagFilter,
    RejectCounter,
)
from services.learner.checkpoints import (
    checkpoint_dir,
    list_checkpoints,
    quarantine,
    read_checkpoint,
    write_checkpoint,
)
from services.runtime import write_text_durable

log = logging.getLogger(__name__)

#: ``env_steps``: env steps of the chunks learned from; ``env_steps_received``: of every
#: admitted chunk (stale ones dropped later included).
COUNTERS = ("version", "updates", "env_steps", "samples", "chunks", "env_steps_received")


#: checkpoint counter ``fork_<k>`` = the last version of incarnation k this lineage inherited
FORK = "fork_"
INCARNATION_FILE = "incarnation"


class ResumeError(ValueError):
    """A learner that cannot start in its run folder as asked (nothing to resume, or
    checkpoints that a fresh start would overwrite)."""


def next_incarnation(run_dir: Path, inherited: int) -> int:
    """One more than every incarnation started in ``run_dir`` (its ``incarnation`` file) and
    than ``inherited`` (the resumed checkpoint's); written durably before it is used, so a
    crash can never make two learners share one."""
    path = Path(run_dir) / INCARNATION_FILE
    try:
        last = int(path.read_text().strip())
    except FileNotFoundError:
        last = 0
    except (OSError, ValueError) as e:
        log.warning("%s unreadable (%s): incarnations restart above the checkpoint's", path, e)
        last = 0
    incarnation = max(last, inherited) + 1
    write_text_durable(path, f"{incarnation}\n")
    return incarnation


def check_batch_geometry(config: SSAGConfig) -> None:
    """``ppo.num_minibatches`` splits the rollout's columns (chunks): it must divide
    ``services.batch_chunks``."""
    b, m = config.services.batch_chunks, config.ppo.num_minibatches
    if b % m:
        raise ConfigError(f"invalid configuration: ppo.num_minibatches ({m}) must divide "
                          f"services.batch_chunks ({b}): minibatches split the chunks")


def chunk_observations(chunk: TrajectoryChunk) -> list[PolicyObservation]:
    """The T policy observations of a chunk (graphs rebuilt with their room labels)."""
    out = []
    for t in range(chunk.steps):
        x, ei, e = chunk.graph(t)
        n0, n1 = chunk.node_offsets[t], chunk.node_offsets[t + 1]
        data = Data(x=torch.from_numpy(np.array(x)), edge_index=torch.from_numpy(np.array(ei)),
                    edge_attr=torch.from_numpy(np.array(e)),
                    y=torch.from_numpy(np.array(chunk.node_labels[n0:n1])))
        out.append(PolicyObservation(np.array(chunk.maps[t]), int(chunk.goal_category[t]),
                                     np.array(chunk.pose[t]), data,
                                     np.array(chunk.critic_inputs[t])))
    return out


def rollout_from_chunks(chunks: list[TrajectoryChunk], num_actions: int, hidden_size: int,
                        gamma: float, lam: float) -> RolloutBuffer:
    """A finished :class:`RolloutBuffer` with one column per chunk (all of length T)."""
    t_len, b = chunks[0].steps, len(chunks)
    buf = RolloutBuffer(t_len, b, num_actions, hidden_size)
    buf.reset(torch.from_numpy(np.stack([c.hidden for c in chunks])))
    obs = [chunk_observations(c) for c in chunks]

    def col(name: str, t: int) -> torch.Tensor:
        return torch.from_numpy(np.array([getattr(c, name)[t] for c in chunks]))

    for t in range(t_len):
        buf.add([o[t] for o in obs], col("starts", t).float(), col("actions", t),
                col("log_probs", t), col("values", t), col("rewards", t),
                torch.from_numpy(np.stack([c.log_priors[t] for c in chunks])))
    next_value = torch.tensor([c.next_value for c in chunks], dtype=torch.float32)
    next_start = torch.tensor([bool(c.dones[-1]) for c in chunks], dtype=torch.float32)
    buf.finish(next_value, next_start, gamma, lam)
    return buf


@dataclass
class UpdateResult:
    """One PPO update: the new version and what it learned from."""

    version: int
    updates: int
    stats: dict[str, float]
    samples: int
    update_s: float
    mean_reward: float
    episode_ends: int
    chunk_versions: list[int]  #: policy version of each chunk of the batch
    lags: list[int]  #: learner version at update time minus each chunk's version


def learner_device(config: SSAGConfig) -> torch.device:
    """The learner's torch device (``services.learner_device``); ``cuda`` without a usable GPU
    is a :class:`ConfigError` naming the setting (at start, not at the first update)."""
    name = config.services.learner_device
    if name == "cuda" and not torch.cuda.is_available():
        build = torch.version.cuda or "none (a CPU-only build)"
        raise ConfigError(f"services.learner_device: 'cuda' requested but no CUDA device is "
                          f"usable (torch {torch.__version__}, CUDA build: {build}); install a "
                          "CUDA build of torch on the learner host or set "
                          "services.learner_device=cpu")
    return torch.device(name)


class LearnerCore:
    """Module docstring. ``run_dir`` holds the checkpoints."""

    def __init__(self, config: SSAGConfig, run_dir: Path, resume: bool = False) -> None:
        check_batch_geometry(config)
        self.config = config
        self.run_dir = Path(run_dir)
        g = config.goals.goal_grid_size
        self.device = learner_device(config)
        with torch.random.fork_rng(devices=[]):  # initial weights from config.seed
            torch.manual_seed(config.seed)
            self.model = PolicyNetwork(config.policy, config.reasoning, g)
        self.model.to(self.device)  # made on the CPU first: the same weights on every device
        if self.device.type == "cpu":
            self.model.to_channels_last()  # 7–9 % faster updates (its docstring)
        self.trainer = PPOTrainer(self.model, config.ppo, seed=config.seed, device=self.device)
        self.rejects = RejectCounter()
        self.filter = PolicyLagFilter(config.transport.max_policy_lag, self.rejects)
        self.version = self.updates = self.env_steps = self.samples = self.chunks = 0
        self.env_steps_received = 0
        self.offered = 0  # payloads offered (this learner process)
        self.unattributed = 0  # of them undecodable or unsigned: they name no stream
        self.ledger = Ledger()  # what became of each actor stream's chunks
        self.pending: list[TrajectoryChunk] = []
        self._weights: Weights | None = None
        self._expected = {
            "maps": (self.model.map_channels, self.model.map_size, self.model.map_size),
            "actions": self.model.num_actions, "hidden": self.model.hidden_size,
            "steps": config.services.chunk_length,
        }
        self.resumed_from: Path | None = None
        self.quarantined: list[Path] = []  # corrupt checkpoints moved aside on resume
        #: ancestor incarnation → the last version of it this learner inherited
        self.forks: dict[int, int] = {}
        inherited = 0
        found = list_checkpoints(self.run_dir)
        if resume:
            inherited = self._resume(found)
        elif found:
            raise ResumeError(f"{checkpoint_dir(self.run_dir)} holds checkpoints (newest "
                              f"v{found[-1][0]}): continue them with --resume, or start in "
                              "another run folder (transport.run_id); nothing was changed")
        if self.resumed_from is None and config.ppo.init_from:
            load_policy(config.ppo.init_from, self.model,  # ValueError naming a bad file
                        expert_pooling=config.policy.expert_pooling)
        #: this learner's incarnation: higher than every earlier start in this run folder
        self.incarnation = next_incarnation(self.run_dir, inherited)
        self.filter.set_lineage(self.incarnation, self.forks)

    # ---- state -------------------------------------------------------------------------

    def counters(self) -> dict[str, int | float]:
        out: dict[str, int | float] = {k: getattr(self, k) for k in COUNTERS}
        out["incarnation"] = self.incarnation
        out.update({f"{FORK}{k}": v for k, v in self.forks.items()})
        out.update({f"reject_{k}": v for k, v in self.rejects.as_dict().items()})
        out["accepted"] = self.filter.accepted
        return out

    def _resume(self, found: list[tuple[int, Path]]) -> int:
        """Restore the newest intact checkpoint of ``found`` (oldest first); a corrupt one is
        moved aside to ``checkpoints/corrupt/`` (kept, never read again), saying so. The
        incarnation that wrote it; :class:`ResumeError` if none is intact."""
        for version, path in reversed(found):
            try:
                return self._restore(path)
            except ValueError as e:
                aside = quarantine(path)
                log.warning("checkpoint v%d %s is unreadable (%s); moved to %s, falling back "
                            "to the next older one", version, path.name, e, aside)
                self.quarantined.append(aside)
        where = checkpoint_dir(self.run_dir)
        raise ResumeError(f"--resume: no intact checkpoint in {where} "
                          f"({len(found)} unreadable)" if found else
                          f"--resume: no checkpoint in {where} to resume from")

    def _restore(self, path: Path) -> int:
        """Load ``path``; the incarnation that wrote it (its versions become ours)."""
        counters = read_checkpoint(path, self.model, self.trainer.optimizer)
        for k in COUNTERS:
            setattr(self, k, int(counters.get(k, 0)))
        self.rejects.restore({k[len("reject_"):]: int(v) for k, v in counters.items()
                              if k.startswith("reject_")})
        self.filter.accepted = int(counters.get("accepted", 0))
        self.trainer.updates = self.updates
        self.trainer.generator.manual_seed(self.config.seed + 1_000_003 * self.updates)
        self.resumed_from = path
        written_by = int(counters.get("incarnation", 0))
        self.forks = {int(k[len(FORK):]): int(v) for k, v in counters.items()
                      if k.startswith(FORK) and k[len(FORK):].isdigit()}
        self.forks[written_by] = self.version
        log.info("resumed from %s: version %d, %d updates", path, self.version, self.updates)
        return written_by

    # ---- chunks --------------------------------------------------------------------------

    def _fits(self, c: TrajectoryChunk) -> bool:
        e = self._expected
        return (c.steps == e["steps"] and tuple(c.maps.shape[1:]) == e["maps"]
                and c.log_priors.shape[1] == e["actions"] and c.hidden.shape == (e["hidden"],))

    def _plausible(self, c: TrajectoryChunk) -> bool:
        """At most one episode's steps per decision, plus the open decision's (env_steps
        counts the steps since the previous chunk)."""
        return c.env_steps <= (c.steps + 1) * self.config.env.task.max_steps

    def offer(self, payload: object, auth: str | None = None) -> TrajectoryChunk | None:
        """Admit one received payload (module docstring, step 1); the chunk or None.
        ``auth``: the session's verdict on its signature (``unsigned`` / ``bad_signature``
        are counted and dropped unread)."""
        self.offered += 1
        if auth is not None:
            self.rejects.add(auth)
            self.unattributed += 1
            return None
        try:
            chunk = TrajectoryChunk.decode(payload, self.config.transport.max_message_bytes)
        except MessageError as e:  # names no stream: counted apart from the books
            self.rejects.add_error(e)
            self.unattributed += 1
            return None
        if not self.ledger.receive(chunk):
            self.rejects.add(DUPLICATE)
            return None
        reason = self.filter.judge(chunk, self.version)
        if reason is not None:
            self.ledger.dropped(chunk, reason)
            return None
        if not self._fits(chunk):
            self.filter.accepted -= 1
            self.rejects.add(Reason.BAD_SHAPE)
            self.ledger.dropped(chunk, Reason.BAD_SHAPE.value)
            log.warning("chunk %s/%d does not fit the learner's network (T=%d, maps %s, "
                        "%d blocks, hidden %d)", chunk.actor_id, chunk.seq, chunk.steps,
                        tuple(chunk.maps.shape[1:]), chunk.log_priors.shape[1],
                        chunk.hidden.shape[0])
            return None
        if not self._plausible(chunk):
            self.filter.accepted -= 1
            self.rejects.add(Reason.BAD_VALUE)
            self.ledger.dropped(chunk, Reason.BAD_VALUE.value)
            log.warning("chunk %s/%d claims %d env steps for %d decisions", chunk.actor_id,
                        chunk.seq, chunk.env_steps, chunk.steps)
            return None
        self.pending.append(chunk)
        self.env_steps_received += chunk.env_steps
        return chunk

    @property
    def ready(self) -> bool:
        return len(self.pending) >= self.config.services.batch_chunks

    # ---- PPO ---------------------------------------------------------------------------

    def _snapshot(self) -> tuple[dict, dict, int, torch.Tensor]:
        return (copy.deepcopy(self.model.state_dict()),
                copy.deepcopy(self.trainer.optimizer.state_dict()), self.trainer.updates,
                self.trainer.generator.get_state())

    def _roll_back(self, snap: tuple[dict, dict, int, torch.Tensor]) -> None:
        self.model.load_state_dict(snap[0])
        self.trainer.optimizer.load_state_dict(snap[1])
        self.trainer.updates = snap[2]
        self.trainer.generator.set_state(snap[3])

    def _finite_model(self) -> bool:
        return all(bool(torch.isfinite(v).all()) for v in self.model.state_dict().values()
                   if v.is_floating_point())

    def update(self) -> UpdateResult | None:
        """Step 2 of the module docstring on the oldest ``batch_chunks`` waiting chunks.

        Guarded: if building the rollout or the PPO step raises, or leaves a non-finite loss
        or weight, the model, Adam and the trainer are rolled back to before the update, the
        batch is counted as ``update_failed`` (one per chunk) and None is returned; the
        version does not change."""
        b = self.config.services.batch_chunks
        if len(self.pending) < b:
            raise RuntimeError(f"update needs {b} chunks, {len(self.pending)} wait")
        batch, self.pending = self.pending[:b], self.pending[b:]
        t0 = time.perf_counter()
        ppo = self.config.ppo
        snap = self._snapshot()
        try:
            buf = rollout_from_chunks(batch, self.model.num_actions, self.model.hidden_size,
                                      ppo.gamma, ppo.gae_lambda)
            stats = self.trainer.update(buf)
            if not (math.isfinite(stats.get("loss", 0.0)) and self._finite_model()):
                raise FloatingPointError("the update made a non-finite loss or weight")
        except Exception as e:  # noqa: BLE001 - a bad batch must never end the learner
            self._roll_back(snap)
            self.rejects.add(UPDATE_FAILED, len(batch))
            for c in batch:
                self.ledger.dropped(c, UPDATE_FAILED)
            log.warning("update on chunks %s rejected and rolled back (%s: %s)",
                        [f"{c.actor_id}/{c.seq}" for c in batch], type(e).__name__, e)
            return None
        dt = time.perf_counter() - t0
        for c in batch:
            self.ledger.used(c)
        n = sum(c.steps for c in batch)
        lags = [self.filter.lag(c.policy_incarnation, c.policy_version, self.version) or 0
                for c in batch]
        self.version += 1
        self.updates += 1
        self.samples += n
        self.chunks += b
        self.env_steps += sum(c.env_steps for c in batch)
        self._weights = None
        self._drop_stale()
        rewards = np.concatenate([c.rewards for c in batch])
        return UpdateResult(self.version, self.updates, stats, n, dt, float(rewards.mean()),
                            int(sum(int(c.dones.sum()) for c in batch)),
                            [c.policy_version for c in batch], lags)

    def _drop_stale(self) -> None:
        keep = []
        for c in self.pending:
            lag = self.filter.lag(c.policy_incarnation, c.policy_version, self.version)
            if lag is None or lag > self.filter.max_lag:
                self.rejects.add(STALE)
                self.ledger.dropped(c, STALE)
            else:
                keep.append(c)
        self.pending = keep

    def weights(self) -> Weights:
        """The newest weights (version = :attr:`version`)."""
        if self._weights is None or self._weights.version != self.version:
            state = {k: v.detach().cpu().numpy().copy()
                     for k, v in self.model.state_dict().items()}
            self._weights = Weights.from_state(self.version, state,
                                               incarnation=self.incarnation)
        return self._weights

    def checkpoint(self) -> CheckpointNotice:
        """Save now (atomic) and return the notice."""
        counters = self.counters()
        path, digest = write_checkpoint(self.run_dir, self.version, self.model,
                                        self.trainer.optimizer, counters,
                                        self.config.services.keep_checkpoints,
                                        self.config.policy.expert_pooling)
        return CheckpointNotice(self.version, str(path.resolve()), digest, counters,
                                incarnation=self.incarnation)

    @property
    def checkpoint_due(self) -> bool:
        return self.updates > 0 and self.updates % self.config.services.checkpoint_every == 0
