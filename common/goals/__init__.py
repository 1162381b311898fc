"""Long-term goal selection (§3.4): the Product of Experts of Eq. (11) over the policy
``π_θ``, the semantic heatmap of Eq. (12) and the frontier mask of Eq. (13), plus goal
detection on the map and the STOP rule.

* :mod:`common.goals.frontier`: ``F_frt``, ``M_geo`` (Eq. 13), reachability.
* :mod:`common.goals.heatmap`: ``P(o_goal | R_g)`` (Eq. 12) over each room's cells.
* :mod:`common.goals.poe`: pooling onto the G×G goal grid, Eq. (11), the map goal.
* :mod:`common.goals.detection`: goal blobs on the semantic map, :func:`should_stop`.
"""

from __future__ import annotations

from common.goals.detection import (
    GoalDetection,
    detect_goal,
    distance_to_mask,
    should_stop,
)
from common.goals.frontier import frontier_mask, geometric_expert, reachable_mask
from common.goals.heatmap import (
    object_given_room,
    room_goal_probability,
    semantic_heatmap,
    semantic_heatmap_for_graph,
)
from common.goals.poe import (
    GoalSelection,
    block_edges,
    poe_goal,
    pool_to_grid,
    product_of_experts,
)

__all__ = [
    "GoalDetection",
    "GoalSelection",
    "block_edges",
    "detect_goal",
    "distance_to_mask",
    "frontier_mask",
    "geometric_expert",
    "object_given_room",
    "poe_goal",
    "pool_to_grid",
    "product_of_experts",
    "reachable_mask",
    "room_goal_probability",
    "semantic_heatmap",
    "semantic_heatmap_for_graph",
    "should_stop",
]
