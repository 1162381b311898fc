"""Local navigation: the Fast Marching planner that drives the agent to a goal (§3.4).

:class:`LocalPlanner` (``local_planner.py``) turns the obstacle/explored map, the map-frame pose
and goal cells into FORWARD/LEFT/RIGHT; the grid algorithms are in ``fmm_planner.py``, the
collision map in ``collision_map.py``, stuck detection and recovery in ``stuck.py``.
"""

from __future__ import annotations

from common.planning.collision_map import CollisionMap
from common.planning.fmm_planner import Window, descend, distance_field
from common.planning.local_planner import LocalPlanner, PlanStep, planner_step_timing
from common.planning.stuck import Recovery, StuckDetector

__all__ = [
    "CollisionMap",
    "LocalPlanner",
    "PlanStep",
    "Recovery",
    "StuckDetector",
    "Window",
    "descend",
    "distance_field",
    "planner_step_timing",
]
