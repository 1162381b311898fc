"""Seeded procedural multi-room houses (unfurnished), the third scene source beside R2V plans
and ProcTHOR houses; :func:`generate_furnished_house` adds furniture by
:func:`common.world.sources.placement.furnish`.

Layout (all sizes drawn from :class:`common.config.GeneratorConfig`, interiors in metres):

* Room count ``n`` uniform over ``[min_rooms, max_rooms]`` (4–12), corridor included.
* Most houses (all with ``n >= 6``, half of those with 5) have a *spine*: a corridor
  (1.0–1.6 m wide) runs along ``x``; a strip of rooms (2.8–4.0 m deep) lies on each side of it.
  The public end holds the living room (full depth, or stacked with the kitchen or dining
  room), sometimes a west column with kitchen and dining room stacked, and kitchen/dining rooms
  may take the first slots of the strips next to the living room (variants A1/A2 without,
  B1–B4 with a dining room, in ``metadata["generator"]["layout"]``). Bedrooms, bathrooms and a
  storage room (type ``None``) fill the strips, so each of them borders the corridor. The two
  strips are equalised by widening/narrowing bedrooms, kitchens and dining rooms within their
  area limits, or, in ``l_shape_prob`` of houses, made unequal on purpose: an L-shaped outline
  (≈ 30 % of houses are L-shaped in the end).
* Small houses without a corridor (*compact*): kitchen (and dining room) column, a full-depth
  living room, and a column of private rooms that all border the living room.
* Room types follow plausible rules: living room at the entrance (the front door opens into it
  in most houses) and at the corridor's start, kitchen adjacent to the living or dining room,
  bedrooms and bathrooms off the corridor, at least one bathroom, a dining room with
  probability ``dining_prob`` where the count allows (the generator is the only source of
  dining rooms). Areas: bedroom 8–16 m², bathroom 3–7, living 15–35, kitchen 6–15, dining 8–16.
* Doors (0.8–1.0 m, never closer than 0.1 m to a corner): a minimum spanning tree over the
  adjacent room pairs, with costs that prefer corridor and public-room doors (bathrooms hang
  off the corridor), plus extra doors between adjacent public rooms (loops) and occasional
  en-suite doors (:mod:`common.world.sources.generator_doors`).

Geometry on the grid (cells of ``world.resolution``): every room is an axis-aligned rectangle on
a lattice of wall centre lines; each rectangle edge is a wall band ``world.wall_thickness``
thick (rounded to whole cells) straddling its line, so room interiors are exact rectangles,
walls between rooms are one band, and the rectangles' outer edges close the house. A door is an
opening cut through one band. Finally the whole grid is flipped/transposed at random (one of the
8 symmetries of the square). ``room_map`` is ``-1`` on walls, door openings and outdoors;
``floor`` is the rooms plus the door openings; at least ``outdoor_margin`` (≥ 0.5 m) of outdoors
surrounds the outer walls. ``metadata["generator"]`` records each room's interior rectangle.
Same seed and config → identical :meth:`Scene.content_hash`.

The room layout (composition, spine and compact variants) is in
:mod:`common.world.sources.generator_layout`; this module rasterises it.
"""

from __future__ import annotations

import math

import numpy as np

from common.categories import room_index
from common.config import AgentConfig, WorldConfig
from common.world.scene import Door, Room, Scene
from common.world.sources.generator_doors import _doors
from common.world.sources.generator_layout import _compact, _compose, _Grid, _spine

GENERATOR_VERSION = 1

_ROOM_TYPE = {
    "living": room_index("living room"), "kitchen": room_index("kitchen"),
    "dining": room_index("dining room"), "corridor": room_index("corridor"),
    "bedroom": room_index("bedroom"), "bathroom": room_index("bathroom"),
    "storage": room_index("None"),
}


def _box_transform(box: tuple[int, int, int, int], shape: tuple[int, int], flip_r: bool,
                   flip_c: bool, transpose: bool) -> tuple[int, int, int, int]:
    r0, r1, c0, c1 = box
    h, w = shape
    if flip_r:
        r0, r1 = h - r1, h - r0
    if flip_c:
        c0, c1 = w - c1, w - c0
    if transpose:
        r0, r1, c0, c1 = c0, c1, r0, r1
    return r0, r1, c0, c1


