"""The multi-channel semantic map ``M_t`` built online from depth, detections and the ESTIMATED
pose (paper §3.1; SemExp's mapper, ``../shared/reference/NOTES.md``).

State: a float32 grid ``(19, S, S)`` (channel layout :mod:`common.mapping.channels`, rows along
map ``y``, columns along map ``x``, the cell convention of :mod:`common.world.scene`) and the
estimated pose in the MAP frame. :meth:`SemanticMap.reset` puts the agent at the map centre,
``(S·res/2, S·res/2, 0)`` (S = 480, res = 0.05: a 24 m map, §4.1). :meth:`SemanticMap.update`
first dead-reckons the odometry reading (:func:`common.world.sim.noise.integrate`) — the map never
sees the true pose — then projects the frame from the new estimate
(:mod:`common.mapping.projection`, where the pixel geometry and the height slices are stated).
:mod:`common.mapping.frames` relates the map frame to the world frame.

Update rules (all values in ``[0, 1]``):

* OBSTACLE, EXPLORED: binary, 1 once a point falls in the cell, never cleared (SemExp's
  max-aggregation of a thresholded count, with threshold 1 point). A spurious obstacle, e.g.
  from a misregistered frame, stays.
* CURRENT_LOCATION: the disk of cells whose centre lies within ``location_radius`` (0.18 m) of the
  estimated position, cleared and redrawn at every update; PAST_LOCATIONS: the union of those
  disks (the estimated trajectory, a continuous band since steps are shorter than the disk).
* Semantic channel ``k`` (``P_sem^k`` of Eq. (1)): ``P ← max(P, conf)`` over pixels labelled
  ``k`` with ``conf > confidence_threshold`` (0.9, §4.1), of any height ≥ ``semantic_min_height``
  (a TV on the wall above the camera marks its cells). ``max`` keeps ``P`` a detector
  confidence, as Eq. (1) reads it; unlike a noisy-OR it does not let a repeated false positive
  climb to certainty.

Bad input (nothing is changed unless stated): a depth/labels/confidence array of the wrong
shape (vs each other or the sensor) → ``ValueError`` naming the array and both shapes; a
non-integer label array or a non-floating depth/confidence array → ``ValueError``; labels
outside ``-1..14`` at a sampled pixel (every pixel at ``frame_downscale`` 1; unsampled pixels
are never read) → ``ValueError`` naming the pixel; odometry of the wrong shape or
non-finite → ``ValueError``; an odometry reading with ``|dx|`` or ``|dy|`` above
``max_odometry_step`` or ``|dyaw|`` above ``max_odometry_turn_deg`` → :class:`MapUpdateError`
naming the reading. NaN/inf depth pixels are ignored and counted (:attr:`SemanticMap.stats`,
:attr:`SemanticMap.total_nonfinite`). An estimate that leaves the map is kept: its points outside
the grid are dropped (counted as ``outside_map``) and its location disk is clipped. An empty
frame (all ``max_depth``) changes only the location channels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

from common.categories import NUM_OBJECT_CLASSES
from common.config import MappingConfig, SensorConfig
from common.mapping import projection as pj
from common.mapping.channels import (
    CURRENT_LOCATION,
    EXPLORED,
    NUM_CHANNELS,
    OBSTACLE,
    PAST_LOCATIONS,
    SEMANTIC_START,
)
from common.world.sim.noise import Pose, integrate


@njit(cache=True)
def stamp_location(grid: np.ndarray, ch_current: int, ch_past: int, x: float, y: float,
                   radius: float, res: float, box: np.ndarray) -> None:
    """Clear CURRENT_LOCATION inside the previous disk's box, then mark the disk of cells whose
    centre lies within ``radius`` of ``(x, y)`` (and always the cell holding it) in CURRENT and
    PAST_LOCATIONS; ``box`` (r0, r1, c0, c1), inclusive, is read and updated. Clipped to the
    grid: a disk outside the map marks nothing."""
    size_r, size_c = grid.shape[1], grid.shape[2]
    if box[0] <= box[1]:
        for r in range(max(box[0], 0), min(box[1], size_r - 1) + 1):
            for c in range(max(box[2], 0), min(box[3], size_c - 1) + 1):
                grid[ch_current, r, c] = 0.0
    r0 = int(math.floor((y - radius) / res))
    r1 = int(math.floor((y + radius) / res))
    c0 = int(math.floor((x - radius) / res))
    c1 = int(math.floor((x + radius) / res))
    box[0], box[1], box[2], box[3] = r0, r1, c0, c1
    ra, ca = int(math.floor(y / res)), int(math.floor(x / res))
    r2 = radius * radius
    for r in range(max(r0, 0), min(r1, size_r - 1) + 1):
        dy = (r + 0.5) * res - y
        for c in range(max(c0, 0), min(c1, size_c - 1) + 1):
            dx = (c + 0.5) * res - x
            if dx * dx + dy * dy <= r2 or (r == ra and c == ca):
                grid[ch_current, r, c] = 1.0
                grid[ch_past, r, c] = 1.0


class MapUpdateError(ValueError):
    """An update the map refuses without changing its state (a physically impossible pose
    jump in the odometry)."""


class SemanticMap:
    """The online semantic map of one episode (module docstring).

    ``grid`` is a read-only view of the live state; copy it to keep a snapshot.
    """

    def __init__(self, mapping: MappingConfig, sensor: SensorConfig) -> None:
        self.mapping = mapping
        self.sensor = sensor
        s = int(mapping.map_size_cells)
        self.size = s
        self.resolution = float(mapping.resolution)
        self._grid = np.zeros((NUM_CHANNELS, s, s), dtype=np.float32)
        self._view = self._grid.view()
        self._view.flags.writeable = False
        self.table = pj.pixel_table(sensor, mapping.frame_downscale)
        self._params = pj.kernel_params(mapping, sensor)
        self._scratch = pj.ProjectionScratch.for_table(self.table)
        self._stats = np.zeros(pj.N_STATS, dtype=np.int64)
        self._box = np.array([0, -1, 0, -1], dtype=np.int64)  # previous disk box (empty)
        self._max_step = float(mapping.max_odometry_step)
        self._max_turn = math.radians(mapping.max_odometry_turn_deg)
        self._shape = (int(sensor.height), int(sensor.width))
        self.reset()

    # ---- state ----------------------------------------------------------------------------

    def reset(self) -> None:
        """Empty map; estimated pose ``(S·res/2, S·res/2, 0)``; no frame projected yet."""
        self._grid.fill(0.0)
        self._box[:] = (0, -1, 0, -1)
        half = self.size * self.resolution / 2.0
        self._pose = Pose(half, half, 0.0)
        self._trajectory: list[Pose] = [self._pose]
        self._stats.fill(0)
        self.total_nonfinite = 0
        self.updates = 0
        self._stamp()

    @property
    def grid(self) -> np.ndarray:
        """float32 ``(19, S, S)``, read-only view of the live map."""
        return self._view

    @property
    def pose(self) -> Pose:
        """The estimated pose in the map frame."""
        return self._pose

    @property
    def trajectory(self) -> tuple[Pose, ...]:
        """Estimated poses: the reset pose, then one per :meth:`update`."""
        return tuple(self._trajectory)

    @property
    def stats(self) -> pj.ProjectionStats:
        """Pixel counts of the last projected frame."""
        return pj.ProjectionStats.from_array(self._stats)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """``(row, col)`` of the cell holding map-frame point ``(x, y)``; not clipped, so it may
        lie outside the grid (see :meth:`in_map`)."""
        return int(math.floor(y / self.resolution)), int(math.floor(x / self.resolution))

    @property
    def agent_cell(self) -> tuple[int, int]:
        """``(row, col)`` of the estimated agent position (may lie outside the grid)."""
        return self.cell_of(self._pose.x, self._pose.y)

    def in_map(self, row: int, col: int) -> bool:
        """Whether ``(row, col)`` is a cell of the grid."""
        return 0 <= row < self.size and 0 <= col < self.size

    # ---- updates --------------------------------------------------------------------------

    def update_first(self, depth: np.ndarray, labels: np.ndarray,
                     confidence: np.ndarray) -> None:
        """Project the reset observation from the current estimate without moving it (no
        odometry, no new trajectory entry)."""
        d, lab, conf = self._check_frame(depth, labels, confidence)
        self._project(d, lab, conf)
        self._stamp()

    def update(self, depth: np.ndarray, labels: np.ndarray, confidence: np.ndarray,
               odometry: np.ndarray) -> None:
        """Dead-reckon ``odometry`` ``[dx, dy, dyaw]`` (previous agent frame) into the estimate,
        then project the frame (``depth`` ``(H, W)`` or ``(H, W, 1)`` m, ``labels`` int16
        ``(H, W)`` class or −1, ``confidence`` float32 ``(H, W)``) from the new estimate."""
        d, lab, conf = self._check_frame(depth, labels, confidence)
        odo = self._check_odometry(odometry)
        self._pose = integrate(self._pose, odo)
        self._trajectory.append(self._pose)
        self._project(d, lab, conf)
        self._stamp()

    def observe(self, obs: Mapping[str, Any], *, first: bool = False) -> None:
        """:meth:`update` (or :meth:`update_first` if ``first``) from an ``ObjectNavEnv``
        observation dict (``depth``, ``semantic``, ``confidence``, ``odometry``)."""
        if first:
            self.update_first(obs["depth"], obs["semantic"], obs["confidence"])
        else:
            self.update(obs["depth"], obs["semantic"], obs["confidence"], obs["odometry"])

    # ---- internals ------------------------------------------------------------------------

    def _check_frame(self, depth: np.ndarray, labels: np.ndarray,
                     confidence: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The three arrays as float32 / int16 / float32 ``(H, W)`` (cast only where the dtype
        differs), or ``ValueError`` naming the array; nothing is changed."""
        arrays = []
        for name, arr, dtype in (("depth", depth, np.float32), ("labels", labels, np.int16),
                                 ("confidence", confidence, np.float32)):
            if not isinstance(arr, np.ndarray):
                raise ValueError(f"{name}: expected a numpy array, got {type(arr).__name__}")
            if name == "depth" and arr.ndim == 3 and arr.shape[2] == 1:
                arr = arr.reshape(arr.shape[:2])
            if arr.shape != self._shape:
                raise ValueError(f"{name}: shape {arr.shape} does not match the sensor's "
                                 f"(height, width) {self._shape}")
            if name == "labels":
                if not np.issubdtype(arr.dtype, np.integer):
                    raise ValueError(f"labels: expected an integer array, got {arr.dtype}")
                if arr.dtype != dtype:  # range-check before the cast, which would wrap
                    arr = self._narrow_labels(arr)
            elif arr.dtype != dtype:
                if not np.issubdtype(arr.dtype, np.floating):
                    raise ValueError(f"{name}: expected a floating-point array, got {arr.dtype}")
                arr = arr.astype(dtype)
            arrays.append(arr)
        d, lab, conf = arrays
        t = self.table
        bad = pj.first_bad_label(lab, t.rows, t.col0, t.downscale, len(t.cols),
                                  NUM_OBJECT_CLASSES)
        if bad >= 0:
            self._raise_bad_label(lab, int(bad))
        return d, lab, conf

    def _narrow_labels(self, arr: np.ndarray) -> np.ndarray:
        t = self.table
        sampled = arr[np.ix_(t.rows, t.cols)].astype(np.int64)
        bad = np.flatnonzero((sampled < -1) | (sampled >= NUM_OBJECT_CLASSES))
        if bad.size:
            i, j = divmod(int(bad[0]), len(t.cols))
            self._raise_bad_label(arr, int(t.rows[i]) * self._shape[1] + int(t.cols[j]))
        return arr.astype(np.int16)

    def _raise_bad_label(self, labels: np.ndarray, flat: int) -> None:
        v, u = divmod(flat, self._shape[1])
        raise ValueError(f"labels: pixel (row {v}, col {u}) holds {int(labels[v, u])}, "
                         f"outside -1..{NUM_OBJECT_CLASSES - 1}")

    def _check_odometry(self, odometry: np.ndarray) -> np.ndarray:
        odo = np.asarray(odometry, dtype=np.float64)
        if odo.shape != (3,):
            raise ValueError(f"odometry: expected shape (3,) [dx, dy, dyaw], got {odo.shape}")
        if not np.isfinite(odo).all():
            raise ValueError(f"odometry must be finite, got {odo.tolist()}")
        dx, dy, dyaw = (float(v) for v in odo)
        if abs(dx) > self._max_step or abs(dy) > self._max_step or abs(dyaw) > self._max_turn:
            raise MapUpdateError(
                f"odometry reading [dx={dx:.4g} m, dy={dy:.4g} m, dyaw={dyaw:.4g} rad] is a pose "
                f"jump: a step moves at most max_odometry_step={self._max_step} m per axis and "
                f"turns at most max_odometry_turn_deg={self.mapping.max_odometry_turn_deg}°; "
                f"the map is unchanged")
        return odo

    def _project(self, d: np.ndarray, lab: np.ndarray, conf: np.ndarray) -> None:
        t, p, k = self.table, self._pose, self._scratch
        pj.project_frame(d, lab, conf, t.rows, t.yc, t.col0, t.downscale, t.xc, p.x, p.y,
                         p.yaw, self._params, self._grid, OBSTACLE, EXPLORED, SEMANTIC_START,
                         bool(self.mapping.fill_floor_gaps), k.dirs, k.cells, k.codes,
                         k.counts, self._stats)
        self.total_nonfinite += int(self._stats[pj.S_NONFINITE])
        self.updates += 1

    def _stamp(self) -> None:
        stamp_location(self._grid, CURRENT_LOCATION, PAST_LOCATIONS, self._pose.x,
                          self._pose.y, float(self.mapping.location_radius), self.resolution,
                          self._box)

