"""Seeded furniture placement: furnish a scene's rooms with the 15 object classes of
``OBJECT_CLASSES`` and plausible ``OTHER_OBJECT`` obstacles, by the spec of
:mod:`common.world.sources.furniture` (what goes in which room type, sizes, heights, rules).

:func:`furnish` walks the rooms in id order; each room draws its objects from its own
``numpy`` Generator seeded by ``(seed, room id)``, so the result is a pure function of the scene
and the seed, and a change in one room does not reshuffle the others. For every object it draws
a count, then for each instance up to ``max_tries`` candidate poses by the entry's rule (see the
furniture module) with fresh sizes, and keeps the first candidate that passes every check:

1. **Door clearance**: the footprint stays out of every door's zone, on both sides of the door.
   ``door_zone="box"`` (default): a rectangle centred on the door, as wide as the opening
   along the wall (+ ``door_margin`` each end) and reaching ``min(width/2, 0.5 m) + agent
   diameter + door_margin`` to each side across it — the disc's reach in front of an ordinary
   0.8–1.0 m door, without barring the wall beside it, and capped for R2V's 1.7 m sliding
   doors. ``"disc"``: radius ``width/2 + agent diameter + door_margin`` around the centre.
2. **No collision**: no other object overlaps it in 3-D (footprints by the separating-axis
   test, z-ranges strictly overlapping), except its own support; floor-standing objects
   (blocking, not supported) keep ``object_gap`` between their footprints whatever their
   heights, since a floating table top stands for a table with legs.
3. **Inside its room**: every cell of its raster footprint (the rule of
   :func:`common.world.scene.object_footprint`) is a cell of the room, so it touches no wall,
   door opening or outdoors.
4. **Against the wall** where the rule says so: a point ``wall_gap + res/2`` behind the back
   face lies in a wall (or non-floor) cell.
5. **Connectivity**: for objects that block motion (``z_min < agent.height``), the navigable map
   ``scene.navigable_map(r, agent.height)`` (``r`` the wider ``walkway_radius`` of the config,
   ours, world version 2; and always the agent's radius too, so a walkway never lets furniture
   cut off floor the agent could reach) is updated exactly on a crop around the
   object (distance transform of the new footprint: a cell stays navigable iff it is farther
   than the radius from it, as in ``navigable_map``), and within that crop (grown by 2 cells)
   every 4- and 8-connected navigable region must stay in one piece. This is sufficient for the
   whole house: paths leaving the crop cross its unchanged border. It is conservative: a split
   that the house would reconnect through another door is rejected too. Each map is checked
   the same way.
6. **Goal reachability**: every goal-class object (first six classes; placed or already in the
   scene and reachable) keeps a navigable cell (of the walkway's map) of its own room within
   ``goal_reach`` (1.0 m, the success distance) straight-line of its footprint — the check
   runs for the new object and for every earlier one near it. Restricting to the object's
   room is stricter than asked, and keeps the cell on the object's side of the wall.
7. **Room fill**: floor-standing objects cover at most ``max_fill`` of the room's floor.

A supported object (rule ``on``) gets ``z_min`` equal to its support's ``z_max`` and a footprint
inside the support's. An instance with no passing candidate is skipped and counted in
``metadata["placement"]`` (``skipped``, by label, and the rejections by check). Classes in
``exclude`` are never added, and objects the scene already has (R2V toilets, sinks, bathtubs,
counters; matched by category, or by label through :data:`furniture.ALIASES`) are not added
twice; existing supports carry small objects.

The model is split by concern: rectangle geometry in
:mod:`common.world.sources.placement_geometry`, the state and the checks above in
:mod:`common.world.sources.placement_state`, the candidate poses by rule in
:mod:`common.world.sources.placement_poses`; this module walks the rooms and entries.
"""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np

from common.categories import NUM_GOAL_CLASSES, NUM_OBJECT_CLASSES, OTHER_OBJECT, ROOM_CLASSES
from common.config import AgentConfig, PlacementConfig
from common.world.scene import Scene
from common.world.sources.furniture import FURNITURE, ROOM_TABLES
from common.world.sources.placement_geometry import (  # noqa: F401 - re-exported (public API)
    footprint_crop,
    point_rect_distance,
    rect_corners,
    separation,
)
from common.world.sources.placement_poses import _place, _place_dependent
from common.world.sources.placement_state import (  # noqa: F401 - _Cand, _try re-exported (tests)
    _Cand,
    _Obj,
    _RoomCtx,
    _State,
    _try,
    canonical_label,
)

