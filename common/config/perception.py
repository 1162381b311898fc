"""Perception: semantic map (§3.1), room segmentation (§3.2.1), room graph (§3.2.2–3.2.3)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from common.config.base import Strict

# --------------------------------------------------------------------------------------------
# Perception: semantic map (§3.1), room segmentation (§3.2.1), room graph (§3.2.2–3.2.3)
# --------------------------------------------------------------------------------------------


class MappingConfig(Strict):
    """The multi-channel semantic map built online from RGB-D and the estimated pose (§3.1).

    Channel layout is fixed in :mod:`common.mapping.channels`. Heights follow SemExp
    (NOTES.md): obstacle = points between ``obstacle_min_height`` and camera height + margin,
    explored = projected points within ``vision_range`` up to the band's top (ours; SemExp's
    any point, the ceiling included, is ``explored_high_points=True``).
    """

    map_size_cells: int = Field(480, ge=32, le=4096, description="480 cells = 24 m (§4.1)")
    resolution: float = Field(0.05, gt=0, le=0.5, description="m per cell (§4.1)")
    vision_range: float = Field(5.0, gt=0, description="m; SemExp's 100 cells")
    obstacle_min_height: float = Field(0.25, ge=0, description="m (SemExp: 25 cm)")
    obstacle_height_margin: float = Field(0.01, ge=0, description="m above the camera")
    # Every pixel by measurement (README, issue 12): SemExp's 4 makes the map update 2.18 →
    # 0.25 ms but costs SPL on val_std (ssag −0.022, ssag-ppo −0.029 [−0.058, −0.003]).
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
    # SemExp marks a cell explored from any point projected into it, the ceiling included
    # (its ``all_height_proj``; True here). A point above the agent says nothing about the
    # floor below it: the ceiling above a wardrobe or a bathtub and the top of a wall behind
    # furniture make those cells explored and obstacle-free, so 20 % of frontier cells lie
    # inside furniture and walls (bench frontiers). False (ours, the default): only points up
    # to the obstacle band's top (camera height + margin) mark EXPLORED; 99.5 % of frontier
    # cells are then real, the heuristic agents' SPL is unchanged and the warm start learns
    # more (README, "Are the map's frontiers real?").
    explored_high_points: bool = Field(False, description="SemExp (True): points above the "
                                       "agent mark EXPLORED too")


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
    # Ours, every mode (common/ssag/segmentation_frame.py): segment only F's bounding box plus
    # a margin wider than every neighbourhood used (exact: same labels, time ∝ the box).
    crop_to_free: bool = Field(True, description="segment F's bounding box only (exact)")
    # Ours, every mode: turn F square to its dominant wall direction (mod 90°) before
    # segmenting, and the labels back. An online map is in the start pose's frame, at any
    # angle to the walls, and adaptive's door lines (step 2b) are axis-aligned. Off = §3.2.1.
    align_to_walls: bool = Field(False, description="rotate F to its walls first")
    # ... only when the walls are at least this far from the grid axes (smaller turns cost
    # resampling and gain nothing).
    align_min_angle_deg: float = Field(3.0, ge=0, le=45, description="deg, smallest turn")
    # Ours (common/ssag/room_space.py): obstacle cells holding a detected object count as free
    # space for segmentation (furniture is never a wall; against a wall it narrows a room like
    # a doorway). Off = §3.2.1's F = traversable ∩ explored.
    furniture_is_free: bool = Field(False, description="detected objects are not walls")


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


