"""The policy's input s_t (§3.4) from the perception state, and its batched collation.

One :class:`PolicyObservation` holds:

* ``maps`` uint8 ``(C, K, K)`` with ``K = PolicyConfig.map_input_size``: the semantic map M_t
  (19 channels of :mod:`common.mapping.channels`, values in [0, 1]) quantised to ``round(255 v)``.
  Channels ``0..18`` are the GLOBAL view: the whole ``S×S`` map max-pooled onto ``K×K`` blocks
  (blocks as :func:`common.goals.poe.block_edges`, so the view is aligned with the G×G goal grid
  whenever ``G`` divides ``K``); with ``PolicyConfig.local_view`` channels ``19..37`` are the
  LOCAL view: the ``local_crop``-cell window centred on the agent's cell (zero outside the map)
  max-pooled onto ``K×K``. This is SemExp's global + local input, at 120 (default) instead of
  240 cells for CPU training; max pooling keeps thin obstacles and small objects visible.
* ``goal``: the goal category index 0..5;
* ``pose`` float32 ``(4,)``: ``(x / (S·res), y / (S·res), sin yaw, cos yaw)`` of the estimated
  map-frame pose (x = column, y = row, as the map);
* ``graph``: the SSAG as a ``torch_geometric`` ``Data`` (``RoomGraph.to_pyg()``: ``x`` (N, 31),
  ``edge_index``, ``edge_attr`` (E, 8)), with ``y`` (N,) int64 room-type labels for the auxiliary
  loss (``-1`` = ignored; all ``-1`` when no labels are given);
* ``critic`` (training only, ``PolicyConfig.privileged_critic``): float32 ``(CRITIC_DIM,)``
  privileged facts for the critic alone (:func:`critic_features`); ``None`` when acting.

:func:`collate` stacks observations into a :class:`PolicyBatch`; graphs of any size, 0 nodes
included, become one ``torch_geometric`` ``Batch``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor
from torch_geometric.data import Batch, Data

from common.categories import NUM_GOAL_CLASSES
from common.config import PolicyConfig
from common.mapping.channels import NUM_CHANNELS
from common.ssag.room_graph import RoomGraph

if TYPE_CHECKING:
    from common.ssag.perception import SSAGPerception

__all__ = ["CRITIC_DIM", "POSE_DIM", "PolicyBatch", "PolicyObservation", "build_observation",
           "collate", "critic_features", "global_view", "map_channels", "max_pool_map",
           "observation_from_perception"]

POSE_DIM = 4
#: privileged critic inputs (:func:`critic_features`)
CRITIC_DIM = 3
#: metres per unit of the critic's distance feature, and where it saturates
CRITIC_DISTANCE_SCALE = 10.0
CRITIC_DISTANCE_CAP = 30.0


def critic_features(distance_to_success: float, steps: int, max_steps: int) -> np.ndarray:
    """The privileged critic inputs (``PolicyConfig.privileged_critic``), float32 (3,):
    ``min(D, 30 m) / 10 m`` (0 when D is not finite), ``1`` if D is finite else ``0``, and the
    share of the episode's step budget left, ``(max_steps − steps) / max_steps``, clipped to
    [0, 1]. ``D`` is the env's true geodesic distance to the success region (the quantity
    r_dist of Eq. 10 pays for reducing) and the step limit ends every episode, so the return
    depends on both while the agent's map shows neither."""
    if max_steps < 1:
        raise ValueError(f"max_steps: must be >= 1, got {max_steps}")
    d = float(distance_to_success)
    finite = np.isfinite(d) and d >= 0.0
    left = min(max((max_steps - int(steps)) / max_steps, 0.0), 1.0)
    return np.array([min(d, CRITIC_DISTANCE_CAP) / CRITIC_DISTANCE_SCALE if finite else 0.0,
                     1.0 if finite else 0.0, left], dtype=np.float32)


def map_channels(config: PolicyConfig) -> int:
    """Channels of ``PolicyObservation.maps``: 19, or 38 with the local view."""
    return NUM_CHANNELS * (2 if config.local_view else 1)


