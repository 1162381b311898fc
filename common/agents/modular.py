"""The modular ObjectNav agent: one perception, goal logic and planner, several goal strategies.

Every step (``act``): the perception stage integrates the observation (semantic map every
step; rooms and room graph every ``PerceptionConfig.graph_interval`` steps, §3.1–3.2). Then:

0. **Look around** (``goals.look_around_turns`` > 0, ours) — the first actions turn LEFT in
   place until the agent has looked all around or a goal is on the map; then the room graph
   is rebuilt on that view and step 2 chooses the first long-term goal from it.
1. **Goal seen** — the goal category's semantic channel holds an accepted blob
   (:func:`common.goals.detection.detect_goal`): plan to the blob, and STOP once
   :func:`~common.goals.detection.should_stop` says the estimated position is within the
   success distance minus the stop margin of it. A false detection therefore ends in a wrong
   STOP, which the benchmark counts.
2. **Otherwise, a long-term goal** — chosen by the agent's strategy at the start, whenever
   the room graph is rebuilt (every ``graph_interval`` = 25 steps, SemExp's global interval),
   when the goal is reached (within ``goals.ltg_reached`` m), or when the planner reports it
   unreachable.
3. **Local navigation** — the FMM planner (:class:`common.planning.LocalPlanner`) turns the
   target into forward/left/right, with collision marking and stuck recovery.

Strategies (``bench nav --agents``): ``random`` (a uniformly random map cell within
``goals.random_radius`` m, the planner takes the nearest reachable cell), ``frontier`` (the
nearest frontier cell, Euclidean, at least ``goals.frontier_min_distance`` m away), and PoE
(Eq. 11–13, :func:`common.goals.poe.poe_goal`) with the room-type distribution
(:mod:`common.agents.room_types`) from the heuristic prior (``ssag-prior``), the GAT fused with
it by Eq. 8 (``ssag``), or the true room types under each room (``oracle-rooms``, privileged);
``oracle-graph`` (:mod:`common.agents.oracle_graph`) replaces the graph itself by the explored
true rooms (:meth:`ModularAgent._goal_graph`).
"""

from __future__ import annotations

import copy
import math
import time
from collections import deque
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from common.agents.agent import Truth
from common.agents.room_types import RoomTypes
from common.categories import NUM_ROOM_CLASSES
from common.config import SSAGConfig
from common.goals.detection import detect_goal, should_stop, stop_region
from common.goals.frontier import frontier_mask
from common.goals.heatmap import object_given_room
from common.goals.poe import GoalSelection, poe_goal
from common.mapping.channels import EXPLORED, OBSTACLE
from common.planning import LocalPlanner
from common.ssag.cooccurrence import Cooccurrence
from common.ssag.perception import SSAGPerception
from common.ssag.room_graph import RoomGraph
from common.world.sim.actions import Action
from common.world.sim.noise import wrap_angle

#: Calls per stage whose times ``stats`` medians: a window, so that a long-lived agent (an
#: actor's, for hours) keeps constant memory.
TIMING_WINDOW = 4096


