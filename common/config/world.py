"""Scenes and their sources: R2V, ProcTHOR, the generator, placement, splits."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from common.config.base import Strict, _default_cache_dir, _default_data_dir

# --------------------------------------------------------------------------------------------
# World: scenes and their sources
# --------------------------------------------------------------------------------------------


class SplitConfig(Strict):
    """Scene-level train/val/test fractions (frozen rule: ``common/world/splits.py``)."""

    train: float = Field(0.7, gt=0, lt=1)
    val: float = Field(0.15, gt=0, lt=1)

    @model_validator(mode="after")
    def _sums(self) -> SplitConfig:
        if self.train + self.val >= 1.0:
            raise ValueError("train + val must leave a non-empty test fraction")
        return self


class ProcTHORConfig(Strict):
    """Loading ProcTHOR houses (``common/world/sources/procthor.py``)."""

    # Outdoor band kept around the house's floor polygons, so that the exterior walls' full
    # thickness and a ring of outdoor cells lie inside the grid (0.5 m: the world issue's minimum).
    margin: float = Field(0.5, ge=0.5, le=5.0, description="m of outdoors around the house")
    # Largest house side accepted; ProcTHOR's 4-room houses are 8-16 m across, so a bigger
    # extent means corrupt coordinates (rejected as "too_large" instead of a huge grid).
    max_extent: float = Field(60.0, gt=1.0, le=500.0, description="m, longest house side")
    # Walls whose heights differ by more than this are "inconsistent": the scene then takes
    # WorldConfig.ceiling_height instead of the walls' height (ProcTHOR uses one height per house).
    ceiling_tolerance: float = Field(0.01, ge=0, description="m spread of wall heights")


class R2VConfig(Strict):
    """Loading R2V real floor plans (``common/world/sources/r2v.py``, ``r2v_parse.py``,
    ``r2v_scale.py``).

    Scale cue sizes are real Japanese apartment sizes, tuned within their real ranges so that
    no cue is biased against the others over the shipped plans (median over plans of each
    cue's log deviation from the median of the other cues: within ±0.02).
    """

    # Door cue: a low quantile of the door segment lengths, which skips sliding pairs and
    # balcony windows; the 25 % quantile matches hinged interior door openings (0.7-0.8 m).
    door_quantile: float = Field(0.25, ge=0, le=1, description="quantile of door lengths")
    door_m: float = Field(0.78, gt=0, description="m, that quantile's real length")
    # Unit-bath tubs: 1.2-1.4 m long (long side of the bathtub box, median over the plan).
    bathtub_m: float = Field(1.32, gt=0, description="m, bathtub box long side")
    # Toilet box: the annotators' box encloses the drawn symbol (bowl, tank and outline), a
    # little more than the toilet itself (0.7-0.8 x 0.4-0.47 m); cue: sqrt of the area ratio.
    toilet_length_m: float = Field(0.83, gt=0, description="m, toilet box long side")
    toilet_width_m: float = Field(0.52, gt=0, description="m, toilet box short side")
    # Japanese system kitchens are 0.60-0.65 m deep (short side of the cooking_counter box).
    counter_depth_m: float = Field(0.62, gt=0, description="m, cooking counter depth")
    # Bedrooms of 6-8 tatami (1.62 m² each): about 11.5 m² (median over single-label bedrooms).
    bedroom_area_m2: float = Field(11.5, gt=0, description="m², typical bedroom")
    # Cues agree when a strict majority of them, at least ``min_cues``, lie within this factor
    # of each other (1.6: about ±25 % around their middle, 3-4 times a cue's typical scatter).
    cue_tolerance: float = Field(1.6, gt=1.0, description="max ratio between agreeing cues")
    min_cues: int = Field(2, ge=1, description="cues needed to trust a scale")
    # Whole apartments (all enclosed indoor regions): Japanese 1R ~15 m² to large 4LDK ~150 m².
    min_total_area_m2: float = Field(12.0, gt=0, description="m², smallest apartment")
    max_total_area_m2: float = Field(200.0, gt=0, description="m², largest apartment")
    # Median single-label bedroom area: 2.5 to 18 tatami.
    min_bedroom_area_m2: float = Field(4.0, gt=0, description="m², smallest median bedroom")
    max_bedroom_area_m2: float = Field(30.0, gt=0, description="m², largest median bedroom")
    # A plan wider than this at its estimated scale is implausible (and its grid too large):
    # the loaded shipped plans span 5-20 m.
    max_extent_m: float = Field(60.0, gt=0, description="m, longest plan side")
    # Outdoor band beyond the walls' outer faces (the world issue's minimum).
    margin_m: float = Field(0.5, ge=0.5, le=5.0, description="m of outdoors around the plan")
    # Wall ends that stop this close to another wall/door segment are joined to it: "a few
    # cm" of annotation slop (the shipped plans' end gaps have a mode below 8 cm).
    gap_close_m: float = Field(0.10, ge=0, le=0.5, description="m, largest gap closed")
    # Unlabelled enclosed regions this large are rooms of type None; smaller ones are slivers
    # (pipe shafts, wall-thickness gaps): merged into the room behind their door, else wall.
    # 1 m² is below the smallest real room (a toilet room, ~0.8 x 1.3 m).
    min_room_area_m2: float = Field(1.0, gt=0, description="m², room-sized threshold")
    # Plans whose largest door-connected group of rooms holds less of the room area than this
    # are rejected ("disconnected": e.g. the two floors of a maisonette, or a missing door
    # annotation cutting off most of the flat); others keep their unreachable groups.
    min_main_group_fraction: float = Field(0.6, ge=0, le=1, description="area share")
    # The README says balconies are outdoors: balcony-only regions are not floor.
    balcony_outdoors: bool = True
    # Openings between a room and the outdoors (a balcony included) stay closed walls, as in
    # the ProcTHOR loader, since the outdoors is not modelled; R2V's "door" class also holds
    # the windows (its "opening" primitive): 26 % of door segments lie on the envelope.
    open_exterior_doors: bool = False
    # Fixture heights (m, from the floor): Western toilet with tank; washbasin/sink rim with
    # faucet just above a counter top, so a sink inside a kitchen counter box stays visible;
    # unit-bath tub rim; JIS kitchen counter height; "special" built-ins (shoe cabinets,
    # washing-machine places, storage units).
    toilet_height: float = Field(0.75, gt=0, description="m")
    sink_height: float = Field(0.88, gt=0, description="m")
    bathtub_height: float = Field(0.55, gt=0, description="m")
    counter_height: float = Field(0.85, gt=0, description="m")
    special_height: float = Field(1.0, gt=0, description="m")
    # A fixture is kept when this share of its box lies on its room's cells (clipped to them).
    min_fixture_inside: float = Field(0.5, gt=0, le=1, description="share of the box")

    @model_validator(mode="after")
    def _ranges(self) -> R2VConfig:
        if self.min_total_area_m2 >= self.max_total_area_m2:
            raise ValueError("min_total_area_m2 must be below max_total_area_m2")
        if self.min_bedroom_area_m2 >= self.max_bedroom_area_m2:
            raise ValueError("min_bedroom_area_m2 must be below max_bedroom_area_m2")
        return self


class PlacementConfig(Strict):
    """Seeded furniture placement model (``common/world/sources/placement.py``; spec table in
    ``common/world/sources/furniture.py``). Distances in metres."""

    max_tries: int = Field(30, ge=1, le=1000,
                           description="candidate poses per object before it is skipped")
    wall_gap: float = Field(0.01, ge=0, le=0.04,
                            description="gap between a wall and the back of an object against "
                                        "it (\"within a few cm\")")
    object_gap: float = Field(0.02, ge=0, le=0.3,
                              description="least gap between two floor-standing objects")
    door_zone: Literal["box", "disc"] = Field(
        "box", description="clearance zone kept free at every door, both sides: 'box' = the "
        "opening's width along the wall x (min(door width/2, 0.5) + agent diameter) to each side "
        "of the door centre across it; 'disc' = radius door width/2 + agent diameter around the "
        "centre (bars the wall beside doors too, and R2V's 1.7 m sliding doors reach 1.2 m into "
        "rooms: ~20 % of R2V bedrooms got no bed)")
    door_margin: float = Field(0.0, ge=0, le=1.0,
                               description="added to the door zone's reach (and, for 'box', to "
                                           "its half width along the wall)")
    goal_reach: float = Field(1.0, gt=0, le=5.0,
                              description="a goal object keeps a navigable cell of its room this "
                                          "close (straight line) = success distance (§4.1)")
    # Ours (world version 2): the connectivity and goal checks (5, 6 of placement.py) run on
    # the navigable map of a disk this wide instead of the agent's, so furniture keeps a walkway
    # of twice it (0.56 m) between rooms; real homes keep 0.6 m or more. None = the agent's
    # radius, 0.18 m (world version 1, `--set world.placement.walkway_radius=null`): gaps of
    # 0.36 m then pass, and 12-14 % of the val episodes need one (`bench clearance`).
    walkway_radius: float | None = Field(0.28, ge=0.05, le=1.0,
                                         description="m; disk of the placement's connectivity "
                                                     "check (None = the agent's radius, the "
                                                     "world version 1 of the episode sets "
                                                     "before 2026-12-24)")
    max_fill: float = Field(0.5, gt=0, le=1.0,
                            description="share of a room's floor that floor-standing objects may "
                                        "cover (furnished bedrooms reach ~0.4-0.5)")


class GeneratorConfig(Strict):
    """Procedural multi-room houses (``common/world/sources/generator.py``). Areas in m² are room
    interiors (walls excluded); ranges are (low, high), drawn uniformly unless stated."""

    min_rooms: int = Field(4, ge=4, le=16, description="rooms per house incl. corridor, "
                                                        "uniform over [min_rooms, max_rooms]")
    max_rooms: int = Field(12, ge=4, le=16)
    corridor_width: tuple[float, float] = Field((1.0, 1.6), description="m, hallway spine")
    strip_depth: tuple[float, float] = Field((2.8, 4.0),
                                             description="m, rooms on each side of the spine")
    door_width: tuple[float, float] = Field((0.8, 1.0), description="m, interior doors")
    bedroom_area: tuple[float, float] = (8.0, 16.0)
    bathroom_area: tuple[float, float] = (3.0, 7.0)
    living_area: tuple[float, float] = (15.0, 35.0)
    kitchen_area: tuple[float, float] = (6.0, 15.0)
    dining_area: tuple[float, float] = (8.0, 16.0)
    storage_area: tuple[float, float] = Field((2.5, 6.5), description="closet/utility (None)")
    dining_prob: float = Field(0.6, ge=0, le=1,
                               description="P(dining room) where the room count allows; the "
                                           "generator is the only source of dining rooms")
    storage_prob: float = Field(0.3, ge=0, le=1, description="P(storage room), >= 4 private")
    small_corridor_prob: float = Field(0.5, ge=0, le=1,
                                       description="P(corridor) in 5-room houses; always from 6")
    extra_door_prob: float = Field(0.5, ge=0, le=1,
                                   description="P(extra door) between adjacent public rooms "
                                               "(living/kitchen/dining/corridor): loops")
    ensuite_prob: float = Field(0.15, ge=0, le=1, description="P(bedroom-bathroom door)")
    l_shape_prob: float = Field(0.3, ge=0, le=1,
                                description="P(unequal wings, an L-shaped outline)")
    front_door: bool = Field(True, description="a door from the living room (or the corridor "
                                               "end) to outdoors")
    outdoor_margin: float = Field(0.6, ge=0.5, le=5.0, description="m of outdoors around")

    @model_validator(mode="after")
    def _ranges(self) -> GeneratorConfig:
        if self.min_rooms > self.max_rooms:
            raise ValueError("min_rooms must not exceed max_rooms")
        for name in ("corridor_width", "strip_depth", "door_width", "bedroom_area",
                     "bathroom_area", "living_area", "kitchen_area", "dining_area",
                     "storage_area"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"{name}: need 0 < low <= high, got ({lo}, {hi})")
        if self.door_width[1] > self.corridor_width[0]:
            raise ValueError("door_width high must not exceed corridor_width low")
        return self


#: Stride between the placement seeds of two ``furnish_seed`` values: a scene is furnished
#: with ``furnish_seed · FURNISH_SEED_STRIDE + its own seed`` (a prime above every scene seed,
#: so no two (furnish seed, scene) pairs share a placement seed). A constant, not a setting:
#: built scenes are cached by the world settings, so it must not vary between runs.
FURNISH_SEED_STRIDE = 1_000_003


class WorldConfig(Strict):
    """Scene model and scene sources (issue: the world)."""

    resolution: float = Field(0.05, gt=0, le=0.2, description="m per cell (§4.1: 5 cm)")
    ceiling_height: float = Field(2.6, gt=1.0, le=6.0, description="m; walls reach it")
    wall_thickness: float = Field(0.15, ge=0.05, le=0.4, description="m, R2V/generator walls")
    r2v_dir: Path = Field(default_factory=lambda: _default_data_dir() / "r2v")
    procthor_dir: Path = Field(default_factory=lambda: _default_data_dir() / "procthor")
    cache_dir: Path = Field(default_factory=_default_cache_dir)
    generated_scenes: int = Field(150, ge=0, le=100_000, description="procedural houses")
    generator_seed: int = Field(0, ge=0)
    furnish_seed: int = Field(0, ge=0, description="seed of the placement model")
    splits: SplitConfig = SplitConfig()
    procthor: ProcTHORConfig = ProcTHORConfig()
    r2v: R2VConfig = R2VConfig()
    placement: PlacementConfig = PlacementConfig()
    generator: GeneratorConfig = GeneratorConfig()


