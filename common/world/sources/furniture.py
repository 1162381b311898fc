"""The furniture spec of the placement model (:mod:`common.world.sources.placement`): what goes
in which room, how big it is, how high, and by which rule it is placed.

Two tables.

* :data:`FURNITURE` — one :class:`Furniture` per label: category (an ``OBJECT_CLASSES`` index
  or ``OTHER_OBJECT``), ``width`` (side to side, i.e. along the wall an object backs onto),
  ``depth`` (back to front), ``z_min`` and ``height`` ranges in metres (``z_max = z_min +
  height``). A supported object's ``z_min`` is its support's ``z_max``, not drawn. Objects are
  boxes whose local ``x`` axis is their facing direction, so a placed object has
  ``ObjectInstance.size == (depth, width)`` and ``yaw`` points from its back to its front.
  Sizes are of ordinary European/Japanese furniture (IKEA-style catalogue dimensions): a bed
  0.9–1.8 × 1.9–2.1 m with its top at 0.5–0.6 m; a dining-table top is ONE box floating at
  z ≈ 0.70–0.78 (no legs), which still blocks an agent 0.88 m tall.
* :data:`ROOM_TABLES` — per room type, the ordered :class:`Entry` list: a label, a count
  distribution, the placement rule and, for dependent rules, the parent or support labels.
  Parents come before their dependants.

Rules (:data:`RULES`): ``wall`` (back against a wall), ``corner`` (back and one side against
walls), ``wall_or_corner`` (either, half and half), ``centre`` (a free spot far from the walls),
``around`` (chairs at the sides of a table or in front of a desk), ``front`` (in front of the
parent, e.g. a coffee table before a couch), ``beside`` (at a side of the parent, backs
aligned, e.g. nightstands), ``on`` (on top of a support; ``z_min`` = the support's ``z_max``),
``wall_high`` (hung on a wall above head height, e.g. a wall TV: it does not block motion).

Which object goes in which room follows ProcTHOR's own placement weights
(``../shared/data/procthor/placement-annotations.json``: ``inBedrooms``/``inLivingRooms``/
``inKitchens``/``inBathrooms`` 0/1/2, ``onFloor``, ``onEdge``, ``inCorner``) for the four room
types it covers — e.g. Bed only in bedrooms (2), Sofa 2 in living rooms and 1 in bedrooms,
TVStand 2 in living rooms (its Television has no room weights: it stands on the stand), Chair 2
in kitchens, living rooms and bedrooms, Desk 2 in bedrooms, HousePlant 1 everywhere, Toilet only
in bathrooms, Fridge/CounterTop only in kitchens, AlarmClock in bedrooms, Cup 2 and Bottle 1 in
kitchens — and common sense for the room types it lacks (dining rooms: a table with chairs;
corridors: consoles, plants, wall clocks; storage: shelves and boxes). Count probabilities are
our own choices, tuned so that each goal class has a dominant room type while chairs, plants
and TVs stay spread over several (bedroom TVs are rarer than living-room TVs).
"""

from __future__ import annotations

from dataclasses import dataclass

from common.categories import OBJECT_CLASSES, OTHER_OBJECT, ROOM_CLASSES, object_index

RULES: tuple[str, ...] = (
    "wall", "corner", "wall_or_corner", "centre", "around", "front", "beside", "on", "wall_high",
)

#: Rules whose object has its back against a wall (checked: some point just behind the back
#: face lies in a wall cell).
WALL_RULES: frozenset[str] = frozenset({"wall", "corner", "wall_or_corner", "beside",
                                        "wall_high"})


@dataclass(frozen=True)
class Furniture:
    """Geometry of one kind of object (metres; see the module docstring for the frame)."""

    label: str
    category: int
    width: tuple[float, float]
    depth: tuple[float, float]
    height: tuple[float, float]
    z_min: tuple[float, float] = (0.0, 0.0)
    support: bool = False  # small objects may stand on it
    square: bool = False  # width == depth (pots, cups, bottles)

    @property
    def category_name(self) -> str:
        return "other" if self.category == OTHER_OBJECT else OBJECT_CLASSES[self.category]


