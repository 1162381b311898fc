"""Policy-lag filtering of trajectory chunks and counting of every rejected message.

Asynchronous actors act with the newest weights they have; by the time a chunk reaches the
learner, the learner may have updated further. Like Sample Factory's ``max_policy_lag``
(NOTES.md), the learner keeps a chunk only if ``learner_version - chunk.policy_version <=
max_lag`` and counts the rest, so PPO's clipped ratio (§4.2) only sees near-on-policy data.
A chunk from a version the learner never published (``policy_version > learner_version``:
another run's actor, or a corrupt tag) is dropped as ``future``.
"""

from __future__ import annotations

import threading

from common.transport.codec import MessageError, Reason
from common.transport.messages import TrajectoryChunk

STALE = "stale"
FUTURE = "future"
#: Chunks of a batch whose PPO update failed (raised, or made a non-finite loss or weight);
#: the update was rolled back.
UPDATE_FAILED = "update_failed"
#: Every reason a message can be dropped for, in report order.
REJECT_REASONS: tuple[str, ...] = (STALE, FUTURE, *(r.value for r in Reason), UPDATE_FAILED)


class RejectCounter:
    """Thread-safe counts of dropped messages by reason (:data:`REJECT_REASONS`); Zenoh
    callbacks count from their own threads while the service reads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts = dict.fromkeys(REJECT_REASONS, 0)

    def add(self, reason: str | Reason, n: int = 1) -> None:
        key = reason.value if isinstance(reason, Reason) else reason
        if key not in self._counts:
            raise ValueError(f"unknown reject reason {key!r}; one of {REJECT_REASONS}")
        with self._lock:
            self._counts[key] += n

    def add_error(self, error: MessageError) -> None:
        """Count a decode failure under its reason."""
        self.add(error.reason)

    def __getitem__(self, reason: str | Reason) -> int:
        key = reason.value if isinstance(reason, Reason) else reason
        with self._lock:
            return self._counts[key]

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    def as_dict(self) -> dict[str, int]:
        """All reasons (zeros included), e.g. for metrics and checkpoint counters."""
        with self._lock:
            return dict(self._counts)

    def restore(self, counts: dict[str, int]) -> None:
        """Set counts from :meth:`as_dict` output (resume from a checkpoint)."""
        for k, v in counts.items():
            if k not in self._counts or isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"cannot restore reject count {k!r}={v!r}")
        with self._lock:
            self._counts.update(counts)


class PolicyLagFilter:
    """Accepts a chunk iff ``0 <= learner_version - chunk.policy_version <= max_lag``."""

    def __init__(self, max_lag: int, counter: RejectCounter | None = None) -> None:
        if isinstance(max_lag, bool) or not isinstance(max_lag, int) or max_lag < 0:
            raise ValueError(f"max_lag must be an int >= 0, got {max_lag!r}")
        self.max_lag = max_lag
        self.counter = counter if counter is not None else RejectCounter()
        self._lock = threading.Lock()
        self.accepted = 0

    def accept(self, chunk: TrajectoryChunk | int, learner_version: int) -> bool:
        """True to keep ``chunk`` (or a chunk of that policy version); counts a drop."""
        version = chunk.policy_version if isinstance(chunk, TrajectoryChunk) else chunk
        lag = learner_version - version
        if lag < 0:
            self.counter.add(FUTURE)
            return False
        if lag > self.max_lag:
            self.counter.add(STALE)
            return False
        with self._lock:
            self.accepted += 1
        return True

    def admit(self, payload: object, learner_version: int,
              max_bytes: int) -> TrajectoryChunk | None:
        """Decode a received payload and filter it: the chunk, or None after counting why it
        was dropped (a decode failure's reason, ``stale`` or ``future``). Never raises for a
        bad payload."""
        try:
            chunk = TrajectoryChunk.decode(payload, max_bytes)
        except MessageError as e:
            self.counter.add_error(e)
            return None
        return chunk if self.accept(chunk, learner_version) else None
