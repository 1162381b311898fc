"""The learner service: :class:`~services.learner.learner.LearnerCore` on a Zenoh session.

* liveliness token ``ssag/<run>/alive/learner/main``;
* an inbox on ``ssag/<run>/traj/*`` (bounded by ``services.inbox_limit``); every payload goes
  through :meth:`LearnerCore.offer` (bad ones are counted, never raised);
* after each PPO update: weights (version + 1, SHA-256 content hash) published on
  ``ssag/<run>/weights`` and served to late joiners by a queryable on the same key; the
  current weights are re-published every ``services.weights_republish_s``. Versions are
  ``(incarnation, number)``: every start of the learner has a higher incarnation;
* every ``services.checkpoint_every`` updates (and at shutdown, when anything was learned
  since the last one) a checkpoint and a :class:`CheckpointNotice` on ``ssag/<run>/checkpoint``;
* ``<run>/learner.jsonl`` gets one line per update (losses, KL, rewards, counters, rates),
  and the same numbers go to a TensorBoard event file in ``<run>/tb/`` (``tensorboard
  --logdir runs/``; :mod:`common.eventfile`);
  ``<run>/learner_status.json`` is rewritten about once a second (progress displays);
  ``<run>/config.json`` is the configuration it runs with.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from common.config import SSAGConfig
from common.eventfile import ScalarEventWriter
from common.transport.keys import RunKeys
from common.transport.messages import MSGPACK_ENCODING
from common.transport.session import TransportSession, open_session
from services.learner.checkpoints import checkpoint_path, list_checkpoints
from services.learner.learner import LearnerCore, UpdateResult
from services.runtime import LEARNER_ID, RateMeter, append_jsonl, run_dir, write_json_atomic

log = logging.getLogger(__name__)

#: encoding of the checkpoint bytes served on ssag/<run>/ckpt/<N> (a torch.save zip)
CHECKPOINT_ENCODING = "application/octet-stream"
#: s between two log lines about failed writes of one file
DISK_LOG_S = 30.0


class LearnerService:
    """The learner (module docstring); ``max_updates`` stops it after that many updates of
    this run (None: until ``stop``)."""

    def __init__(self, config: SSAGConfig, resume: bool = False,
                 max_updates: int | None = None) -> None:
        self.config = config
        self.keys = RunKeys(config.transport.run_id)
        self.dir = run_dir(config)
        self.core = LearnerCore(config, self.dir, resume=resume)
        self.max_updates = max_updates
        self.metrics_path = self.dir / "learner.jsonl"
        self.status_path = self.dir / "learner_status.json"
        self.notices: list[str] = []  # checkpoint paths announced
        self._notice_payloads: list[bytes] = []  # the newest notice, for late joiners
        self.actors_alive: set[str] = set()  # actor ids whose liveliness token is up
        self.actors_lost = 0  # tokens that went away (crash, partition, stop)
        self._lock = threading.Lock()
        self._encoded: tuple[int, bytes] | None = None
        self._received = RateMeter()
        self._samples = RateMeter()
        self._last_checkpoint = self.core.version if self.core.resumed_from else -1
        self.locators: list[str] = []
        self.disk_errors: dict[str, int] = {}  # failed writes per file (disk full, ...)
        self._disk_logged: dict[str, float] = {}
        self.ready = threading.Event()  # session open, queryable declared
        self._tb: ScalarEventWriter | None = None  # <run>/tb/, opened at the first update

    def _weights_payload(self) -> bytes:
        with self._lock:
            version = self.core.version
            if self._encoded is None or self._encoded[0] != version:
                self._encoded = (version, self.core.weights().encode(
                    self.config.transport.max_message_bytes))
            return self._encoded[1]

    def _actor_seen(self, key: str, alive: bool) -> None:
        """Liveliness of the actors (a Zenoh thread): who is up, and who went (a crash, a
        partition: its unsent chunks show as the stream's not_received / missing)."""
        try:
            _, actor = self.keys.parse_alive(key)
        except ValueError:
            return
        with self._lock:
            if alive:
                self.actors_alive.add(actor)
            elif actor in self.actors_alive:
                self.actors_alive.discard(actor)
                self.actors_lost += 1
                log.warning("actor %s is gone (its liveliness token ended)", actor)

    def _answer_notices(self, key: str, params: str) -> list[tuple[str, bytes, str]]:
        """The newest checkpoint's notice (an evaluator catching up; one reply: Zenoh's
        default consolidation keeps one per key anyway)."""
        with self._lock:
            return [(self.keys.checkpoint, p, MSGPACK_ENCODING)
                    for p in self._notice_payloads[-1:]]

    def _answer_checkpoint(self, key: str, params: str) -> list[tuple[str, bytes, str]]:
        """The bytes of checkpoint ``ckpt/<N>`` (signed by the session like every reply):
        the evaluator fetches them by version and never opens a path a message names."""
        path = checkpoint_path(self.dir, self.keys.version_of_checkpoint_file(key))
        if not path.is_file():
            raise LookupError(f"no checkpoint {path.name} (kept: "
                              f"{[v for v, _ in list_checkpoints(self.dir)]})")
        return [(key, path.read_bytes(), CHECKPOINT_ENCODING)]

    def _answer(self, key: str, params: str) -> Iterator[tuple[str, bytes, str]]:
        # served from a Zenoh thread: only the cached encoding (never encodes during an update
        # without the lock; the lock is held only while swapping versions)
        yield self.keys.weights, self._weights_payload(), MSGPACK_ENCODING

    def run(self, stop: threading.Event, session: TransportSession | None = None) -> LearnerCore:
        try:
            if session is None:
                with open_session(self.config.transport) as s:
                    return self._run(s, stop)
            return self._run(session, stop)
        finally:
            if self._tb is not None:
                self._tb.close()
                self._tb = None

    def _disk(self, what: str, write, *args) -> bool:
        """Run one file write; an OSError (disk full, folder unwritable) is logged (at most
        once per ``DISK_LOG_S`` per file) and counted in ``disk_errors``, never raised: the
        learner trains on and a later write may succeed. Whether it was written."""
        try:
            write(*args)
            return True
        except OSError as e:
            self.disk_errors[what] = self.disk_errors.get(what, 0) + 1
            now = time.monotonic()
            if now - self._disk_logged.get(what, -DISK_LOG_S) >= DISK_LOG_S:
                self._disk_logged[what] = now
                log.error("cannot write %s (%s); training goes on (%d failure(s) so far)",
                          what, e, self.disk_errors[what])
            return False

    def _status(self, extra: dict | None = None) -> None:
        with self._lock:
            alive, lost = sorted(self.actors_alive), self.actors_lost
        st = {**self.core.counters(), "pending": len(self.core.pending),
              "chunks_per_s": round(self._received.overall, 3),
              "samples_per_s": round(self._samples.overall, 3), "time": time.time(),
              "checkpoints": self.notices[-3:], "disk_errors": dict(self.disk_errors),
              "offered": self.core.offered, "unattributed": self.core.unattributed,
              "streams": self.core.ledger.report(),
              "actors_alive": alive, "actors_lost": lost,
              **(extra or {})}
        self._disk("learner_status.json", write_json_atomic, self.status_path, st)

    def _run(self, session: TransportSession, stop: threading.Event) -> LearnerCore:
        core, cfg = self.core, self.config
        self._disk("config.json", write_json_atomic, self.dir / "config.json",
                   cfg.model_dump(mode="json"))
        session.liveliness_token(self.keys.alive("learner", LEARNER_ID))
        session.watch_liveliness(self.keys.alive_role("actor"), self._actor_seen)
        inbox = session.inbox(self.keys.traj_all, maxlen=cfg.services.inbox_limit)
        weights_pub = session.publisher(self.keys.weights)
        notice_pub = session.publisher(self.keys.checkpoint)
        self._weights_payload()
        session.queryable(self.keys.weights, self._answer)
        session.queryable(self.keys.checkpoint, self._answer_notices)
        session.queryable(self.keys.checkpoint_files, self._answer_checkpoint)
        if cfg.transport.adminspace:
            self.locators = session.locators()
        weights_pub.put(self._weights_payload())
        self.ready.set()
        done = 0
        last_status = 0.0
        last_publish = time.monotonic()
        try:
            while not stop.is_set():
                if time.monotonic() - last_publish >= cfg.services.weights_republish_s:
                    weights_pub.put(self._weights_payload())  # actors re-sync on their own
                    last_publish = time.monotonic()
                item = inbox.get(timeout=0.1)
                items = ([item] if item is not None else []) + inbox.drain()
                for it in items:
                    self._received.add(1)
                    core.offer(it.payload, it.auth)
                while core.ready and not stop.is_set():
                    res = core.update()
                    if res is None:  # rejected batch, rolled back and counted
                        continue
                    done += 1
                    self._samples.add(res.samples)
                    weights_pub.put(self._weights_payload())
                    last_publish = time.monotonic()
                    self._log(res)
                    if core.checkpoint_due:
                        self._checkpoint(notice_pub)
                    if self.max_updates is not None and done >= self.max_updates:
                        stop.set()
                if time.monotonic() - last_status > 1.0:
                    self._status({"inbox_overflow": inbox.overflowed})
                    last_status = time.monotonic()
        finally:
            if core.version != self._last_checkpoint and core.updates > 0:
                self._checkpoint(notice_pub)
            self._status({"inbox_overflow": inbox.overflowed, "stopped": True})
        return core

    def _checkpoint(self, publisher) -> None:
        """Write a checkpoint and announce it; a failed write (disk full) announces nothing
        and leaves no file behind (save_policy writes a temp file, renamed only once whole)."""
        notice = None

        def write() -> None:
            nonlocal notice
            notice = self.core.checkpoint()

        if not self._disk("checkpoint", write) or notice is None:
            return
        payload = notice.encode(self.config.transport.max_message_bytes)
        with self._lock:
            self._notice_payloads = [payload]
        publisher.put(payload)
        self.notices.append(notice.path)
        self._last_checkpoint = notice.version
        log.info("checkpoint v%d: %s", notice.version, Path(notice.path).name)

    def _log(self, res: UpdateResult) -> None:
        row = {
            "time": time.time(), "version": res.version, "updates": res.updates,
            "samples": res.samples, "update_s": round(res.update_s, 4),
            "samples_per_s": round(res.samples / res.update_s, 3) if res.update_s else None,
            "mean_reward": res.mean_reward, "episode_ends": res.episode_ends,
            "max_lag": max(res.lags), "chunk_versions": res.chunk_versions,
            "env_steps": self.core.env_steps,
            "rejects": self.core.rejects.total, **res.stats}
        self._disk("learner.jsonl", append_jsonl, self.metrics_path, row)
        self._disk("tensorboard", self._tensorboard, row)

    def _tensorboard(self, row: dict) -> None:
        """The numbers of a learner.jsonl line as ``learner/<name>`` scalars of the run's
        TensorBoard event file (``<run>/tb/``), stepped by env steps (cleanrl's global_step)."""
        if self._tb is None:
            self._tb = ScalarEventWriter(self.dir / "tb")
        self._tb.add_scalars(int(row["env_steps"]), {
            f"learner/{k}": v for k, v in row.items() if k not in ("time", "env_steps")},
            wall_time=row["time"])