class ModularAgent:
    """Map → rooms → graph → goal → FMM; the goal strategy decides the long-term goal."""

    name: ClassVar[str] = "modular"
    privileged: ClassVar[bool] = False

    def __init__(self, config: SSAGConfig, cooccurrence: Cooccurrence, strategy: str,
                 room_types: RoomTypes | None = None, seed: int = 0) -> None:
        if strategy not in ("random", "frontier", "poe"):
            raise ValueError(f"strategy: unknown {strategy!r}; expected random, frontier, poe")
        if strategy == "poe" and room_types is None and not self.privileged:
            # privileged agents take theirs from each episode's truth (at reset)
            raise ValueError("strategy 'poe' needs room_types (the room-type distribution)")
        self.config = config
        self.strategy = strategy
        self.room_types = room_types
        self.perception = SSAGPerception(config.perception, config.env.sensor,
                                         cooccurrence.matrix)
        self.p_obj_room = object_given_room(cooccurrence, config.goals.object_given_room)
        self.res = float(config.perception.mapping.resolution)
        self.planner = LocalPlanner(config.planning, config.env.agent, self.res)
        self.seed = int(seed)
        self.timings: dict[str, deque[float]] = {}  # the last TIMING_WINDOW calls per stage
        self.calls: dict[str, int] = {}
        self.reset_counters()

    def reset_counters(self) -> None:
        self.steps = 0
        self.ltg: tuple[int, int] | None = None
        self.ltg_set_at = 0
        self.selection: GoalSelection | None = None
        self.searching = True  #: no goal on the map at the last step
        self.goal_seen_at: int | None = None
        self.rng = np.random.default_rng(self.seed)
        self.retired: np.ndarray | None = None  # bool (S, S): frontier cells given up on
        self.rejected: np.ndarray | None = None  # bool (S, S): goal cells that failed a check
        self.rejected_at = 0  # the step of the last rejection
        self.verify_failures = 0
        self.verify_turns = 0  # verification steps spent on the current blob
        self.verify_passes = 0  # facing frames that showed it
        self.rejections = 0
        self.looking_around = self.config.goals.look_around_turns > 0  # the start's turns
        self.left_map = False  # the estimated position left the map (the agent STOPped)
        self._memo: _SelectionMemo | None = None  # the last PoE selection and its inputs

    # ---- episode -----------------------------------------------------------------------

    def reset(self, obs: Mapping[str, Any], truth: Truth | None) -> None:
        self.goal = int(obs["goal"])
        self.reset_counters()
        self.planner.reset()
        self.start_truth = truth
        t0 = time.perf_counter()
        self.perception.reset(obs)
        self._time("perception", t0)

    def _time(self, part: str, t0: float) -> None:
        if part not in self.timings:
            self.timings[part] = deque(maxlen=TIMING_WINDOW)
            self.calls[part] = 0
        self.timings[part].append((time.perf_counter() - t0) * 1e3)
        self.calls[part] += 1

    def stats(self) -> dict[str, Any]:
        """Median ms per stage over its last :data:`TIMING_WINDOW` calls, and call counts (for
        ``bench agent`` / the harness)."""
        out: dict[str, Any] = {f"{k}_ms": float(np.median(v)) for k, v in self.timings.items()}
        out.update({f"{k}_calls": n for k, n in self.calls.items()})
        out["goal_seen_at"] = self.goal_seen_at
        out["stop_rejections"] = self.rejections
        out["left_map"] = self.left_map
        out["graph_failures"] = self.perception.failed_updates
        return out

    def _verify(self, obs: Mapping[str, Any], goal_mask: np.ndarray, pose) -> Action | None:
        """Look before STOP (``GoalConfig.verify_*``): face the nearest goal cell, then STOP if
        the current frame shows the goal class (>= ``verify_min_pixels`` pixels above the
        confidence threshold, no deeper than the blob's distance + ``verify_depth_slack``) in
        ``verify_min_passes`` of up to ``verify_frames`` facing frames; between frames the agent
        turns LEFT and back for a fresh detection. A detector misjudges single frames both ways
        (ours: a visible true goal is missed or under the 0.9 threshold in some frames, a
        confused one is above it in ≈ 31 %), so the vote trades missed goals against wrong
        stops. Once the passes can no longer be reached, the blob is rejected (a confusion or a
        false positive) and ``None`` lets the search go on."""
        cfg = self.config.goals
        if not cfg.verify_before_stop:
            return Action.STOP
        rr, cc = np.nonzero(goal_mask)
        d2 = ((cc + 0.5) * self.res - pose.x) ** 2 + ((rr + 0.5) * self.res - pose.y) ** 2
        k = int(np.argmin(d2))
        bearing = math.atan2((rr[k] + 0.5) * self.res - pose.y, (cc[k] + 0.5) * self.res - pose.x)
        err = wrap_angle(bearing - pose.yaw)
        self.verify_turns += 1
        facing = abs(err) <= math.radians(cfg.verify_heading_deg)
        # the steps spent on one blob are bounded (GoalConfig.verify_turn_slack)
        in_budget = self.verify_turns <= 2 * cfg.verify_frames + cfg.verify_turn_slack
        if not facing and in_budget:
            return Action.LEFT if err > 0 else Action.RIGHT
        labels = np.asarray(obs["semantic"])
        conf = np.asarray(obs["confidence"])
        depth = np.asarray(obs["depth"]).reshape(labels.shape)
        near = depth <= math.sqrt(float(d2[k])) + cfg.verify_depth_slack
        seen = int(np.count_nonzero((labels == self.goal) & near &
                                    (conf > self.config.perception.mapping.confidence_threshold)))
        need = cfg.verify_min_passes
        if seen >= cfg.verify_min_pixels:
            self.verify_passes += 1
            if self.verify_passes >= need:
                return Action.STOP
        else:
            self.verify_failures += 1
        if self.verify_failures <= cfg.verify_frames - need and in_budget:
            return Action.LEFT  # the next call turns back to face the goal: a fresh frame
        # reject the blob holding the nearest goal cell
        import cv2

        n, lab = cv2.connectedComponents(goal_mask.view(np.uint8), connectivity=8)
        blob = lab == lab[rr[k], cc[k]]
        if self.rejected is None:
            self.rejected = np.zeros_like(goal_mask)
        self.rejected |= blob
        self.rejected_at = self.steps
        self.rejections += 1
        self.verify_failures = self.verify_turns = self.verify_passes = 0
        return None

    def _forget_rejections(self) -> None:
        """Rejected goal blobs are forgotten ``goals.reject_expiry_steps`` steps after the last
        rejection (0: never), so a true goal that failed one look before STOP (missed by the
        detector in the facing frames) can be checked again later; a confusion is rejected
        again by the same vote."""
        expiry = self.config.goals.reject_expiry_steps
        if self.rejected is not None and expiry and self.steps - self.rejected_at > expiry:
            self.rejected = None

    def act(self, obs: Mapping[str, Any], truth: Truth | None, collided: bool) -> Action:
        per = self.perception
        if self.steps > 0:
            t0 = time.perf_counter()
            rebuilt = per.step(obs)
            self._time("graph" if rebuilt else "map", t0)
        else:
            rebuilt = True
        self._after_perception()
        self.steps += 1
        grid = per.map.grid
        pose = per.map.pose
        t0 = time.perf_counter()
        det = detect_goal(grid, self.goal, self.res, self.config.goals)
        self._forget_rejections()
        goal_mask = det.mask if self.rejected is None else det.mask & ~self.rejected
        found = bool(goal_mask.any())
        self.searching = not found  # no goal on the map: long-term goals drive the agent
        if self.looking_around:
            if not found and self.steps <= self.config.goals.look_around_turns:
                self._time("goal", t0)
                return Action.LEFT
            rebuilt = self._end_look_around(rebuilt, found)
        if found:
            if self.goal_seen_at is None:
                self.goal_seen_at = self.steps
            if not should_stop(pose, goal_mask, self.res, self.config.env.task.success_distance,
                               self.config.goals.stop_margin):
                # out of range: the next verification starts afresh
                self.verify_failures = self.verify_turns = self.verify_passes = 0
            else:
                verdict = self._verify(obs, goal_mask, pose)
                if verdict is not None:
                    self._time("goal", t0)
                    return verdict
                goal_mask = det.mask & ~self.rejected if self.rejected is not None else goal_mask
                found = bool(goal_mask.any())
        if found:
            target = goal_mask
            if self.config.goals.approach_stop_region:
                reach = (self.config.env.task.success_distance - self.config.goals.stop_margin
                         - self.res)
                target = stop_region(goal_mask, self.res, max(reach, 0.0))
        else:
            if self._needs_new_goal(rebuilt, pose):
                t1 = time.perf_counter()
                self.ltg = self._select(truth)
                self._time("select", t1)
                self.ltg_set_at = self.steps
            target = np.zeros(grid.shape[1:], dtype=bool)
            if self.ltg is not None:
                target[self.ltg] = True
            else:
                target[per.map.agent_cell] = True
        self._time("goal", t0)
        if not per.map.in_map(*per.map.agent_cell):
            self.left_map = True
            return Action.STOP  # lost: off the map, nothing left to plan on
        t0 = time.perf_counter()
        plan = self.planner.step(self._obstacles(grid), grid[EXPLORED] > 0.5,
                                 (pose.x, pose.y, pose.yaw), target, collided)
        self._time("plan", t0)
        if not found and not plan.reachable and self.ltg is not None:
            self._retire(self.ltg)
            self.ltg = None  # choose another at the next step
        return plan.action

    def _end_look_around(self, rebuilt: bool, found: bool) -> bool:
        """The start's look-around is over (``GoalConfig.look_around_turns``): unless a goal is
        on the map, rebuild the room graph on the full view, so that the first long-term goal
        (a policy's first decision) reads it; returns whether the graph is now rebuilt."""
        self.looking_around = False
        if found or rebuilt:
            return rebuilt
        t0 = time.perf_counter()
        self.perception.refresh()
        self._time("graph", t0)
        return True

    def _obstacles(self, grid: np.ndarray) -> np.ndarray:
        """The planner's obstacles: the map's, and its border band
        (``PlanningConfig.map_edge_margin``), so no plan leads off the finite map."""
        obstacle = grid[OBSTACLE] > 0.5
        b = int(math.ceil(self.config.planning.map_edge_margin / self.res))
        if b:
            obstacle[:b] = obstacle[-b:] = True
            obstacle[:, :b] = obstacle[:, -b:] = True
        return obstacle

    def _retire(self, cell: tuple[int, int]) -> None:
        size = self.perception.map.size
        if self.retired is None:
            self.retired = np.zeros((size, size), dtype=bool)
        k = int(math.ceil(self.config.goals.retire_radius / self.res))
        r, c = cell
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, size), max(c - k, 0), min(c + k + 1, size)
        rr, cc = np.ogrid[r0:r1, c0:c1]
        self.retired[r0:r1, c0:c1] |= (rr - r) ** 2 + (cc - c) ** 2 <= k * k

    def _retired_mask(self) -> np.ndarray | None:
        """Retired cells, counted as explored by goal selection or only taken out of its
        frontier (``GoalConfig.retired_are_explored``)."""
        return self.retired if self.retired is not None and self.retired.any() else None

    def _retired_explored(self) -> np.ndarray | None:
        """The retired cells that goal selection counts as explored (``also_explored`` of the
        policy's block helpers): all of them with ``retired_are_explored``, else none."""
        return self._retired_mask() if self.config.goals.retired_are_explored else None

    # ---- long-term goals ---------------------------------------------------------------

    def _after_perception(self) -> None:
        """Hook run after the map has integrated the step's observation (rewards, logging)."""

    def _needs_new_goal(self, rebuilt: bool, pose) -> bool:
        if self.ltg is None or rebuilt:
            return True
        r, c = self.ltg
        d = math.hypot((c + 0.5) * self.res - pose.x, (r + 0.5) * self.res - pose.y)
        if d < self.config.goals.ltg_reached:
            self._retire(self.ltg)
            return True
        return False

    def _select(self, truth: Truth | None) -> tuple[int, int] | None:
        grid = self.perception.map.grid
        pose = self.perception.map.pose
        size = grid.shape[1]
        if self.strategy == "random":
            return self._random_cell(size, pose)
        if self.strategy == "frontier":
            return self._frontier_goal()
        sel = self._poe_selection(truth)
        return sel.goal_cell if sel.goal_cell is not None else self._random_cell(size, pose)

    def _poe_selection(self, truth: Truth | None) -> GoalSelection:
        """The PoE of Eq. (11)–(13) on the current map and :meth:`_goal_graph`, retired
        frontier cells counted as explored; kept as :attr:`selection`."""
        grid = self.perception.map.grid
        graph, probs = self._goal_graph(truth)
        memo = self._memo
        cell = self.perception.map.agent_cell
        visited = self.planner.visited
        if memo is not None and memo.same_inputs(grid, graph, probs, cell, self.retired,
                                                 visited):
            sel = memo.selection  # the same inputs give the same selection (argmax: no rng)
        else:
            sel = poe_goal(grid, graph.labels, probs, self.p_obj_room, self.goal,
                           self.perception.map.pose, self.res, self.config.goals,
                           room_ids=graph.room_ids, rng=self.rng,
                           retired=self._retired_mask(), passable=visited)
            if self.config.goals.selection == "argmax" and sel.goal_cell is not None:
                self._memo = _SelectionMemo(grid, graph, probs, cell, self.retired, visited,
                                            sel)
        self.selection = sel
        return sel

    def poe_selection_now(self) -> GoalSelection:
        """The PoE selection of the current map without acting on it (the warm start's extra
        states, :mod:`common.policy.pretrain_data`): the agent's :attr:`selection` and random
        generator are left as they were, so its behaviour does not change."""
        kept, rng = self.selection, self.rng
        self.rng = copy.deepcopy(rng)
        try:
            return self._poe_selection(None)
        finally:
            self.selection, self.rng = kept, rng

    def _frontier_goal(self) -> tuple[int, int]:
        """The nearest frontier cell (:meth:`_nearest_frontier`), or a random cell when the
        map has no frontier left."""
        grid = self.perception.map.grid
        pose = self.perception.map.pose
        return self._nearest_frontier(grid, pose) or self._random_cell(grid.shape[1], pose)

    def final_graph(self) -> tuple[np.ndarray, RoomGraph, np.ndarray | None]:
        """Room labels (S, S), room graph and P(room_c | R_i) of the final map (the episode
        PNG): the map segmented once more and :attr:`room_types` (``None``: none)."""
        per = self.perception
        graph = per.refresh()
        rt = self.room_types
        return per.rooms, graph, rt.probs(graph) if rt is not None and graph.num_nodes else None

    def _goal_graph(self, truth: Truth | None) -> tuple[RoomGraph, np.ndarray]:
        """The room graph the PoE reads and its P(room_c | R_i): the perception's graph and
        :attr:`room_types` (``oracle-graph`` replaces both by the true rooms)."""
        graph = self.perception.graph
        if not graph.num_nodes:
            return graph, np.zeros((0, NUM_ROOM_CLASSES))
        if self.room_types is None:
            raise RuntimeError(f"{self.name}: a PoE goal without a room-type source")
        return graph, self.room_types.probs(graph)

    def _random_cell(self, size: int, pose) -> tuple[int, int]:
        a = self.rng.uniform(-math.pi, math.pi)
        d = self.config.goals.random_radius * math.sqrt(self.rng.uniform())
        c = int(np.clip((pose.x + d * math.cos(a)) / self.res, 0, size - 1))
        r = int(np.clip((pose.y + d * math.sin(a)) / self.res, 0, size - 1))
        return r, c

    def _nearest_frontier(self, grid: np.ndarray, pose) -> tuple[int, int] | None:
        cfg = self.config.goals
        f = frontier_mask(grid, self.res, cfg.frontier_min_length, cfg.clearance,
                          self._retired_mask(), cfg.retired_are_explored)
        rr, cc = np.nonzero(f)
        if rr.size == 0:
            return None
        d = np.hypot((cc + 0.5) * self.res - pose.x, (rr + 0.5) * self.res - pose.y)
        far = d >= cfg.frontier_min_distance
        if far.any():
            rr, cc, d = rr[far], cc[far], d[far]
        k = int(np.argmin(d))
        return int(rr[k]), int(cc[k])