def _edges(size: int, k: int) -> np.ndarray:
    return np.rint(np.linspace(0, size, k + 1)).astype(np.int64)


def max_pool_map(grid: np.ndarray, k: int) -> np.ndarray:
    """Max of a ``(C, S, S)`` array over ``k×k`` blocks (boundaries ``round(linspace(0, S,
    k+1))``); float32 ``(C, k, k)``. Needs ``k <= S``."""
    if grid.ndim != 3 or grid.shape[1] != grid.shape[2]:
        raise ValueError(f"grid: expected (C, S, S), got shape {grid.shape}")
    size = grid.shape[1]
    if not 1 <= k <= size:
        raise ValueError(f"map_input_size: must be in 1..{size} (the map side), got {k}")
    g = np.asarray(grid, dtype=np.float32)
    if size % k == 0:  # equal blocks: elementwise maxima of strided slices
        # rows first: each slice g[:, i::b, :] is whole contiguous rows, so the big pass reads
        # memory in order; the column pass then runs on the b-times smaller array (19×480²
        # -> 120: 2.2 ms against 6.6 ms columns first; the same maxima)
        b = size // k
        rows = g[:, 0::b, :].copy()
        for i in range(1, b):
            np.maximum(rows, g[:, i::b, :], out=rows)
        out = rows[:, :, 0::b].copy()
        for j in range(1, b):
            np.maximum(out, rows[:, :, j::b], out=out)
        return out
    starts = _edges(size, k)[:-1]
    return np.maximum.reduceat(np.maximum.reduceat(g, starts, axis=1), starts, axis=2)


def _local_window(grid: np.ndarray, cell: tuple[int, int], crop: int) -> np.ndarray:
    """``(C, crop, crop)`` window with the agent's cell at index ``crop // 2``; 0 outside."""
    c, size = grid.shape[0], grid.shape[1]
    out = np.zeros((c, crop, crop), dtype=np.float32)
    r0, c0 = cell[0] - crop // 2, cell[1] - crop // 2
    sr0, sr1 = max(r0, 0), min(r0 + crop, size)
    sc0, sc1 = max(c0, 0), min(c0 + crop, size)
    if sr0 < sr1 and sc0 < sc1:
        out[:, sr0 - r0:sr1 - r0, sc0 - c0:sc1 - c0] = grid[:, sr0:sr1, sc0:sc1]
    return out


def _quantise(v: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(v, 0.0, 1.0) * 255.0).astype(np.uint8)


def global_view(grid: np.ndarray, k: int) -> np.ndarray:
    """The GLOBAL view of ``PolicyObservation.maps`` (its channels ``0..18``): the map ``grid``
    (19, S, S) max-pooled onto ``k×k`` blocks and quantised, uint8 (19, k, k)."""
    return _quantise(max_pool_map(grid, k))


@dataclass(frozen=True, eq=False)
class PolicyObservation:
    """One state s_t of the policy (module docstring)."""

    maps: np.ndarray  #: uint8 (C, K, K)
    goal: int  #: goal category 0..5
    pose: np.ndarray  #: float32 (4,) x, y normalised, sin / cos yaw
    graph: Data  #: the SSAG (x, edge_index, edge_attr, y)
    critic: np.ndarray | None = None  #: float32 (CRITIC_DIM,) privileged, training only


