"""ObjectNav metrics, one class per measure (habitat-lab style), and their aggregation.

Each :class:`Measure` is ``reset`` with the episode and its :class:`GoalField`, ``update``\\ d
after every environment step with the agent's TRUE position (never the noisy pose estimate), and
read with ``get``. Definitions (Anderson et al. 2018, "On Evaluation of Embodied Navigation
Agents"; habitat-lab ``Success``/``SPL``/``DistanceToGoal``; paper §4.1):

* :class:`Success` ``S``: 1.0 iff the agent called STOP and the cell holding its position at that
  moment is in the success region (navigable and within 1.0 m geodesic of a goal instance).
  **Our success requires STOP**: an episode that times out inside the success region is a
  failure. SemExp's evaluation also counts such time-outs as successes, so its numbers are not
  directly comparable with ours.
* :class:`SPL`: ``S · d0 / max(d0, path_length)``. ``d0`` is the episode's stored
  ``start_distance`` (the geodesic distance from the start to the success region, as generated);
  at reset it is checked against ``field.at(start)``, and a difference above
  :data:`START_DISTANCE_TOLERANCE` raises :class:`EpisodeMismatchError` (an episode file stale for
  this scene or these agent/task settings). If ``d0 = 0`` and nothing was walked, SPL = S.
* :class:`DistanceToSuccess` (DTS): geodesic distance from the current position to the success
  region (``GoalField.at``); read at the episode end it is the paper's DTS, 0 on success.
* :class:`PathLength`: the sum of Euclidean displacements between consecutive true positions,
  starting at the episode's start.
* :class:`Steps`: the number of actions taken, STOP included.

Protocol: ``step`` is the 1-based number of the action just taken and must increase by one per
update; no update may follow STOP. Violations raise ``ValueError``/``RuntimeError``.

:func:`aggregate` reduces per-episode results to means with seeded 95 % percentile-bootstrap
confidence intervals.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from common.world.task.episodes import Episode
from common.world.task.geodesic import GoalField

#: Largest accepted difference (m) between an episode's stored start distance and the field's.
START_DISTANCE_TOLERANCE = 1e-3


class EpisodeMismatchError(ValueError):
    """An episode that does not belong to the goal field it is evaluated with."""


def check_episode(episode: Episode, field: GoalField) -> float:
    """Check that ``episode`` belongs to ``field``; return ``field.at(start)``."""
    if episode.scene != field.scene_name or episode.goal != field.goal:
        raise EpisodeMismatchError(
            f"episode {episode.episode_id} (scene {episode.scene}, goal {episode.goal_name}) "
            f"evaluated with the field of scene {field.scene_name}, goal {field.goal_name}"
        )
    d = field.at(episode.start[0], episode.start[1])
    if not abs(d - episode.start_distance) <= START_DISTANCE_TOLERANCE:
        raise EpisodeMismatchError(
            f"episode {episode.episode_id}: stored start_distance {episode.start_distance:.4f} m "
            f"but the goal field gives {d:.4f} m at the start; the episode file is stale for this "
            "scene or these agent/task settings"
        )
    return d


class Measure(ABC):
    """One episode metric (module docstring)."""

    uuid: str = ""

    @abstractmethod
    def reset(self, episode: Episode, field: GoalField) -> None:
        """Start a new episode."""

    @abstractmethod
    def update(self, x: float, y: float, stopped: bool, step: int) -> None:
        """Account for one step that left the agent (true position) at (x, y)."""

    @abstractmethod
    def get(self) -> float:
        """The metric's current value."""


class _StepChecked(Measure):
    """Shared bookkeeping: the step protocol and the field."""

    def __init__(self) -> None:
        self._field: GoalField | None = None
        self._last_step = 0
        self._stopped = False

    def reset(self, episode: Episode, field: GoalField) -> None:
        check_episode(episode, field)
        self._field = field
        self._last_step = 0
        self._stopped = False

    def _advance(self, stopped: bool, step: int) -> GoalField:
        if self._field is None:
            raise RuntimeError(f"{self.uuid}: update() before reset()")
        if self._stopped:
            raise RuntimeError(f"{self.uuid}: update() after STOP; reset() first")
        if step != self._last_step + 1:
            raise ValueError(f"{self.uuid}: step {step} after step {self._last_step}; steps are "
                             "1-based and consecutive")
        self._last_step = step
        self._stopped = bool(stopped)
        return self._field


class Success(_StepChecked):
    """1.0 iff STOP was called inside the success region (STOP is required)."""

    uuid = "success"

    def reset(self, episode: Episode, field: GoalField) -> None:
        super().reset(episode, field)
        self._value = 0.0

    def update(self, x: float, y: float, stopped: bool, step: int) -> None:
        field = self._advance(stopped, step)
        if stopped:
            self._value = 1.0 if field.is_success(x, y) else 0.0

    def get(self) -> float:
        return self._value


class PathLength(_StepChecked):
    """Sum of Euclidean displacements of the true position since the start (m)."""

    uuid = "path_length"

    def reset(self, episode: Episode, field: GoalField) -> None:
        super().reset(episode, field)
        self._pos = (float(episode.start[0]), float(episode.start[1]))
        self._value = 0.0

    def update(self, x: float, y: float, stopped: bool, step: int) -> None:
        self._advance(stopped, step)
        self._value += math.hypot(x - self._pos[0], y - self._pos[1])
        self._pos = (float(x), float(y))

    def get(self) -> float:
        return self._value


