"""The one typed configuration of SSAG.

Every setting of every stage lives here as a pydantic model whose defaults are the paper's values
(section or equation beside each field) or, where the paper is silent, the ObjectNav standard of
habitat-lab / SemExp (``../shared/reference/NOTES.md``). Models are frozen and forbid unknown keys,
so a typo or a wrong value fails at start with a message naming the field::

    >>> load_config(overrides=["env.sensor.hfov_deg=-3"])
    Traceback (most recent call last):
    ...
    common.config.ConfigError: invalid configuration: env.sensor.hfov_deg: Input should be ...

Load from a JSON or TOML file with :func:`load_config`, override with ``dotted.key=value``
strings (values parsed as JSON where they parse, else taken as strings).
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _default_data_dir() -> Path:
    env = os.environ.get("SSAG_DATA_DIR")
    return Path(env) if env else (PROJECT_ROOT / ".." / "shared" / "data").resolve()


def _default_cache_dir() -> Path:
    env = os.environ.get("SSAG_CACHE_DIR")
    return Path(env) if env else PROJECT_ROOT / ".cache" / "ssag"


class ConfigError(ValueError):
    """An invalid configuration value, file or override; the message names the field."""


class Strict(BaseModel):
    """Base of every config model: frozen, no unknown keys, defaults validated too."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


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
    """Loading ProcTHOR houses (``common/world/procthor.py``)."""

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
    """Loading R2V real floor plans (``common/world/r2v.py``, ``r2v_parse.py``, ``r2v_scale.py``).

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
    """Seeded furniture placement model (``common/world/placement.py``; spec table in
    ``common/world/furniture.py``). Distances in metres."""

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
    max_fill: float = Field(0.5, gt=0, le=1.0,
                            description="share of a room's floor that floor-standing objects may "
                                        "cover (furnished bedrooms reach ~0.4-0.5)")


class GeneratorConfig(Strict):
    """Procedural multi-room houses (``common/world/generator.py``). Areas in m² are room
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


# --------------------------------------------------------------------------------------------
# Environment: sensors, agent, task, noise, detector
# --------------------------------------------------------------------------------------------


