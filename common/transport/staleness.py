"""Policy-lag filtering of trajectory chunks and counting of every rejected message.

Asynchronous actors act with the newest weights they have; by the time a chunk reaches the
learner, the learner may have updated further. Like Sample Factory's ``max_policy_lag``
(NOTES.md), the learner keeps a chunk only if ``learner_version - chunk.policy_version <=
max_lag`` and counts the rest, so PPO's clipped ratio (§4.2) only sees near-on-policy data.
A chunk from a version the learner never published (``policy_version > learner_version``:
another run's actor, or a corrupt tag) is dropped as ``future``. Versions are ``(learner
incarnation, number)`` (:class:`PolicyLagFilter`), so a restarted learner never mistakes the
lost versions of its crashed predecessor for its own.
"""

from __future__ import annotations

import logging
import math
import threading
import time

from common.transport.codec import MessageError, Reason
from common.transport.messages import TrajectoryChunk

log = logging.getLogger(__name__)

STALE = "stale"
FUTURE = "future"
#: Chunks of a batch whose PPO update failed (raised, or made a non-finite loss or weight);
#: the update was rolled back.
UPDATE_FAILED = "update_failed"
#: A chunk whose (actor, incarnation, seq) was seen already (a replay; accounting.py).
DUPLICATE = "duplicate"
#: Every reason a message can be dropped for, in report order.
REJECT_REASONS: tuple[str, ...] = (STALE, FUTURE, *(r.value for r in Reason), UPDATE_FAILED,
                                   DUPLICATE)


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


class DropLog:
    """Rate-limited warnings of dropped chunks: at most one line per ``interval_s`` per
    reason, saying how many were dropped since the last line and one example."""

    def __init__(self, interval_s: float = 10.0) -> None:
        self.interval_s = interval_s
        self._lock = threading.Lock()
        self._since: dict[str, int] = {}
        self._last: dict[str, float] = {}

    def note(self, reason: str, example: str) -> None:
        now = time.monotonic()
        with self._lock:
            self._since[reason] = self._since.get(reason, 0) + 1
            if now - self._last.get(reason, -math.inf) < self.interval_s:
                return
            n, self._since[reason], self._last[reason] = self._since[reason], 0, now
        log.warning("dropped %d %s chunk(s) since the last report, e.g. %s", n, reason, example)


class PolicyLagFilter:
    """Accepts a chunk iff it was acted with weights of this learner's lineage at most
    ``max_lag`` versions ago (module docstring).

    Versions are ``(incarnation, number)``: each learner start has a higher incarnation
    (:meth:`set_lineage`), and a resumed learner inherits the versions of the checkpoint it
    resumed from (``forks``: ancestor incarnation → the last version of it inherited). A chunk
    of the current incarnation, or of an ancestor at or below its fork, is judged by its lag;
    one of a newer incarnation, or of a version the learner never published, is ``future``;
    one of an abandoned branch (an older incarnation beyond the fork: weights lost in a
    crash) is ``stale``. Drops are logged, rate-limited (:class:`DropLog`)."""

    def __init__(self, max_lag: int, counter: RejectCounter | None = None) -> None:
        if isinstance(max_lag, bool) or not isinstance(max_lag, int) or max_lag < 0:
            raise ValueError(f"max_lag must be an int >= 0, got {max_lag!r}")
        self.max_lag = max_lag
        self.counter = counter if counter is not None else RejectCounter()
        self._lock = threading.Lock()
        self.accepted = 0
        self.incarnation = 0
        self.forks: dict[int, int] = {}
        self.drops = DropLog()

    def set_lineage(self, incarnation: int, forks: dict[int, int]) -> None:
        self.incarnation, self.forks = int(incarnation), dict(forks)

    def lag(self, incarnation: int, version: int, learner_version: int) -> int | None:
        """Versions between a chunk's policy and the learner's; None if not of its lineage
        (negative: a version the learner never published)."""
        if incarnation == self.incarnation:
            return learner_version - version
        if incarnation > self.incarnation:
            return -1
        fork = self.forks.get(incarnation)
        return None if fork is None or version > fork else learner_version - version

    def accept(self, chunk: TrajectoryChunk | int, learner_version: int) -> bool:
        """True to keep ``chunk`` (or a chunk of that version of the current incarnation);
        counts a drop."""
        return self.judge(chunk, learner_version) is None

    def judge(self, chunk: TrajectoryChunk | int, learner_version: int) -> str | None:
        """None to keep ``chunk``, else the reason it was dropped (counted)."""
        if isinstance(chunk, TrajectoryChunk):
            inc, version = chunk.policy_incarnation, chunk.policy_version
            what = f"{chunk.actor_id}/{chunk.seq} at ({inc}, {version})"
        else:
            inc, version, what = self.incarnation, chunk, f"version {chunk}"
        lag = self.lag(inc, version, learner_version)
        reason = STALE if lag is None or lag > self.max_lag else FUTURE if lag < 0 else None
        if reason is not None:
            self.counter.add(reason)
            self.drops.note(reason, f"{what}, learner at ({self.incarnation}, "
                            f"{learner_version})")
            return reason
        with self._lock:
            self.accepted += 1
        return None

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
