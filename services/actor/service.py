"""The actor service: :class:`~services.actor.actor.ActorLoop` on a Zenoh session.

* declares the liveliness token ``ssag/<run>/alive/actor/<id>``;
* subscribes to ``ssag/<run>/weights`` (newest only) and, as a late joiner, asks the
  learner's queryable on the same key for the newest weights, retrying until it gets them;
  it asks again every ``services.weights_resync_s`` (a restarted learner's weights have a
  higher incarnation and are taken even with a lower version number: no deadlock);
  it never acts with weights the learner did not publish (their version tags the chunks);
  weights are hash-checked on decode and applied between rollouts (chunk boundaries);
* publishes each chunk on ``ssag/<run>/traj/<id>`` (BLOCK + RELIABLE), timing encode + put
  against the whole loop (the transport overhead of ``bench train``);
* appends finished training episodes to ``<run>/actors/<id>.jsonl`` after every step (the
  loop keeps only the newest ``services.episode_history``; the totals in :class:`ActorStats`
  count them all);
* stops when ``stop`` is set (SIGINT/SIGTERM in ``python -m services.actor``); the session
  is always closed.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from common.config import SSAGConfig
from common.transport.accounting import stream_id
from common.transport.codec import MessageError
from common.transport.keys import RunKeys
from common.transport.messages import Weights
from common.transport.session import TransportSession, open_session
from common.transport.staleness import STALE, RejectCounter
from services.actor.actor import ActorLoop, EnvFactory, train_envs
from services.runtime import append_jsonl, run_dir, write_json_atomic

log = logging.getLogger(__name__)

#: s between two rewrites of the actor's status file
STATUS_S = 1.0


@dataclass
class ActorStats:
    """Counters of one actor service (read by the deploy runner and ``bench train``)."""

    env_steps: int = 0
    chunks: int = 0  # sent: chunks 0 .. chunks-1 of stream <actor>@<incarnation>
    stream: str = ""
    bytes_sent: int = 0
    transport_s: float = 0.0  # encode + put
    loop_s: float = 0.0  # everything after the first weights
    weights_applied: int = 0
    bad_weights: int = 0
    version: int = -1
    episodes: int = 0  # finished training episodes
    successes: int = 0
    weights_rejects: dict[str, int] = field(default_factory=dict)  # by reason
    failed_steps: int = 0  # env steps that raised (episode abandoned)
    log_errors: int = 0  # failed appends to the episode log (disk full, ...)
    dropped_decisions: int = 0  # unsent decisions of abandoned episodes


class ActorService:
    """One actor (module docstring). ``envs`` overrides the train-split environments."""

    def __init__(self, config: SSAGConfig, actor_id: str, env_factory: EnvFactory | None = None,
                 seed: int | None = None, log_episodes: bool = True) -> None:
        self.config = config
        self.actor_id = actor_id
        self.keys = RunKeys(config.transport.run_id)
        self.keys.traj(actor_id)  # validates the id
        seed = config.seed if seed is None else seed
        factory = env_factory or train_envs
        envs = factory(config, config.services.envs_per_actor, seed)
        self.loop = ActorLoop(config, actor_id, envs, seed=seed)
        self.stats = ActorStats(stream=stream_id(actor_id, self.loop.incarnation))
        self.rejects = RejectCounter()  # weights dropped, by reason
        self.log_path: Path | None = (run_dir(config) / "actors" / f"{actor_id}.jsonl"
                                      if log_episodes else None)
        self._logged = 0  # episodes of the loop already appended to log_path

    def take_weights(self, payload: bytes, auth: str | None = None) -> bool:
        """Decode and offer one weights payload; a bad one (undecodable, non-finite, not this
        network's tensors) is counted by reason in :attr:`rejects`, never raised, and so are
        weights not newer than those taken (``stale``) and, with a run secret, unsigned or
        badly signed ones (``auth``, the session's verdict). Whether the weights were taken."""
        if auth is not None:
            self.rejects.add(auth)
            self.stats.bad_weights += 1
            self.stats.weights_rejects = self.rejects.as_dict()
            return False
        try:
            w = Weights.decode(payload, self.config.transport.max_message_bytes)
            taken = self.loop.offer_weights(w)
        except MessageError as e:
            self.stats.bad_weights += 1
            self.rejects.add_error(e)
            self.stats.weights_rejects = self.rejects.as_dict()
            log.warning("actor %s: weights rejected (%s)", self.actor_id, e)
            return False
        if not taken:  # not newer than the weights taken already (a repeat, a late reply)
            self.rejects.add(STALE)
            self.stats.weights_rejects = self.rejects.as_dict()
        else:
            self.stats.weights_applied += 1
            self.stats.version = w.version
        return taken

    def _query_weights(self, session: TransportSession, timeout: float) -> None:
        replies, errors = session.get(self.keys.weights, timeout=timeout)
        for r in replies:
            self.take_weights(r.payload, r.auth)
        if errors:
            log.warning("actor %s: weights query errors: %s", self.actor_id, errors)

    def _fetch_newest(self, session: TransportSession, stop: threading.Event) -> None:
        """Late joiner: query the learner until weights arrive (or ``stop``)."""
        timeout = self.config.services.weights_timeout_s
        while not stop.is_set() and not self.loop.has_weights:
            self._query_weights(session, min(timeout, 2.0))
            if not self.loop.has_weights:
                stop.wait(0.2)

    def record_episodes(self) -> None:
        """Append the episodes finished since the last call to ``log_path`` and update the
        episode totals of :attr:`stats` (called after every loop step)."""
        if self.log_path is not None:
            try:
                for ep in self.loop.episodes_since(self._logged):
                    append_jsonl(self.log_path, {"actor": self.actor_id, **asdict(ep)})
            except OSError as e:  # disk full: the actor acts on, its totals stay exact
                self.stats.log_errors += 1
                if self.stats.log_errors == 1 or self.stats.log_errors % 100 == 0:
                    log.error("actor %s: cannot write %s (%s; %d failure(s))", self.actor_id,
                              self.log_path, e, self.stats.log_errors)
        self._logged = self.loop.totals.episodes
        self.stats.episodes = self.loop.totals.episodes
        self.stats.successes = self.loop.totals.successes

    def run(self, stop: threading.Event, session: TransportSession | None = None) -> ActorStats:
        """Act until ``stop``; opens (and closes) its own session unless one is given."""
        if session is None:
            with open_session(self.config.transport) as s:
                return self._run(s, stop)
        return self._run(session, stop)

    def _run(self, session: TransportSession, stop: threading.Event) -> ActorStats:
        session.liveliness_token(self.keys.alive("actor", self.actor_id))
        weights_in = session.inbox(self.keys.weights, maxlen=1)
        pub = session.publisher(self.keys.traj(self.actor_id))
        self._fetch_newest(session, stop)
        t_start = time.perf_counter()
        last_sync = time.monotonic()
        try:
            self._loop(session, stop, pub, weights_in, t_start, last_sync)
        finally:
            self.write_status()
        return self.stats

    def write_status(self) -> None:
        """``<run>/actors/<id>.status.json``: the stats, ``sent`` chunks of this stream
        included (the run's books, common/transport/accounting.py); a failed write counts
        as a log error."""
        if self.log_path is None:
            return
        try:
            write_json_atomic(self.log_path.with_suffix(".status.json"), asdict(self.stats))
        except OSError:
            self.stats.log_errors += 1

    def _loop(self, session: TransportSession, stop: threading.Event, pub, weights_in,
              t_start: float, last_sync: float) -> None:
        max_bytes = self.config.transport.max_message_bytes
        resync = self.config.services.weights_resync_s
        last_status = time.monotonic()
        while not stop.is_set():
            for item in weights_in.drain():
                self.take_weights(item.payload, item.auth)
            if time.monotonic() - last_sync >= resync:  # a restarted learner, a lost put
                self._query_weights(session, min(resync, 1.0))
                last_sync = time.monotonic()
            chunks = self.loop.step()
            for c in chunks:
                t0 = time.perf_counter()
                payload = c.encode(max_bytes, self.config.transport.zlib_level)
                pub.put(payload)
                self.stats.transport_s += time.perf_counter() - t0
                self.stats.chunks += 1
                self.stats.bytes_sent += len(payload)
            self.stats.env_steps = self.loop.env_steps
            self.stats.failed_steps = self.loop.failed_steps
            self.stats.dropped_decisions = self.loop.dropped_decisions
            self.record_episodes()
            self.stats.loop_s = time.perf_counter() - t_start
            if time.monotonic() - last_status > STATUS_S:
                self.write_status()
                last_status = time.monotonic()
