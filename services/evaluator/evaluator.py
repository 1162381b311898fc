"""The evaluator service (issue 5): benchmark every checkpoint the learner announces.

One :class:`Evaluator` owns, on a :class:`~common.transport.session.TransportSession` it is
given (the caller opens and closes the session):

* a queued subscription to checkpoint notices ``ssag/<run>/checkpoint``
  (:class:`~common.transport.messages.CheckpointNotice`);
* a queryable on ``ssag/<run>/metrics/**`` answering ``latest``, ``v/<N>`` and
  ``category/<cat>`` with JSON text (encoding ``application/json``); a wildcard query
  (``metrics/**``, ``metrics/v/*``, ...) is answered with every concrete key it matches
  (:mod:`services.evaluator.queries`);
* the liveliness token ``ssag/<run>/alive/evaluator/<id>``.

For each notice (:meth:`Evaluator.handle_notice`): decode it (malformed → rejected, counted);
skip a version already in the store (restart-safe: the store is reloaded from disk; a version
number of another learner incarnation is evaluated anew, the older record kept aside); fetch the
checkpoint's bytes by version from the learner (``ssag/<run>/ckpt/<N>``, a signed reply; else
this evaluator's own ``<checkpoint_root>/policy_v<N>.pt``; never a path named by a message),
check their SHA-256 against the notice and load those same bytes with
``torch.load(weights_only=True)`` (:mod:`services.evaluator.checkpoints`; missing file,
mismatch, unloadable → rejected, counted); play the fixed held-out episode set (val split
unless told otherwise; test only when asked for explicitly) with the greedy ``ssag-ppo``
agent in this process (:func:`common.agents.harness.run_episode`), summarise it as ``bench
nav`` does (:mod:`services.evaluator.records`: SR, SPL, DTS with 95 % bootstrap intervals per
goal and source), store the record atomically (:mod:`services.evaluator.store`) and publish
it on ``metrics/v/<N>``, ``metrics/latest`` and ``metrics/category/<cat>``.

:meth:`Evaluator.poll` takes every notice waiting and evaluates only the newest version not yet
evaluated; the older ones are counted as ``superseded`` (checkpoints arriving faster than they
can be evaluated).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from common.config import SSAGConfig
from common.transport.codec import MessageError
from common.transport.keys import RunKeys
from common.transport.messages import JSON_ENCODING, CheckpointNotice
from common.transport.session import TransportSession
from services.evaluator.checkpoints import CheckpointRejected, load_verified_bytes
from services.evaluator.queries import MetricsReplies
from services.evaluator.records import (
    AGENT_NAME,
    version_record,
)
from services.evaluator.store import EvalStore

log = logging.getLogger(__name__)

EVAL_SPLITS = ("train", "val", "test")
#: Counter names (all start at 0; ``rejected_<reason>`` for malformed notices come from
#: :class:`~common.transport.codec.Reason`).
COUNTERS = ("notices_received", "evaluated", "already_evaluated", "superseded",
            "rejected_missing_file", "rejected_hash_mismatch", "rejected_unloadable",
            "interrupted", "eval_errors", "inbox_overflowed")


class EvaluationInterrupted(RuntimeError):
    """The stop event was set while episodes were running; nothing was stored."""


@dataclass(frozen=True)
class Outcome:
    """What became of one notice: ``evaluated`` (``record`` set), ``already_evaluated`` or
    ``rejected`` (``reason`` = the counter that was raised, ``detail`` = why)."""

    status: Literal["evaluated", "already_evaluated", "rejected"]
    version: int | None
    reason: str | None = None
    detail: str = ""
    record: dict[str, Any] | None = field(default=None, repr=False)


class Evaluator:
    """The evaluator service on an open session (module docstring).

    ``Evaluator(config, session, run_dir)`` declares its subscription, queryable and token
    at once and loads its store from ``<run_dir>/eval``; :meth:`poll` / :meth:`run_forever`
    evaluate; :meth:`close` undeclares everything (the session stays open: its owner closes
    it). ``episodes`` held-out episodes of ``split`` (:func:`~common.agents.harness.
    benchmark_episodes` with ``seed`` over ``sources``) are chosen once, so every version is
    measured on the same set. Checkpoint bytes are fetched from the learner by version
    (``ssag/<run>/ckpt/<N>``, up to ``fetch_timeout_s``), else read from
    ``<checkpoint_root>/policy_v<N>.pt`` (default ``<run_dir>/checkpoints``)."""

    def __init__(self, config: SSAGConfig, session: TransportSession,
                 run_dir: str | os.PathLike[str], *, episodes: int = 6, split: str = "val",
                 seed: int = 0, sources: Sequence[str] = ("r2v", "procthor", "generated"),
                 evaluator_id: str | None = None,
                 checkpoint_root: str | os.PathLike[str] | None = None,
                 max_waiting_notices: int = 64, catalog: Any = None,
                 fetch_timeout_s: float = 30.0, min_start_distance: float = 3.0,
                 baseline: str | None = "ssag") -> None:
        from common.agents.harness import benchmark_episodes
        from common.ssag.cooccurrence import load_cooccurrence
        from common.world.catalog import SceneCatalog

        if split not in EVAL_SPLITS:
            raise ValueError(f"evaluation split must be one of {EVAL_SPLITS}, got {split!r}")
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
        if split == "test":
            log.warning("evaluating on the TEST split: use this for the final report only")
        self.config = config
        self.session = session
        self.keys = RunKeys(config.transport.run_id)
        self.run_dir = Path(run_dir)
        self.split = split
        self.seed = int(seed)
        self.evaluator_id = evaluator_id or f"evaluator-{os.getpid()}"
        self.checkpoint_root = (Path(checkpoint_root) if checkpoint_root is not None
                                else self.run_dir / "checkpoints")
        self.fetch_timeout_s = fetch_timeout_s
        self.store = EvalStore(self.run_dir / "eval")
        self._tb = None  # <run>/tb/ event file, opened at the first evaluated version
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self.replies = MetricsReplies(self.keys, self.store, self.stats)
        self._lock = threading.RLock()  # store + counters: evaluation vs. Zenoh callbacks
        self._closed = threading.Event()
        self._stop_event: threading.Event | None = None
        self.catalog = catalog or SceneCatalog(config.world, config.env.agent,
                                               sources=tuple(sources))
        self.episodes = benchmark_episodes(self.catalog, config, split, episodes, seed=seed,
                                           min_start_distance=min_start_distance)
        if not self.episodes:
            raise ValueError(f"no {split} episodes starting >= {min_start_distance:g} m in "
                             f"sources {list(sources)}")
        if baseline is not None:
            from common.agents.registry import AGENTS

            if baseline not in AGENTS:
                raise ValueError(f"unknown baseline agent {baseline!r}; known: {sorted(AGENTS)}")
        self.baseline = baseline
        self._baseline_results: list[Any] | None = None
        self._scenes: dict[str, Any] = {}
        self._cooccurrence = load_cooccurrence()
        self._handles: list[Any] = []
        try:
            self._inbox = session.inbox(self.keys.checkpoint, maxlen=max_waiting_notices,
                                        remote_only=False)
            self._handles.append(self._inbox)
            self._handles.append(session.queryable(self.keys.metrics_all, self._answer))
            self._handles.append(session.liveliness_token(
                self.keys.alive("evaluator", self.evaluator_id)))
        except Exception:
            self.close()
            raise
        log.info("evaluator %s: %d %s episodes, %d version(s) in the store", self.evaluator_id,
                 len(self.episodes), split, len(self.store.versions()))

    # --- lifecycle ----------------------------------------------------------------------------
    def close(self) -> None:
        """Stop a running evaluation at its next episode and undeclare everything."""
        self._closed.set()
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def stats(self) -> dict[str, int]:
        """A copy of the counters (module docstring; :data:`COUNTERS`)."""
        with self._lock:
            self.counters["inbox_overflowed"] = self._inbox.overflowed
            return dict(self.counters)

    def _stopping(self) -> bool:
        return self._closed.is_set() or (self._stop_event is not None
                                         and self._stop_event.is_set())

    def _count(self, name: str) -> None:
        with self._lock:
            self.counters[name] = self.counters.get(name, 0) + 1

    # --- notices ------------------------------------------------------------------------------
    def run_forever(self, stop_event: threading.Event, poll_s: float = 0.2) -> None:
        """Evaluate notices until ``stop_event`` is set (an evaluation under way stops at its
        next episode, unstored). Errors of one evaluation are logged and counted
        (``eval_errors``), never fatal."""
        self._stop_event = stop_event
        self.catch_up()
        while not self._stopping():
            try:
                self.poll(poll_s)
            except EvaluationInterrupted:
                self._count("interrupted")
            except Exception:
                log.exception("evaluation failed")
                self._count("eval_errors")

    def catch_up(self, timeout: float = 2.0) -> int:
        """Ask the learner for its newest checkpoint's notice (announced while this evaluator
        was down, or before its subscription was known) and queue it as if it had just
        arrived; how many came. :meth:`poll` then evaluates it unless already done."""
        replies, _ = self.session.get(self.keys.checkpoint,
                                      timeout=min(timeout, self.config.transport.query_timeout_s))
        for r in replies:
            self._inbox._push(r)
        if replies:
            log.info("caught up on %d checkpoint notice(s) from the learner", len(replies))
        return len(replies)

    def poll(self, timeout: float = 0.0) -> Outcome | None:
        """Wait up to ``timeout`` s for notices; take all that wait, and evaluate the newest
        version not yet evaluated (falling back to the next newest if it is rejected); the
        others are counted (``superseded`` / ``already_evaluated`` / ``rejected_*``). None if
        no notice came; else the outcome of the last notice handled."""
        first = self._inbox.get(timeout)
        if first is None:
            return None
        notices: dict[tuple[int, int], CheckpointNotice] = {}
        outcome: Outcome | None = None
        for item in (first, *self._inbox.drain()):
            self._count("notices_received")
            n = self._decode(item.payload, item.auth)
            if isinstance(n, Outcome):
                outcome = n
            elif self.store.has(n.version, n.incarnation) or (n.incarnation,
                                                                 n.version) in notices:
                self._count("already_evaluated")
                outcome = Outcome("already_evaluated", n.version)
            else:
                notices[n.incarnation, n.version] = n
        for k, key in enumerate(sorted(notices, reverse=True)):
            outcome = self.evaluate_notice(notices[key])
            if outcome.status == "evaluated":
                with self._lock:
                    self.counters["superseded"] += len(notices) - k - 1
                self._write_index()
                break
        return outcome

    def handle_notice(self, payload: bytes, auth: str | None = None) -> Outcome:
        """Decode one notice payload (msgpack) and evaluate it now (module docstring);
        ``auth`` is the session's verdict on its signature (None: signed or no secret)."""
        self._count("notices_received")
        n = self._decode(payload, auth)
        return n if isinstance(n, Outcome) else self.evaluate_notice(n)

    def _decode(self, payload: bytes, auth: str | None = None) -> CheckpointNotice | Outcome:
        if auth is not None:
            return self._reject(None, f"rejected_{auth}", "not signed with the run secret")
        try:
            return CheckpointNotice.decode(payload, self.config.transport.max_message_bytes)
        except MessageError as e:
            return self._reject(None, f"rejected_{e.reason.value}", str(e))

    def _reject(self, version: int | None, reason: str, detail: str) -> Outcome:
        log.warning("checkpoint notice v%s rejected (%s): %s", version, reason, detail)
        self._count(reason)
        self._write_index()
        return Outcome("rejected", version, reason, detail)

    def _fetch(self, version: int) -> tuple[bytes, str]:
        """The bytes of checkpoint ``version`` and where they came from: asked of the
        learner's queryable ``ckpt/<N>`` (signed replies only), else read from the regular
        file ``<checkpoint_root>/policy_v<N>.pt`` of this evaluator's own configuration.
        Never a path named by a message (a notice's ``path`` is for people only)."""
        key = self.keys.checkpoint_file(version)
        replies, errors = self.session.get(key, timeout=self.fetch_timeout_s)
        signed = [r for r in replies if r.auth is None and r.key == key]
        if signed:
            return signed[0].payload, key
        local = self.checkpoint_root / f"policy_v{version:06d}.pt"
        if local.is_file():  # a regular file: never a FIFO or a device
            try:
                return local.read_bytes(), str(local)
            except OSError as e:
                errors.append(f"{local}: {e}")
        why = "; ".join([*errors, *(f"dropped reply: {r.auth}" for r in replies
                                    if r.auth is not None)]) or "no answer"
        raise CheckpointRejected("rejected_missing_file", f"v{version}: the learner did not "
                                 f"serve {key} ({why}) and {local} is not a file")

    def evaluate_notice(self, notice: CheckpointNotice) -> Outcome:
        """Fetch (:meth:`_fetch`), verify and load
        (:func:`~services.evaluator.checkpoints.load_verified_bytes`), benchmark, store and
        publish one decoded notice."""
        v = notice.version
        if self.store.has(v, notice.incarnation):
            self._count("already_evaluated")
            return Outcome("already_evaluated", v)
        try:
            data, source = self._fetch(v)
            network, stored_counters = load_verified_bytes(self.config, data,
                                                           notice.content_hash, source)
        except CheckpointRejected as e:
            return self._reject(v, e.reason, e.detail)
        record = self._benchmark(notice, network, stored_counters, source)
        with self._lock:
            self.store.put(record, self.counters)
            self.counters["evaluated"] += 1
        self._write_index()
        self._tensorboard(record)
        self._publish(record)
        log.info("v%d: SR %.3f SPL %.3f DTS %.2f over %d %s episodes", v, record["SR"] or 0.0,
                 record["SPL"] or 0.0, record["DTS"] or 0.0, record["episodes"], self.split)
        return Outcome("evaluated", v, record=record)

    def _tensorboard(self, record: dict[str, Any]) -> None:
        """The version's headline metrics in the run's TensorBoard files (``<run>/tb/``),
        stepped by the checkpoint's env steps like the learner's; a failed write is logged."""
        from common.eventfile import ScalarEventWriter
        from services.evaluator.records import record_scalars

        try:
            if self._tb is None:
                self._tb = ScalarEventWriter(self.run_dir / "tb")
            step = record.get("training", {}).get("env_steps", record["version"])
            self._tb.add_scalars(int(step), record_scalars(record))
        except OSError as e:
            log.warning("tensorboard: %s", e)

    def _write_index(self) -> None:
        counters = self.stats()
        with self._lock:
            self.store.write_index(counters)

    # --- benchmarking -------------------------------------------------------------------------
    def _scene(self, name: str) -> Any:
        if name not in self._scenes:
            self._scenes[name] = self.catalog.load(self.catalog.find(name))
        return self._scenes[name]

    def _benchmark(self, notice: CheckpointNotice, network: Any,
                   stored_counters: dict[str, int | float], path: str) -> dict[str, Any]:
        """Play the episode set greedily with ``network`` and build the version's record
        (:func:`~services.evaluator.records.version_record`)."""
        from common.agents.harness import run_episode
        from common.agents.policy_agent import PolicyAgent
        from common.world.sim.env import ObjectNavEnv

        t0 = time.perf_counter()
        results = []
        for ep in self.episodes:
            if self._stopping():
                raise EvaluationInterrupted(f"v{notice.version}: stopped after "
                                            f"{len(results)}/{len(self.episodes)} episodes")
            env = ObjectNavEnv(self.config, scenes=[self._scene(ep.scene)], episodes=[ep])
            agent = PolicyAgent(self.config, self._cooccurrence, network, seed=ep.seed,
                                sample=False)
            results.append(run_episode(env, agent, ep, keep_trajectory=False))
        paired = None
        if self.baseline is not None:
            from services.evaluator.baseline import paired_against

            paired = paired_against(results, self._baseline(), self.baseline)
        return version_record(run=self.keys.run, notice=notice, split=self.split,
                              seed=self.seed, evaluator_id=self.evaluator_id, results=results,
                              stored_counters=stored_counters, path=path,
                              wall_s=time.perf_counter() - t0, paired=paired)

    def _baseline(self) -> list[Any]:
        """The baseline agent's results on the episode set: played once per run (on the first
        version evaluated) and kept in ``eval/baseline_<agent>.json``
        (:mod:`services.evaluator.baseline`)."""
        from common.agents.harness import run_episode
        from common.agents.registry import make_agent
        from common.world.sim.env import ObjectNavEnv
        from services.evaluator.baseline import baseline_key, load_or_play_baseline

        assert self.baseline is not None
        if self._baseline_results is None:
            def play() -> list[Any]:
                log.info("playing the baseline %s on %d episodes (once per run)",
                         self.baseline, len(self.episodes))
                out = []
                for ep in self.episodes:
                    if self._stopping():
                        raise EvaluationInterrupted("stopped while playing the baseline")
                    env = ObjectNavEnv(self.config, scenes=[self._scene(ep.scene)],
                                       episodes=[ep])
                    agent = make_agent(self.baseline, self.config, seed=ep.seed)
                    out.append(run_episode(env, agent, ep, keep_trajectory=False))
                return out

            key = baseline_key(self.baseline, self.episodes,
                               self.config.model_dump(mode="json", exclude={"transport"}))
            self._baseline_results = load_or_play_baseline(
                self.run_dir / "eval" / f"baseline_{self.baseline}.json", self.baseline, key,
                play)
        return self._baseline_results

    # --- replies ------------------------------------------------------------------------------
    def _publish(self, record: dict[str, Any]) -> None:
        """Put the keys the new ``record`` changed (v/<N>, latest, its categories)."""
        with self._lock:
            replies = list(self.replies.concrete(record_only=record))
        for key, payload in replies:
            self.session.put(key, payload, JSON_ENCODING)

    def _answer(self, key: str, parameters: str) -> list[tuple[str, bytes, str]]:
        """Queryable handler (runs in a Zenoh thread; reads only the in-memory store)."""
        with self._lock:
            return self.replies.answer(key)


__all__ = ["AGENT_NAME", "COUNTERS", "EVAL_SPLITS", "EvaluationInterrupted", "Evaluator",
           "Outcome"]