class IntervalDecisionAgent(ModularAgent):
    """A modular agent whose long-term goals are policy decisions (``ssag-ppo``,
    ``oracle-decision``): with ``PolicyConfig.decide_at_interval`` one decision per graph
    rebuild (every ``graph_interval`` steps, and the start), a goal reached or found
    unreachable in between replaced by the nearest frontier (not a decision). Subclasses
    implement :meth:`_decide`."""

    def _needs_new_goal(self, rebuilt: bool, pose) -> bool:
        self._decide_now = rebuilt or not self.decides_at_interval()
        return super()._needs_new_goal(rebuilt, pose)

    def decides_at_interval(self) -> bool:
        """Whether only graph rebuilds are decisions (``PolicyConfig.decide_at_interval``)."""
        return self.config.policy.decide_at_interval

    def _select(self, truth: Truth | None) -> tuple[int, int] | None:
        if not getattr(self, "_decide_now", True):
            return self._frontier_goal()
        return self._decide(truth)

    def _decide(self, truth: Truth | None) -> tuple[int, int] | None:
        """One policy decision: the map goal cell."""
        raise NotImplementedError


class _SelectionMemo:
    """A PoE selection with the inputs it read (``poe_goal``: the map's explored and obstacle
    channels, the room graph and its P(room_c | R_i), the agent's cell, the retired cells, the
    visited path): asked again with the same inputs, the argmax selection is the same, so it
    is reused. An agent that reaches a long-term goal next to itself and turns in place
    (nothing new in view) would otherwise repeat the same selection every step."""

    def __init__(self, grid: np.ndarray, graph: RoomGraph, probs: np.ndarray,
                 cell: tuple[int, int], retired: np.ndarray | None,
                 visited: np.ndarray | None, selection: GoalSelection) -> None:
        self.explored = grid[EXPLORED].copy()
        self.obstacle = grid[OBSTACLE].copy()
        self.graph, self.probs, self.cell = graph, probs.copy(), tuple(cell)
        self.retired = None if retired is None else retired.copy()
        self.visited = None if visited is None else visited.copy()
        self.selection = selection

    def same_inputs(self, grid: np.ndarray, graph: RoomGraph, probs: np.ndarray,
                    cell: tuple[int, int], retired: np.ndarray | None,
                    visited: np.ndarray | None = None) -> bool:
        if graph is not self.graph or tuple(cell) != self.cell:
            return False
        for now, then in ((retired, self.retired), (visited, self.visited)):
            if (now is None) != (then is None):
                return False
            if now is not None and not np.array_equal(now, then):
                return False
        return (np.array_equal(probs, self.probs) and np.array_equal(grid[OBSTACLE], self.obstacle)
                and np.array_equal(grid[EXPLORED], self.explored))
