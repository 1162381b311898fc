"""A privileged exploring driver for DATA GENERATION only (it is not an agent).

:class:`WaypointFollower` sees the true pose and the true navigable grid of the scene and drives
an ObjectNavEnv episode through a sequence of random waypoints, so that the perception stage
(which sees only the noisy observations) builds room graphs of partially explored houses:

* a waypoint is a navigable cell drawn uniformly among those at geodesic distance
  ``>= waypoint_min_distance`` from the agent (any reachable cell if none is that far);
* the path to it descends the FMM distance field of :func:`common.world.task.geodesic.
  geodesic_distance`: the target is the lowest-distance cell within a 0.35 m disk around the
  agent; the driver turns towards it when the heading error exceeds half a turn step, else
  moves forward;
* within ``waypoint_reach`` of the waypoint it looks around (a full turn) with probability
  ``spin_prob`` and draws the next waypoint; a blocked forward move turns it by one step in a
  random direction, and 30 steps without getting closer give up the waypoint.

It never calls STOP.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from common.agents.agent import Truth
from common.config import AgentConfig, ReasoningDatasetConfig
from common.world.sim.actions import Action
from common.world.sim.noise import Pose, wrap_angle
from common.world.task.geodesic import geodesic_distance

LOOKAHEAD_M = 0.35
PATIENCE_STEPS = 30

__all__ = ["WaypointAgent", "WaypointFollower"]


class WaypointFollower:
    """Waypoint-following driver on the true navigable grid (module docstring)."""

    def __init__(self, navigable: np.ndarray, resolution: float, agent: AgentConfig,
                 config: ReasoningDatasetConfig, rng: np.random.Generator) -> None:
        nav = np.asarray(navigable)
        if nav.ndim != 2 or nav.dtype != bool:
            raise ValueError(f"navigable: expected a 2-D bool grid, got {nav.dtype} {nav.shape}")
        self.nav = nav
        self.res = float(resolution)
        self.turn = math.radians(agent.turn_deg)
        self.config = config
        self.rng = rng
        self.field: np.ndarray | None = None
        self.queue: deque[Action] = deque()
        self.best = math.inf
        self.since_progress = 0
        k = int(math.ceil(LOOKAHEAD_M / self.res))
        dr, dc = np.mgrid[-k:k + 1, -k:k + 1]
        disk = dr * dr + dc * dc <= k * k
        self.offsets = np.stack([dr[disk], dc[disk]], axis=1)

    def cell(self, pose: Pose) -> tuple[int, int]:
        return int(math.floor(pose.y / self.res)), int(math.floor(pose.x / self.res))

    def _new_waypoint(self, pose: Pose) -> None:
        r, c = self.cell(pose)
        h, w = self.nav.shape
        self.field = None
        if not (0 <= r < h and 0 <= c < w):
            return
        src = np.zeros_like(self.nav)
        src[r, c] = True
        dist = geodesic_distance(self.nav, src, self.res)
        reach = np.isfinite(dist) & self.nav
        reach[r, c] = False
        far = reach & (dist >= self.config.waypoint_min_distance)
        pool = far if far.any() else reach
        cells = np.flatnonzero(pool)
        if len(cells) == 0:
            return
        goal = np.zeros_like(self.nav)
        goal.flat[cells[int(self.rng.integers(len(cells)))]] = True
        self.field = geodesic_distance(self.nav, goal, self.res)
        self.best = math.inf
        self.since_progress = 0

    def act(self, pose: Pose, collided: bool = False) -> Action:
        """The next action from the true pose (and whether the last move was blocked)."""
        if self.queue:
            return self.queue.popleft()
        if collided:
            return Action.LEFT if self.rng.random() < 0.5 else Action.RIGHT
        if self.field is None:
            self._new_waypoint(pose)
            if self.field is None:
                return Action.LEFT
        r, c = self.cell(pose)
        here = float(self.field[r, c]) if self.nav[r, c] else math.inf
        if here <= self.config.waypoint_reach or self.since_progress > PATIENCE_STEPS:
            reached = here <= self.config.waypoint_reach
            self.field = None
            if reached and self.rng.random() < self.config.spin_prob:
                turn = Action.LEFT if self.rng.random() < 0.5 else Action.RIGHT
                self.queue.extend([turn] * int(round(2 * math.pi / self.turn)))
                return self.queue.popleft()
            return self.act(pose)
        if here < self.best - 1e-6:
            self.best, self.since_progress = here, 0
        else:
            self.since_progress += 1
        target = self._target(r, c)
        if target is None:
            return Action.LEFT
        ty, tx = (target[0] + 0.5) * self.res, (target[1] + 0.5) * self.res
        err = math.atan2(ty - pose.y, tx - pose.x) - pose.yaw
        err = wrap_angle(err)
        if abs(err) > self.turn / 2:
            return Action.LEFT if err > 0 else Action.RIGHT  # LEFT = +yaw
        return Action.FORWARD

    def _target(self, r: int, c: int) -> tuple[int, int] | None:
        assert self.field is not None
        h, w = self.nav.shape
        rr, cc = r + self.offsets[:, 0], c + self.offsets[:, 1]
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        rr, cc = rr[ok], cc[ok]
        vals = self.field[rr, cc]
        if not np.isfinite(vals).any():
            return None
        k = int(np.argmin(vals))
        return int(rr[k]), int(cc[k])


class WaypointAgent:
    """The :class:`WaypointFollower` as a privileged agent of the episode loop
    (:class:`~common.agents.harness.EpisodeRun`): built on the true navigable grid of each
    episode at ``reset``, driven by the true pose. Data generation only, not a navigation
    agent (it never calls STOP)."""

    name: ClassVar[str] = "waypoint-driver"
    privileged: ClassVar[bool] = True

    def __init__(self, agent: AgentConfig, config: ReasoningDatasetConfig,
                 rng: np.random.Generator) -> None:
        self.agent, self.config, self.rng = agent, config, rng
        self.driver: WaypointFollower | None = None

    def reset(self, obs: Mapping[str, Any], truth: Truth | None) -> None:
        if truth is None:
            raise ValueError("the waypoint driver is privileged: it needs the episode's Truth")
        self.driver = WaypointFollower(truth.goal_field.navigable, truth.scene.resolution,
                                       self.agent, self.config, self.rng)

    def act(self, obs: Mapping[str, Any], truth: Truth | None, collided: bool) -> Action:
        if self.driver is None or truth is None:
            raise RuntimeError("WaypointAgent.act before reset, or without Truth")
        return self.driver.act(Pose(*truth.pose), collided)
