"""The composite reward of Eq. (10) with the room reward of Eq. (9) (§3.3, coefficients §4.2).

Per env step ``t``::

    r_t = r_dist + r_cov + r_room + r_time
    r_dist = λ_dist (D_{t−1} − D_t)        D = privileged geodesic distance to the success region
                                            (``info["distance_to_success"]`` of ObjectNavEnv);
                                            0 when either D is not finite (as the env does)
    r_cov  = λ_cov ΔA_exp                   ΔA_exp = m² of newly explored map cells (EXPLORED
                                            channel > 0.5, cell area res²)
    r_room = λ_room m_goalᵀ p*_i            Eq. (9), once per FIRST visit of a room R_i
                                            (SSAGPerception.new_room_visits increments),
                                            m_goal = M[o_goal, :] (the (15, 7) co-occurrence
                                            matrix's goal row), p*_i the fused room-type
                                            probabilities of Eq. (8) (or p^h when no fused
                                            output is given)
    r_time = −λ_time

plus an optional ``success_reward`` on a successful STOP (0 by default: Eq. 10 has none).
``use_room_reward=False`` drops r_room ("w/o Room Reward", Table 2); ``room_semantic=False``
makes it a flat λ_room per first visit.

The reward of one GLOBAL step (one long-term goal decision, §3.4) is the sum of the env-step
rewards between two decisions: :class:`DecisionReward` accumulates them and :meth:`DecisionReward.
take` returns and clears the sum.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from common.categories import NUM_GOAL_CLASSES, NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES
from common.config import RewardConfig
from common.mapping.channels import EXPLORED

if TYPE_CHECKING:
    from common.ssag.perception import SSAGPerception

__all__ = ["DecisionReward", "PerceptionReward", "RewardTerms", "explored_area", "room_reward",
           "visited_room_probs"]


@dataclass(frozen=True)
class RewardTerms:
    """The terms of Eq. (10) (summed over one or more env steps)."""

    distance: float = 0.0
    coverage: float = 0.0
    room: float = 0.0
    time: float = 0.0
    success: float = 0.0

    @property
    def total(self) -> float:
        """r = r_dist + r_cov + r_room + r_time (+ success)."""
        return self.distance + self.coverage + self.room + self.time + self.success

    def __add__(self, other: RewardTerms) -> RewardTerms:
        return RewardTerms(self.distance + other.distance, self.coverage + other.coverage,
                           self.room + other.room, self.time + other.time,
                           self.success + other.success)


def explored_area(grid: np.ndarray, resolution: float) -> float:
    """A_exp in m²: cells of the EXPLORED channel > 0.5 times res²."""
    if grid.ndim != 3 or grid.shape[0] <= EXPLORED:
        raise ValueError(f"grid: expected the (19, S, S) semantic map, got {grid.shape}")
    return float(np.count_nonzero(grid[EXPLORED] > 0.5)) * float(resolution) ** 2


def room_reward(cooccurrence: np.ndarray, goal: int, room_probs: np.ndarray,
                config: RewardConfig) -> float:
    """Eq. (9) for one first visit: ``λ_room · M[goal, :] · p*`` (``room_semantic``), or
    ``λ_room``; 0 when ``use_room_reward`` is off."""
    if not config.use_room_reward:
        return 0.0
    if not config.room_semantic:
        return float(config.room_coef)
    m = np.asarray(cooccurrence, dtype=np.float64)
    if m.shape != (NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES):
        raise ValueError(f"cooccurrence: expected M ({NUM_OBJECT_CLASSES}, "
                         f"{NUM_ROOM_CLASSES}), got {m.shape}")
    if not 0 <= int(goal) < NUM_GOAL_CLASSES:
        raise ValueError(f"goal: expected 0..{NUM_GOAL_CLASSES - 1}, got {goal}")
    p = np.asarray(room_probs, dtype=np.float64)
    if p.shape != (NUM_ROOM_CLASSES,) or not np.isfinite(p).all() or (p < 0).any():
        raise ValueError(f"room_probs: expected p* ({NUM_ROOM_CLASSES},) of finite "
                         f"probabilities, got shape {p.shape}")
    return float(config.room_coef * m[int(goal)] @ p)


def visited_room_probs(perception: SSAGPerception,
                       fused: np.ndarray | None = None) -> np.ndarray | None:
    """p* (7,) of the room the agent stands in (``perception.current_room()``): the row of
    ``fused`` (N, 7) (Eq. 8 over ``perception.graph``'s nodes) or else of the graph's prior p^h;
    None when the agent is in no room of the graph."""
    room = perception.current_room()
    graph = perception.graph
    if room <= 0 or room not in set(graph.room_ids.tolist()):
        return None
    i = graph.node_of_room(room)
    probs = graph.prior if fused is None else np.asarray(fused)
    if probs.shape != (graph.num_nodes, NUM_ROOM_CLASSES):
        raise ValueError(f"fused: expected ({graph.num_nodes}, {NUM_ROOM_CLASSES}) for the "
                         f"graph's nodes, got {probs.shape}")
    return np.asarray(probs[i], dtype=np.float64)


class DecisionReward:
    """Eq. (10) per env step, summed over one global decision interval (module docstring)."""

    def __init__(self, config: RewardConfig) -> None:
        self.config = config
        self._pending = RewardTerms()
        self.episode = RewardTerms()
        self._distance = math.nan
        self._area = 0.0

    def reset(self, distance: float, area_m2: float) -> None:
        """A new episode: the start distance D_0 and explored area (m²) after the first frame
        (the first frame's area earns nothing)."""
        self._distance = float(distance)
        self._area = float(area_m2)
        self._pending = RewardTerms()
        self.episode = RewardTerms()

    def step(self, distance: float, area_m2: float, room_scores: Sequence[float] = (),
             success: bool = False) -> RewardTerms:
        """One env step: new distance D_t, explored area A_exp (m²), the Eq. (9) reward of
        each room first visited in this step (:func:`room_reward`), whether the episode ended
        in a successful STOP. Returns this step's terms and adds them to the pending sum."""
        cfg = self.config
        d = float(distance)
        r_dist = cfg.distance_coef * (self._distance - d) \
            if math.isfinite(d) and math.isfinite(self._distance) else 0.0
        self._distance = d
        r_cov = cfg.coverage_coef * (float(area_m2) - self._area)
        self._area = float(area_m2)
        r_room = float(sum(room_scores)) if cfg.use_room_reward else 0.0
        terms = RewardTerms(r_dist, r_cov, r_room, -cfg.time_penalty,
                            cfg.success_reward if success else 0.0)
        self._pending = self._pending + terms
        self.episode = self.episode + terms
        return terms

    def take(self) -> RewardTerms:
        """The summed terms since the last call (the global step's reward); clears them."""
        out, self._pending = self._pending, RewardTerms()
        return out


class PerceptionReward:
    """:class:`DecisionReward` fed from an :class:`~common.ssag.perception.SSAGPerception` and
    the env's ``info``: call :meth:`reset` after ``perception.reset`` and :meth:`step` after
    every ``perception.step``."""

    def __init__(self, config: RewardConfig, perception: SSAGPerception, goal: int) -> None:
        self.rewards = DecisionReward(config)
        self.perception = perception
        self.goal = int(goal)
        self._visits = 0

    def reset(self, info: dict) -> None:
        p = self.perception
        self._visits = p.new_room_visits
        self.rewards.reset(info["distance_to_success"], explored_area(p.map.grid, p.resolution))

    def step(self, info: dict, success: bool = False,
             fused: np.ndarray | None = None) -> RewardTerms:
        """``fused``: optional p* (N, 7) of the current graph's nodes (else p^h)."""
        p = self.perception
        scores: list[float] = []
        new = p.new_room_visits - self._visits
        self._visits = p.new_room_visits
        if new > 0:
            probs = visited_room_probs(p, fused)
            if probs is not None:
                score = room_reward(p.cooccurrence, self.goal, probs, self.rewards.config)
                scores.extend([score] * new)
        return self.rewards.step(info["distance_to_success"],
                                 explored_area(p.map.grid, p.resolution), scores, success)

    def take(self) -> RewardTerms:
        return self.rewards.take()
