"""``oracle-goal``: the agent that knows WHERE the goal is, and nothing else (privileged: the
ceiling of any search, room reasoning included, for this agent's map, planner and STOP).

At reset it walks the true geodesic from its true start down ``GoalField.distance_to_success``
(steepest descent over the 8 neighbours of the world grid: the largest drop per metre) to the
first cell of the success region: the end of the shortest path to the nearest goal instance.
Its long-term goal is the footprint cell of a goal instance nearest that success cell, sent
into the map frame through the true start pose: the agent drives at the object itself, so it
faces it when it arrives (a goal in a toilet room is seen only from its doorway). Until the
object is on its map (then the usual approach and look before STOP take over) it keeps that
goal; only if the agent comes within ``goals.ltg_reached`` of it without a detection, or the
cell is off the map, does it choose as ``oracle-graph`` does.

Everything else is the ``ssag`` agent's: the map from noisy odometry, the planner on that map
(unknown space free), the goal detection, the approach to the STOP region and the look before
STOP. So ``oracle-path`` − ``oracle-goal`` is what the agent's own navigation, detection and
STOP cost, and ``oracle-goal`` − ``ssag`` is what search costs: the most that any room
reasoning (or a learned π_θ) could win back.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from common.agents.agent import Truth
from common.agents.oracle_graph import OracleGraphAgent
from common.world.scene import Scene
from common.world.task.geodesic import GoalField, goal_footprints

_NEIGHBOURS = tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc)


def success_cell_on_path(field: GoalField, x: float, y: float) -> tuple[int, int] | None:
    """(row, col) of the world-grid success cell that steepest descent of
    ``field.distance_to_success`` reaches from the cell of (x, y); ``None`` when that cell has
    no finite distance (unreachable) or the descent stalls before the region."""
    rc = field.cell(x, y)
    if rc is None:
        return None
    d = field.distance_to_success
    h, w = d.shape
    r, c = rc
    if not math.isfinite(float(d[r, c])):
        return None
    for _ in range(h * w):
        if field.success_region[r, c]:
            return r, c
        here, best = float(d[r, c]), (0.0, r, c)
        for dr, dc in _NEIGHBOURS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w:
                slope = (here - float(d[rr, cc])) / math.hypot(dr, dc)
                if slope > best[0]:
                    best = (slope, rr, cc)
        if best[0] <= 0.0:
            return None  # a plateau outside the region (not met on FMM fields)
        r, c = best[1], best[2]
    return None


def nearest_instance_cell(scene: Scene, goal: int, rc: tuple[int, int]) -> tuple[int, int]:
    """The footprint cell of an instance of ``goal`` nearest (straight line) to world cell
    ``rc``; ``rc`` itself when the scene has none."""
    rows, cols = np.nonzero(goal_footprints(scene, goal))
    if not rows.size:
        return rc
    k = int(np.argmin((rows - rc[0]) ** 2 + (cols - rc[1]) ** 2))
    return int(rows[k]), int(cols[k])


class OracleGoalAgent(OracleGraphAgent):
    """The PoE agent whose long-term goal is the true nearest goal (module docstring)."""

    name: ClassVar[str] = "oracle-goal"

    def reset(self, obs, truth: Truth | None) -> None:
        super().reset(obs, truth)
        if truth is None:
            raise ValueError("oracle-goal is privileged: it needs the episode's Truth")
        self.oracle_cell = self._goal_in_map(truth)
        self.oracle_reached = self.oracle_cell is None

    def _goal_in_map(self, truth: Truth) -> tuple[int, int] | None:
        from common.mapping.frames import map_from_world
        from common.world.sim.noise import Pose

        x, y, _ = truth.pose
        rc = success_cell_on_path(truth.goal_field, x, y)
        if rc is None:
            return None
        rc = nearest_instance_cell(truth.scene, self.goal, rc)
        res_w = truth.goal_field.resolution
        m = self.perception.map
        frame = map_from_world(Pose(*truth.pose), m.size, m.resolution)
        mx, my = frame.world_to_map((rc[1] + 0.5) * res_w, (rc[0] + 0.5) * res_w)
        row = int(math.floor(float(my) / m.resolution))
        col = int(math.floor(float(mx) / m.resolution))
        return (row, col) if 0 <= row < m.size and 0 <= col < m.size else None

    def _select(self, truth: Truth | None) -> tuple[int, int] | None:
        if not self.oracle_reached:
            assert self.oracle_cell is not None
            r, c = self.oracle_cell
            pose = self.perception.map.pose
            d = math.hypot((c + 0.5) * self.res - pose.x, (r + 0.5) * self.res - pose.y)
            if d >= self.config.goals.ltg_reached:
                return self.oracle_cell
            self.oracle_reached = True
        return super()._select(truth)

    def _retire(self, cell: tuple[int, int]) -> None:
        if cell == self.oracle_cell and not self.oracle_reached:
            return  # the true goal is never given up (an unreachable plan replans next step)
        super()._retire(cell)


__all__ = ["OracleGoalAgent", "nearest_instance_cell", "success_cell_on_path"]