class SensorConfig(Strict):
    """Egocentric RGB-D camera (§4.1; habitat-lab ObjectNav)."""

    width: int = Field(640, ge=16, le=4096, description="px (§4.1)")
    height: int = Field(480, ge=16, le=4096, description="px (§4.1)")
    hfov_deg: float = Field(79.0, gt=0, lt=180, description="horizontal FOV (§4.1)")
    camera_height: float = Field(0.88, gt=0, description="m above the floor (§4.1)")
    min_depth: float = Field(0.5, ge=0, description="m, depth clipped below (habitat)")
    max_depth: float = Field(5.0, gt=0, description="m, depth clipped above (habitat)")
    render_range: float = Field(15.0, gt=0, description="m, farthest surface drawn in RGB")

    @model_validator(mode="after")
    def _depth_range(self) -> SensorConfig:
        if self.min_depth >= self.max_depth:
            raise ValueError("min_depth must be below max_depth")
        return self

    @property
    def focal_px(self) -> float:
        """Focal length in pixels of the pinhole camera: ``(W/2) / tan(HFOV/2)``."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)


class AgentConfig(Strict):
    """The embodiment and its discrete actions (§4.2; habitat-lab ObjectNav)."""

    radius: float = Field(0.18, gt=0, le=1.0, description="m (habitat)")
    height: float = Field(0.88, gt=0, description="m; objects starting lower block motion")
    forward_step: float = Field(0.25, gt=0, le=2.0, description="m per FORWARD (§4.2)")
    turn_deg: float = Field(30.0, gt=0, le=180, description="deg per LEFT/RIGHT (§4.2)")


class TaskConfig(Strict):
    """ObjectNav episode definition (§4.1–4.2)."""

    max_steps: int = Field(500, ge=1, description="T_max (§4.1)")
    success_distance: float = Field(1.0, gt=0, description="m geodesic to the object (§4.1)")
    min_start_distance: float = Field(1.0, ge=0, description="m geodesic to success region")
    max_start_distance: float = Field(30.0, gt=0, description="m geodesic to success region")

    @model_validator(mode="after")
    def _range(self) -> TaskConfig:
        if self.min_start_distance >= self.max_start_distance:
            raise ValueError("min_start_distance must be below max_start_distance")
        return self


NoiseLevel = Literal["off", "default", "strong"]

_NOISE_PRESETS: dict[str, dict[str, float]] = {
    "off": dict(forward_std=0.0, drift_std=0.0, turn_std_deg=0.0, pose_xy_std=0.0,
                pose_yaw_std_deg=0.0),
    "default": dict(forward_std=0.02, drift_std=0.01, turn_std_deg=1.5, pose_xy_std=0.01,
                    pose_yaw_std_deg=0.1),
    "strong": dict(forward_std=0.05, drift_std=0.03, turn_std_deg=4.0, pose_xy_std=0.03,
                   pose_yaw_std_deg=0.3),
}


class NoiseConfig(Strict):
    """Actuation and pose-sensor noise, Gaussian per step.

    ``preset`` (off / default / strong) fills every field not given explicitly. Actuation
    defaults are of the order of habitat's LoCoBot model: a 0.25 m step lands with 2 cm std
    along and 1 cm across the heading, a 30° turn with 1.5° std. The pose sensor reports each
    true motion with 1 cm (x, y) and 0.1° (yaw) std, so dead reckoning drifts as derived in
    :func:`common.world.noise.predicted_position_errors`: heading errors dominate (each rotates
    the rest of the path): a 500-step random walk (60 % forward) drifts ≈ 0.45 m RMS at the
    default and ≈ 1.4 m at ``strong`` (3 cm / 0.3° per step).
    """

    preset: NoiseLevel = "default"
    forward_std: float = Field(0.02, ge=0, description="m along heading per FORWARD")
    drift_std: float = Field(0.01, ge=0, description="m across heading per FORWARD")
    turn_std_deg: float = Field(1.5, ge=0, description="deg per action (turns and forward)")
    pose_xy_std: float = Field(0.01, ge=0, description="m per step of the odometry reading")
    pose_yaw_std_deg: float = Field(0.1, ge=0, description="deg per step of the odometry")

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict):
            preset = data.get("preset", "default")
            if preset in _NOISE_PRESETS:
                return {**_NOISE_PRESETS[preset], **data}
        return data


_DETECTOR_PRESETS: dict[str, dict[str, Any]] = {
    "off": dict(enabled=False),
    "default": dict(enabled=True),
    "strong": dict(enabled=True, max_recall=0.85, area50_px=600.0, distance_scale_m=5.0,
                   confusion_prob=0.15, false_positives_per_frame=0.3),
}


class DetectorConfig(Strict):
    """Simulated instance-segmentation detector standing in for Mask R-CNN (§4.1).

    An instance with ``A`` visible pixels at median depth ``d`` is detected with probability
    ``max_recall * sigmoid((log2 A - log2 area50_px) / area_softness_log2) * exp(-d /
    distance_scale_m)``; a detection takes a similar class with ``confusion_prob``; Poisson(
    ``false_positives_per_frame``) blobs of a random class appear on other surfaces; each has a
    confidence, and consumers keep pixels above ``confidence_threshold`` (0.9, §4.1).
    ``enabled=False`` is a perfect detector (every visible instance, confidence 1).
    """

    preset: NoiseLevel = "default"
    enabled: bool = True
    max_recall: float = Field(0.95, ge=0, le=1)
    area50_px: float = Field(300.0, gt=0, description="visible px at which recall halves")
    area_softness_log2: float = Field(1.0, gt=0)
    distance_scale_m: float = Field(8.0, gt=0)
    confusion_prob: float = Field(0.08, ge=0, le=1)
    false_positives_per_frame: float = Field(0.1, ge=0)
    tp_confidence_mean: float = Field(0.95, ge=0, le=1)
    tp_confidence_std: float = Field(0.04, ge=0)
    confused_confidence_mean: float = Field(0.85, ge=0, le=1)
    fp_confidence_mean: float = Field(0.75, ge=0, le=1)
    other_confidence_std: float = Field(0.1, ge=0)
    mask_erode_px: int = Field(1, ge=0, le=10, description="mask boundary imprecision")
    confidence_threshold: float = Field(0.9, ge=0, le=1, description="§4.1")
    # Share of the detection latent's variance that is per instance and persists over an
    # episode (common/world/detector.py): 0 = independent frames, 1 = the same outcome every
    # frame at a given mean recall. 0.5 (our choice): real detectors miss the same atypical or
    # occluded instance over many frames, yet viewpoint changes still matter.
    difficulty_correlation: float = Field(0.5, ge=0, le=1, description="per-instance persistence")
    # False-positive blob size (px at 640x480): from a few-cm patch up to about a 50x60 px
    # region, the range of spurious Mask R-CNN masks on walls and clutter (our choice).
    fp_min_area_px: float = Field(150.0, gt=0, description="smallest false-positive blob")
    fp_max_area_px: float = Field(3000.0, gt=0, description="largest false-positive blob")

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict):
            preset = data.get("preset", "default")
            if preset in _DETECTOR_PRESETS:
                return {**_DETECTOR_PRESETS[preset], **data}
        return data

    @model_validator(mode="after")
    def _fp_area_range(self) -> DetectorConfig:
        if self.fp_min_area_px > self.fp_max_area_px:
            raise ValueError("fp_min_area_px must not exceed fp_max_area_px")
        return self


class EnvRewardConfig(Strict):
    """The environment's own reward: the privileged terms of Eq. (10).

    ``r = distance_coef · (D_{t-1} − D_t) − time_penalty (+ success_reward on a successful
    STOP)`` with ``D_t`` the geodesic distance to the success region. The map-derived terms of
    Eq. (10) (coverage, room reward of Eq. 9) are added by the agent side, which owns the map.
    """

    distance_coef: float = Field(0.1, ge=0, description="λ_dist (§4.2, Eq. 10)")
    time_penalty: float = Field(0.01, ge=0, description="λ_time (§4.2, Eq. 10)")
    success_reward: float = Field(2.5, ge=0, description="habitat-lab ObjectNav success reward")


class EnvConfig(Strict):
    """The ObjectNav gymnasium environment ``SSAG/ObjectNav-v0``."""

    reward: EnvRewardConfig = EnvRewardConfig()
    sensor: SensorConfig = SensorConfig()
    agent: AgentConfig = AgentConfig()
    task: TaskConfig = TaskConfig()
    noise: NoiseConfig = NoiseConfig()
    detector: DetectorConfig = DetectorConfig()
    render_rgb: bool = True


# --------------------------------------------------------------------------------------------
# Perception: semantic map (§3.1), room segmentation (§3.2.1), room graph (§3.2.2–3.2.3)
# --------------------------------------------------------------------------------------------


class MappingConfig(Strict):
    """The multi-channel semantic map built online from RGB-D and the estimated pose (§3.1).

    Channel layout is fixed in :mod:`common.mapping.channels`. Heights follow SemExp
    (NOTES.md): obstacle = points between ``obstacle_min_height`` and camera height + margin,
    explored = any projected point within ``vision_range``.
    """

    map_size_cells: int = Field(480, ge=32, le=4096, description="480 cells = 24 m (§4.1)")
    resolution: float = Field(0.05, gt=0, le=0.5, description="m per cell (§4.1)")
    vision_range: float = Field(5.0, gt=0, description="m; SemExp's 100 cells")
    obstacle_min_height: float = Field(0.25, ge=0, description="m (SemExp: 25 cm)")
    obstacle_height_margin: float = Field(0.01, ge=0, description="m above the camera")
    frame_downscale: int = Field(1, ge=1, le=16, description="SemExp: 4 (640×480 → 160×120)")
    confidence_threshold: float = Field(0.9, ge=0, le=1, description="§4.1")
    semantic_min_height: float = Field(0.0, ge=0, description="m; lowest semantic point kept")
    # Radius of the CURRENT_LOCATION / PAST_LOCATIONS disk: the agent's body, habitat's
    # 0.18 m (= AgentConfig.radius; the map is built without the env config, so it is repeated).
    location_radius: float = Field(0.18, gt=0, le=2.0, description="m, agent marker disk")
    # Largest odometry translation (|dx| or |dy|) one step can produce: 4 × the 0.25 m FORWARD
    # step; a real step, even at the "strong" noise preset (σ ≈ 0.06 m all told), stays below
    # 0.5 m, so a bigger reading is a pose jump (corrupt reading) and is refused.
    max_odometry_step: float = Field(1.0, gt=0, description="m per step, |dx| and |dy|")
    # Largest |dyaw| per step: a 30° turn plus noise never comes near 90° (the brief's π/2).
    max_odometry_turn_deg: float = Field(90.0, gt=0, le=180, description="deg per step")
    # Mark the floor between two floor points of consecutive sampled rows of one image column
    # as explored (they lie on one ray plane through the camera, so the floor between them is
    # seen). Our addition to SemExp's recipe: it closes the gaps that sparse far floor rows
    # leave (≈ 4 cells at 4 m with frame_downscale 4), so both scales give the same explored
    # area; False = SemExp literally (only cells holding a point).
    fill_floor_gaps: bool = Field(True, description="close gaps between far floor rows")


SegmentationMode = Literal["paper", "iterative", "adaptive"]


class SegmentationConfig(Strict):
    """Online morphological room segmentation (§3.2.1).

    ``paper``: one erosion by a disk of radius ``door_width / 2`` as §3.2.1 reads literally.
    ``iterative``: Bormann et al.'s morphological idea (erode step by step, keep each region
    once its area falls in ``[min_room_area, max_room_area]``).
    ``adaptive`` (ours, ``common/ssag/segmentation_adaptive.py``): doorways of every width found
    on the component tree of the distance map, furniture ignored; uses the ``opening_*``,
    ``furniture_*`` and ``wall_gap`` fields instead of ``door_width`` / ``max_*``.
    """

    mode: SegmentationMode = "paper"
    door_width: float = Field(0.9, gt=0, description="m, doorway prior (§3.2.1)")
    closing_size: int = Field(3, ge=1, description="cells, 3×3 closing element K_c (§3.2.1)")
    min_room_area: float = Field(1.0, gt=0, description="m², S_r: A_min = S_r/δ² (§3.2.1)")
    max_room_area: float = Field(47.0, gt=0, description="m², iterative mode upper limit")
    max_erosion: float = Field(1.5, gt=0, description="m, iterative mode's deepest erosion")
    match_min_iou: float = Field(0.2, ge=0, le=1, description="online identity matching")
    # RoomTracker: a previous room also matches a new region that holds at least this share of
    # it (a room that grows as it is explored has a small IoU with its earlier self).
    match_min_containment: float = Field(0.5, gt=0, le=1, description="share of the old room")
    # adaptive mode. A narrowing of half-width s between two spaces of inscribed radius p is a
    # doorway when s <= opening_ratio * p on both sides (each side at least 25 % wider than the
    # opening: rooms are, corridor wiggles and junction bulges are not) ...
    opening_ratio: float = Field(0.8, gt=0, lt=1, description="max opening / room width")
    # ... and the part of each side wider than the opening covers at least
    # opening_extent * (opening width)² (a room extends beyond its door; a bulge does not).
    opening_extent: float = Field(0.25, ge=0, description="core area / opening width²")
    # Obstacle blobs (8-connected, after bridging gaps <= wall_gap) no longer than this and not
    # elongated are furniture (beds ~2 m, sofas, tables, chairs) and ignored when looking for
    # doorways; walls are longer or thin (side² >= furniture_max_elongation * area).
    furniture_max_extent: float = Field(2.5, ge=0, description="m; 0 disables")
    furniture_max_elongation: float = Field(6.0, ge=1, description="side² / area of furniture")
    wall_gap: float = Field(0.1, ge=0, description="m; wall fragments this close are one wall")
    # Door lines (adaptive step 2b): a gap of at most door_line_max_width between obstacles on
    # one row/column, filled by a closing and no thicker than a wall (door_line_max_thickness),
    # is closed like the door lines of Bormann et al.'s ground truth (open-front cubicles).
    door_line_max_width: float = Field(2.0, ge=0, description="m, §3.2.1 doorways; 0 disables")
    door_line_max_thickness: float = Field(0.3, gt=0, description="m, thickest wall bridged")


PriorEvidence = Literal["eq1", "saturating"]


class GraphConfig(Strict):
    """Room node (31-d, §3.2.2) and edge (8-d, §3.2.3) features (``common/ssag/``)."""

    frontier_kernel: int = Field(3, ge=3, description="cells, K of Eq. (4)")
    adjacency_radius: int = Field(1, ge=1, description="cells, disk K of §3.2.3")
    area_norm: float = Field(50.0, gt=0, description="m², normalised area = area / area_norm")
    distance_norm: float = Field(24.0, gt=0, description="m, distances / map size (§4.1)")
    door_width_norm: float = Field(2.0, gt=0, description="m, door width / door_width_norm")
    contact_norm: float = Field(40.0, gt=0, description="cells, contact size / contact_norm")
    # About the perimeter of a square of area_norm (4·√50 = 28.3 m), rounded up; our choice.
    perimeter_norm: float = Field(30.0, gt=0, description="m, perimeter / perimeter_norm")
    # Unknown cells this close to a room (geodesically, through non-obstacle unknown space)
    # count as the room's unexplored part in Eq. (2)-(4). Our choice: 1 m covers an unseen strip
    # or corner of the room, and stays well short of a room's width (3-4 m), so unknown space
    # is not handed to a room across a whole unseen neighbour.
    extent_distance: float = Field(1.0, ge=0, description="m, room extent into unknown space")
    # W_k of Eq. (5): "eq1" = S^k of Eq. (1) literally (a mean: nearly uniform softmax);
    # "saturating" = 1 - exp(-mass_k / typical footprint_k) (common/ssag/node_features.py).
    prior_evidence: PriorEvidence = Field("saturating", description="W_k of Eq. (5)")
    # β multiplying u of Eq. (5) before the softmax of Eq. (6); the paper's literal form is
    # prior_evidence="eq1", prior_scale=1. 5: one fully seen bed gives p(bedroom) ≈ 0.65 for a
    # bed row putting 0.8 on bedrooms (worked example in common/ssag/node_features.py).
    prior_scale: float = Field(5.0, gt=0, description="β, u ← β·u before Eq. (6)")

    @model_validator(mode="after")
    def _odd_frontier_kernel(self) -> GraphConfig:
        if self.frontier_kernel % 2 != 1:
            raise ValueError("frontier_kernel must be odd (a centred square element)")
        return self


class PerceptionConfig(Strict):
    """Everything between the sensors and the room graph."""

    mapping: MappingConfig = MappingConfig()
    segmentation: SegmentationConfig = SegmentationConfig()
    graph: GraphConfig = GraphConfig()
    # Segmentation + graph are rebuilt once per global decision: SemExp's long-term goal
    # interval of 25 env steps (NOTES.md); the map itself is updated every step.
    graph_interval: int = Field(25, ge=1, description="env steps between room-graph updates")
    # The floor under the agent is never seen (camera 0.88 m, vertical half-FOV 31°: floor
    # visible from 1.46 m ahead), so "the room the agent is in" (Eq. 9's visits) is the room
    # cell nearest to the estimated position within this radius.
    room_search_radius: float = Field(1.5, gt=0, description="m, room under the agent")
    # Our additions (common/ssag/room_space.py): enclosed unknown pockets up to this area join
    # F before segmentation (the unseen floor disk around the start is ~6.7 m²) ...
    pocket_max_area: float = Field(8.0, ge=0, description="m², unknown pockets counted as F")
    # ... and rooms grow this far into obstacle/semantic cells for the graph, so a room holds
    # its furniture (a bed is an obstacle, never in F) when Eq. (1) sums P_sem over its cells.
    footprint_reach: float = Field(1.0, ge=0, description="m, room growth into furniture")


# --------------------------------------------------------------------------------------------
# Goal selection: Product of Experts (§3.4, Eq. 11-13), goal detection and STOP
# --------------------------------------------------------------------------------------------

PoolingMode = Literal["max", "mean"]
GoalSelectionMode = Literal["argmax", "sample"]
ObjectGivenRoom = Literal["presence", "room_given_object"]
OutsideRoomValue = Literal["marginal", "eps"]


class GoalConfig(Strict):
    """Long-term goal selection and the STOP rule (``common/goals/``; rules stated there)."""

    # ε of Eq. (13) and the lower bound of every expert before the product (§3.4). The paper
    # gives no value; 1e-3 (ours): a non-frontier block weighs 1/1000 of a frontier block.
    eps: float = Field(1e-3, gt=0, lt=1, description="ε (Eq. 13, §3.4 lower bound)")
    # G of the coarse G×G goal grid of π_θ(g|s) and Eq. (11); 24 blocks over the 480-cell
    # (24 m, §4.1) map = 1 m blocks (ours; the paper does not state the grid).
    goal_grid_size: int = Field(24, ge=1, le=480, description="G, goal grid side (Eq. 11)")
    pooling: PoolingMode = Field("max", description="cells -> G×G blocks, per expert (Eq. 11)")
    # Pool the semantic heatmap over a block's room cells only (blocks without any room cell
    # take the outside value); False pools over every cell of the block.
    heatmap_rooms_only: bool = Field(True, description="semantic pooling over room cells")
    # Source of P(o_goal | room_c) in Eq. (12): "presence" = P(object present | room type)
    # of common/ssag/cooccurrence.py; "room_given_object" = the row M[o_goal, :] as §3.4 reads.
    object_given_room: ObjectGivenRoom = Field("presence", description="P(o|room_c), Eq. (12)")
    # Heatmap value of cells in no room: "marginal" = Eq. (12) with a uniform room type
    # distribution; "eps" = ε.
    outside_room: OutsideRoomValue = Field("marginal", description="Eq. (12) outside rooms")
    selection: GoalSelectionMode = Field("argmax", description="argmax or sample of Eq. (11)")
    seed: int = Field(0, ge=0, description="seed of 'sample' when no generator is passed")
    # Frontier components (8-connected) shorter than this are noise (ours: 0.25 m = 5 cells).
    frontier_min_length: float = Field(0.25, ge=0, description="m, F_frt filter (Eq. 13)")
    # Candidate goal cells keep this distance from obstacle cells (SemExp's 3-cell dilation).
    clearance: float = Field(0.15, ge=0, le=1.0, description="m, goal cells from obstacles")
    # M_geo and the goal cell only on cells connected to the agent through non-obstacle space.
    reachable_only: bool = Field(True, description="restrict F_frt to the agent's component")
    # Detection: a blob of the goal channel (8-connected cells >= threshold) of at least
    # detection_min_area becomes the goal. The map keeps only confidences > 0.9 (§4.1).
    detection_threshold: float = Field(0.9, gt=0, le=1, description="P_sem of a goal cell")
    detection_min_area: float = Field(0.025, ge=0, description="m², smallest goal blob (ours)")
    # ... and at least this share of the class's typical footprint (TYPICAL_FOOTPRINT_M2 in
    # common/ssag/node_features.py): seen at an angle a real object marks much more than
    # that, a few cells of a confused class on a neighbouring object do not (ours).
    detection_min_footprint: float = Field(0.1, ge=0, le=1,
                                           description="share of a typical footprint")
    # STOP when the Euclidean distance from the estimated position to the nearest goal-blob
    # cell centre <= success_distance (§4.1: 1 m) - stop_margin (pose drift, geodesic >= line).
    stop_margin: float = Field(0.25, ge=0, lt=1.0, description="m below the success distance")
    # Look before STOP (ours; common/agents/modular.py): once within the stop distance, face
    # the goal and STOP only if the current frame shows the goal class on at least
    # verify_min_pixels pixels (640×480; a chair 0.75 m away covers ~20,000); after
    # verify_frames frames without it the blob is rejected as a confusion / false positive.
    verify_before_stop: bool = Field(True, description="check the current frame before STOP")
    verify_min_pixels: int = Field(300, ge=1, description="goal pixels in the current frame")
    verify_frames: int = Field(2, ge=1, description="frames looked at before rejecting")
    verify_heading_deg: float = Field(20.0, gt=0, le=180, description="deg, facing the goal")
    verify_depth_slack: float = Field(1.0, ge=0, description="m beyond the blob's distance")


# --------------------------------------------------------------------------------------------
# Planning: the Fast Marching local planner (§3.4)
# --------------------------------------------------------------------------------------------


class PlanningConfig(Strict):
    """The FMM local planner that drives the agent to the long-term goal g_ltg (§3.4;
    ``common/planning``). The paper only names FMM; the rest follows SemExp's planner
    (NOTES.md): dilated obstacles plus a collision map, replanned every step on a local window.
    Distances in metres."""

    # None = AgentConfig.radius (0.18 m, habitat); SemExp dilates by a 3-cell disk (0.15 m).
    dilation_radius: float | None = Field(None, ge=0, le=1.0,
                                          description="m; obstacle dilation (§3.4, SemExp)")
    unexplored_traversable: bool = Field(True, description="plan through unexplored cells "
                                         "(optimistic, SemExp practice; §3.4)")
    # Window: bounding box of agent and goal plus this margin, at most window_max_size per side
    # (SemExp's local map: 240 cells = 12 m at 5 cm); a goal beyond it is clamped toward the agent.
    window_margin: float = Field(2.0, ge=0.25, le=20.0, description="m around agent+goal (§3.4)")
    window_max_size: float = Field(12.0, ge=1.0, le=100.0,
                                   description="m, longest window side (SemExp 240 cells, §3.4)")
    # Retry on the whole map when the goal is not reachable inside the window.
    full_map_fallback: bool = Field(True, description="replan on the full map if unreachable "
                                    "in the window (§3.4)")
    # Short-term subgoal: this far along the descending FMM field; None = forward_step (0.25 m).
    subgoal_distance: float | None = Field(None, gt=0, le=2.0,
                                           description="m along the path (§3.4, SemExp step)")
    # Turn when |heading error| exceeds this fraction of the turn angle (0.5: 15° of 30°).
    turn_threshold: float = Field(0.5, gt=0, le=1.0, description="x turn angle (§3.4)")
    # Collision map (SemExp): a blocked FORWARD marks a strip ahead of the agent centre.
    collision_near: float = Field(0.10, ge=0, le=0.5, description="m, strip start ahead (SemExp)")
    collision_far: float = Field(0.25, gt=0, le=1.0, description="m, strip end ahead (SemExp)")
    collision_width: float = Field(0.15, gt=0, le=1.0, description="m, first strip (SemExp)")
    collision_width_growth: float = Field(0.10, ge=0, le=0.5,
                                          description="m wider per consecutive collision (SemExp)")
    collision_max_width: float = Field(0.45, gt=0, le=2.0, description="m (SemExp: 7 cells)")
    # Stuck detection (the dead-end oscillation failure mode named in §4.4).
    stuck_collisions: int = Field(4, ge=1, le=50,
                                  description="blocked FORWARDs without a successful one (§4.4)")
    stuck_window_steps: int = Field(12, ge=2, le=200,
                                    description="steps over which progress is judged (§4.4)")
    stuck_min_progress: float = Field(0.25, ge=0, le=5.0,
                                      description="m of motion or of goal distance gained "
                                                  "per window, else stuck (§4.4)")
    oscillation_reversals: int = Field(3, ge=1, le=50,
                                       description="LEFT<->RIGHT reversals in the window (§4.4)")
    max_cell_revisits: int = Field(4, ge=2, le=100,
                                   description="entries into one revisit cell, else stuck (§4.4)")
    revisit_cell_size: float = Field(0.25, gt=0, le=2.0, description="m, revisit grid (§4.4)")
    # Recovery: turn to the most open heading, then drive up to this many FORWARDs.
    recovery_forward_steps: int = Field(3, ge=1, le=20, description="FORWARDs (§4.4)")
    recovery_scan_range: float = Field(1.5, gt=0, le=10.0, description="m, free-ray scan (§4.4)")
    recovery_clear_radius: float = Field(0.5, ge=0, le=5.0,
                                         description="m; collision marks cleared around an "
                                                     "enclosed agent (§4.4)")

    @model_validator(mode="after")
    def _ordered(self) -> PlanningConfig:
        if self.collision_far <= self.collision_near:
            raise ValueError("collision_far must exceed collision_near")
        if self.collision_max_width < self.collision_width:
            raise ValueError("collision_max_width must be >= collision_width")
        if self.window_max_size < 2 * self.window_margin:
            raise ValueError("window_max_size must be >= 2 * window_margin")
        return self


# --------------------------------------------------------------------------------------------
# Room-type reasoning: the edge-aware GATv2 (§3.2.4, Eq. 7-8), its data set and training
# --------------------------------------------------------------------------------------------


class ReasoningDatasetConfig(Strict):
    """Room graphs of partially explored scenes with true room types (``common/reasoning``).

    A privileged waypoint follower (true pose, true navigable grid) drives ObjectNavEnv
    episodes with the default noise; the perception stage builds the graphs the agent would
    see, and a snapshot of the graph is kept every ``snapshot_every`` graph updates."""

    episode_steps: int = Field(300, ge=1, le=100_000, description="env steps per episode "
                               "(<= T_max 500, §4.1: graphs of partial exploration)")
    snapshot_every: int = Field(1, ge=1, description="graph updates (every "
                                "PerceptionConfig.graph_interval = 25 steps) between snapshots")
    min_room_share: float = Field(0.5, gt=0, le=1, description="share of a node's cells "
                                  "over a true room needed for a label (else -1, ignored)")
    waypoint_min_distance: float = Field(2.0, ge=0, description="m, geodesic distance of a "
                                         "new random waypoint from the agent (driver)")
    waypoint_reach: float = Field(0.3, gt=0, description="m, waypoint counts as reached")
    spin_prob: float = Field(0.5, ge=0, le=1, description="P(a 360° look-around at a "
                             "reached waypoint) (driver)")
    train_episodes: int = Field(360, ge=1, description="episodes of the train split")
    val_episodes: int = Field(80, ge=1, description="episodes of the val split (reporting)")
    workers: int = Field(2, ge=1, le=64, description="spawned generator processes")


class ReasoningTrainingConfig(Strict):
    """Supervised training of the GAT on the data set (cross-entropy of p̂^gnn, Eq. 7)."""

    # epochs / dropout / weight decay chosen on held-out TRAIN-split episodes (100-119 of 120,
    # then 300-359 of 360): their loss rises after ~5-10 epochs (near-duplicate snapshots).
    epochs: int = Field(10, ge=1, le=10_000)
    batch_size: int = Field(32, ge=1, description="graphs per batch")
    lr: float = Field(3e-3, gt=0, lt=1, description="AdamW learning rate")
    weight_decay: float = Field(0.05, ge=0, lt=1, description="AdamW weight decay")
    seed: int = Field(0, ge=0, description="torch / shuffling seed")


class ReasoningConfig(Strict):
    """The room-type reasoner of §3.2.4: GATv2 message passing with residual + LayerNorm
    (Eq. 7) over the 31-d nodes (§3.2.2) and 8-d edges (§3.2.3), fused with p^h (Eq. 8)."""

    num_layers: int = Field(2, ge=1, le=16, description="L message-passing layers (§3.2.4: "
                            "L = 2 best)")
    hidden_size: int = Field(64, ge=4, le=4096, description="d of h_i^(l) (§3.2.4; "
                             "unstated in the paper)")
    heads: int = Field(4, ge=1, le=64, description="GATv2 attention heads, concatenated to d "
                       "(§3.2.4; unstated in the paper)")
    dropout: float = Field(0.3, ge=0, lt=1, description="dropout on h and attention (ours)")
    fusion_lambda: float = Field(0.6, ge=0, le=1, description="λ of Eq. (8): weight of the "
                                 "GNN term, p* = λ p̂^gnn + (1 - λ) p^h (§3.2.4: 0.6)")
    # The trained reasoner the ``ssag`` agent uses: None = the packaged one
    # (common/reasoning/data/gat_default.pt). Ablations of L and of the edge features
    # (Tables 2-4) train their own with ``python -m common.reasoning train --set ...``.
    checkpoint: str | None = Field(None, description="path of a reasoner checkpoint")
    use_edge_features: bool = Field(True, description="edge-aware attention with e_ij "
                                    "(§3.2.3; False = Table 2 'w/o Edge Features')")
    self_loops: bool = Field(False, description="add i to N(i); Eq. (7) sums over "
                             "neighbours only, h_i enters through the residual")
    dataset: ReasoningDatasetConfig = ReasoningDatasetConfig()
    training: ReasoningTrainingConfig = ReasoningTrainingConfig()

    @model_validator(mode="after")
    def _heads_divide(self) -> ReasoningConfig:
        if self.hidden_size % self.heads:
            raise ValueError(f"hidden_size ({self.hidden_size}) must be a multiple of heads "
                             f"({self.heads}): the heads are concatenated to d")
        return self


# --------------------------------------------------------------------------------------------
# Policy and learning: the §3.4 network, the Eq. (9-10) reward and PPO (§4.2)
# --------------------------------------------------------------------------------------------


class PolicyConfig(Strict):
    """The goal-oriented search policy of §3.4 (``common/policy/``): CNN stream over the map,
    GAT stream over the SSAG, goal and pose embeddings, GRU, actor over the G×G goal grid
    (G = ``GoalConfig.goal_grid_size``) and critic."""

    # Map input (ours; SemExp feeds its global policy a 240×240 global map + local map): the
    # whole 480-cell map max-pooled to map_input_size ("global view") and, with local_view, an
    # agent-centred local_crop-cell window max-pooled to the same size ("local view").
    map_input_size: int = Field(120, ge=8, le=1024, description="cells per side of each CNN "
                                "view (ours: 480 -> 120 = 20 cm cells)")
    local_view: bool = Field(True, description="add the agent-centred local view (SemExp)")
    local_crop: int = Field(240, ge=8, le=4096, description="cells of the local window "
                            "(SemExp's 240-cell = 12 m local map)")
    cnn_channels: tuple[int, ...] = Field((32, 64, 128, 64, 32), min_length=1, max_length=8,
                                          description="conv widths (SemExp global policy)")
    hidden_size: int = Field(256, ge=8, le=4096, description="GRU hidden size (§4.2: 256)")
    cnn_features: int = Field(256, ge=8, le=4096, description="CNN stream output (ours)")
    goal_embedding: int = Field(32, ge=1, le=1024, description="goal category embedding (ours)")
    pose_embedding: int = Field(32, ge=1, le=1024, description="pose embedding (ours)")
    use_graph_stream: bool = Field(True, description="GAT stream over the SSAG (§3.4); False = "
                                   "the 'semexp'-style baseline without it")
    use_poe: bool = Field(True, description="refine π_θ by the PoE of Eq. (11); False = "
                                            "Table 2 'w/o PoE' (π_θ's cell directly)")
    mask_unselectable: bool = Field(True, description="give 0 probability to goal blocks "
                                    "without a reachable traversable cell (either mode)")
    checkpoint: str | None = Field(None, min_length=1, description="policy checkpoint file "
                                   "(save_policy) to load; None = fresh weights (§4.2)")

    @model_validator(mode="after")
    def _crop(self) -> PolicyConfig:
        if self.local_crop < self.map_input_size:
            raise ValueError(f"local_crop ({self.local_crop}) must be >= map_input_size "
                             f"({self.map_input_size}): the crop is max-pooled down to it")
        return self


class RewardConfig(Strict):
    """The composite reward of Eq. (10), ``r = r_dist + r_cov + r_room + r_time`` (§3.3), with
    the coefficients of §4.2, summed over the env steps of one global decision."""

    distance_coef: float = Field(0.1, ge=0, description="λ_dist of r_dist = λ(D_{t-1} − D_t) "
                                 "(Eq. 10, §4.2: 0.1)")
    coverage_coef: float = Field(0.02, ge=0, description="λ_cov per m² of newly explored area "
                                 "(Eq. 10, §4.2: 0.02)")
    room_coef: float = Field(0.5, ge=0, description="λ_room of Eq. (9) (§4.2: 0.5)")
    time_penalty: float = Field(0.01, ge=0, description="λ_time, r_time = −λ_time per env step "
                                "(Eq. 10, §4.2: 0.01)")
    use_room_reward: bool = Field(True, description="r_room of Eq. (9); False = Table 2 "
                                  "'w/o Room Reward'")
    room_semantic: bool = Field(True, description="Eq. (9) m_goal·p* scaling; False = a flat "
                                "λ_room per first visit (ours, for a missing M)")
    success_reward: float = Field(0.0, ge=0, description="bonus on a successful STOP (Eq. 10 "
                                  "has none; habitat-lab ObjectNav uses 2.5)")


class PPOConfig(Strict):
    """PPO of §4.2 (cleanrl's recurrent PPO layout: envs are sequences, minibatches over
    envs), with the room-type cross-entropy of the reasoner as an auxiliary loss."""

    lr: float = Field(2.5e-5, gt=0, lt=1, description="Adam learning rate (§4.2: 2.5e-5)")
    adam_eps: float = Field(1e-5, gt=0, description="Adam ε (cleanrl)")
    gamma: float = Field(0.99, ge=0, le=1, description="discount per global step (§4.2: 0.99)")
    gae_lambda: float = Field(0.95, ge=0, le=1, description="GAE λ (ours: the usual 0.95)")
    clip_coef: float = Field(0.2, gt=0, lt=1, description="PPO clip ε (§4.2: 0.2)")
    clip_value: bool = Field(True, description="clip the value loss too (cleanrl)")
    epochs: int = Field(4, ge=1, le=1000, description="epochs per update (§4.2: 4)")
    num_minibatches: int = Field(2, ge=1, le=4096, description="minibatches per epoch "
                                 "(over envs; must divide the env count)")
    entropy_coef: float = Field(1e-4, ge=0, description="entropy bonus (§4.2: 1e-4)")
    value_coef: float = Field(0.5, ge=0, description="value loss weight (ours: cleanrl 0.5)")
    aux_coef: float = Field(0.1, ge=0, description="room-type cross-entropy weight (ours)")
    max_grad_norm: float = Field(0.5, gt=0, description="global grad-norm clip (cleanrl 0.5)")
    normalize_advantages: bool = Field(True, description="per-minibatch advantage norm.")
    target_kl: float | None = Field(None, gt=0, description="stop the epochs early above "
                                    "this approx. KL (None: never)")


# --------------------------------------------------------------------------------------------
# Transport: Zenoh sessions and messages of the actor/learner/evaluator services (§4.2)
# --------------------------------------------------------------------------------------------


class TransportConfig(Strict):
    """Zenoh session and message limits (``common/transport``). The paper (§4.2) trains with
    PPO but says nothing of distribution; the defaults follow NOTES.md (Zenoh traps found on
    this machine; Sample Factory's ``max_policy_lag``)."""

    run_id: str = Field("local", min_length=1, max_length=128, pattern=r"^[^/*$#?]+$",
                        description="namespace of every key: ssag/<run_id>/... (ours)")
    mode: Literal["peer", "client", "router"] = Field(
        "peer", description="Zenoh mode; multi-machine: actors/evaluator 'client' to routers "
        "(NOTES.md: peers do not route for other peers)")
    listen: tuple[str, ...] = Field(("tcp/127.0.0.1:0",), description="listen endpoints; "
                                    "loopback, OS-chosen port by default (NOTES.md: a peer "
                                    "listens on all interfaces unless told); a hub sets a port")
    connect: tuple[str, ...] = Field((), description="endpoints to connect to (a hub peer or "
                                     "routers, e.g. 'tcp/10.0.0.1:7447')")
    multicast_scouting: bool = Field(False, description="UDP multicast discovery (NOTES.md: "
                                     "off for local runs and tests)")
    gossip_scouting: bool = Field(True, description="learn other peers' locators through "
                                  "connected ones (Zenoh default), so peers of one hub mesh")
    adminspace: bool = Field(True, description="read-only Zenoh admin space; lets "
                             "TransportSession.locators() report a port-0 listener's port")
    lease_s: float = Field(10.0, ge=0.5, le=600.0, description="s without traffic before a "
                           "peer (and its liveliness tokens) is declared gone (Zenoh default "
                           "10 s; NOTES.md)")
    max_message_bytes: int = Field(64 * 2**20, ge=1024, le=2**30, description="largest "
                                   "encoded message accepted or sent (ours; Zenoh's own link "
                                   "limit is 1 GiB)")
    max_policy_lag: int = Field(2, ge=0, le=1_000_000, description="learner drops chunks "
                                "more than this many policy versions old (NOTES.md: Sample "
                                "Factory max_policy_lag; ours)")
    query_timeout_s: float = Field(5.0, gt=0, le=600.0, description="s a get() waits for "
                                   "replies (ours)")

    @model_validator(mode="after")
    def _endpoints(self) -> TransportConfig:
        for name in ("listen", "connect"):
            for ep in getattr(self, name):
                if "/" not in ep or ep.startswith("/") or ep.endswith("/"):
                    raise ValueError(f"{name}: endpoint {ep!r} is not of the form "
                                     "'<protocol>/<address>' (e.g. 'tcp/127.0.0.1:7447')")
        if self.mode == "client" and not self.connect:
            raise ValueError("mode 'client' needs at least one connect endpoint (a router)")
        return self


class ServicesConfig(Strict):
    """The actor / learner services (``services/``) around PPO (§4.2): rollout geometry and
    checkpoints. A PPO batch is ``batch_chunks`` chunks of ``chunk_length`` global decisions
    (cleanrl's T × B rollout; ``ppo.num_minibatches`` must divide ``batch_chunks``)."""

    envs_per_actor: int = Field(1, ge=1, le=64, description="environments per actor process "
                                "(ours)")
    chunk_length: int = Field(8, ge=1, le=4096, description="global decisions per trajectory "
                              "chunk = PPO rollout length T (ours; §4.2 gives none)")
    batch_chunks: int = Field(4, ge=1, le=4096, description="chunks per PPO update = rollout "
                              "columns B (ours)")
    checkpoint_every: int = Field(5, ge=1, description="PPO updates between checkpoints")
    keep_checkpoints: int = Field(3, ge=1, description="newest checkpoint files kept")
    runs_dir: Path = Field(Path("runs"), description="run folders: <runs_dir>/<run_id>/")
    label_rooms: bool = Field(True, description="the actor labels graph nodes with their true "
                              "room type for the auxiliary loss (privileged, training only)")
    inbox_limit: int = Field(256, ge=1, description="chunks waiting at the learner before the "
                             "oldest are dropped (ours)")
    weights_timeout_s: float = Field(10.0, gt=0, le=600.0, description="s an actor waits for "
                                     "the learner's weights at start (late joiner)")


# --------------------------------------------------------------------------------------------
# Root
# --------------------------------------------------------------------------------------------


class SSAGConfig(Strict):
    """Root configuration: one field per stage."""

    world: WorldConfig = WorldConfig()
    env: EnvConfig = EnvConfig()
    perception: PerceptionConfig = PerceptionConfig()
    goals: GoalConfig = GoalConfig()
    planning: PlanningConfig = PlanningConfig()
    reasoning: ReasoningConfig = ReasoningConfig()
    policy: PolicyConfig = PolicyConfig()
    reward: RewardConfig = RewardConfig()
    ppo: PPOConfig = PPOConfig()
    transport: TransportConfig = TransportConfig()
    services: ServicesConfig = ServicesConfig()
    seed: int = Field(0, ge=0)


def _format_validation_error(err: ValidationError) -> str:
    parts = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<root>"
        parts.append(f"{loc}: {e['msg']} (got {e.get('input')!r})")
    return "invalid configuration: " + "; ".join(parts)


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _set_dotted(tree: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node = tree
    for k in keys[:-1]:
        child = node.setdefault(k, {})
        if not isinstance(child, dict):
            raise ConfigError(f"override {dotted!r}: {k!r} is a value, not a section")
        node = child
    node[keys[-1]] = value


def read_config_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a JSON (``.json``) or TOML (``.toml``) config file into a plain dict."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"cannot read config file {p}: {e.strerror}") from e
    try:
        if p.suffix.lower() == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        elif p.suffix.lower() == ".json":
            data = json.loads(raw.decode("utf-8"))
        else:
            raise ConfigError(f"config file {p}: unknown format {p.suffix!r} (use .json or .toml)")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"config file {p} is not valid {p.suffix[1:].upper()}: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"config file {p}: top level must be a table/object")
    return data


def load_config(
    path: str | os.PathLike[str] | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    base: dict[str, Any] | None = None,
) -> SSAGConfig:
    """Build the configuration from defaults, an optional file and ``key=value`` overrides.

    Raises :class:`ConfigError` naming the field on any invalid value.
    """
    tree: dict[str, Any] = dict(base or {})
    if path is not None:
        tree = _deep_merge(tree, read_config_file(path))
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form dotted.key=value")
        key, value = item.split("=", 1)
        _set_dotted(tree, key.strip(), _parse_value(value.strip()))
    try:
        return SSAGConfig.model_validate(tree)
    except ValidationError as e:
        raise ConfigError(_format_validation_error(e)) from None


def _deep_merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out
