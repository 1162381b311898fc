"""Ground truth of room graph nodes: the true room type under each node's footprint, and how
much of that true room the map has observed.

The map lives in the map frame of the episode (:mod:`common.mapping.frames`): the start pose at
the map centre heading ``+x``. Each map cell of a node's footprint (``RoomGraph.labels ==
room_id``) is sent to the world by :class:`~common.mapping.frames.MapFrame` (built from the
episode's TRUE start pose; the map itself drifts with the agent's dead reckoning, as the agent's
would) and looked up in ``scene.room_map``:

* ``label``: the majority true room type (index into ``ROOM_CLASSES``) of the node's cells that
  fall in a room; ``-1`` (ignored) when fewer than ``min_room_share`` of its cells fall in any
  room (walls, outdoors, off the scene);
* ``room``: the ``Room.id`` of the true room of that type holding most of the node's cells
  (``-1``);
* ``observed``: explored cells of that true room / its area, the explored channel of the map
  sent to the world grid (nearest neighbour); ``nan`` for unlabelled nodes.

:func:`true_room_labels` goes the other way: the true rooms of the scene sent INTO the map frame
(each map cell takes the room under its centre) and restricted to a mask of map cells (what
the agent has explored), as a room label map in the layout of
:func:`~common.ssag.room_graph.build_room_graph` (0 = none, room ``Room.id`` + 1 elsewhere):
the nodes of the ``oracle-graph`` agent and the ground truth of ``bench rooms --online``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.categories import NUM_ROOM_CLASSES
from common.mapping.channels import EXPLORED
from common.mapping.frames import MapFrame
from common.ssag.room_graph import RoomGraph
from common.world.scene import Scene

__all__ = ["NodeTruth", "node_truth", "TrueRooms", "true_room_labels"]


@dataclass(frozen=True)
class NodeTruth:
    """Per-node ground truth (N,): ``label`` int64, ``room`` int64, ``observed`` float32."""

    label: np.ndarray
    room: np.ndarray
    observed: np.ndarray


def node_truth(graph: RoomGraph, semantic_map: np.ndarray, scene: Scene, frame: MapFrame,
               min_room_share: float = 0.5) -> NodeTruth:
    """True room type, true room and observed fraction of every node (module docstring).

    ``semantic_map`` is the (19, S, S) map the graph was built from; ``frame`` maps its cells
    to the scene's world frame."""
    n = graph.num_nodes
    if graph.labels.shape != (frame.map_size, frame.map_size):
        raise ValueError(f"graph.labels shape {graph.labels.shape} does not match the map "
                         f"frame's {frame.map_size}×{frame.map_size}")
    label = np.full(n, -1, np.int64)
    room = np.full(n, -1, np.int64)
    observed = np.full(n, np.nan, np.float32)
    if n == 0:
        return NodeTruth(label, room, observed)
    num_inst = len(scene.rooms)
    inst_type = np.array([r.room_type for r in scene.rooms], np.int64)
    # room_map holds Room.id values: index them 0..num_inst-1 (-1 stays "no room")
    max_id = max([r.id for r in scene.rooms] + [int(scene.room_map.max()), 0])
    lut = np.full(max_id + 2, -1, np.int64)
    lut[[r.id for r in scene.rooms]] = np.arange(num_inst)
    room_index = lut[scene.room_map.astype(np.int64)]  # -1 -> lut[-1] = -1

    rows, cols = np.nonzero(graph.labels > 0)
    node = np.searchsorted(graph.room_ids, graph.labels[rows, cols])
    inst = _world_lookup(room_index, scene.resolution, frame,
                         (cols + 0.5) * frame.resolution, (rows + 0.5) * frame.resolution)
    # counts[node, instance + 1]: column 0 = cells over no room
    counts = np.bincount(node * (num_inst + 1) + inst + 1,
                         minlength=n * (num_inst + 1)).reshape(n, num_inst + 1)
    totals = counts.sum(axis=1)
    in_room = counts[:, 1:]
    share = in_room.sum(axis=1) / np.maximum(totals, 1)
    type_counts = np.zeros((n, NUM_ROOM_CLASSES), np.int64)
    for t in range(NUM_ROOM_CLASSES):
        type_counts[:, t] = in_room[:, inst_type == t].sum(axis=1)

    explored = frame.map_grid_to_world(semantic_map[EXPLORED] > 0.5, scene.shape,
                                       scene.resolution, fill=False)
    rm = room_index
    valid = rm >= 0
    area = np.bincount(rm[valid], minlength=num_inst)
    seen = np.bincount(rm[valid & explored], minlength=num_inst)

    for i in range(n):
        if totals[i] == 0 or share[i] < min_room_share:
            continue
        t = int(np.argmax(type_counts[i]))
        same = np.where(inst_type == t, in_room[i], -1)
        k = int(np.argmax(same))
        label[i], room[i] = t, scene.rooms[k].id
        observed[i] = seen[k] / max(int(area[k]), 1)
    return NodeTruth(label, room, observed)


def _world_lookup(room_map: np.ndarray, world_res: float, frame: MapFrame, xm: np.ndarray,
                  ym: np.ndarray) -> np.ndarray:
    """Room index (−1 none / off the grid) of ``room_map`` under map-frame points."""
    xw, yw = frame.map_to_world(xm, ym)
    r = np.floor(np.asarray(yw) / world_res).astype(np.int64)
    c = np.floor(np.asarray(xw) / world_res).astype(np.int64)
    h, w = room_map.shape
    ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    out = np.full(r.shape, -1, np.int64)
    out[ok] = room_map[r[ok], c[ok]]
    return out


@dataclass(frozen=True)
class TrueRooms:
    """The true rooms of a scene in a map frame: ``labels`` int32 (S, S), 0 = no room, else
    ``Room.id + 1``; ``room_ids`` int64 (n,) the labels present, increasing; ``types`` int64
    (n,) their true room types (index into ``ROOM_CLASSES``)."""

    labels: np.ndarray
    room_ids: np.ndarray
    types: np.ndarray


def true_room_labels(scene: Scene, frame: MapFrame, mask: np.ndarray,
                     min_cells: int = 0) -> TrueRooms:
    """The scene's true rooms on the map cells of ``mask`` (bool (S, S), e.g. the explored
    channel), each map cell taking the true room under its centre (nearest neighbour through
    ``frame``); rooms with fewer than ``min_cells`` cells in ``mask`` are left out (0)."""
    s = frame.map_size
    if not isinstance(mask, np.ndarray) or mask.shape != (s, s) or mask.dtype != np.bool_:
        got = getattr(mask, "shape", type(mask).__name__)
        raise ValueError(f"mask: expected a bool ({s}, {s}) map-frame grid, got {got} "
                         f"{getattr(mask, 'dtype', '')}")
    ids = scene.room_map.astype(np.int64) + 1  # -1 (no room) -> 0
    labels = frame.world_grid_to_map(ids, scene.resolution, fill=0).astype(np.int32)
    labels[~mask] = 0
    present, counts = np.unique(labels[labels > 0], return_counts=True)
    small = present[counts < min_cells]
    if len(small):
        labels[np.isin(labels, small)] = 0
    keep = present[counts >= min_cells].astype(np.int64)
    type_of = {r.id + 1: r.room_type for r in scene.rooms}
    types = np.array([type_of[int(i)] for i in keep], np.int64)
    return TrueRooms(labels, keep, types)
