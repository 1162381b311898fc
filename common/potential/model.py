"""The goal-distance network: per block of the goal grid and per goal category, the predicted
geodesic distance (m) from the block's goal cell to the category's success region (ours, after
PONI's fully convolutional object potentials).

:class:`GoalDistanceNet`, for the global map view ``maps`` uint8 ``(B, 19, K, K)`` (the
policy's global view, :func:`common.policy.observation.max_pool_map` of the semantic map onto
``K×K`` cells, ``K = s·G``):

* patch stem: ``Conv s×s, stride s`` (19 → width) → ReLU, one vector per block of the G×G
  goal grid (``s = K / G``: 5 cells of 0.2 m, a 1 m block with the defaults), so the stem sees
  every cell of its block (doorways, thin walls, small objects);
* residual blocks ``x + Conv 3×3 (dilation d) → ReLU → Conv 3×3 (dilation d)``, then ReLU, one
  per ``PotentialConfig.dilations``: a receptive field over the whole map;
* head ``Conv 1×1`` (width → 6): one distance map per goal category, through ``cap ·
  sigmoid``, so predictions lie in ``(0, distance_cap)``.

:meth:`GoalDistanceNet.forward` returns all six ``(B, 6, G, G)``; :meth:`for_goals` picks each
state's own category ``(B, G, G)``. The convolutions share weights across blocks and the
network has no absolute position input, so what it learns at one place of a map holds at every
other (and, with the training's dihedral augmentation, under rotations and mirrors).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from common.categories import NUM_GOAL_CLASSES
from common.config import PotentialConfig
from common.mapping.channels import NUM_CHANNELS
from common.policy.square_symmetries import SYMMETRIES, dihedral, undo_dihedral

__all__ = ["GoalDistanceNet"]


class _Residual(nn.Module):
    def __init__(self, width: int, dilation: int) -> None:
        super().__init__()
        self.a = nn.Conv2d(width, width, 3, padding=dilation, dilation=dilation)
        self.b = nn.Conv2d(width, width, 3, padding=dilation, dilation=dilation)

    def forward(self, x: Tensor) -> Tensor:
        return torch.relu(x + self.b(torch.relu(self.a(x))))


class GoalDistanceNet(nn.Module):
    """Module docstring. ``map_size`` = K (cells of the global view), ``grid`` = G."""

    def __init__(self, config: PotentialConfig, map_size: int, grid: int) -> None:
        super().__init__()
        if grid < 1 or map_size < grid or map_size % grid:
            raise ValueError(f"map_size {map_size} must be a positive multiple of the goal grid "
                             f"{grid} (one stem patch per block)")
        self.config = config
        self.map_size, self.grid = int(map_size), int(grid)
        s = map_size // grid
        w = config.width
        self.stem = nn.Sequential(nn.Conv2d(NUM_CHANNELS, w, s, stride=s), nn.ReLU())
        self.body = nn.Sequential(*(_Residual(w, d) for d in config.dilations))
        self.head = nn.Conv2d(w, NUM_GOAL_CLASSES, 1)

    def forward(self, maps: Tensor) -> Tensor:
        """(B, 6, G, G) predicted distances in metres, in ``(0, distance_cap)``."""
        if maps.ndim != 4 or maps.shape[1] != NUM_CHANNELS \
                or maps.shape[2:] != (self.map_size, self.map_size):
            raise ValueError(f"maps: expected (B, {NUM_CHANNELS}, {self.map_size}, "
                             f"{self.map_size}), got {tuple(maps.shape)}")
        x = maps.float() / 255.0 if maps.dtype == torch.uint8 else maps.float()
        out = self.head(self.body(self.stem(x)))
        return self.config.distance_cap * torch.sigmoid(out)

    def for_goals(self, maps: Tensor, goal: Tensor, symmetries: int = 1) -> Tensor:
        """(B, G, G): each state's prediction for its own goal category ``goal`` (B,); with
        ``symmetries`` > 1 the mean over the first ``symmetries`` of the 8 symmetries of the
        square (:data:`SYMMETRIES`: the map transformed, the prediction transformed back),
        test-time augmentation matching the training's."""
        if symmetries not in (1, 2, 4, 8):
            raise ValueError(f"symmetries must be 1, 2, 4 or 8, got {symmetries}")
        total = None
        for t in SYMMETRIES[:symmetries]:
            d = undo_dihedral(self.forward(dihedral(maps, t).contiguous()), t)
            total = d if total is None else total + d
        assert total is not None
        d = total / symmetries
        return d[torch.arange(d.shape[0]), goal.long()]
