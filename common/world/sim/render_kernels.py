"""numba kernels of the egocentric renderer (:mod:`common.world.sim.render` documents the camera).

One call of :func:`render_frame` draws one frame column by column. For column ``u`` the
horizontal ray ``(x, y) + s·d_u`` with ``d_u = forward + x_c(u)·right`` carries every pixel of the
column, and ``s`` IS the pixel's depth along the optical axis (the forward component of
``s·d_u`` is ``s``). So, per column:

1. an Amanatides–Woo DDA over the padded solid grid gives the first solid cell face at
   ``s_wall`` (its normal, and the room type of the last room cell passed, for the tint);
2. every row starts with the nearer of the floor/ceiling plane (depth ``h/−y_c`` or
   ``(C−h)/y_c``, a per-row table) and the wall (``s_wall``, the same for the whole column);
3. each box whose precomputed column span covers ``u`` is cut with the ray by a 2-D slab test
   in its own frame (``[s_in, s_out]``, entry face), and only the rows it can cover
   (bounded analytically from ``z_min``, ``z_max``, ``s_in``, ``s_out``) are depth-tested
   exactly: the side face at ``s_in`` where ``z_min ≤ h + y_c·s_in ≤ z_max``, else the top
   (bottom) face at ``(z − h)/y_c`` when that is still ``≤ s_out``;
4. the column is written out: clipped depth, instance id and, when asked, the shaded colour.
   A floor or ceiling pixel's depth is its row's plane depth and a wall pixel's the column's
   ``s_wall``, so their attenuation (and the ceiling's and walls' whole colours) come from
   per-frame row and per-column values, computed by the same expressions as per pixel.

Everything is float64 inside; ``fastmath`` is on except the no-NaN/no-Inf assumptions, and no
infinity is ever produced (``BIG`` stands for "no hit").
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

BIG = 1.0e30
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

# kinds of surface per pixel
K_NONE = 0
K_FLOOR = 1
K_CEIL = 2
K_WALL = 3
K_OBJ = 4

# columns of the packed object table (float64, one row per box)
O_CX, O_CY, O_COS, O_SIN, O_HX, O_HY, O_Z0, O_Z1, O_RAD, O_R, O_G, O_B = range(12)
OBJ_FIELDS = 12

# rows of the packed palette (float32, RGB 0..255): room types 0..6, then "no room" (7)
P_WALL = 0  # 8 rows of wall tints
P_FLOOR = 8  # 8 rows of floor colours
P_CEIL = 16
P_FOG = 17
PALETTE_ROWS = 18

# lighting constants (unitless shade factors)
LIGHT_X, LIGHT_Y, LIGHT_Z = 0.36, 0.48, 0.80  # unit vector towards the light
AMBIENT = 0.72
DIFFUSE = 0.28
CEIL_SHADE = 0.86
ATTEN_PER_M = 0.06  # colour *= 1 / (1 + ATTEN_PER_M * depth)
TILE_PER_M = 2.0  # 0.5 m floor tiles
GROUT = 0.03  # fraction of a tile drawn as grout line
SKIRTING_M = 0.08  # walls are darker below this height


@njit(cache=True, fastmath=FASTMATH)
def _shade(nx: float, ny: float, nz: float) -> float:
    return AMBIENT + DIFFUSE * (nx * LIGHT_X + ny * LIGHT_Y + nz * LIGHT_Z)


@njit(cache=True, fastmath=FASTMATH)
def _march(info, res, x, y, dx, dy, s_max):
    """First solid cell face along ``(x, y) + s·(dx, dy)`` in the padded grid ``info``.

    Returns ``(s, nx, ny, room_type)``: ``s = BIG`` when nothing is hit before ``s_max``;
    ``(nx, ny)`` the hit face's outward normal; ``room_type`` of the last room cell passed
    (``7`` = none). A camera inside a solid cell (or outside the grid) hits at ``s = 0``.
    """
    gh, gw = info.shape
    i = int(math.floor(x / res))
    j = int(math.floor(y / res))
    if i < 0 or j < 0 or i >= gw or j >= gh or info[j, i] == -2:
        return 0.0, -dx, -dy, 7
    rt = info[j, i]
    room = 7 if rt < 0 else rt
    if dx > 0.0:
        step_i = 1
        t_max_x = ((i + 1) * res - x) / dx
        t_dx = res / dx
    elif dx < 0.0:
        step_i = -1
        t_max_x = (i * res - x) / dx
        t_dx = -res / dx
    else:
        step_i = 0
        t_max_x = BIG
        t_dx = BIG
    if dy > 0.0:
        step_j = 1
        t_max_y = ((j + 1) * res - y) / dy
        t_dy = res / dy
    elif dy < 0.0:
        step_j = -1
        t_max_y = (j * res - y) / dy
        t_dy = -res / dy
    else:
        step_j = 0
        t_max_y = BIG
        t_dy = BIG
    while True:
        if t_max_x < t_max_y:
            if t_max_x > s_max:
                return BIG, 0.0, 0.0, room
            i += step_i
            c = info[j, i]
            if c == -2:
                # exact distance to the face, not the accumulated sum
                bx = (i if step_i > 0 else i + 1) * res
                return (bx - x) / dx, -float(step_i), 0.0, room
            t_max_x += t_dx
        else:
            if t_max_y > s_max:
                return BIG, 0.0, 0.0, room
            j += step_j
            c = info[j, i]
            if c == -2:
                by = (j if step_j > 0 else j + 1) * res
                return (by - y) / dy, 0.0, -float(step_j), room
            t_max_y += t_dy
        if c >= 0:
            room = c


@njit(cache=True, fastmath=FASTMATH)
def _object_spans(objs, x, y, fx, fy, rx, ry, half_w, focal, width, s_max, spans):
    """Column span ``[u0, u1]`` of every box in view (``u0 > u1``: not drawn). Returns the
    number of boxes in view, whose indices are written to ``spans[:, 2]``."""
    n = 0
    for k in range(objs.shape[0]):
        cx = objs[k, O_CX] - x
        cy = objs[k, O_CY] - y
        # bounding circle: every point of the box has depth within f_centre ± rad
        f_centre = cx * fx + cy * fy
        rad = objs[k, O_RAD]
        if f_centre - rad > s_max or f_centre + rad <= 0.0:
            continue
        c = objs[k, O_COS]
        s = objs[k, O_SIN]
        hx = objs[k, O_HX]
        hy = objs[k, O_HY]
        f_min = BIG
        f_max = -BIG
        q_min = BIG
        q_max = -BIG
        behind = False
        for corner in range(4):
            ax = hx if corner == 1 or corner == 2 else -hx
            ay = hy if corner >= 2 else -hy
            px = cx + ax * c - ay * s
            py = cy + ax * s + ay * c
            f = px * fx + py * fy
            r = px * rx + py * ry
            f_min = min(f_min, f)
            f_max = max(f_max, f)
            if f <= 1e-6:
                behind = True
            else:
                q = r / f
                q_min = min(q_min, q)
                q_max = max(q_max, q)
        if f_max <= 0.0 or f_min > s_max:
            continue
        if behind:
            u0 = 0
            u1 = width - 1
        else:
            u0 = max(int(math.floor(half_w - 0.5 + focal * q_min)) - 1, 0)
            u1 = min(int(math.ceil(half_w - 0.5 + focal * q_max)) + 1, width - 1)
            if u0 > u1:
                continue
        spans[n, 0] = u0
        spans[n, 1] = u1
        spans[n, 2] = k
        n += 1
    return n


@njit(cache=True, fastmath=FASTMATH)
def _row_at(yc, height, focal):
    """The (fractional) row whose centre looks along ``y_c``: inverse of
    ``y_c = (H/2 - (v + 0.5)) / f``."""
    return height / 2.0 - 0.5 - focal * yc


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _draw_box(k, objs, obj_ids, x, y, dx, dy, s_wall, s_max, cam_h, focal, row_yc,
              col_s, col_kind, col_id, col_rgb, do_rgb):
    """Depth-test box ``k`` against the column ray ``(x, y) + s·(dx, dy)`` (step 3)."""
    height = col_s.shape[0]
    c = objs[k, O_COS]
    sn = objs[k, O_SIN]
    hx = objs[k, O_HX]
    hy = objs[k, O_HY]
    # camera and ray in the box frame
    ox = x - objs[k, O_CX]
    oy = y - objs[k, O_CY]
    px = ox * c + oy * sn
    py = -ox * sn + oy * c
    lx = dx * c + dy * sn
    ly = -dx * sn + dy * c
    t_near = -BIG
    t_far = BIG
    axis = -1
    if abs(lx) < 1e-12:
        if abs(px) > hx:
            return
    else:
        t1 = (-hx - px) / lx
        t2 = (hx - px) / lx
        t_near = min(t1, t2)
        t_far = max(t1, t2)
        axis = 0
    if abs(ly) < 1e-12:
        if abs(py) > hy:
            return
    else:
        t1 = (-hy - py) / ly
        t2 = (hy - py) / ly
        if min(t1, t2) > t_near:
            t_near = min(t1, t2)
            axis = 1
        t_far = min(t_far, max(t1, t2))
    s_in = max(t_near, 0.0)  # 0: the camera stands inside the footprint
    s_out = t_far
    if s_out < s_in or s_in >= s_wall or s_in > s_max:
        return
    z0 = objs[k, O_Z0] - cam_h  # box heights relative to the camera
    z1 = objs[k, O_Z1] - cam_h
    # the rows that can hit the box: y_c in [yc_lo, yc_hi] (side face at s_in, top/bottom
    # faces between s_in and s_out), one row of margin; each row is then tested exactly
    v0 = 0
    v1 = height - 1
    if s_in > 1e-9:
        v0 = max(v0, int(math.floor(_row_at(max(z1 / s_in, z1 / s_out), height, focal))) - 1)
        v1 = min(v1, int(math.ceil(_row_at(min(z0 / s_in, z0 / s_out), height, focal))) + 1)
    else:
        if s_out <= 0.0 and (z1 < 0.0 or z0 > 0.0):
            # the camera on the footprint's far edge, above or below the box: every row
            # would meet its top or bottom face beyond s_out (and z / s_out is no number)
            return
        if z1 < 0.0:
            v0 = max(v0, int(math.floor(_row_at(z1 / s_out, height, focal))) - 1)
        if z0 > 0.0:
            v1 = min(v1, int(math.ceil(_row_at(z0 / s_out, height, focal))) + 1)
    side = top = bot = br = bg = bb = 0.0
    if do_rgb:
        nx = 0.0
        ny = 0.0
        if axis == 0:  # entered through a local ±x face: normal against the ray
            sg = -1.0 if lx > 0.0 else 1.0
            nx = sg * c
            ny = sg * sn
        elif axis == 1:
            sg = -1.0 if ly > 0.0 else 1.0
            nx = -sg * sn
            ny = sg * c
        side = _shade(nx, ny, 0.0)
        top = _shade(0.0, 0.0, 1.0)
        bot = _shade(0.0, 0.0, -1.0)
        br = objs[k, O_R]
        bg = objs[k, O_G]
        bb = objs[k, O_B]
    oid = obj_ids[k]
    for v in range(v0, v1 + 1):
        yc = row_yc[v]
        z_in = yc * s_in
        if z_in >= z0 and z_in <= z1:
            s = s_in
            shade = side
        elif z_in > z1:  # passes above the box at s_in: the top face, if it comes down
            if yc >= 0.0:
                continue
            s = z1 / yc
            if s > s_out:
                continue
            shade = top
        else:  # passes below: the bottom face, if it goes up
            if yc <= 0.0:
                continue
            s = z0 / yc
            if s > s_out:
                continue
            shade = bot
        if s < col_s[v]:
            col_s[v] = s
            col_kind[v] = K_OBJ
            col_id[v] = oid
            if do_rgb:
                col_rgb[v, 0] = br * shade
                col_rgb[v, 1] = bg * shade
                col_rgb[v, 2] = bb * shade


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _floor_colour(info, res, palette, wx, wy, shade):
    """Floor colour at world point ``(wx, wy)``: room type's colour, 0.5 m tiles, grout."""
    gh, gw = info.shape
    ci = min(max(int(wx / res), 0), gw - 1)
    cj = min(max(int(wy / res), 0), gh - 1)
    rt = info[cj, ci]
    p = P_FLOOR + (7 if rt < 0 else rt)
    tx = wx * TILE_PER_M
    ty = wy * TILE_PER_M
    ix = math.floor(tx)
    iy = math.floor(ty)
    if (int(ix) + int(iy)) & 1:
        shade *= 0.93
    if tx - ix < GROUT or ty - iy < GROUT:
        shade *= 0.8
    return palette[p, 0] * shade, palette[p, 1] * shade, palette[p, 2] * shade


