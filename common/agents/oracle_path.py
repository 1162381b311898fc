"""``oracle-path``: follows the ground-truth geodesic to the nearest goal and STOPs inside the
success region — the SPL ceiling of the benchmark (it sees the true pose and the scene).

Rule: among the 12 headings the agent can face (its yaw plus multiples of the 30° turn), keep
those whose forward step stays on the navigable grid (points along the step, by default every
5 cm, have a finite geodesic distance; ``agents.oracle_path``), skip a heading that just
collided from this cell (5° heading bins), and head for the
one whose step end has the smallest geodesic distance to success
(``GoalField.distance_to_success``, FMM on the true navigable grid; ties: the smaller turn).
Turn towards it (LEFT increases the yaw) or move forward; STOP as soon as the true position is
in the success region (within the success distance of a goal instance, geodesically).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from common.agents.agent import Truth
from common.config import AgentConfig, OraclePathConfig
from common.world.sim.actions import Action
from common.world.sim.noise import wrap_angle


class OraclePathAgent:
    """Privileged shortest-path follower (module docstring)."""

    name: ClassVar[str] = "oracle-path"
    privileged: ClassVar[bool] = True

    def __init__(self, agent: AgentConfig, config: OraclePathConfig | None = None) -> None:
        self.config = config if config is not None else OraclePathConfig()
        self.turn = math.radians(agent.turn_deg)
        self.step = float(agent.forward_step)
        self.n_headings = max(int(round(2 * math.pi / self.turn)), 1)
        self._blocked: set[tuple[int, int, int]] = set()

    def reset(self, obs: Mapping[str, Any], truth: Truth | None) -> None:
        if truth is None:
            raise ValueError("oracle-path is privileged: it needs the episode's Truth")
        self._blocked = set()
        self._last: tuple[int, int, int] | None = None

    def _key(self, field, x: float, y: float, yaw: float) -> tuple[int, int, int]:
        rc = field.cell(x, y) or (-1, -1)
        k = int(round(wrap_angle(yaw) / (2 * math.pi / self.config.heading_bins)))
        return rc[0], rc[1], k

    def act(self, obs: Mapping[str, Any], truth: Truth | None, collided: bool) -> Action:
        if truth is None:
            raise ValueError("oracle-path is privileged: it needs the episode's Truth")
        x, y, yaw = truth.pose
        field = truth.goal_field
        if collided and self._last is not None:
            self._blocked.add(self._last)
        self._last = None
        if field.is_success(x, y):
            return Action.STOP
        best: tuple[float, int] | None = None
        cfg = self.config
        for k in range(self.n_headings):
            turns = k if k <= self.n_headings // 2 else k - self.n_headings
            a = yaw + turns * self.turn
            if self._key(field, x, y, a) in self._blocked:
                continue
            pts = [field.at(x + t * math.cos(a), y + t * math.sin(a))
                   for t in np.linspace(cfg.step_first_sample, self.step, cfg.step_samples)]
            if not all(math.isfinite(d) for d in pts):
                continue
            cand = (pts[-1] + cfg.turn_tie_break * abs(turns), turns)
            if best is None or cand < best:
                best = cand
        if best is None or best[1] == 0:
            if best is None and not self._blocked:
                return Action.LEFT
            self._last = self._key(field, x, y, yaw)
            return Action.FORWARD if best is not None else Action.LEFT
        return Action.LEFT if best[1] > 0 else Action.RIGHT
