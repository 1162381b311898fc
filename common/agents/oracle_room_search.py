"""``oracle-room-search``: room-by-room search on the TRUE room layout (privileged: a decisive
use of perfect room knowledge, against the PoE's soft one in ``oracle-layout``).

At reset it takes the scene's true rooms in the map frame (all of them, seen or not, as
``oracle-layout``) and their true types. Each long-term goal is the inmost cell (the one
farthest from the room's edge) of the room with the best score

    P(o_goal present | type of the room) / (1 + d),

``d`` the straight-line distance (m) from the agent to the room's nearest cell, over the rooms
not yet searched. A room counts as searched once ``SEARCHED_SHARE`` of its cells are explored on
the agent's map, or once its goal cell has been reached or found unreachable. Rooms smaller
than A_min (``segmentation.min_room_area``) are skipped. With no room left it chooses as
``oracle-layout`` does. Everything else (map, detection, approach, look before STOP, planner)
is the ``ssag`` agent's. The score is ours: the presence table of Eq. (12) over a distance
discount, a greedy room order, not an optimal tour.

``agents.oracle_room_search.room_types`` says what it knows of the types: ``"true"`` (the
above), ``"area"`` (``P(o_goal present | type)`` averaged over ``P(type | the room's floor
area)`` of the training houses, :mod:`common.ssag.room_sizes`: places and sizes true, types
only as sizes predict them) or ``"uniform"`` (every room worth the same).
"""

from __future__ import annotations

from typing import ClassVar

import cv2
import numpy as np

from common.agents.agent import Truth
from common.agents.oracle_graph import OracleLayoutAgent
from common.mapping.channels import EXPLORED
from common.ssag.room_sizes import load_room_sizes, type_given_area

#: A room is searched once this share of its cells is explored on the agent's map.
SEARCHED_SHARE = 0.6


class OracleRoomSearchAgent(OracleLayoutAgent):
    """Greedy room-by-room search on the true room layout (module docstring)."""

    name: ClassVar[str] = "oracle-room-search"

    def reset(self, obs, truth: Truth | None) -> None:
        super().reset(obs, truth)
        if truth is None:
            raise ValueError("oracle-room-search is privileged: it needs the episode's Truth")
        graph, probs = self.true_graph(truth)
        self.room_labels = graph.labels
        #: room id → (rows, cols) of its cells, found once per episode
        self.room_cells = {int(i): np.nonzero(self.room_labels == i) for i in graph.room_ids}
        self.room_value = self._room_values(graph.room_ids, probs)
        self.room_cell = {i: inmost_cell(self.room_labels == i) for i in self.room_value}
        self.searched: set[int] = set()
        self.target_room: int | None = None

    def _room_values(self, room_ids: np.ndarray, probs: np.ndarray) -> dict[int, float]:
        """Room id → P(o_goal present) by ``room_types`` (module docstring)."""
        knows = self.config.agents.oracle_room_search.room_types
        row = self.p_obj_room[self.goal]
        if knows == "uniform":
            return {int(i): 1.0 for i in room_ids}
        if knows == "true":
            return {int(i): float(row[int(np.argmax(p))])
                    for i, p in zip(room_ids, probs, strict=True)}
        counts = load_room_sizes()
        cell_area = self.res * self.res
        return {int(i): float(row @ type_given_area(counts, self.room_cells[int(i)][0].size
                                                    * cell_area)) for i in room_ids}

    def _update_searched(self) -> None:
        explored = self.perception.map.grid[EXPLORED] > 0.5
        for i in self.room_value:
            if i in self.searched:
                continue
            rows, cols = self.room_cells[i]
            if np.count_nonzero(explored[rows, cols]) >= SEARCHED_SHARE * rows.size:
                self.searched.add(i)

    def next_room(self) -> int | None:
        """The unsearched room with the best score (module docstring), or ``None``."""
        self._update_searched()
        pose = self.perception.map.pose
        best: tuple[float, int] | None = None
        for i, value in self.room_value.items():
            if i in self.searched:
                continue
            rows, cols = self.room_cells[i]
            d = float(np.min(np.hypot((cols + 0.5) * self.res - pose.x,
                                      (rows + 0.5) * self.res - pose.y)))
            score = value / (1.0 + d)
            if best is None or score > best[0]:
                best = (score, i)
        return None if best is None else best[1]

    def _select(self, truth: Truth | None) -> tuple[int, int] | None:
        self.target_room = self.next_room()
        if self.target_room is None:
            return super()._select(truth)
        return self.room_cell[self.target_room]

    def _retire(self, cell: tuple[int, int]) -> None:
        if self.target_room is not None and cell == self.room_cell[self.target_room]:
            self.searched.add(self.target_room)  # reached, or unreachable on the map
            self.target_room = None
        super()._retire(cell)


def inmost_cell(mask: np.ndarray) -> tuple[int, int]:
    """(row, col) of the cell of ``mask`` farthest from its edge (L2 distance transform); of
    equally far cells (a long room's middle line) the one nearest the mask's centroid.
    ``mask`` must hold a cell."""
    if not mask.any():
        raise ValueError("mask: no cell")
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    rows, cols = np.nonzero(dist >= dist.max())
    mr, mc = np.nonzero(mask)
    k = int(np.argmin((rows - mr.mean()) ** 2 + (cols - mc.mean()) ** 2))
    return int(rows[k]), int(cols[k])


__all__ = ["OracleRoomSearchAgent", "SEARCHED_SHARE", "inmost_cell"]
