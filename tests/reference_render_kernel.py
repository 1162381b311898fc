"""The renderer's kernel before its per-row/per-column colour tables (commit 717d90d), kept
verbatim as the reference that :mod:`tests.test_sim_kernels` compares the current kernel with,
pixel for pixel. Only :func:`render_frame_reference` is here; it uses the unchanged helpers."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from common.world.sim.render_kernels import (
    ATTEN_PER_M,
    CEIL_SHADE,
    FASTMATH,
    K_CEIL,
    K_FLOOR,
    K_NONE,
    K_WALL,
    P_CEIL,
    P_FOG,
    P_WALL,
    SKIRTING_M,
    _draw_box,
    _floor_colour,
    _march,
    _object_spans,
    _shade,
)


# not cached: numba's cache is keyed on THIS file only, so a cached build would keep stale
# copies of the helpers it inlines from render_kernels after they change
@njit(cache=False, fastmath=FASTMATH)
def render_frame_reference(
    info,  # int8 (gh, gw): -2 solid, -1 free without room, >= 0 room type; padded grid
    res,  # metres per cell
    x,  # camera position in the padded grid's frame (metres)
    y,
    yaw,
    cam_h,  # camera height
    s_max,  # render range (depth)
    min_depth,
    max_depth,
    focal,
    row_yc,  # float64 (H,): y_c per row
    row_s,  # float64 (H,): floor/ceiling depth per row (BIG: none)
    row_kind,  # int8 (H,): K_FLOOR / K_CEIL / K_NONE
    objs,  # float64 (N, OBJ_FIELDS)
    obj_ids,  # int32 (N,)
    palette,  # float32 (PALETTE_ROWS, 3)
    spans,  # int64 (N, 3) scratch
    col_s,  # float64 (H,) scratch
    col_kind,  # int8 (H,) scratch
    col_id,  # int32 (H,) scratch
    col_rgb,  # float32 (H, 3) scratch
    depth,  # out float32 (H, W)
    sem,  # out int32 (H, W)
    rgb,  # out uint8 (H, W, 3); untouched unless do_rgb
    do_rgb,  # bool
):
    """The column-at-a-time kernel as of commit 717d90d (every pixel shaded in the write
    loop), kept verbatim as the reference of the current one."""
    height, width = depth.shape
    half_w = width / 2.0
    fx = math.cos(yaw)
    fy = math.sin(yaw)
    rx = fy  # right = (sin yaw, -cos yaw)
    ry = -fx
    n_vis = _object_spans(objs, x, y, fx, fy, rx, ry, half_w, focal, width, s_max, spans)
    fog = palette[P_FOG]
    ceil_r = palette[P_CEIL, 0] * CEIL_SHADE
    ceil_g = palette[P_CEIL, 1] * CEIL_SHADE
    ceil_b = palette[P_CEIL, 2] * CEIL_SHADE
    floor_shade = _shade(0.0, 0.0, 1.0)
    for u in range(width):
        xc = (u + 0.5 - half_w) / focal
        dx = fx + xc * rx
        dy = fy + xc * ry
        # 1: the wall
        s_wall, wnx, wny, room = _march(info, res, x, y, dx, dy, s_max)
        # 2: floor / ceiling / wall per row
        for v in range(height):
            s = row_s[v]
            kind = row_kind[v]
            if s_wall < s:
                s = s_wall
                kind = K_WALL
            if s > s_max:
                s = s_max
                kind = K_NONE
            col_s[v] = s
            col_kind[v] = kind
            col_id[v] = 0
        # 3: boxes
        for m in range(n_vis):
            if spans[m, 0] <= u <= spans[m, 1]:
                _draw_box(spans[m, 2], objs, obj_ids, x, y, dx, dy, s_wall, s_max, cam_h, focal,
                          row_yc, col_s, col_kind, col_id, col_rgb, do_rgb)
        # 4: write the column
        if do_rgb:
            wshade = _shade(wnx, wny, 0.0)
            wall_r = palette[P_WALL + room, 0] * wshade
            wall_g = palette[P_WALL + room, 1] * wshade
            wall_b = palette[P_WALL + room, 2] * wshade
        else:
            wall_r = wall_g = wall_b = 0.0
        for v in range(height):
            s = col_s[v]
            kind = col_kind[v]
            depth[v, u] = max_depth if kind == K_NONE else min(max(s, min_depth), max_depth)
            sem[v, u] = col_id[v]
            if not do_rgb:
                continue
            if kind == K_NONE:
                rgb[v, u, 0] = np.uint8(fog[0] + 0.5)
                rgb[v, u, 1] = np.uint8(fog[1] + 0.5)
                rgb[v, u, 2] = np.uint8(fog[2] + 0.5)
                continue
            if kind == K_FLOOR:
                r, g, b = _floor_colour(info, res, palette, x + s * dx, y + s * dy, floor_shade)
            elif kind == K_CEIL:
                r, g, b = ceil_r, ceil_g, ceil_b
            elif kind == K_WALL:
                r, g, b = wall_r, wall_g, wall_b
                if cam_h + row_yc[v] * s < SKIRTING_M:
                    r, g, b = r * 0.7, g * 0.7, b * 0.7
            else:
                r, g, b = col_rgb[v, 0], col_rgb[v, 1], col_rgb[v, 2]
            a = 1.0 / (1.0 + ATTEN_PER_M * s)
            rgb[v, u, 0] = np.uint8(min(r * a, 255.0) + 0.5)
            rgb[v, u, 1] = np.uint8(min(g * a, 255.0) + 0.5)
            rgb[v, u, 2] = np.uint8(min(b * a, 255.0) + 0.5)