class SPL(Measure):
    """Success weighted by (normalised inverse) Path Length, ``S · d0 / max(d0, path)``.

    Given the ``success`` and ``path`` measures of a :class:`MetricSet`, it reads them (they
    are updated once, by the set); without them it keeps and updates its own."""

    uuid = "spl"

    def __init__(self, success: Success | None = None, path: PathLength | None = None) -> None:
        if (success is None) != (path is None):
            raise ValueError("SPL: give both the success and path-length measures, or neither")
        self._owns = success is None
        self._success = success if success is not None else Success()
        self._path = path if path is not None else PathLength()
        self._d0 = 0.0

    def reset(self, episode: Episode, field: GoalField) -> None:
        if self._owns:
            self._success.reset(episode, field)
            self._path.reset(episode, field)
        self._d0 = float(episode.start_distance)

    def update(self, x: float, y: float, stopped: bool, step: int) -> None:
        if self._owns:
            self._success.update(x, y, stopped, step)
            self._path.update(x, y, stopped, step)

    def get(self) -> float:
        s, p = self._success.get(), self._path.get()
        denom = max(self._d0, p)
        return s if denom == 0.0 else s * self._d0 / denom


class DistanceToSuccess(_StepChecked):
    """Geodesic distance (m) from the true position to the success region (DTS at the end)."""

    uuid = "dts"

    def reset(self, episode: Episode, field: GoalField) -> None:
        super().reset(episode, field)
        self._value = field.at(episode.start[0], episode.start[1])

    def update(self, x: float, y: float, stopped: bool, step: int) -> None:
        field = self._advance(stopped, step)
        self._value = field.at(x, y)

    def get(self) -> float:
        return self._value


class Steps(_StepChecked):
    """Number of actions taken (STOP counts)."""

    uuid = "steps"

    def reset(self, episode: Episode, field: GoalField) -> None:
        super().reset(episode, field)

    def update(self, x: float, y: float, stopped: bool, step: int) -> None:
        self._advance(stopped, step)

    def get(self) -> float:
        return float(self._last_step)


class MetricSet:
    """The standard measures together: success, spl, dts, path_length, steps."""

    def __init__(self, measures: Sequence[Measure] | None = None) -> None:
        if measures is None:
            success, path = Success(), PathLength()  # SPL reads them: each computed once
            measures = (success, SPL(success, path), DistanceToSuccess(), path, Steps())
        self.measures: tuple[Measure, ...] = tuple(measures)
        uuids = [m.uuid for m in self.measures]
        if len(set(uuids)) != len(uuids):
            raise ValueError(f"duplicate measure uuids {uuids}")

    def reset(self, episode: Episode, field: GoalField) -> None:
        for m in self.measures:
            m.reset(episode, field)

    def update(self, x: float, y: float, stopped: bool, step: int) -> None:
        for m in self.measures:
            m.update(x, y, stopped, step)

    def results(self) -> dict[str, float]:
        return {m.uuid: m.get() for m in self.measures}


def aggregate(
    results: Sequence[dict[str, float]],
    n_boot: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
) -> dict[str, dict[str, float]]:
    """Per metric: ``mean``, percentile-bootstrap ``ci_low``/``ci_high`` (``confidence``, seeded)
    and ``n`` over the finite values; ``n_nonfinite`` counts the others (e.g. a DTS of ``inf``
    when an episode ended off the navigable space), which the mean leaves out. Every result must
    have the same keys. An empty list gives ``{}``."""
    if not results:
        return {}
    if n_boot < 1 or not 0 < confidence < 1:
        raise ValueError(f"need n_boot >= 1 and 0 < confidence < 1, got {n_boot}, {confidence}")
    keys = list(results[0])
    for i, r in enumerate(results):
        if set(r) != set(keys):
            raise ValueError(f"aggregate: result {i} has keys {sorted(r)}, result 0 has "
                             f"{sorted(keys)}")
    rng = np.random.default_rng(seed)
    alpha = (1.0 - confidence) / 2.0
    out: dict[str, dict[str, float]] = {}
    for key in keys:
        values = np.array([float(r[key]) for r in results], dtype=np.float64)
        finite = values[np.isfinite(values)]
        n = finite.size
        entry = {"n": float(n), "n_nonfinite": float(values.size - n)}
        if n == 0:
            entry.update(mean=math.nan, ci_low=math.nan, ci_high=math.nan)
        else:
            means = _bootstrap_means(finite, n_boot, rng)
            entry.update(mean=float(finite.mean()),
                         ci_low=float(np.quantile(means, alpha)),
                         ci_high=float(np.quantile(means, 1.0 - alpha)))
        out[key] = entry
    return out


def _bootstrap_means(values: np.ndarray, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """Means of ``n_boot`` resamples with replacement, in chunks of ≤ 4 M drawn indices."""
    n = values.size
    rows = max(1, 4_000_000 // n)
    means = np.empty(n_boot, dtype=np.float64)
    for i in range(0, n_boot, rows):
        m = min(rows, n_boot - i)
        means[i:i + m] = values[rng.integers(0, n, size=(m, n))].mean(axis=1)
    return means
