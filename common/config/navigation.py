"""Goal selection (§3.4, Eq. 11–13) and the Fast Marching local planner."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from common.config.base import Strict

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
    # "mean" (ours; the paper does not say) by measurement (README, "Mean pooling of the
    # experts"): ssag SPL, paired over val_std + val_long, +0.036 [+0.013, +0.059] against
    # "max" (chosen on val_long, confirmed on val_std: +0.036 [+0.011, +0.062]). The policy
    # agents take theirs from PolicyConfig.expert_pooling (max: as they were trained).
    pooling: PoolingMode = Field("mean", description="cells -> G×G blocks, per expert (Eq. 11)")
    # Pool the semantic heatmap over a block's room cells only (blocks without any room cell
    # take the outside value); False pools over every cell of the block.
    heatmap_rooms_only: bool = Field(True, description="semantic pooling over room cells")
    # Source of P(o_goal | room_c) in Eq. (12): "presence" = P(object present | room type)
    # of common/ssag/cooccurrence.py; "room_given_object" = the row M[o_goal, :] as §3.4 reads.
    object_given_room: ObjectGivenRoom = Field("presence", description="P(o|room_c), Eq. (12)")
    # Heatmap value of cells in no room: "marginal" = Eq. (12) with a uniform room type
    # distribution; "eps" = ε.
    outside_room: OutsideRoomValue = Field("marginal", description="Eq. (12) outside rooms")
    # False leaves the semantic expert out of Eq. (11) (an ablation, ours: the PoE of the
    # geometric and policy experts only, what the room graph adds is then nothing).
    use_semantic_expert: bool = Field(True, description="P(o_goal | R_g) in Eq. (11)")
    # A floor under the semantic expert (ours, not the paper's): every cell's P(o_goal | R_g)
    # is at least κ · mean_c P(o_goal | room_c), the value of a room of unknown type. A
    # frontier of a room unlikely to hold the goal (a corridor, a kitchen for a bed) may still
    # lead out of it into unseen rooms; Eq. (12) read literally weighs it down to ε against
    # one of the goal's room type. 0 = off = the paper's Eq. (12), the default by measurement
    # (val_long, paired against 0: κ = 1 ssag ΔSPL -0.012 [-0.045, +0.020], ssag-prior +0.004).
    semantic_floor: float = Field(0.0, ge=0, le=1.0,
                                  description="κ, floor of Eq. (12) in units of the marginal")
    # M_geo weighing each frontier cell by the share of unknown cells within this distance
    # (a square; ours, not the paper's Eq. 13, which gives every frontier cell 1): blocks whose
    # frontier faces open unknown space win over blocks beside a speck of it. m; 0 = off, the
    # default by measurement (ssag, paired against 0: val_long 0.5 / 1 / 2 m ΔSPL -0.009 /
    # +0.014 / -0.004, intervals ±0.03-0.04; val_std, held out, 1 m -0.009 [-0.027, +0.008]).
    frontier_gain_radius: float = Field(0.0, ge=0, le=5.0,
                                        description="m, unknown-area weight of M_geo (0 = off)")
    # Spread each room's Eq. (12) value this far beyond the room's cells (ours; the largest
    # value within the distance wins): the frontier that leads into a room seen only through
    # its doorway lies outside it, in the corridor or room it was seen from, and would carry
    # that room's value instead. m; 0 = off (the paper's Eq. 12 on the room cells), the default
    # by measurement (val_long2 200, paired, 1.0 m against 0: ssag SPL -0.019 [-0.040, 0.000],
    # ssag-prior -0.020 [-0.038, -0.003], oracle-graph -0.015 [-0.042, +0.014]).
    heat_spread: float = Field(0.0, ge=0, le=5.0, description="m; room values reach this "
                               "far beyond the room (0 = off)")
    selection: GoalSelectionMode = Field("argmax", description="argmax or sample of Eq. (11)")
    # Candidate goal cells (and the frontier of M_geo) closer than this to the agent are left
    # out (ours; the frontier baseline's frontier_min_distance plays the same part). With 0 the
    # argmax block is often the agent's own and its goal is "reached" the next step (240 of 403
    # selections on 12 val_std episodes), retiring frontier the agent never explored. Default
    # 0 by measurement: 1.0 m gives ΔSPL +0.004 [-0.032, +0.037], ΔSR -0.02 (ssag, first 100
    # of val_std, paired against 0).
    goal_min_distance: float = Field(0.0, ge=0, le=10.0,
                                     description="m; no long-term goal nearer the agent")
    # A fourth expert in the product of Eq. (11) (ours, not the paper's): exp(-d/λ) of the
    # geodesic distance d from the agent to the block's nearest candidate cell, so that
    # between equally promising blocks the near one wins (`bench phases`: with the paper's
    # three experts the PoE agents explore worse than the nearest frontier until a goal room is
    # seen). λ in m; 0 = off, the paper's Eq. (11), the default by measurement (ssag, first 100
    # of val_std, paired against λ = 0: λ = 3 ΔSPL +0.001 [-0.037, +0.039], λ = 1 -0.034
    # [-0.071, +0.003]).
    distance_scale: float = Field(0.0, ge=0, le=100.0,
                                  description="m, λ of the distance expert (0 = off)")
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
    # 0.15 measured (val_std 300, paired): ssag SPL +0.003 [-0.015, +0.020], wrong stops 13 -> 16.
    stop_margin: float = Field(0.25, ge=0, lt=1.0, description="m below the success distance")
    # The planner's target once a goal is on the map (ours): False = the goal cells (SemExp);
    # True = every cell within the stop distance of them, less one cell for the pose's offset
    # from its cell centre (common.goals.detection.stop_region), so a goal seen on or behind
    # furniture is approached from the near side instead of around the furniture. Measured,
    # all of val_std paired against False: SPL ssag +0.027 [+0.010, +0.047], ssag-ppo +0.027
    # [+0.012, +0.042], frontier +0.023 [+0.008, +0.040] (README, "The STOP region").
    approach_stop_region: bool = Field(True, description="plan to the STOP region, not the "
                                       "goal cells")
    # Look before STOP (ours; common/agents/modular.py): once within the stop distance, face
    # the goal and STOP only if the current frame shows the goal class on at least
    # verify_min_pixels pixels (640×480; a chair 0.75 m away covers ~20,000) in
    # verify_min_passes of up to verify_frames frames facing the goal (the agent turns away and
    # back between them for a fresh detection); else the blob is rejected (confusion / false
    # positive).
    verify_before_stop: bool = Field(True, description="check the current frame before STOP")
    verify_min_pixels: int = Field(300, ge=1, description="goal pixels in the current frame")
    # Measured on val (50 episodes, ssag, noise on): frames/passes 2/1 SR 0.90 SPL 0.435, 2
    # wrong stops; 3/2: 0.88, 0.420, 0; 1/1: 0.90, 0.403, 2 (differences within the CIs).
    verify_frames: int = Field(2, ge=1, description="facing frames voting on the goal")
    verify_min_passes: int = Field(1, ge=1, description="frames that must show the goal")
    # 35 measured (ssag, paired): val_std SPL +0.003 [-0.005, +0.011], val_long -0.009.
    verify_heading_deg: float = Field(20.0, gt=0, le=180, description="deg, facing the goal")
    verify_depth_slack: float = Field(1.0, ge=0, description="m beyond the blob's distance")
    # Rejected goal blobs are forgotten this many steps after the last rejection (ours), so a
    # true goal that failed one look before STOP can be checked again. Default 0 (final) by
    # measurement, ssag on val_std paired against 0: 60 steps gives ΔSR +0.020 [0.000, +0.050]
    # on the first 100 episodes (chosen there), -0.010 [-0.030, 0.000] on the next 100;
    # ΔSPL +0.002 [-0.001, +0.006] over the 200.
    reject_expiry_steps: int = Field(0, ge=0, description="steps; 0 = rejections are final")
    # The steps spent verifying one blob are bounded by 2·verify_frames (turn away and back per
    # frame) + this slack for facing it first: a blob the agent cannot face (the pose estimate
    # moves while turning) is rejected like one it cannot see (ours).
    verify_turn_slack: int = Field(6, ge=0, description="steps beyond 2·verify_frames per blob")
    # Long-term goals of the modular agents (common/agents/modular.py; ours, SemExp-like).
    ltg_reached: float = Field(0.5, gt=0, description="m; a long-term goal this close is "
                               "reached (a new one is chosen)")
    random_radius: float = Field(8.0, gt=0, description="m; radius of the random baseline's "
                                 "goals around the agent")
    frontier_min_distance: float = Field(1.0, ge=0, description="m; the frontier baseline "
                                         "ignores frontier cells closer than this")
    # Around a long-term goal that was reached (or found unreachable) the frontier is retired
    # for the rest of the episode, so the agent does not oscillate between frontiers that the
    # camera cannot clear (unknown cells under furniture, behind door frames). 1 m (ours) by
    # measurement (ssag, val_long2 200, paired against 1 m: 0.5 m SPL -0.028 [-0.056, -0.003],
    # 1.5 m -0.024 [-0.052, +0.002]).
    retire_radius: float = Field(1.0, ge=0, description="m; frontier retired around a goal "
                                 "reached or unreachable")
    # How goal selection retires those cells (ours). True: it counts them as explored, so an
    # unknown part of the disk puts a frontier on the disk's rim, in unknown space (on a
    # mid-episode map 93 % of the frontier cells were such rims; M_geo then sends the agent
    # past the real frontier). False: they only leave F_frt, which keeps every frontier cell
    # on the map's real frontier. True by measurement (val_long2, paired against False:
    # ssag SPL +0.020 [-0.009, +0.050], ssag-prior +0.034 [+0.004, +0.063], oracle-graph
    # +0.018, frontier -0.018 [-0.053, +0.015]; README, "Retired frontier: rims in unknown
    # space").
    retired_are_explored: bool = Field(True, description="retired cells count as explored "
                                       "(their rims become frontier)")
    # Look around at the start (ours; common/agents/modular.py): the first look_around_turns
    # actions turn LEFT in place, unless a goal is on the map, before the first long-term goal
    # is chosen; then the room graph is rebuilt and the first goal (a policy's first decision)
    # is chosen on the full view. Turns add no path length (SPL) but count as steps (500).
    # 10 turns of 30° with the 79° field of view see all around (300° + 79°). 0 = off: with
    # 10, paired against 0 (README, "A look around at the start"), the mean SPL of ssag,
    # ssag-ppo and frontier per episode: val_std +0.025 [+0.000, +0.047], held-out val_long
    # -0.010 [-0.047, +0.024]; not adopted.
    look_around_turns: int = Field(0, ge=0, le=36, description="LEFT turns at the episode "
                                   "start before the first long-term goal; 0 = off")

    @model_validator(mode="after")
    def _passes_within_frames(self) -> GoalConfig:
        if self.verify_min_passes > self.verify_frames:
            raise ValueError(f"verify_min_passes ({self.verify_min_passes}) must be <= "
                             f"verify_frames ({self.verify_frames})")
        return self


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
    # Ours: when the goal is unreachable with the full dilation (the agent walled in by its
    # own map in a gap between furniture and a wall), plan once more with this smaller
    # dilation before falling back to the nearest reachable cell. 0 = off (default by
    # measurement: 0.1 m, paired over val_std + val_long, 400 episodes: ssag SPL +0.008
    # [-0.002, +0.018], SR +0.023 [-0.003, +0.048]; frontier SPL +0.005 [-0.006, +0.017]).
    narrow_fallback_radius: float = Field(0.0, ge=0, le=1.0, description="m; dilation of the "
                                          "replan when the goal is unreachable (0 = off; no "
                                          "effect unless below dilation_radius)")
    # SemExp's visited map: the cells of the agent's own estimated path (a 4-connected line
    # between successive positions) are traversable whatever the map says, so a doorway the
    # agent came through stays open when drift thickens its walls or a collision strip lands
    # in it; the PoE's reachability (goals.reachable_only) counts them as passable too. Off
    # by measurement, val_std 300 paired against off: ssag SPL -0.003 [-0.019, +0.012], SR
    # +0.017 [-0.017, +0.050]; frontier SPL -0.005 [-0.018, +0.009] (README, "Walled in").
    visited_traversable: bool = Field(False, description="the agent's own path is traversable "
                                      "(SemExp's visited map)")
    # Window: bounding box of agent and goal plus this margin, at most window_max_size per side
    # (SemExp's local map: 240 cells = 12 m at 5 cm); a goal beyond it is clamped toward the agent.
    window_margin: float = Field(2.0, ge=0.25, le=20.0, description="m around agent+goal (§3.4)")
    window_max_size: float = Field(12.0, ge=1.0, le=100.0,
                                   description="m, longest window side (SemExp 240 cells, §3.4)")
    # The map is finite (perception.mapping.map_size_cells around the start): its outermost
    # band counts as an obstacle, so no plan leads off the map (a large house entered from one
    # end is wider than 12 m); an agent that still ends up outside its map STOPs (it is lost).
    map_edge_margin: float = Field(0.25, ge=0, le=5.0,
                                   description="m; the map's border band planned as obstacle "
                                               "(ours: the paper's map is finite too, §4.1)")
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