def build_observation(grid: np.ndarray, pose: tuple[float, float, float], goal: int,
                      graph: RoomGraph, resolution: float, config: PolicyConfig,
                      room_labels: np.ndarray | None = None) -> PolicyObservation:
    """s_t from the map ``grid`` (19, S, S), the estimated map-frame ``pose`` ``(x, y, yaw)``
    (m, rad), the ``goal`` index, the room ``graph`` and optional per-node ``room_labels``
    (N,) for the auxiliary loss (-1 = unknown)."""
    if grid.ndim != 3 or grid.shape[0] != NUM_CHANNELS or grid.shape[1] != grid.shape[2]:
        raise ValueError(f"grid: expected the ({NUM_CHANNELS}, S, S) semantic map, got "
                         f"{grid.shape}")
    if not 0 <= int(goal) < NUM_GOAL_CLASSES:
        raise ValueError(f"goal: expected a goal index 0..{NUM_GOAL_CLASSES - 1}, got {goal}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution: must be > 0, got {resolution}")
    x, y, yaw = (float(v) for v in pose)
    if not all(np.isfinite([x, y, yaw])):
        raise ValueError(f"pose: must be finite, got {pose}")
    size, k = grid.shape[1], config.map_input_size
    views = [max_pool_map(grid, k)]
    if config.local_view:
        cell = (int(np.floor(y / resolution)), int(np.floor(x / resolution)))
        views.append(max_pool_map(_local_window(grid, cell, config.local_crop), k))
    extent = size * resolution
    pose_vec = np.array([x / extent, y / extent, np.sin(yaw), np.cos(yaw)], dtype=np.float32)
    data = graph.to_pyg()
    n = graph.num_nodes
    if room_labels is None:
        labels = torch.full((n,), -1, dtype=torch.long)
    else:
        lab = np.asarray(room_labels)
        if lab.shape != (n,):
            raise ValueError(f"room_labels: expected ({n},) (one per node), got {lab.shape}")
        labels = torch.as_tensor(lab.astype(np.int64))
    data.y = labels
    return PolicyObservation(_quantise(np.concatenate(views, axis=0)), int(goal), pose_vec, data)


def observation_from_perception(perception: SSAGPerception, goal: int, config: PolicyConfig,
                                room_labels: np.ndarray | None = None) -> PolicyObservation:
    """:func:`build_observation` on an :class:`~common.ssag.perception.SSAGPerception`'s live
    map, estimated pose and current room graph."""
    p = perception.map.pose
    return build_observation(perception.map.grid, (p.x, p.y, p.yaw), goal, perception.graph,
                             perception.resolution, config, room_labels)


@dataclass(frozen=True, eq=False)
class PolicyBatch:
    """``B`` stacked observations: ``maps`` uint8 (B, C, K, K), ``goal`` (B,) long, ``pose``
    (B, 4) float, ``graph`` a ``torch_geometric`` ``Batch`` of B graphs (``.batch`` (N,)),
    ``critic`` (B, CRITIC_DIM) float or None (the privileged critic inputs, when every
    observation has them)."""

    maps: Tensor
    goal: Tensor
    pose: Tensor
    graph: Batch
    critic: Tensor | None = None

    @property
    def size(self) -> int:
        return int(self.goal.shape[0])

    def to(self, device: torch.device | str) -> PolicyBatch:
        return PolicyBatch(self.maps.to(device), self.goal.to(device), self.pose.to(device),
                           self.graph.to(device),
                           None if self.critic is None else self.critic.to(device))


def collate(observations: Sequence[PolicyObservation]) -> PolicyBatch:
    """Stack observations (same map shape) into a :class:`PolicyBatch`, in order; ``critic``
    only when every observation has its privileged critic inputs (else None)."""
    if len(observations) == 0:
        raise ValueError("collate: need at least one observation")
    shape = observations[0].maps.shape
    for i, o in enumerate(observations):
        if o.maps.shape != shape:
            raise ValueError(f"observations[{i}].maps: shape {o.maps.shape} != {shape}")
    maps = torch.from_numpy(np.stack([o.maps for o in observations]))
    goal = torch.tensor([o.goal for o in observations], dtype=torch.long)
    pose = torch.from_numpy(np.stack([o.pose for o in observations]).astype(np.float32))
    graph = Batch.from_data_list([o.graph for o in observations])
    critic = None
    if all(o.critic is not None for o in observations):
        critic = torch.from_numpy(np.stack([o.critic for o in observations]).astype(np.float32))
    return PolicyBatch(maps, goal, pose, graph, critic)
