"""Map frame ↔ world frame transforms, for tests, evaluation and the benchmark harness.

The semantic map (:mod:`common.mapping.semantic_map`) lives in the MAP frame: the agent starts
at the map centre ``c = (S·res/2, S·res/2)`` heading ``+x`` (yaw 0), and moves by its own dead
reckoning. With a perfect pose the map frame is the world frame rotated and translated so that
the start pose ``(x₀, y₀, ψ₀)`` sits at the centre heading ``+x``:

    p_map = R(−ψ₀)·(p_world − p₀) + c,        p_world = R(ψ₀)·(p_map − c) + p₀,
    yaw_map = yaw_world − ψ₀.

Both frames use the grid convention of :mod:`common.world.scene` (cell ``(r, c)`` covers
``x ∈ [c·res, (c+1)·res)``, ``y ∈ [r·res, (r+1)·res)``; centre at ``+0.5``). Grids are
resampled by nearest neighbour: each target cell takes the source cell containing its centre's
image (cells whose image falls outside the source grid take ``fill``). With ``ψ₀`` a multiple
of 90°, equal resolutions and ``p₀`` on a cell corner the resampling is an exact relabelling of
cells; otherwise a cell may land up to ``res/√2`` from where it belongs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.world.sim.noise import Pose


def _as_float_array(v: float | np.ndarray) -> np.ndarray | float:
    return v if np.isscalar(v) else np.asarray(v, dtype=np.float64)


@dataclass(frozen=True)
class MapFrame:
    """The rigid transform between the world frame and a map frame (module docstring)."""

    start: Pose  # the start pose in the WORLD frame
    map_size: int  # S, cells per side
    resolution: float  # m per map cell

    def __post_init__(self) -> None:
        if self.map_size < 1:
            raise ValueError(f"map_size must be >= 1, got {self.map_size}")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be finite and > 0, got {self.resolution}")

    @property
    def center(self) -> tuple[float, float]:
        """The map-frame position of the start pose: ``(S·res/2, S·res/2)``."""
        h = self.map_size * self.resolution / 2.0
        return h, h

    def world_to_map(self, x: float | np.ndarray, y: float | np.ndarray):
        """Map-frame ``(x, y)`` of world points (scalars or arrays)."""
        x, y = _as_float_array(x), _as_float_array(y)
        c, s = math.cos(self.start.yaw), math.sin(self.start.yaw)
        dx, dy = x - self.start.x, y - self.start.y
        cx, cy = self.center
        return c * dx + s * dy + cx, -s * dx + c * dy + cy

    def map_to_world(self, x: float | np.ndarray, y: float | np.ndarray):
        """World ``(x, y)`` of map-frame points (scalars or arrays)."""
        x, y = _as_float_array(x), _as_float_array(y)
        c, s = math.cos(self.start.yaw), math.sin(self.start.yaw)
        cx, cy = self.center
        dx, dy = x - cx, y - cy
        return c * dx - s * dy + self.start.x, s * dx + c * dy + self.start.y

    def world_pose_to_map(self, pose: Pose) -> Pose:
        """A world pose expressed in the map frame."""
        x, y = self.world_to_map(pose.x, pose.y)
        return Pose(x, y, pose.yaw - self.start.yaw)

    def map_pose_to_world(self, pose: Pose) -> Pose:
        """A map-frame pose expressed in the world frame."""
        x, y = self.map_to_world(pose.x, pose.y)
        return Pose(x, y, pose.yaw + self.start.yaw)

    def world_grid_to_map(self, grid_world: np.ndarray, world_res: float,
                          fill: float | bool = 0) -> np.ndarray:
        """Resample a world-frame grid (``(H, W)``, any dtype, e.g. ``scene.walls``) into the
        map frame: ``(S, S)``, same dtype, nearest neighbour, ``fill`` outside it."""
        grid_world = _check_grid("grid_world", grid_world, world_res)
        s = self.map_size
        centres = (np.arange(s, dtype=np.float64) + 0.5) * self.resolution
        xm, ym = np.meshgrid(centres, centres)  # xm varies along columns
        xw, yw = self.map_to_world(xm, ym)
        return _sample(grid_world, xw, yw, world_res, fill)

    def map_grid_to_world(self, grid_map: np.ndarray, world_shape: tuple[int, int],
                          world_res: float, fill: float | bool = 0) -> np.ndarray:
        """Resample a map-frame grid (``(S, S)`` or ``(C, S, S)``) into a world grid of
        ``world_shape`` at ``world_res``: nearest neighbour, ``fill`` outside the map."""
        grid_map = np.asarray(grid_map)
        if grid_map.shape[-2:] != (self.map_size, self.map_size):
            raise ValueError(f"grid_map: expected shape (..., {self.map_size}, {self.map_size}),"
                             f" got {grid_map.shape}")
        if len(world_shape) != 2 or min(world_shape) < 1:
            raise ValueError(f"world_shape must be (H, W) with H, W >= 1, got {world_shape}")
        if not (math.isfinite(world_res) and world_res > 0):
            raise ValueError(f"world_res must be finite and > 0, got {world_res}")
        h, w = world_shape
        xw, yw = np.meshgrid((np.arange(w) + 0.5) * world_res, (np.arange(h) + 0.5) * world_res)
        xm, ym = self.world_to_map(xw, yw)
        if grid_map.ndim == 2:
            return _sample(grid_map, xm, ym, self.resolution, fill)
        flat = grid_map.reshape(-1, self.map_size, self.map_size)
        out = np.stack([_sample(g, xm, ym, self.resolution, fill) for g in flat])
        return out.reshape(*grid_map.shape[:-2], h, w)


def _check_grid(name: str, grid: np.ndarray, res: float) -> np.ndarray:
    grid = np.asarray(grid)
    if grid.ndim != 2 or min(grid.shape) < 1:
        raise ValueError(f"{name}: expected a 2-D grid (H, W), got shape {grid.shape}")
    if not (math.isfinite(res) and res > 0):
        raise ValueError(f"{name}: resolution must be finite and > 0, got {res}")
    return grid


def _sample(grid: np.ndarray, x: np.ndarray, y: np.ndarray, res: float,
            fill: float | bool) -> np.ndarray:
    """``grid`` at the cells containing points ``(x, y)`` (same shape as ``x``), ``fill``
    where a point falls outside."""
    h, w = grid.shape
    c = np.floor(x / res).astype(np.int64)
    r = np.floor(y / res).astype(np.int64)
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    out = np.full(x.shape, fill, dtype=grid.dtype)
    out[inside] = grid[r[inside], c[inside]]
    return out


def map_from_world(start_pose_world: Pose, map_size: int, res: float) -> MapFrame:
    """The :class:`MapFrame` of a map of ``map_size`` cells at ``res`` whose start pose is
    ``start_pose_world`` (e.g. ``Pose(*episode.start)``)."""
    if not isinstance(start_pose_world, Pose):
        start_pose_world = Pose(*start_pose_world)
    return MapFrame(start_pose_world, int(map_size), float(res))
