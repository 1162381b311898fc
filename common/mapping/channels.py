"""The semantic map's channel layout (SemExp's, NOTES.md): fixed, shared by every consumer.

``map[c, row, col]`` with rows along world ``y`` and columns along world ``x`` of the MAP frame
(the frame of the agent's estimated pose; see :mod:`common.mapping.semantic_map`).
"""

from __future__ import annotations

from common.categories import NUM_OBJECT_CLASSES

OBSTACLE = 0  #: 1 where an obstacle point was projected (heights of MappingConfig)
EXPLORED = 1  #: 1 where a point no higher than the obstacle band was projected (vision range)
CURRENT_LOCATION = 2  #: the agent's current cell(s) (a small disk)
PAST_LOCATIONS = 3  #: every cell the agent has stood on
SEMANTIC_START = 4  #: first of the 15 semantic channels: P_sem^k of Eq. (1)
NUM_CHANNELS = SEMANTIC_START + NUM_OBJECT_CLASSES  # 19


def semantic_channel(k: int) -> int:
    """The map channel of object class ``k`` (index into OBJECT_CLASSES)."""
    if not 0 <= k < NUM_OBJECT_CLASSES:
        raise ValueError(f"object class index {k} outside 0..{NUM_OBJECT_CLASSES - 1}")
    return SEMANTIC_START + k
