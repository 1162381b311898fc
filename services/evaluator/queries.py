"""What the evaluator's queryable on ``ssag/<run>/metrics/**`` answers, from its store.

* ``metrics/latest``: the newest record plus the evaluator's counters;
* ``metrics/v/<N>``: the record of version N;
* ``metrics/category/<cat>``: that goal's metrics in the newest version with episodes of it;
* a key expression with wildcards (``metrics/**``, ``metrics/v/*``, ``metrics/v/1$*``):
  every concrete key above that it matches (:func:`key_matches`, Zenoh's ``*``, ``**`` and
  ``$*``), none being no error.

A concrete key with nothing behind it is a :class:`LookupError` and a key that is not one of
these a :class:`~common.transport.keys.KeyExprError`: the session turns both into error
replies (expected misses, logged without a traceback)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

from common.categories import GOAL_CLASSES
from common.transport.keys import RunKeys, category_chunk
from common.transport.messages import JSON_ENCODING, metrics_json
from services.evaluator.records import category_record
from services.evaluator.store import EvalStore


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


def is_wildcard(key: str) -> bool:
    """Whether ``key`` is a key expression with wildcards rather than a concrete key."""
    return "*" in key


class MetricsReplies:
    """The metrics replies of one run's ``store`` (module docstring); ``counters()`` gives
    the evaluator counters that ``latest`` carries. Not locked: the caller holds the lock
    that guards the store."""

    def __init__(self, keys: RunKeys, store: EvalStore,
                 counters: Callable[[], dict[str, int]]) -> None:
        self.keys = keys
        self.store = store
        self.counters = counters

    def latest(self) -> dict[str, Any] | None:
        """The ``metrics/latest`` reply: the newest record plus the current counters."""
        rec = self.store.latest()
        return None if rec is None else {**rec, "evaluator_counters": self.counters()}

    def category(self, chunk: str) -> dict[str, Any] | None:
        """The ``metrics/category/<chunk>`` reply: that goal's metrics in the newest version
        that has episodes of it (None if none has; :class:`LookupError` for a chunk that
        names no goal category)."""
        names = {category_chunk(g): g for g in GOAL_CLASSES}
        if chunk not in names:
            raise LookupError(f"unknown goal category {chunk!r}; known: {sorted(names)}")
        for v in reversed(self.store.versions()):
            rec = self.store.get(v)
            assert rec is not None
            reply = category_record(rec, names[chunk])
            if reply is not None:
                return reply
        return None

    def concrete(self, record_only: dict[str, Any] | None = None
                 ) -> Iterator[tuple[str, bytes]]:
        """Every concrete metrics key with its JSON payload, or only those that the new
        ``record_only`` changed (its version, ``latest`` if it is the newest, its goals)."""
        versions = self.store.versions()
        if record_only is not None:
            versions = [record_only["version"]]
        latest = self.latest()
        if latest is not None and (record_only is None or latest["version"] in versions):
            yield self.keys.metrics_latest, metrics_json(latest)
        for v in versions:
            rec = self.store.get(v)
            if rec is not None:
                yield self.keys.metrics_version(v), metrics_json(rec)
        goals = GOAL_CLASSES if record_only is None else tuple(record_only.get("per_goal", {}))
        for g in goals:
            reply = self.category(category_chunk(g))
            if reply is not None:
                yield self.keys.metrics_category(g), metrics_json(reply)

    def answer(self, key: str) -> list[tuple[str, bytes, str]]:
        """The replies ``(key, payload, encoding)`` to a query on ``key`` (module docstring)."""
        if is_wildcard(key):
            return [(k, p, JSON_ENCODING) for k, p in self.concrete() if key_matches(key, k)]
        q = self.keys.parse_metrics(key)  # KeyExprError → error reply naming the key
        if q.kind == "latest":
            reply = self.latest()
            what = "no checkpoint has been evaluated yet"
        elif q.kind == "version":
            assert q.version is not None
            reply = self.store.get(q.version)
            what = (f"version {q.version} has not been evaluated (evaluated: "
                    f"{self.store.versions()})")
        else:
            assert q.category is not None
            reply = self.category(q.category)
            what = f"no evaluated version has episodes of category {q.category!r}"
        if reply is None:
            raise LookupError(what)
        return [(key, metrics_json(reply), JSON_ENCODING)]


__all__ = ["MetricsReplies", "is_wildcard", "key_matches"]
