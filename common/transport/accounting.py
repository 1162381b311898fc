"""Every trajectory chunk accounted for (issue 11).

Each chunk names its stream, ``(actor id, actor incarnation)``, and its place in it, ``seq``
(0, 1, 2, ... per stream). One publisher's samples arrive in order, so the learner's
:class:`Ledger` knows, for each stream, how many chunks were sent up to the newest it saw
(``last seq + 1``) and what became of each: ``used`` by an update, dropped by a reason
(stale, bad_shape, update_failed, ...), still ``pending`` at the learner, or ``missing``
(a gap in the sequence: lost before the learner listened, dropped by a full inbox, or by
Zenoh). A ``duplicate`` (a seq already seen: a replay) is rejected and counted apart.

With the actors' own ``sent`` counts (:func:`balance`), the run's books close exactly::

    sent = used + dropped + missing + pending + not_received

where ``not_received`` are the chunks an actor sent after the newest one the learner saw
(in flight when the learner stopped). Payloads that could not be decoded name no stream and
are counted apart (``unattributed``).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from common.transport.messages import TrajectoryChunk
from common.transport.staleness import DUPLICATE


def stream_id(actor_id: str, actor_incarnation: int) -> str:
    """``<actor>@<incarnation>``: the key of one stream in reports."""
    return f"{actor_id}@{actor_incarnation}"


@dataclass
class Stream:
    """What became of one actor incarnation's chunks at the learner."""

    next_seq: int = 0  # 1 + the newest seq seen
    received: int = 0  # decoded chunks, duplicates excluded
    used: int = 0
    missing: int = 0  # sequence gaps
    duplicates: int = 0
    dropped: dict[str, int] = field(default_factory=dict)  # by reason

    @property
    def pending(self) -> int:
        return self.received - self.used - sum(self.dropped.values())

    def report(self) -> dict[str, Any]:
        return {"seen_up_to": self.next_seq, "received": self.received, "used": self.used,
                "dropped": dict(self.dropped), "missing": self.missing,
                "pending": self.pending, "duplicates": self.duplicates}


class Ledger:
    """Per-stream books of the learner (module docstring); thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.streams: dict[str, Stream] = {}

    def receive(self, chunk: TrajectoryChunk) -> bool:
        """Book a decoded chunk's arrival; False for a duplicate (reject it)."""
        with self._lock:
            s = self.streams.setdefault(stream_id(chunk.actor_id, chunk.actor_incarnation),
                                        Stream())
            if chunk.seq < s.next_seq:
                s.duplicates += 1
                return False
            s.missing += chunk.seq - s.next_seq
            s.next_seq = chunk.seq + 1
            s.received += 1
            return True

    def _stream(self, chunk: TrajectoryChunk) -> Stream:
        # setdefault: a chunk handed to the learner directly (bench train) was never received
        return self.streams.setdefault(stream_id(chunk.actor_id, chunk.actor_incarnation),
                                       Stream())

    def used(self, chunk: TrajectoryChunk) -> None:
        with self._lock:
            self._stream(chunk).used += 1

    def dropped(self, chunk: TrajectoryChunk, reason: str) -> None:
        """Book a received chunk dropped for ``reason`` (after :meth:`receive`)."""
        with self._lock:
            d = self._stream(chunk).dropped
            d[reason] = d.get(reason, 0) + 1

    def report(self) -> dict[str, dict[str, Any]]:
        with self._lock:
            return {k: s.report() for k, s in sorted(self.streams.items())}


def balance(streams: Mapping[str, Mapping[str, Any]], sent: Mapping[str, int]
            ) -> dict[str, Any]:
    """The run's books from the learner's stream reports (:meth:`Ledger.report`) and each
    stream's ``sent`` count (the actors'): totals, per-stream ``not_received`` and whether
    ``sent == used + dropped + missing + pending + not_received`` holds for every stream."""
    total = {"sent": 0, "used": 0, "dropped": {}, "missing": 0, "pending": 0,
             "not_received": 0, "duplicates": 0}
    rows, balanced = {}, True
    for sid in sorted(set(streams) | set(sent)):
        st = streams.get(sid, {})
        n = int(sent.get(sid, 0))
        seen = int(st.get("seen_up_to", 0))
        dropped = dict(st.get("dropped", {}))
        row = {"sent": n, "used": int(st.get("used", 0)), "dropped": dropped,
               "missing": int(st.get("missing", 0)), "pending": int(st.get("pending", 0)),
               "not_received": n - seen, "duplicates": int(st.get("duplicates", 0))}
        explained = (row["used"] + sum(dropped.values()) + row["missing"] + row["pending"]
                     + row["not_received"])
        row["balanced"] = sid in sent and explained == n and n >= seen
        balanced &= row["balanced"]
        rows[sid] = row
        for k in ("sent", "used", "missing", "pending", "not_received", "duplicates"):
            total[k] += row[k]
        for k, v in dropped.items():
            total["dropped"][k] = total["dropped"].get(k, 0) + v
    return {**total, "balanced": balanced, "streams": rows}


__all__ = ["DUPLICATE", "Ledger", "Stream", "balance", "stream_id"]
