"""``oracle-graph``: the PoE agent on a PERFECT room graph (privileged: the ceiling of room
reasoning on this world).

Its nodes are the scene's TRUE rooms restricted to what the agent has explored: the true room
map sent into the agent's map frame through the episode's true start pose (as ``oracle-rooms``
labels its nodes, :func:`~common.reasoning.labels.true_room_labels`), cut to the map's explored
cells, rooms with fewer than A_min = ``segmentation.min_room_area`` explored cells left out;
each node has its true type (one-hot P(room_c | R_i)). Everything else (map, goal detection,
look-before-STOP, the PoE of Eq. 11–13, the FMM planner) is the ``ssag`` agent's. The graph is
rebuilt exactly when the perception rebuilds its own (every ``graph_interval`` steps), so it
sees the same map at the same moments. With ``oracle-rooms`` (true types on the agent's OWN
segments) it separates what is lost to segmentation from what is lost to type inference.

``oracle-layout`` (:class:`OracleLayoutAgent`) goes one step further: its nodes are ALL the
scene's true rooms, explored or not, with their true types, so the semantic expert of Eq. (12)
also covers the unknown cells of rooms not yet seen (the rooms behind a frontier). It is the
ceiling of any room reasoning, the prediction of unseen rooms' types and extents included
(ours; the paper's GAT types only the rooms on the map). Everything else is ``oracle-graph``'s.

The map drifts with dead reckoning while the true rooms are placed by the true start pose, as
for ``oracle-rooms``: with pose noise the true rooms land up to the drift away from the map.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from common.agents.agent import Truth
from common.agents.modular import ModularAgent
from common.categories import NUM_ROOM_CLASSES
from common.mapping.channels import EXPLORED
from common.ssag.room_graph import RoomGraph, build_room_graph


class OracleGraphAgent(ModularAgent):
    """The PoE agent whose room graph is the explored part of the true rooms (module doc)."""

    name: ClassVar[str] = "oracle-graph"
    privileged: ClassVar[bool] = True

    def __init__(self, config, cooccurrence, seed: int = 0) -> None:
        super().__init__(config, cooccurrence, "poe", None, seed=seed)  # types: true rooms
        self._oracle: tuple[RoomGraph, RoomGraph, np.ndarray] | None = None

    def _goal_graph(self, truth: Truth | None) -> tuple[RoomGraph, np.ndarray]:
        per = self.perception
        if self._oracle is not None and self._oracle[0] is per.graph:
            return self._oracle[1], self._oracle[2]
        graph, probs = self.true_graph(truth)
        self._oracle = (per.graph, graph, probs)
        return graph, probs

    def final_graph(self) -> tuple[np.ndarray, RoomGraph, np.ndarray]:
        """The graph this agent navigates by, on the final map: the explored true rooms."""
        graph, probs = self.true_graph(self.start_truth)
        return graph.labels, graph, probs

    def _room_cells(self, grid: np.ndarray) -> np.ndarray:
        """The map cells the true rooms are cut to: the explored ones."""
        return grid[EXPLORED] > 0.5

    def true_graph(self, truth: Truth | None) -> tuple[RoomGraph, np.ndarray]:
        """The true-room graph of the current map and its one-hot true types (n, 7)."""
        from common.mapping.frames import map_from_world
        from common.reasoning.labels import true_room_labels
        from common.world.sim.noise import Pose

        start = getattr(self, "start_truth", None)
        if start is None or truth is None:
            raise ValueError("oracle-graph is privileged: it needs the episode's Truth")
        per = self.perception
        m = per.map
        frame = map_from_world(Pose(*start.pose), m.size, m.resolution)
        seg = self.config.perception.segmentation
        min_cells = int(math.ceil(seg.min_room_area / (m.resolution * m.resolution) - 1e-9))
        rooms = true_room_labels(truth.scene, frame, self._room_cells(m.grid), min_cells)
        graph = build_room_graph(m.grid, rooms.labels, per.cooccurrence, per.config.graph,
                                 m.resolution)
        # build_room_graph orders nodes by increasing id, as true_room_labels does
        probs = np.eye(NUM_ROOM_CLASSES)[rooms.types].astype(np.float64)
        if not np.array_equal(graph.room_ids, rooms.room_ids):
            raise RuntimeError("oracle-graph: graph nodes differ from the true rooms")
        return graph, probs


class OracleLayoutAgent(OracleGraphAgent):
    """The PoE agent whose room graph is the WHOLE true room layout, unseen rooms included
    (module docstring): the ceiling of room reasoning that also predicts unseen rooms."""

    name: ClassVar[str] = "oracle-layout"

    def _room_cells(self, grid: np.ndarray) -> np.ndarray:
        """Every map cell: the true rooms, explored or not."""
        return np.ones(grid.shape[1:], dtype=bool)