@dataclass(frozen=True)
class Entry:
    """One line of a room table.

    ``counts[k]`` is P(k instances); for ``around``/``front``/``beside`` the count is drawn per
    parent instance. ``parents`` names the parent (or, for ``on``, support) labels. The entry is
    not drawn in rooms smaller than ``min_area`` m², nor when the room already holds an object
    labelled one of ``unless``.
    """

    label: str
    counts: tuple[float, ...]
    rule: str
    parents: tuple[str, ...] = ()
    min_area: float = 0.0
    unless: tuple[str, ...] = ()


def _c(name: str) -> int:
    return object_index(name)


O = OTHER_OBJECT  # noqa: E741 - short alias inside the table only

_FURNITURE_LIST: tuple[Furniture, ...] = (
    # --- bedroom --------------------------------------------------------------------------
    Furniture("bed", _c("bed"), (0.9, 1.8), (1.9, 2.1), (0.5, 0.6)),
    Furniture("nightstand", O, (0.4, 0.55), (0.35, 0.45), (0.5, 0.65), support=True),
    Furniture("wardrobe", O, (0.8, 2.0), (0.55, 0.65), (1.9, 2.2)),
    Furniture("dresser", O, (0.8, 1.4), (0.42, 0.55), (0.75, 0.95), support=True),
    Furniture("desk", O, (1.0, 1.4), (0.55, 0.7), (0.72, 0.78), support=True),
    # --- seating and living ---------------------------------------------------------------
    Furniture("chair", _c("chair"), (0.42, 0.5), (0.45, 0.55), (0.85, 0.95)),
    Furniture("armchair", _c("chair"), (0.7, 0.9), (0.7, 0.9), (0.8, 0.95)),
    Furniture("couch", _c("couch"), (1.6, 2.3), (0.8, 1.0), (0.75, 0.85)),
    Furniture("coffee_table", O, (0.8, 1.2), (0.45, 0.65), (0.4, 0.48), support=True),
    Furniture("tv_stand", O, (1.2, 1.8), (0.38, 0.5), (0.45, 0.6), support=True),
    Furniture("tv", _c("tv"), (0.8, 1.4), (0.08, 0.2), (0.5, 0.65)),
    Furniture("tv_wall", _c("tv"), (0.8, 1.4), (0.04, 0.08), (0.45, 0.6), z_min=(1.0, 1.1)),
    Furniture("side_table", O, (0.4, 0.6), (0.4, 0.6), (0.5, 0.65), support=True),
    Furniture("bookshelf", O, (0.6, 1.2), (0.28, 0.4), (0.8, 1.9), support=True),
    Furniture("potted_plant", _c("potted plant"), (0.3, 0.5), (0.3, 0.5), (0.5, 1.5),
              square=True),
    # --- dining ---------------------------------------------------------------------------
    # tables: "depth" is the length along the table's yaw, "width" across it
    Furniture("dining_table", _c("dining table"), (0.8, 1.0), (1.2, 2.0), (0.03, 0.05),
              z_min=(0.70, 0.73), support=True),
    Furniture("kitchen_table", _c("dining table"), (0.6, 0.9), (0.8, 1.3), (0.03, 0.05),
              z_min=(0.70, 0.73), support=True),
    Furniture("sideboard", O, (1.0, 1.8), (0.4, 0.5), (0.8, 0.9), support=True),
    # --- kitchen --------------------------------------------------------------------------
    Furniture("counter", O, (1.2, 3.0), (0.58, 0.65), (0.88, 0.92), support=True),
    Furniture("oven", _c("oven"), (0.58, 0.62), (0.58, 0.65), (0.85, 0.9)),
    Furniture("refrigerator", _c("refrigerator"), (0.6, 0.8), (0.65, 0.75), (1.7, 1.9)),
    Furniture("kitchen_sink", _c("sink"), (0.6, 1.0), (0.55, 0.62), (0.86, 0.92), support=True),
    Furniture("tall_cabinet", O, (0.5, 0.9), (0.5, 0.62), (1.9, 2.2)),
    Furniture("microwave", O, (0.45, 0.55), (0.35, 0.42), (0.26, 0.32)),
    # --- bathroom -------------------------------------------------------------------------
    Furniture("toilet", _c("toilet"), (0.36, 0.42), (0.62, 0.75), (0.7, 0.8)),
    Furniture("bathroom_sink", _c("sink"), (0.5, 0.9), (0.4, 0.55), (0.8, 0.9), support=True),
    Furniture("bathtub", O, (1.5, 1.7), (0.7, 0.8), (0.5, 0.6)),
    Furniture("shower", O, (0.8, 0.95), (0.8, 0.95), (1.9, 2.1)),
    Furniture("washing_machine", O, (0.58, 0.62), (0.55, 0.62), (0.82, 0.88), support=True),
    Furniture("bath_cabinet", O, (0.4, 0.7), (0.3, 0.4), (0.8, 1.0), support=True),
    # --- corridor / storage ---------------------------------------------------------------
    Furniture("console", O, (0.8, 1.2), (0.28, 0.38), (0.8, 1.0), support=True),
    Furniture("storage_shelf", O, (0.8, 1.2), (0.35, 0.5), (1.6, 2.0)),
    Furniture("box", O, (0.3, 0.6), (0.3, 0.5), (0.25, 0.6)),
    # --- small objects (on supports) and wall decor ----------------------------------------
    Furniture("book", _c("book"), (0.15, 0.25), (0.2, 0.3), (0.03, 0.2)),
    Furniture("clock", _c("clock"), (0.15, 0.3), (0.06, 0.12), (0.15, 0.3)),
    Furniture("wall_clock", _c("clock"), (0.25, 0.4), (0.04, 0.06), (0.25, 0.4),
              z_min=(1.6, 1.9)),
    Furniture("vase", _c("vase"), (0.1, 0.25), (0.1, 0.25), (0.2, 0.45), square=True),
    Furniture("cup", _c("cup"), (0.07, 0.1), (0.07, 0.1), (0.08, 0.12), square=True),
    Furniture("bottle", _c("bottle"), (0.06, 0.1), (0.06, 0.1), (0.2, 0.33), square=True),
)

