"""The perception stage of one episode: semantic map → room segmentation → room graph.

:class:`SSAGPerception` wires the pure modules of §3.1–3.2.3 together for an agent:

1. every env step: :class:`~common.mapping.semantic_map.SemanticMap` integrates the noisy
   odometry and projects the frame (§3.1);
2. every ``PerceptionConfig.graph_interval`` steps (and on demand, :meth:`refresh`):
   F = traversable ∩ explored (traversable = not an obstacle cell) plus enclosed unknown
   pockets (:mod:`common.ssag.room_space`), segmented by
   :func:`~common.ssag.segmentation.segment_rooms` (§3.2.1), relabelled with persistent ids
   by :class:`~common.ssag.room_tracking.RoomTracker`; the rooms grown into their furniture
   (:func:`~common.ssag.room_space.room_footprints`) become the SSAG
   :class:`~common.ssag.room_graph.RoomGraph` (§3.2.2–3.2.3), whose ``labels`` are thus the
   footprints; :attr:`rooms` keeps the segmentation itself;
3. the room under the estimated position is marked visited (:meth:`RoomTracker.visit`), which
   is the "first visit" of the room reward, Eq. (9): :attr:`new_room_visits` counts them.

It knows nothing of transport or of the policy; the agents and the services call it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from common.config import PerceptionConfig, SensorConfig
from common.mapping.semantic_map import SemanticMap
from common.ssag.room_graph import RoomGraph, build_room_graph
from common.ssag.room_space import free_space, room_footprints, segmentation_free_space
from common.ssag.room_tracking import RoomTracker
from common.ssag.segmentation import segment_rooms

__all__ = ["SSAGPerception", "free_space"]


class SSAGPerception:
    """Semantic map, tracked rooms and room graph of one episode (module docstring)."""

    def __init__(self, config: PerceptionConfig, sensor: SensorConfig,
                 cooccurrence: np.ndarray) -> None:
        m = np.asarray(cooccurrence, dtype=np.float64)
        if m.shape != (15, 7):
            raise ValueError(f"cooccurrence: expected the (15, 7) matrix M, got {m.shape}")
        self.config = config
        self.cooccurrence = m
        self.map = SemanticMap(config.mapping, sensor)
        self.tracker = RoomTracker(config.segmentation)
        self.resolution = float(config.mapping.resolution)
        self.reset_state()

    def reset_state(self) -> None:
        size = self.map.size
        self.steps = 0
        self.rooms = np.zeros((size, size), dtype=np.int32)
        self.graph: RoomGraph = build_room_graph(self.map.grid, self.rooms, self.cooccurrence,
                                                 self.config.graph, self.resolution)
        self.new_room_visits = 0
        self.graph_updates = 0
        self.failed_updates = 0
        self.last_failure: str | None = None

    def reset(self, obs: Mapping[str, Any]) -> None:
        """A new episode from the reset observation of an ``ObjectNavEnv``."""
        self.map.reset()
        self.tracker.reset()
        self.reset_state()
        self.map.observe(obs, first=True)
        self.refresh()

    def step(self, obs: Mapping[str, Any]) -> bool:
        """Integrate one step's observation; returns whether the room graph was rebuilt."""
        self.map.observe(obs)
        self.steps += 1
        if self.steps % self.config.graph_interval == 0:
            self.refresh()
            return True
        return False

    def refresh(self) -> RoomGraph:
        """Segment the current map, track room ids, rebuild the graph, mark the visit.

        A segmentation or graph build that fails (any exception) is counted in
        :attr:`failed_updates` (the last message in :attr:`last_failure`) and the episode goes
        on with the last good rooms and graph."""
        grid, cfg = self.map.grid, self.config
        try:
            free = segmentation_free_space(grid, self.resolution, cfg.pocket_max_area,
                                           cfg.segmentation.furniture_is_free)
            labels = segment_rooms(free, self.resolution, cfg.segmentation)
            rooms = self.tracker.update(labels)
            footprints = room_footprints(rooms, grid, self.resolution, cfg.footprint_reach)
            graph = build_room_graph(grid, footprints, self.cooccurrence, cfg.graph,
                                     self.resolution)
        except Exception as exc:  # noqa: BLE001  (counted; the agent keeps its last graph)
            self.failed_updates += 1
            self.last_failure = f"{type(exc).__name__}: {exc}"
            return self.graph
        self.rooms, self.graph = rooms, graph
        self.graph_updates += 1
        room = self.current_room()
        if room > 0 and self.tracker.visit(room):
            self.new_room_visits += 1
        return self.graph

    def current_room(self) -> int:
        """The tracked room id the agent stands in (0: none).

        The camera never sees the floor under the agent: with the camera at 0.88 m and a
        vertical half-FOV of 31° (HFOV 79°, 4:3), the floor is visible from ~1.46 m ahead.
        So the room is the label of the room cell NEAREST to the estimated position within
        ``PerceptionConfig.room_search_radius`` (Euclidean; ties: the smaller id).
        """
        r, c = self.map.agent_cell
        k = int(math.ceil(self.config.room_search_radius / self.resolution))
        h, w = self.rooms.shape
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if r0 >= r1 or c0 >= c1:
            return 0
        win = self.rooms[r0:r1, c0:c1]
        rows, cols = np.nonzero(win)
        if len(rows) == 0:
            return 0
        d2 = (rows + r0 - r) ** 2 + (cols + c0 - c) ** 2
        ok = d2 <= k * k
        if not ok.any():
            return 0
        ids = win[rows[ok], cols[ok]]
        d2 = d2[ok]
        best = d2 == d2.min()
        return int(ids[best].min())
