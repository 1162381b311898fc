"""Egocentric RGB-D + semantic renderer of a :class:`~common.world.scene.Scene` (our stand-in
for Habitat's sensors, which cannot be installed here; sensor values of §4.1).

Camera model (exact)
--------------------
A level pinhole camera at height ``sensor.camera_height`` (0.88 m), ``sensor.width`` ×
``sensor.height`` pixels (640 × 480), horizontal field of view ``sensor.hfov_deg`` (79°), square
pixels, focal length ``f = (W/2) / tan(HFOV/2)`` px. Pixel ``(u, v)`` (``u`` column, ``v`` row,
``v = 0`` at the top) looks along the camera-frame direction ``(x_c, y_c, 1)`` with

    x_c = (u + 0.5 − W/2) / f   (to the right),    y_c = (H/2 − (v + 0.5)) / f   (up).

In the world frame of :mod:`common.world.scene` (``x`` = grid column, ``y`` = grid row, ``z`` up,
yaw from ``+x`` towards ``+y``) the camera at ``(x, y, yaw)`` has forward ``(cos yaw, sin yaw, 0)``,
right ``(sin yaw, −cos yaw, 0)`` and up ``(0, 0, 1)``, so a positive yaw change is a LEFT turn.
``depth`` is the distance along the optical axis (the forward component of the hit point),
not along the ray, clipped with ``np.clip(·, min_depth, max_depth)`` like habitat's depth sensor.

World geometry
--------------
* Structure: every cell with ``scene.walls`` or ``~scene.floor`` (and everything outside the
  grid) is solid from the floor to the ceiling; its faces are the exact cell boundaries. The floor
  is the plane ``z = 0``, the ceiling ``z = scene.ceiling_height``. Door openings are free cells,
  so doors are full-height openings (no lintel, no door leaf).
* Objects: every :class:`ObjectInstance` is an oriented box (footprint rectangle ``center``,
  ``size``, ``yaw``; ``z_min``..``z_max``), intersected exactly, top and bottom faces included: a
  low bed does not hide the wall above it, the floor shows under a floating table top, a TV
  hanging on a wall is drawn where it hangs.
* Surfaces whose depth exceeds ``sensor.render_range`` (15 m) are not drawn: depth
  ``max_depth``, semantic 0, fog colour.

Outputs (:class:`Frame`): ``rgb`` uint8 ``(H, W, 3)``; ``depth`` float32 ``(H, W)`` metres;
``semantic`` int32 ``(H, W)``: the :attr:`ObjectInstance.id` seen at the pixel, 0 for structure
(walls, floor, ceiling) and for nothing.

Colours (deterministic, for looks only, never for geometry): walls tinted by the type of the room
last crossed before the hit (the camera's side of the wall; ``scene.room_type_map()``), a dark
skirting band below 8 cm; the floor coloured by the room type under the point, with 0.5 m tiles
and grout lines anchored in the world; a plain ceiling; objects by category
(:data:`OBJECT_PALETTE`, OTHER_OBJECT neutral grey), brightness ×0.9..1.1 by instance id.
Shading: ``0.72 + 0.28·(n·L)`` with a fixed light direction ``L``, times ``1 / (1 + 0.06·depth)``
distance attenuation.

Limits: one sample per pixel (no anti-aliasing), no textures, lights or shadows; doors are
full-height openings; an object beyond ``max_depth`` but within ``render_range`` keeps its id in
``semantic`` while its depth reads ``max_depth``; a camera
inside a solid cell or outside the grid sees a wall at depth 0 everywhere.

Speed (one core, 640 × 480, a 10 × 8 m six-room house with 46 boxes, median of 300 poses):
about 1.8 ms per frame with colour, 1.0 ms without; the first call in a process compiles the
kernels (≈ 2 s) unless numba's cache (``__pycache__``) already holds them (≈ 0.2 s).
The column-wise algorithm is described in :mod:`common.world.sim.render_kernels`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES, OTHER_OBJECT
from common.config import SensorConfig
from common.world.scene import Scene, SceneError
from common.world.sim import render_kernels as rk
from common.world.sim.buffers import BlockPool

#: Object colours by category index (SemExp's 15 classes), RGB 0..255.
OBJECT_PALETTE: tuple[tuple[int, int, int], ...] = (
    (178, 64, 52),  # chair
    (66, 92, 164),  # couch
    (58, 146, 62),  # potted plant
    (206, 150, 176),  # bed
    (246, 246, 246),  # toilet
    (34, 34, 40),  # tv
    (124, 82, 50),  # dining table
    (92, 92, 98),  # oven
    (170, 202, 218),  # sink
    (226, 232, 238),  # refrigerator
    (198, 58, 118),  # book
    (238, 198, 40),  # clock
    (40, 160, 172),  # vase
    (248, 140, 40),  # cup
    (100, 198, 122),  # bottle
)
OTHER_COLOUR: tuple[int, int, int] = (150, 142, 132)

#: Wall tint per room type (ROOM_CLASSES order), then "no room".
WALL_PALETTE: tuple[tuple[int, int, int], ...] = (
    (204, 212, 232),  # bedroom
    (198, 228, 224),  # bathroom
    (232, 216, 190),  # dining room
    (236, 228, 186),  # kitchen
    (234, 210, 198),  # living room
    (216, 216, 210),  # corridor
    (206, 206, 206),  # None
    (200, 200, 200),  # no room
)
#: Floor colour per room type (ROOM_CLASSES order), then "no room" (door openings).
FLOOR_PALETTE: tuple[tuple[int, int, int], ...] = (
    (160, 120, 86),  # bedroom: wood
    (192, 196, 202),  # bathroom: tiles
    (150, 110, 76),  # dining room: wood
    (186, 180, 170),  # kitchen: tiles
    (166, 126, 90),  # living room: wood
    (150, 140, 130),  # corridor
    (142, 142, 142),  # None
    (136, 132, 126),  # no room
)
_POOL_BLOCKS = 4  # output blocks kept for reuse by Renderer.render (3.3 MB each at 640 x 480)

CEILING_COLOUR: tuple[int, int, int] = (242, 242, 236)
FOG_COLOUR: tuple[int, int, int] = (182, 190, 200)


@dataclass(frozen=True)
class Frame:
    """One egocentric observation (see the module docstring for units and conventions)."""

    rgb: np.ndarray  # uint8 (H, W, 3)
    depth: np.ndarray  # float32 (H, W), metres along the optical axis, clipped
    semantic: np.ndarray  # int32 (H, W), ObjectInstance.id, 0 for structure / nothing


def _palette() -> np.ndarray:
    assert len(WALL_PALETTE) == len(FLOOR_PALETTE) == NUM_ROOM_CLASSES + 1
    rows = [*WALL_PALETTE, *FLOOR_PALETTE, CEILING_COLOUR, FOG_COLOUR]
    pal = np.asarray(rows, dtype=np.float32)
    assert pal.shape == (rk.PALETTE_ROWS, 3)
    return pal


class Renderer:
    """Renders :class:`Frame` s of one scene for one sensor; cheap to call, one core.

    ``__init__`` precomputes the padded solid/room-type grid, the packed object table and the
    per-row ray tables; :meth:`render` allocates fresh output arrays, :meth:`render_into`
    writes caller-owned ones (faster in a loop). Not thread-safe (shared scratch buffers).
    """

    def __init__(self, scene: Scene, sensor: SensorConfig) -> None:
        if not 0.0 < sensor.camera_height < scene.ceiling_height:
            raise SceneError(
                f"scene {scene.name}: camera_height {sensor.camera_height} m must lie between "
                f"the floor and the ceiling ({scene.ceiling_height} m)"
            )
        self.scene = scene
        self.sensor = sensor
        self.width = int(sensor.width)
        self.height = int(sensor.height)
        self.focal = float(sensor.focal_px)
        res = float(scene.resolution)
        self._res = res
        # grid with one solid cell of padding all round: the DDA never leaves it
        rt = scene.room_type_map().astype(np.int8)
        solid = scene.walls | ~scene.floor
        info = np.where(solid, np.int8(-2), np.where(rt >= 0, rt, np.int8(-1))).astype(np.int8)
        self._info = np.ascontiguousarray(np.pad(info, 1, constant_values=np.int8(-2)))
        # per-row tables
        v = np.arange(self.height, dtype=np.float64)
        yc = (self.height / 2.0 - (v + 0.5)) / self.focal
        h, ceil = float(sensor.camera_height), float(scene.ceiling_height)
        row_s = np.full(self.height, rk.BIG)
        row_kind = np.zeros(self.height, dtype=np.int8)
        down, up = yc < 0, yc > 0
        row_s[down] = h / -yc[down]
        row_kind[down] = rk.K_FLOOR
        row_s[up] = (ceil - h) / yc[up]
        row_kind[up] = rk.K_CEIL
        self._row_yc, self._row_s, self._row_kind = yc, row_s, row_kind
        # objects
        n = len(scene.objects)
        objs = np.zeros((n, rk.OBJ_FIELDS), dtype=np.float64)
        ids = np.zeros(n, dtype=np.int32)
        for k, o in enumerate(scene.objects):
            colour = OTHER_COLOUR if o.category == OTHER_OBJECT else OBJECT_PALETTE[o.category]
            # a fixed brightness jitter per instance (0.9..1.1) so that touching boxes of one
            # category stay apart in the image
            jitter = 0.9 + 0.2 * ((o.id * 2654435761) % 1009) / 1008.0
            colour = tuple(min(255.0, ch * jitter) for ch in colour)
            hx, hy = o.size[0] / 2.0, o.size[1] / 2.0
            objs[k] = (
                o.center[0] + res, o.center[1] + res,  # padded grid frame
                math.cos(o.yaw), math.sin(o.yaw), hx, hy, o.z_min, o.z_max,
                math.hypot(hx, hy), *colour,
            )
            ids[k] = o.id
        assert len(OBJECT_PALETTE) == NUM_OBJECT_CLASSES
        self._objs, self._ids = objs, ids
        self._palette = _palette()
        self._spans = np.zeros((max(n, 1), 3), dtype=np.int64)
        self._col_s = np.zeros(self.height, dtype=np.float64)
        self._col_kind = np.zeros(self.height, dtype=np.int8)
        self._col_id = np.zeros(self.height, dtype=np.int32)
        self._col_rgb = np.zeros((self.height, 3), dtype=np.float32)
        self._dummy_rgb = np.zeros((1, 1, 3), dtype=np.uint8)
        self._pool = BlockPool(self.height * self.width * 11, _POOL_BLOCKS)

    def render(self, x: float, y: float, yaw: float, *, rgb: bool = True) -> Frame:
        """Render the view from ``(x, y)`` (metres) facing ``yaw`` (radians).

        With ``rgb=False`` no colour is computed and ``Frame.rgb`` is all zeros. The three
        arrays are views of one memory block that no earlier, still referenced frame uses
        (:class:`~common.world.sim.buffers.BlockPool`): a frame's arrays are never
        overwritten while it is alive.
        """
        h, w = self.height, self.width
        n = h * w
        block = self._pool.take()
        depth = block[: 4 * n].view(np.float32).reshape(h, w)
        sem = block[4 * n : 8 * n].view(np.int32).reshape(h, w)
        img = block[8 * n :].reshape(h, w, 3)
        if not rgb:
            img.fill(0)
        self.render_into(x, y, yaw, depth, sem, img if rgb else None)
        return Frame(rgb=img, depth=depth, semantic=sem)

    def render_into(
        self,
        x: float,
        y: float,
        yaw: float,
        depth: np.ndarray,
        semantic: np.ndarray,
        rgb: np.ndarray | None = None,
    ) -> None:
        """Like :meth:`render`, writing caller-owned C-contiguous buffers: ``depth`` float32
        ``(H, W)``, ``semantic`` int32 ``(H, W)`` and, unless ``None`` (no colour), ``rgb``
        uint8 ``(H, W, 3)``."""
        shape = (self.height, self.width)
        _check_buffer("depth", depth, shape, np.float32)
        _check_buffer("semantic", semantic, shape, np.int32)
        if rgb is not None:
            _check_buffer("rgb", rgb, (*shape, 3), np.uint8)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            raise ValueError(f"render pose must be finite, got ({x}, {y}, {yaw})")
        s = self.sensor
        rk.render_frame(
            self._info, self._res, float(x) + self._res, float(y) + self._res, float(yaw),
            float(s.camera_height), float(s.render_range),
            float(s.min_depth), float(s.max_depth), self.focal,
            self._row_yc, self._row_s, self._row_kind, self._objs, self._ids, self._palette,
            self._spans, self._col_s, self._col_kind, self._col_id, self._col_rgb,
            depth, semantic, self._dummy_rgb if rgb is None else rgb, rgb is not None,
        )


def _check_buffer(name: str, arr: np.ndarray, shape: tuple[int, ...], dtype: type) -> None:
    if not isinstance(arr, np.ndarray) or arr.shape != shape or arr.dtype != dtype:
        got = (getattr(arr, "shape", None), getattr(arr, "dtype", type(arr).__name__))
        raise ValueError(f"render_into: {name} must be {np.dtype(dtype)} {shape}, got {got}")
    if not arr.flags.c_contiguous or not arr.flags.writeable:
        raise ValueError(f"render_into: {name} must be C-contiguous and writeable")