FURNITURE: dict[str, Furniture] = {f.label: f for f in _FURNITURE_LIST}

#: Labels of objects a scene source may already hold that count as one of ours (R2V fixtures,
#: ProcTHOR asset types): an existing ``cooking_counter`` is a ``counter`` (and a support).
ALIASES: dict[str, str] = {
    "cooking_counter": "counter", "CounterTop": "counter", "kitchen_counter": "counter",
    "washing_basin": "bathroom_sink", "Bathtub": "bathtub", "Sofa": "couch", "Bed": "bed",
    "DiningTable": "dining_table", "Desk": "desk", "Dresser": "dresser",
    "SideTable": "side_table", "CoffeeTable": "coffee_table", "TVStand": "tv_stand",
    "ShelvingUnit": "bookshelf", "Fridge": "refrigerator",
}

_LIVING = "living room"

ROOM_TABLES: dict[str, tuple[Entry, ...]] = {
    "bedroom": (
        Entry("bed", (0.0, 1.0), "wall"),
        Entry("nightstand", (0.2, 0.4, 0.4), "beside", ("bed",)),
        Entry("wardrobe", (0.3, 0.7), "wall"),
        Entry("desk", (0.55, 0.45), "wall", min_area=9.0),
        Entry("chair", (0.15, 0.85), "around", ("desk",)),
        Entry("dresser", (0.6, 0.4), "wall"),
        Entry("bookshelf", (0.75, 0.25), "wall"),
        Entry("tv_stand", (0.96, 0.04), "wall"),
        Entry("tv", (0.05, 0.95), "on", ("tv_stand",)),
        Entry("tv_wall", (0.92, 0.08), "wall_high", unless=("tv",)),
        Entry("armchair", (0.85, 0.15), "corner", min_area=12.0),
        Entry("couch", (0.93, 0.07), "wall", min_area=14.0),
        Entry("potted_plant", (0.7, 0.3), "wall_or_corner"),
        Entry("book", (0.3, 0.3, 0.25, 0.15), "on", ("nightstand", "desk", "dresser",
                                                     "bookshelf")),
        Entry("clock", (0.55, 0.45), "on", ("nightstand", "dresser", "desk")),
        Entry("wall_clock", (0.9, 0.1), "wall_high", unless=("clock",)),
        Entry("vase", (0.8, 0.2), "on", ("dresser", "nightstand", "desk")),
        Entry("cup", (0.8, 0.2), "on", ("nightstand", "desk")),
        Entry("bottle", (0.85, 0.15), "on", ("nightstand", "desk", "dresser")),
    ),
    _LIVING: (
        Entry("couch", (0.03, 0.82, 0.15), "wall"),
        Entry("coffee_table", (0.35, 0.65), "front", ("couch",)),
        Entry("tv_stand", (0.35, 0.65), "wall"),
        Entry("tv", (0.05, 0.95), "on", ("tv_stand",)),
        Entry("tv_wall", (0.15, 0.85), "wall_high", unless=("tv",)),
        Entry("armchair", (0.4, 0.4, 0.2), "wall_or_corner"),
        Entry("side_table", (0.5, 0.35, 0.15), "wall_or_corner"),
        Entry("bookshelf", (0.55, 0.35, 0.1), "wall"),
        Entry("dining_table", (0.7, 0.3), "centre", min_area=22.0),
        Entry("chair", (0.0, 0.0, 0.3, 0.2, 0.5), "around", ("dining_table",)),
        Entry("potted_plant", (0.25, 0.4, 0.25, 0.1), "wall_or_corner"),
        Entry("book", (0.2, 0.3, 0.3, 0.2), "on", ("coffee_table", "bookshelf", "side_table")),
        Entry("vase", (0.45, 0.45, 0.1), "on", ("coffee_table", "side_table", "bookshelf",
                                                "tv_stand", "dining_table")),
        Entry("clock", (0.75, 0.25), "on", ("bookshelf", "side_table", "tv_stand")),
        Entry("wall_clock", (0.65, 0.35), "wall_high", unless=("clock",)),
        Entry("cup", (0.6, 0.3, 0.1), "on", ("coffee_table", "side_table", "dining_table")),
        Entry("bottle", (0.85, 0.15), "on", ("coffee_table", "side_table", "dining_table")),
    ),
    "dining room": (
        Entry("dining_table", (0.0, 1.0), "centre"),
        Entry("chair", (0.0, 0.0, 0.15, 0.15, 0.4, 0.1, 0.2), "around", ("dining_table",)),
        Entry("sideboard", (0.45, 0.55), "wall"),
        Entry("bookshelf", (0.85, 0.15), "wall"),
        Entry("potted_plant", (0.4, 0.45, 0.15), "wall_or_corner"),
        Entry("tv_wall", (0.93, 0.07), "wall_high"),
        Entry("vase", (0.35, 0.5, 0.15), "on", ("dining_table", "sideboard")),
        Entry("cup", (0.35, 0.3, 0.2, 0.15), "on", ("dining_table", "sideboard")),
        Entry("bottle", (0.45, 0.35, 0.2), "on", ("dining_table", "sideboard")),
        Entry("book", (0.8, 0.2), "on", ("sideboard", "bookshelf", "dining_table")),
        Entry("clock", (0.8, 0.2), "on", ("sideboard",)),
        Entry("wall_clock", (0.6, 0.4), "wall_high", unless=("clock",)),
    ),
    "kitchen": (
        Entry("refrigerator", (0.05, 0.95), "wall_or_corner"),
        Entry("counter", (0.05, 0.6, 0.35), "wall"),
        Entry("oven", (0.05, 0.95), "wall"),
        Entry("kitchen_sink", (0.1, 0.9), "wall"),
        Entry("tall_cabinet", (0.7, 0.3), "wall"),
        Entry("microwave", (0.45, 0.55), "on", ("counter",)),
        Entry("kitchen_table", (0.6, 0.4), "centre", min_area=8.0),
        Entry("chair", (0.0, 0.15, 0.45, 0.2, 0.2), "around", ("kitchen_table",)),
        Entry("chair", (0.85, 0.15), "wall"),
        Entry("potted_plant", (0.8, 0.2), "wall_or_corner"),
        Entry("cup", (0.25, 0.3, 0.25, 0.2), "on", ("counter", "kitchen_table", "kitchen_sink")),
        Entry("bottle", (0.25, 0.3, 0.25, 0.2), "on", ("counter", "kitchen_table",
                                                       "kitchen_sink")),
        Entry("vase", (0.75, 0.25), "on", ("counter", "kitchen_table")),
        Entry("book", (0.85, 0.15), "on", ("counter", "kitchen_table")),
        Entry("clock", (0.85, 0.15), "on", ("counter",)),
        Entry("wall_clock", (0.6, 0.4), "wall_high", unless=("clock",)),
    ),
    "bathroom": (
        Entry("toilet", (0.0, 1.0), "wall"),
        Entry("bathroom_sink", (0.05, 0.95), "wall"),
        Entry("bathtub", (0.45, 0.55), "wall_or_corner", min_area=3.5),
        Entry("shower", (0.7, 0.3), "corner", unless=("bathtub",)),
        Entry("washing_machine", (0.75, 0.25), "wall", min_area=4.5),
        Entry("bath_cabinet", (0.7, 0.3), "wall"),
        Entry("potted_plant", (0.9, 0.1), "corner"),
        Entry("bottle", (0.3, 0.35, 0.25, 0.1), "on", ("bathroom_sink", "bath_cabinet",
                                                      "washing_machine")),
        Entry("cup", (0.7, 0.3), "on", ("bathroom_sink", "bath_cabinet")),
        Entry("vase", (0.92, 0.08), "on", ("bath_cabinet", "bathroom_sink")),
    ),
    "corridor": (
        Entry("console", (0.55, 0.45), "wall"),
        Entry("bookshelf", (0.88, 0.12), "wall"),
        Entry("potted_plant", (0.45, 0.4, 0.15), "wall_or_corner"),
        Entry("vase", (0.5, 0.5), "on", ("console",)),
        Entry("book", (0.8, 0.2), "on", ("console", "bookshelf")),
        Entry("clock", (0.85, 0.15), "on", ("console",)),
        Entry("wall_clock", (0.75, 0.25), "wall_high", unless=("clock",)),
    ),
    "None": (
        Entry("storage_shelf", (0.4, 0.45, 0.15), "wall"),
        Entry("box", (0.5, 0.3, 0.2), "wall_or_corner"),
        Entry("potted_plant", (0.9, 0.1), "corner"),
    ),
}