def generate_house(seed: int, world: WorldConfig) -> Scene:
    """An unfurnished procedural house ``gen_{seed:05d}`` (source ``"generated"``)."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"generate_house: seed must be an integer >= 0, got {seed!r}")
    cfg = world.generator
    rng = np.random.default_rng(int(seed))
    g = _Grid(world)
    n = int(rng.integers(cfg.min_rooms, cfg.max_rooms + 1))
    corridor, dining, private = _compose(rng, cfg, n)
    if corridor:
        rects, variant = _spine(rng, g, cfg, dining, private)
    else:
        rects, variant = _compact(rng, g, cfg, dining, private)
    openings = _doors(rng, g, cfg, rects)

    walls, opening, interiors, door_boxes = _raster_plan(g, cfg, rects, openings)
    walls, opening, interiors, door_boxes = _random_symmetry(rng, walls, opening, interiors,
                                                             door_boxes)
    order = sorted(range(len(rects)), key=lambda i: (interiors[i][0], interiors[i][2]))
    new_id = {old: new for new, old in enumerate(order)}
    room_map = np.full(walls.shape, -1, dtype=np.int16)
    rooms, meta_rooms = [], []
    for old in order:
        rid = new_id[old]
        r0, r1, c0, c1 = interiors[old]
        if walls[r0:r1, c0:c1].any():
            raise RuntimeError(f"generator: room {rid} interior overlaps a wall (seed {seed})")
        room_map[r0:r1, c0:c1] = rid
        kind = rects[old].kind
        rooms.append(Room(rid, _ROOM_TYPE[kind], kind))
        res = g.res
        meta_rooms.append({"id": rid, "kind": kind, "cells": [r0, r1, c0, c1],
                           "rect": [c0 * res, r0 * res, c1 * res, r1 * res]})
    doors = []
    for (r0, r1, c0, c1), op in zip(door_boxes, openings, strict=True):
        along_x = (c1 - c0) > (r1 - r0)
        width = ((c1 - c0) if along_x else (r1 - r0)) * g.res
        a, b = op.rooms
        doors.append(Door(center=((c0 + c1) / 2 * g.res, (r0 + r1) / 2 * g.res),
                          width=round(width, 9), yaw=0.0 if along_x else math.pi / 2,
                          rooms=(new_id[a], new_id[b] if b >= 0 else -1)))
    floor = (room_map >= 0) | opening
    outline = sum((r.x1 - r.x0) * (r.y1 - r.y0) for r in rects)
    bbox = (max(r.x1 for r in rects) - min(r.x0 for r in rects)) * (
        max(r.y1 for r in rects) - min(r.y0 for r in rects))
    meta = {"generator": {
        "version": GENERATOR_VERSION, "seed": int(seed), "layout": variant,
        "corridor": corridor, "dining": dining, "l_shape": outline != bbox,
        "front_door": any(d.rooms[1] == -1 for d in doors), "rooms": meta_rooms,
    }}
    return Scene(name=f"gen_{int(seed):05d}", source="generated", resolution=g.res,
                 walls=walls, floor=floor, room_map=room_map, rooms=tuple(rooms),
                 doors=tuple(doors), objects=(), ceiling_height=world.ceiling_height,
                 metadata=meta)


def _raster_plan(g: _Grid, cfg, rects: list, openings: list
                 ) -> tuple[np.ndarray, np.ndarray, list[tuple], list[tuple]]:
    """The plan on a grid with an outdoor margin: walls around every room rectangle with the
    door openings cut out, the door cells, and the room interiors and door boxes as
    (r0, r1, c0, c1) cell boxes."""
    margin = math.ceil(cfg.outdoor_margin / g.res - 1e-9)
    o = margin + g.lo
    h = o + max(r.y1 for r in rects) + g.hi + margin
    w = o + max(r.x1 for r in rects) + g.hi + margin
    walls = np.zeros((h, w), dtype=bool)
    for r in rects:
        y0, y1, x0, x1 = r.y0 + o, r.y1 + o, r.x0 + o, r.x1 + o
        walls[y0 - g.lo:y0 + g.hi, x0 - g.lo:x1 + g.hi] = True
        walls[y1 - g.lo:y1 + g.hi, x0 - g.lo:x1 + g.hi] = True
        walls[y0 - g.lo:y1 + g.hi, x0 - g.lo:x0 + g.hi] = True
        walls[y0 - g.lo:y1 + g.hi, x1 - g.lo:x1 + g.hi] = True
    interiors = [(r.y0 + o + g.hi, r.y1 + o - g.lo, r.x0 + o + g.hi, r.x1 + o - g.lo)
                 for r in rects]
    door_boxes = [(op.rows[0] + o, op.rows[1] + o, op.cols[0] + o, op.cols[1] + o)
                  for op in openings]
    opening = np.zeros((h, w), dtype=bool)
    for r0, r1, c0, c1 in door_boxes:
        walls[r0:r1, c0:c1] = False
        opening[r0:r1, c0:c1] = True
    return walls, opening, interiors, door_boxes


def _random_symmetry(rng: np.random.Generator, walls: np.ndarray, opening: np.ndarray,
                     interiors: list[tuple], door_boxes: list[tuple]
                     ) -> tuple[np.ndarray, np.ndarray, list[tuple], list[tuple]]:
    """The plan flipped along rows and/or columns and transposed, each with probability 1/2
    (one of the 8 symmetries of the square), grids and boxes alike."""
    flip_r, flip_c, transpose = (bool(b) for b in rng.random(3) < 0.5)
    shape = walls.shape
    walls = np.flip(walls, 0) if flip_r else walls
    walls = np.flip(walls, 1) if flip_c else walls
    opening = np.flip(opening, 0) if flip_r else opening
    opening = np.flip(opening, 1) if flip_c else opening
    if transpose:
        walls, opening = walls.T, opening.T
    walls, opening = np.ascontiguousarray(walls), np.ascontiguousarray(opening)
    interiors = [_box_transform(b, shape, flip_r, flip_c, transpose) for b in interiors]
    door_boxes = [_box_transform(b, shape, flip_r, flip_c, transpose) for b in door_boxes]
    return walls, opening, interiors, door_boxes


def generate_furnished_house(seed: int, world: WorldConfig, agent: AgentConfig) -> Scene:
    """:func:`generate_house` furnished by the placement model with the same seed."""
    from common.world.sources.placement import furnish

    return furnish(generate_house(seed, world), seed, world.placement, agent)
