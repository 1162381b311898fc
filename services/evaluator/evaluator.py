"""The evaluator service (issue 5): benchmark every checkpoint the learner announces.

One :class:`Evaluator` owns, on a :class:`~common.transport.session.TransportSession` it is
given (the caller opens and closes the session):

* a queued subscription to checkpoint notices ``ssag/<run>/checkpoint``
  (:class:`~common.transport.messages.CheckpointNotice`);
* a queryable on ``ssag/<run>/metrics/**`` answering ``latest``, ``v/<N>`` and
  ``category/<cat>`` with JSON text (encoding ``application/json``); a wildcard query
  (``metrics/**``, ``metrics/v/*``, ...) is answered with every concrete key it matches;
* the liveliness token ``ssag/<run>/alive/evaluator/<id>``.

For each notice (:meth:`Evaluator.handle_notice`): decode it (malformed → rejected, counted);
skip a version already in the store (restart-safe: the store is reloaded from disk); read the
checkpoint file and check its SHA-256 against the notice (missing file / mismatch → rejected,
counted); load it with ``torch.load(weights_only=True)`` (:func:`common.policy.ppo.load_policy`;
unloadable → rejected, counted); play the fixed held-out episode set (val split unless told
otherwise; test only when asked for explicitly) with the greedy ``ssag-ppo`` agent in this
process (:func:`common.agents.harness.run_episode`), summarise it as ``bench nav`` does
(:func:`bench.nav.summarise`: SR, SPL, DTS with 95 % bootstrap intervals per goal and
source), store the record atomically (:mod:`services.evaluator.store`) and publish it on
``metrics/v/<N>``, ``metrics/latest`` and ``metrics/category/<cat>``.

:meth:`Evaluator.poll` takes every notice waiting and evaluates only the newest version not yet
evaluated; the older ones are counted as ``superseded`` (checkpoints arriving faster than they
can be evaluated). The checkpoint bytes that were hashed are the bytes that are loaded (no
second read of the file).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from common.categories import GOAL_CLASSES
from common.config import SSAGConfig
from common.transport.codec import MessageError
from common.transport.keys import RunKeys, category_chunk
from common.transport.messages import JSON_ENCODING, CheckpointNotice, metrics_json
from common.transport.session import TransportSession
from services.evaluator.store import EvalStore

log = logging.getLogger(__name__)

AGENT_NAME = "ssag-ppo"
RECORD_SCHEMA = "ssag.metrics"
RECORD_SCHEMA_VERSION = 1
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


def sha256_hex(data: bytes) -> str:
    """SHA-256 of ``data`` as 64 lowercase hex digits (the notice's ``content_hash``)."""
    return hashlib.sha256(data).hexdigest()


class _NamedBytes(io.BytesIO):
    """Checkpoint bytes that print as the file they came from (in load errors)."""

    def __init__(self, data: bytes, name: str) -> None:
        super().__init__(data)
        self.label = name

    def __str__(self) -> str:
        return self.label


def _chunk_matches(pattern: str, chunk: str) -> bool:
    if pattern == "*":
        return bool(chunk)
    if "$*" not in pattern:
        return pattern == chunk
    parts = pattern.split("$*")
    if not chunk.startswith(parts[0]) or not chunk.endswith(parts[-1]):
        return False
    pos, end = len(parts[0]), len(chunk) - len(parts[-1])
    for mid in parts[1:-1]:
        found = chunk.find(mid, pos, end)
        if found < 0:
            return False
        pos = found + len(mid)
    return pos <= end


def key_matches(pattern: str, key: str) -> bool:
    """Whether the key expression ``pattern`` (``*`` = one chunk, ``**`` = any number of chunks,
    ``$*`` = any part of a chunk) includes the concrete ``key``."""
    p, k = pattern.split("/"), key.split("/")
    memo: dict[tuple[int, int], bool] = {}

    def match(i: int, j: int) -> bool:
        if (i, j) not in memo:
            if i == len(p):
                memo[i, j] = j == len(k)
            elif p[i] == "**":
                memo[i, j] = match(i + 1, j) or (j < len(k) and match(i, j + 1))
            else:
                memo[i, j] = j < len(k) and _chunk_matches(p[i], k[j]) and match(i + 1, j + 1)
        return memo[i, j]

    return match(0, 0)


def _is_wildcard(key: str) -> bool:
    return "*" in key


class Evaluator:
    """The evaluator service on an open session (module docstring).

    ``Evaluator(config, session, run_dir)`` declares its subscription, queryable and token
    at once and loads its store from ``<run_dir>/eval``; :meth:`poll` / :meth:`run_forever`
    evaluate; :meth:`close` undeclares everything (the session stays open: its owner closes
    it). ``episodes`` held-out episodes of ``split`` (:func:`~common.agents.harness.
    benchmark_episodes` with ``seed`` over ``sources``) are chosen once, so every version is
    measured on the same set. Relative checkpoint paths resolve against ``checkpoint_root``
    (default: the working directory)."""

    def __init__(self, config: SSAGConfig, session: TransportSession,
                 run_dir: str | os.PathLike[str], *, episodes: int = 6, split: str = "val",
                 seed: int = 0, sources: Sequence[str] = ("r2v", "procthor", "generated"),
                 evaluator_id: str | None = None,
                 checkpoint_root: str | os.PathLike[str] | None = None,
                 max_waiting_notices: int = 64, catalog: Any = None) -> None:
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
        self.checkpoint_root = Path(checkpoint_root) if checkpoint_root is not None else None
        self.store = EvalStore(self.run_dir / "eval")
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._lock = threading.RLock()  # store + counters: evaluation vs. Zenoh callbacks
        self._closed = threading.Event()
        self._stop_event: threading.Event | None = None
        self.catalog = catalog or SceneCatalog(config.world, config.env.agent,
                                               sources=tuple(sources))
        self.episodes = benchmark_episodes(self.catalog, config, split, episodes, seed=seed)
        if not self.episodes:
            raise ValueError(f"no {split} episodes in sources {list(sources)}")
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
        while not self._stopping():
            try:
                self.poll(poll_s)
            except EvaluationInterrupted:
                self._count("interrupted")
            except Exception:
                log.exception("evaluation failed")
                self._count("eval_errors")

    def poll(self, timeout: float = 0.0) -> Outcome | None:
        """Wait up to ``timeout`` s for notices; take all that wait, and evaluate the newest
        version not yet evaluated (falling back to the next newest if it is rejected); the
        others are counted (``superseded`` / ``already_evaluated`` / ``rejected_*``). None if
        no notice came; else the outcome of the last notice handled."""
        first = self._inbox.get(timeout)
        if first is None:
            return None
        notices: dict[int, CheckpointNotice] = {}
        outcome: Outcome | None = None
        for item in (first, *self._inbox.drain()):
            self._count("notices_received")
            n = self._decode(item.payload)
            if isinstance(n, Outcome):
                outcome = n
            elif self.store.has(n.version) or n.version in notices:
                self._count("already_evaluated")
                outcome = Outcome("already_evaluated", n.version)
            else:
                notices[n.version] = n
        for k, version in enumerate(sorted(notices, reverse=True)):
            outcome = self.evaluate_notice(notices[version])
            if outcome.status == "evaluated":
                with self._lock:
                    self.counters["superseded"] += len(notices) - k - 1
                self._write_index()
                break
        return outcome

    def handle_notice(self, payload: bytes) -> Outcome:
        """Decode one notice payload (msgpack) and evaluate it now (module docstring)."""
        self._count("notices_received")
        n = self._decode(payload)
        return n if isinstance(n, Outcome) else self.evaluate_notice(n)

    def _decode(self, payload: bytes) -> CheckpointNotice | Outcome:
        try:
            return CheckpointNotice.decode(payload, self.config.transport.max_message_bytes)
        except MessageError as e:
            return self._reject(None, f"rejected_{e.reason.value}", str(e))

    def _reject(self, version: int | None, reason: str, detail: str) -> Outcome:
        log.warning("checkpoint notice v%s rejected (%s): %s", version, reason, detail)
        self._count(reason)
        self._write_index()
        return Outcome("rejected", version, reason, detail)

    def _resolve(self, path: str) -> Path:
        p = Path(path)
        if p.is_absolute() or self.checkpoint_root is None:
            return p
        return self.checkpoint_root / p

    def evaluate_notice(self, notice: CheckpointNotice) -> Outcome:
        """Verify, load, benchmark, store and publish one decoded notice."""
        from common.policy.network import PolicyNetwork
        from common.policy.ppo import load_policy

        v = notice.version
        if self.store.has(v):
            self._count("already_evaluated")
            return Outcome("already_evaluated", v)
        path = self._resolve(notice.path)
        try:
            data = path.read_bytes()
        except OSError as e:
            return self._reject(v, "rejected_missing_file", f"cannot read {path}: {e}")
        digest = sha256_hex(data)
        if digest != notice.content_hash:
            return self._reject(v, "rejected_hash_mismatch", f"{path}: SHA-256 {digest[:12]}… "
                                f"!= notice {notice.content_hash[:12]}…")
        cfg = self.config
        network = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
        try:
            # load_policy hands its argument to torch.load(weights_only=True), which reads a
            # file object as well as a path: these are exactly the bytes that were hashed.
            stored_counters = load_policy(_NamedBytes(data, str(path)),  # type: ignore[arg-type]
                                          network)
        except ValueError as e:
            return self._reject(v, "rejected_unloadable", str(e))
        network.eval()
        record = self._benchmark(notice, network, stored_counters, str(path))
        with self._lock:
            self.store.put(record, self.counters)
            self.counters["evaluated"] += 1
        self._write_index()
        self._publish(record)
        log.info("v%d: SR %.3f SPL %.3f DTS %.2f over %d %s episodes", v, record["SR"] or 0.0,
                 record["SPL"] or 0.0, record["DTS"] or 0.0, record["episodes"], self.split)
        return Outcome("evaluated", v, record=record)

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
        """Play the episode set greedily with ``network`` and build the version's record."""
        from bench.nav import summarise
        from common.agents.harness import run_episode
        from common.agents.policy_agent import PolicyAgent
        from common.world.env import ObjectNavEnv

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
        s = summarise({AGENT_NAME: results})[AGENT_NAME]
        overall = s["overall"]
        record = {
            "schema": RECORD_SCHEMA, "schema_version": RECORD_SCHEMA_VERSION,
            "run": self.keys.run, "version": notice.version, "agent": AGENT_NAME,
            "split": self.split, "seed": self.seed, "episodes": len(results),
            **_headline(overall),
            "overall": overall, "per_goal": s["per_goal"], "per_source": s["per_source"],
            "wrong_stops": s["wrong_stops"], "mean_collisions": s["mean_collisions"],
            "mean_episode_wall_s": s["mean_wall_s"],
            "training": {**stored_counters, **notice.counters},
            "checkpoint": {"path": path, "sha256": notice.content_hash,
                           "created": notice.created},
            "evaluator": self.evaluator_id, "evaluated_at": time.time(),
            "eval_wall_s": time.perf_counter() - t0,
            "per_episode": [{"episode_id": r.episode_id, "scene": r.scene, "source": r.source,
                             "goal": r.goal, "stopped": r.stopped, "collisions": r.collisions,
                             **r.metrics} for r in results],
        }
        return json.loads(metrics_json(record))  # JSON-clean: NaN/inf → null, numpy → numbers

    # --- replies ------------------------------------------------------------------------------
    def _publish(self, record: dict[str, Any]) -> None:
        for key, payload in self._replies(record_only=record):
            self.session.put(key, payload, JSON_ENCODING)

    def latest_reply(self) -> dict[str, Any] | None:
        """The ``metrics/latest`` reply: the newest record plus the current counters."""
        rec = self.store.latest()
        return None if rec is None else {**rec, "evaluator_counters": self.stats()}

    def category_reply(self, chunk: str) -> dict[str, Any] | None:
        """The ``metrics/category/<chunk>`` reply: that goal's metrics in the newest version
        that has episodes of it (None if none has)."""
        names = {category_chunk(g): g for g in GOAL_CLASSES}
        if chunk not in names:
            raise LookupError(f"unknown goal category {chunk!r}; known: {sorted(names)}")
        name = names[chunk]
        for v in reversed(self.store.versions()):
            rec = self.store.get(v)
            assert rec is not None
            if name in rec.get("per_goal", {}):
                agg = rec["per_goal"][name]
                return {"schema": RECORD_SCHEMA, "schema_version": RECORD_SCHEMA_VERSION,
                        "run": rec["run"], "version": v, "category": name,
                        "split": rec["split"], "episodes": int(agg["success"]["n"]),
                        **_headline(agg), "metrics": agg, "training": rec.get("training", {})}
        return None

    def _replies(self, record_only: dict[str, Any] | None = None
                 ) -> Iterable[tuple[str, bytes]]:
        """Every concrete metrics key with its JSON payload (or those of one new record)."""
        with self._lock:
            return list(self._replies_locked(record_only))

    def _replies_locked(self, record_only: dict[str, Any] | None
                        ) -> Iterable[tuple[str, bytes]]:
        versions = self.store.versions()
        if record_only is not None:
            versions = [record_only["version"]]
        latest = self.latest_reply()
        if latest is not None and (record_only is None or latest["version"] in versions):
            yield self.keys.metrics_latest, metrics_json(latest)
        for v in versions:
            rec = self.store.get(v)
            if rec is not None:
                yield self.keys.metrics_version(v), metrics_json(rec)
        goals = GOAL_CLASSES if record_only is None else tuple(record_only.get("per_goal", {}))
        for g in goals:
            reply = self.category_reply(category_chunk(g))
            if reply is not None:
                yield self.keys.metrics_category(g), metrics_json(reply)

    def _answer(self, key: str, parameters: str) -> list[tuple[str, bytes, str]]:
        """Queryable handler (runs in a Zenoh thread; reads only the in-memory store)."""
        with self._lock:
            return self._answer_locked(key)

    def _answer_locked(self, key: str) -> list[tuple[str, bytes, str]]:
        if _is_wildcard(key):
            return [(k, p, JSON_ENCODING) for k, p in self._replies() if key_matches(key, k)]
        q = self.keys.parse_metrics(key)  # KeyExprError → error reply naming the key
        if q.kind == "latest":
            reply = self.latest_reply()
            what = "no checkpoint has been evaluated yet"
        elif q.kind == "version":
            assert q.version is not None
            rec = self.store.get(q.version)
            reply = rec
            what = f"version {q.version} has not been evaluated (evaluated: " \
                   f"{self.store.versions()})"
        else:
            assert q.category is not None
            reply = self.category_reply(q.category)
            what = f"no evaluated version has episodes of category {q.category!r}"
        if reply is None:
            raise LookupError(what)
        return [(key, metrics_json(reply), JSON_ENCODING)]


def _headline(agg: dict[str, Any]) -> dict[str, Any]:
    """``SR``, ``SPL``, ``DTS`` means and their 95 % intervals from an aggregate."""
    out: dict[str, Any] = {}
    ci: dict[str, list[Any]] = {}
    for name, m in (("SR", "success"), ("SPL", "spl"), ("DTS", "dts")):
        a = agg.get(m, {})
        out[name] = a.get("mean")
        ci[name] = [a.get("ci_low"), a.get("ci_high")]
    out["ci95"] = ci
    return out


__all__ = ["AGENT_NAME", "COUNTERS", "EvaluationInterrupted", "Evaluator", "Outcome",
           "key_matches", "sha256_hex"]