def _validate() -> None:
    """Fail at import on an inconsistent table (a typo in a label, a bad range)."""
    for f in _FURNITURE_LIST:
        for name in ("width", "depth", "height", "z_min"):
            lo, hi = getattr(f, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"furniture {f.label!r}: bad {name} range {(lo, hi)}")
        if f.width[0] <= 0 or f.depth[0] <= 0 or f.height[0] <= 0:
            raise ValueError(f"furniture {f.label!r}: sizes must be > 0")
    for room, entries in ROOM_TABLES.items():
        if room not in ROOM_CLASSES:
            raise ValueError(f"room table {room!r} is not a room class {ROOM_CLASSES}")
        seen: set[str] = set()
        for e in entries:
            where = f"room table {room!r}, entry {e.label!r}"
            if e.label not in FURNITURE:
                raise ValueError(f"{where}: unknown label")
            if e.rule not in RULES:
                raise ValueError(f"{where}: unknown rule {e.rule!r}")
            if abs(sum(e.counts) - 1.0) > 1e-9 or min(e.counts) < 0:
                raise ValueError(f"{where}: counts {e.counts} are not probabilities")
            for p in e.parents:
                if p not in FURNITURE:
                    raise ValueError(f"{where}: unknown parent {p!r}")
                if p not in seen:
                    raise ValueError(f"{where}: parent {p!r} must come earlier in the table")
                if e.rule == "on" and not FURNITURE[p].support:
                    raise ValueError(f"{where}: {p!r} is not a support")
            if (e.rule in ("around", "front", "beside", "on")) != bool(e.parents):
                raise ValueError(f"{where}: rule {e.rule!r} and parents {e.parents} disagree")
            seen.add(e.label)
    for k, v in ALIASES.items():
        if v not in FURNITURE:
            raise ValueError(f"alias {k!r} -> unknown label {v!r}")


_validate()


def spec_rows() -> list[dict[str, object]]:
    """The spec as flat rows (room, label, category, counts, rule, sizes, z), for reports."""
    rows: list[dict[str, object]] = []
    for room, entries in ROOM_TABLES.items():
        for e in entries:
            f = FURNITURE[e.label]
            mean = sum(k * p for k, p in enumerate(e.counts))
            rows.append(dict(room=room, label=e.label, category=f.category_name,
                             mean_count=round(mean, 2), rule=e.rule, parents=e.parents,
                             width=f.width, depth=f.depth, z_min=f.z_min, height=f.height))
    return rows
