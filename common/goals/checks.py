"""Input checks shared by the goal-selection modules: every bad input is a ``ValueError`` that
names the argument, raised before any numpy/OpenCV work.

Frames: the semantic map's (:mod:`common.mapping.semantic_map`): cell ``(row, col)`` covers map
``x ∈ [col·res, (col+1)·res)``, ``y ∈ [row·res, (row+1)·res)``; a position is looked up in the
cell containing it (``floor``), distances are measured to cell centres ``((col+½)·res,
(row+½)·res)``.
"""

from __future__ import annotations

import math

import numpy as np

from common.categories import NUM_GOAL_CLASSES
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE
from common.world.sim.noise import Pose

#: Anything with ``x`` and ``y`` in metres (a :class:`Pose`) or an ``(x, y)`` pair.
PositionLike = Pose | tuple[float, float] | np.ndarray


def check_grid(grid: np.ndarray, channels: tuple[int, ...] = (OBSTACLE, EXPLORED)) -> int:
    """Check a semantic map ``(19, S, S)`` of floats, finite on ``channels``; returns ``S``."""
    if not isinstance(grid, np.ndarray) or grid.ndim != 3 or grid.shape[0] != NUM_CHANNELS \
            or grid.shape[1] != grid.shape[2] or grid.shape[1] == 0:
        shape = getattr(grid, "shape", type(grid).__name__)
        raise ValueError(f"grid: expected a float32 semantic map ({NUM_CHANNELS}, S, S), got "
                         f"shape {shape}")
    if not np.issubdtype(grid.dtype, np.floating):
        raise ValueError(f"grid: expected floating values, got dtype {grid.dtype}")
    for ch in channels:
        if not np.isfinite(grid[ch]).all():
            raise ValueError(f"grid: channel {ch} holds NaN or infinite values")
    return int(grid.shape[1])


def check_goal(goal: int) -> int:
    """A goal category index 0..5 (:data:`common.categories.GOAL_CLASSES`)."""
    if isinstance(goal, bool) or not isinstance(goal, int | np.integer):
        raise ValueError(f"goal: expected an int goal category index, got {goal!r}")
    if not 0 <= int(goal) < NUM_GOAL_CLASSES:
        raise ValueError(f"goal: category index {goal} outside 0..{NUM_GOAL_CLASSES - 1}")
    return int(goal)


def check_resolution(resolution: float) -> float:
    """A positive finite number of metres per cell."""
    r = float(resolution)
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"resolution: must be a positive number of m per cell, got {resolution}")
    return r


def position_xy(agent: PositionLike) -> tuple[float, float]:
    """``(x, y)`` metres of a :class:`Pose` or an ``(x, y)`` pair; finite."""
    if isinstance(agent, Pose):
        x, y = agent.x, agent.y
    else:
        arr = np.asarray(agent, dtype=np.float64)
        if arr.shape != (2,):
            raise ValueError(f"agent: expected a Pose or an (x, y) pair in metres, got "
                             f"{agent!r}")
        x, y = float(arr[0]), float(arr[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"agent: position ({x}, {y}) is not finite")
    return x, y


def agent_cell(agent: PositionLike, resolution: float, size: int) -> tuple[int, int]:
    """``(row, col)`` of the cell holding the agent's position; it must lie on the map."""
    x, y = position_xy(agent)
    row, col = math.floor(y / resolution), math.floor(x / resolution)
    if not (0 <= row < size and 0 <= col < size):
        raise ValueError(f"agent: position ({x:.3f}, {y:.3f}) m is cell ({row}, {col}), outside "
                         f"the {size}×{size} map")
    return int(row), int(col)


def check_mask(mask: np.ndarray, shape: tuple[int, int], name: str) -> np.ndarray:
    """A boolean (or 0/1) array of ``shape``; returned as bool."""
    if not isinstance(mask, np.ndarray) or mask.shape != shape:
        got = getattr(mask, "shape", type(mask).__name__)
        raise ValueError(f"{name}: expected a boolean array of shape {shape}, got {got}")
    if mask.dtype != np.bool_:
        if not np.isin(mask, (0, 1)).all():
            raise ValueError(f"{name}: expected boolean (or 0/1) values")
        mask = mask.astype(bool)
    return mask
