"""The agent interface of the navigation harness.

An agent sees what a robot would: the env's observation dict (RGB-D, detector labels and
confidences, noisy odometry, goal category). Privileged agents (the oracle baselines) set
``privileged = True`` and also receive :class:`Truth`: the scene, the goal's ground-truth
geodesic field and the true pose. The harness gives :class:`Truth` to privileged agents only,
so a non-privileged agent cannot read the true pose by accident.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

from common.world.scene import Scene
from common.world.sim.actions import Action
from common.world.task.geodesic import GoalField


@dataclass
class Truth:
    """Ground truth for privileged agents: the scene, the goal field, the true pose."""

    scene: Scene
    goal_field: GoalField
    pose: tuple[float, float, float]


class Agent(Protocol):
    """What the harness drives: ``reset`` once per episode, then ``act`` every step."""

    name: ClassVar[str]
    privileged: ClassVar[bool]

    def reset(self, obs: Mapping[str, Any], truth: Truth | None) -> None: ...

    def act(self, obs: Mapping[str, Any], truth: Truth | None, collided: bool) -> Action: ...