@njit(cache=True, fastmath=FASTMATH)
def render_frame(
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
    """Render one frame into ``depth``, ``sem`` (and ``rgb``); see the module docstring."""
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
    # a floor or ceiling pixel's depth is its row's plane depth (step 2), so its distance
    # attenuation, and a ceiling pixel's whole colour, are the same along the row
    row_atten = np.empty(height)
    ceil_px = np.empty((height, 3), dtype=np.uint8)
    if do_rgb:
        for v in range(height):
            a = 1.0 / (1.0 + ATTEN_PER_M * row_s[v])
            row_atten[v] = a
            ceil_px[v, 0] = np.uint8(min(ceil_r * a, 255.0) + 0.5)
            ceil_px[v, 1] = np.uint8(min(ceil_g * a, 255.0) + 0.5)
            ceil_px[v, 2] = np.uint8(min(ceil_b * a, 255.0) + 0.5)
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
        # a wall pixel's depth is the column's s_wall: its colour is one of two per column
        wall_a = 1.0 / (1.0 + ATTEN_PER_M * s_wall)
        wall_px0 = np.uint8(min(wall_r * wall_a, 255.0) + 0.5)
        wall_px1 = np.uint8(min(wall_g * wall_a, 255.0) + 0.5)
        wall_px2 = np.uint8(min(wall_b * wall_a, 255.0) + 0.5)
        skirt_px0 = np.uint8(min(wall_r * 0.7 * wall_a, 255.0) + 0.5)
        skirt_px1 = np.uint8(min(wall_g * 0.7 * wall_a, 255.0) + 0.5)
        skirt_px2 = np.uint8(min(wall_b * 0.7 * wall_a, 255.0) + 0.5)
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
            if kind == K_CEIL:
                rgb[v, u, 0] = ceil_px[v, 0]
                rgb[v, u, 1] = ceil_px[v, 1]
                rgb[v, u, 2] = ceil_px[v, 2]
                continue
            if kind == K_WALL:
                if cam_h + row_yc[v] * s < SKIRTING_M:
                    rgb[v, u, 0] = skirt_px0
                    rgb[v, u, 1] = skirt_px1
                    rgb[v, u, 2] = skirt_px2
                else:
                    rgb[v, u, 0] = wall_px0
                    rgb[v, u, 1] = wall_px1
                    rgb[v, u, 2] = wall_px2
                continue
            if kind == K_FLOOR:
                r, g, b = _floor_colour(info, res, palette, x + s * dx, y + s * dy, floor_shade)
                a = row_atten[v]
            else:
                r, g, b = col_rgb[v, 0], col_rgb[v, 1], col_rgb[v, 2]
                a = 1.0 / (1.0 + ATTEN_PER_M * s)
            rgb[v, u, 0] = np.uint8(min(r * a, 255.0) + 0.5)
            rgb[v, u, 1] = np.uint8(min(g * a, 255.0) + 0.5)
            rgb[v, u, 2] = np.uint8(min(b * a, 255.0) + 0.5)
