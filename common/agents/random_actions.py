"""``random-actions``: a uniformly random action every step (STOP, FORWARD, LEFT, RIGHT with
probability ¼ each), SemExp's "Random" row (Chaplot et al. 2020, Table 1: SR ≈ 0). It sees
nothing and plans nothing: the floor of the benchmark's scale. ``random`` is another thing,
random long-term goals driven by the same mapping and planner as every modular agent.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from common.agents.agent import Truth
from common.world.sim.actions import Action


class RandomActionsAgent:
    """Uniform over the four actions (module docstring); seeded per episode."""

    name: ClassVar[str] = "random-actions"
    privileged: ClassVar[bool] = False

    def __init__(self, seed: int = 0) -> None:
        self._seed = int(seed)
        self._rng = np.random.default_rng(self._seed)

    def reset(self, obs: Mapping[str, Any], truth: Truth | None) -> None:
        self._rng = np.random.default_rng(self._seed)

    def act(self, obs: Mapping[str, Any], truth: Truth | None, collided: bool) -> Action:
        return Action(int(self._rng.integers(len(Action))))