PLACEMENT_VERSION = 1


def _register_existing(st: _State, rooms: dict[int, _RoomCtx]) -> None:
    """Add the scene's own objects: obstacles, supports, and goals to keep reachable."""
    scene = st.scene
    for o in scene.objects:
        rid = o.room
        if rid not in rooms:
            i, j = scene.to_cell(*o.center)
            inside = 0 <= i < scene.shape[0] and 0 <= j < scene.shape[1]
            rid = int(scene.room_map[i, j]) if inside else -1
        rec = _Obj(o, o.corners(), o.z_min < st.agent.height, -1, "existing", True)
        st.add(rec)
        if rid in rooms:
            rooms[rid].objects.append(rec)
        if 0 <= o.category < NUM_GOAL_CLASSES:
            g = st.goal_zone(o, rid if rid in rooms else -1)
            if st.goal_ok(g, (0, 0, 0, 0), None):
                st.goals.append(g)
            else:
                st.unreachable_existing += 1


def furnish(scene: Scene, seed: int, config: PlacementConfig, agent: AgentConfig,
            exclude: frozenset[int] = frozenset()) -> Scene:
    """A new scene: ``scene``'s objects plus furniture placed by the spec (module docstring)."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"furnish({scene.name}): seed must be an integer >= 0, got {seed!r}")
    bad = [k for k in exclude if not 0 <= k < NUM_OBJECT_CLASSES]
    if bad:
        raise ValueError(f"furnish({scene.name}): exclude holds {bad}, not object class indices "
                         f"0..{NUM_OBJECT_CLASSES - 1}")
    st = _State(scene, config, agent)
    rooms = {r.id: _RoomCtx(scene, r.id, st.wallish) for r in scene.rooms}
    _register_existing(st, rooms)
    attempted: Counter[str] = Counter()
    skipped: Counter[str] = Counter()
    for r in sorted(scene.rooms, key=lambda r: r.id):
        room = rooms[r.id]
        if room.empty:
            continue
        rng = np.random.default_rng([int(seed), r.id])
        existing = [o.inst for o in room.objects]
        for e in ROOM_TABLES[ROOM_CLASSES[r.room_type]]:
            f = FURNITURE[e.label]
            n = int(rng.choice(len(e.counts), p=e.counts))  # drawn first: stable streams
            if f.category in exclude or room.area < e.min_area:
                continue
            labels = {canonical_label(o.inst) for o in room.objects}
            if any(u in labels for u in e.unless):
                continue
            if e.rule in ("around", "front", "beside"):
                parents = [o for o in room.objects if canonical_label(o.inst) in e.parents]
                for p in parents:
                    k = n if p is parents[0] else int(rng.choice(len(e.counts), p=e.counts))
                    if k:
                        ok, fail = _place_dependent(st, room, rng, e, p, k)
                        attempted[e.label] += k
                        skipped[e.label] += fail
                continue
            if e.rule == "on" and not any(canonical_label(o.inst) in e.parents
                                          for o in room.objects):
                continue
            if f.category != OTHER_OBJECT:
                have = sum(o.category == f.category for o in existing)
            else:
                have = sum(canonical_label(o) == e.label for o in existing)
            n = max(0, n - have)
            if n:
                ok, fail = _place(st, room, rng, e, n)
                attempted[e.label] += n
                skipped[e.label] += fail
    new = [o for o in st.objs if not o.existing]
    meta = {
        "version": PLACEMENT_VERSION, "seed": int(seed), "placed": len(new),
        "attempted": sum(attempted.values()), "skipped": sum(skipped.values()),
        "skipped_by_label": {k: v for k, v in sorted(skipped.items()) if v},
        "rejections": dict(sorted(st.rejections.items())),
        "unreachable_existing_goals": st.unreachable_existing,
        "excluded": sorted(int(k) for k in exclude),
        "objects": [[o.inst.id, o.rule, o.support] for o in new],
    }
    return dataclasses.replace(scene, objects=tuple(scene.objects) + tuple(o.inst for o in new),
                               metadata={**scene.metadata, "placement": meta})
