"""The Fast Marching local planner: map + goal cells + pose → one of FORWARD / LEFT / RIGHT (§3.4).

Each :meth:`LocalPlanner.step` (the grid steps are stated in :mod:`common.planning.fmm_planner`):

1. if the previous action was a blocked FORWARD (``collided_last``), mark the collision map
   (:mod:`common.planning.collision_map`);
2. choose the window around the agent and the goal cells; if no goal cell lies inside it, the
   goal cell nearest the agent is clamped towards the agent onto the window's edge (a proxy);
3. traversable = not dilated obstacle, not collision, (explored unless optimistic); the goal's
   dilation band (not its raw obstacle cells) is opened so a goal object on the map, itself an
   obstacle, can be approached; the agent's own cell is always freed;
4. reachability by a 4-connected labelling (the cells the FMM front can reach); if the goal (or
   proxy) is not reachable inside the window and the window is not the whole map, try the whole
   map; if still not reachable, the target becomes the cell of the agent's component nearest to
   the goal (``reachable=False``); an agent enclosed by its own collision marks has them cleared
   within ``recovery_clear_radius`` and plans once more;
   then the FMM distance from the target cells, marched only as far as needed: a narrow band
   of the previous step's distance to the same goal + 1 m (else ``1.5 × straight-line distance
   + 2 m``), grown ×1.5 until it holds the agent with two cells to spare, inside the ellipse
   of cells whose distances to a source and to the agent sum to at most that band; exactly the
   unbounded field's values where the path runs, at a fraction of the cost;
5. the short-term subgoal is the end of the steepest-descent path ``subgoal_distance`` (one
   forward step) long; the action turns towards it when the heading error exceeds
   ``turn_threshold × turn`` (15°), else FORWARD;
6. :class:`common.planning.stuck.StuckDetector` may start a :class:`~common.planning.stuck.
   Recovery`, whose scripted actions then replace the planned one until it ends.

The planner never returns STOP: stopping is the caller's decision (at the goal it turns LEFT).
Bad input raises ``ValueError`` naming it: non-bool or non-2-D grids, shape mismatches, no goal
cells, a non-finite pose or one outside the map.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass

import numpy as np

from common.config import AgentConfig, PlanningConfig
from common.planning import fmm_planner as fp
from common.planning.collision_map import CollisionMap
from common.planning.stuck import Recovery, StuckDetector
from common.world.raster import disk
from common.world.sim.actions import Action


@dataclass(frozen=True)
class PlanStep:
    """One planner decision. ``distance``: geodesic metres from the agent's cell to the planning
    target (the goal cells, the clamped proxy, or the nearest reachable cell); ``goal_gap``:
    straight-line metres from that target to the nearest goal cell (0 when the goal cells are
    the target); ``reachable``: the goal (or its proxy, when clamped) is reachable on the planning
    map; ``subgoal``: map-frame ``(x, y)`` metres; ``path``: map cells ``(r, c)`` from the agent
    cell to the subgoal; ``recovering``: the action comes from a recovery; ``stuck_reason``: the
    condition that started the active recovery."""

    action: Action
    reachable: bool
    distance: float
    goal_gap: float
    subgoal: tuple[float, float]
    path: tuple[tuple[int, int], ...]
    recovering: bool
    stuck_reason: str | None
    goal_clamped: bool
    window: fp.Window


@dataclass
class _Plan:
    dist: np.ndarray | None  #: None until :meth:`LocalPlanner._plan` marches it
    trav: np.ndarray
    win: fp.Window
    sources: np.ndarray
    reachable: bool
    goal_gap: float
    clamped: bool
    labels: np.ndarray | None = None  #: the reachability labelling (reused when unreachable)


class LocalPlanner:
    """FMM local planner with a collision map and stuck recovery (module docstring)."""

    def __init__(self, config: PlanningConfig, agent: AgentConfig, resolution: float) -> None:
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be finite and > 0, got {resolution!r}")
        self.config = config
        self.agent = agent
        self.res = float(resolution)
        radius = agent.radius if config.dilation_radius is None else config.dilation_radius
        self.dilation_cells = radius / self.res
        self.kernel = disk(self.dilation_cells)
        narrow = config.narrow_fallback_radius / self.res
        self.narrow = (disk(narrow), narrow) if 0 < narrow < self.dilation_cells else None
        self.turn_rad = math.radians(agent.turn_deg)
        step = agent.forward_step if config.subgoal_distance is None else config.subgoal_distance
        self.subgoal_cells = step / self.res
        self.margin_cells = max(1, int(round(config.window_margin / self.res)))
        self.max_cells = max(2 * self.margin_cells + 1,
                             int(round(config.window_max_size / self.res)))
        self.collisions: CollisionMap | None = None
        self.detector = StuckDetector(config)
        self.recovery = Recovery(config, self.turn_rad, agent.forward_step)
        self.reset()

    def reset(self) -> None:
        """Start a new episode: forget the collision map, the history and any recovery."""
        self.collisions = None
        self.detector.reset()
        self.recovery.cancel()
        self._last_action: Action | None = None
        self._cache: tuple[fp.Window, np.ndarray, np.ndarray, float | None, np.ndarray] | None \
            = None
        self._hint: tuple[tuple, float] | None = None  # (goal key, last distance to it)
        #: bool (S, S), the cells of the estimated path (``visited_traversable``), else None
        self.visited: np.ndarray | None = None
        self._last_rc: tuple[int, int] | None = None

    # ---- input checks --------------------------------------------------------------------

    def _check(self, obstacle: np.ndarray, explored: np.ndarray, goal: np.ndarray,
               pose: tuple[float, float, float]) -> tuple[int, int]:
        for name, a in (("obstacle", obstacle), ("explored", explored), ("goal", goal)):
            if not isinstance(a, np.ndarray) or a.dtype != bool or a.ndim != 2:
                desc = f"{a.dtype} array of shape {a.shape}" if isinstance(a, np.ndarray) \
                    else type(a).__name__
                raise ValueError(f"{name} must be a 2-D bool array, got {desc}")
        if explored.shape != obstacle.shape or goal.shape != obstacle.shape:
            raise ValueError(f"map shapes differ: obstacle {obstacle.shape}, explored "
                             f"{explored.shape}, goal {goal.shape}")
        if len(pose) != 3 or not all(math.isfinite(float(v)) for v in pose):
            raise ValueError(f"pose must be three finite numbers (x, y, yaw), got {pose!r}")
        if not goal.any():
            raise ValueError("goal has no cells: the planner needs at least one goal cell")
        x, y = float(pose[0]), float(pose[1])
        r, c = int(math.floor(y / self.res)), int(math.floor(x / self.res))
        h, w = obstacle.shape
        if not (0 <= r < h and 0 <= c < w):
            raise ValueError(f"pose ({x:.3f}, {y:.3f}) m lies outside the {h}×{w} map "
                             f"(0 ≤ x < {w * self.res:.2f}, 0 ≤ y < {h * self.res:.2f} m)")
        return r, c

    # ---- planning ------------------------------------------------------------------------

    def _field(self, win: fp.Window, trav: np.ndarray, sources: np.ndarray,
               agent: tuple[int, int], hint: float | None = None) -> np.ndarray:
        """FMM field from ``sources`` that holds the (reachable) ``agent`` cell with two cells
        to spare, marched only that far (module docstring, step 4); reused when the window,
        traversable cells and sources are unchanged and the agent lies inside its band.
        ``hint``: the agent's distance to these goal cells one step ago (m), the first guess."""
        if self._cache is not None:
            w0, t0, s0, bound0, d0 = self._cache
            if (w0 == win and np.array_equal(t0, trav) and np.array_equal(s0, sources)
                    and (bound0 is None or d0[agent] <= bound0 - 2 * self.res)):
                return d0
        rows, cols = fp.mask_cells(sources)
        euclid = float(np.sqrt(((rows - agent[0]) ** 2 + (cols - agent[1]) ** 2).min())) \
            * self.res
        diagonal = math.hypot(*trav.shape) * self.res
        bound: float | None = 1.5 * euclid + 2.0 if hint is None else max(hint, euclid) + 1.0
        while True:
            d = self._bounded(trav, sources, rows, cols, agent, bound)
            if bound is None or d[agent] <= bound - 2 * self.res:
                break
            bound = 1.5 * bound if 1.5 * bound < 2 * diagonal else None  # then: the whole window
        self._cache = (win, trav.copy(), sources.copy(), bound, d)
        return d

    def _bounded(self, trav: np.ndarray, sources: np.ndarray, rows: np.ndarray,
                 cols: np.ndarray, agent: tuple[int, int], bound: float | None) -> np.ndarray:
        """The FMM field marched to ``bound`` m inside the ellipse ``|p − s| + |p − agent| ≤
        bound`` + 2 cells (``s`` the source nearest ``p``; ``rows, cols`` the source cells; all
        of ``trav`` when ``bound`` is None).

        Exact where the path runs: every path of length ≤ ``bound`` between a source and the
        agent lies inside that ellipse (a path is no shorter than the straight line), and so do
        the shortest paths of the cells next to the agent's path with a lower distance, whose
        values steer the descent; what the ellipse cuts off is farther than ``bound``."""
        if bound is None:
            return fp.distance_field(trav, sources, self.res)
        # the ellipse of a source s lies within bound/2 of the midpoint of agent and s
        half = bound / self.res / 2.0 + 2.0
        r0 = max(0, int(math.floor((agent[0] + rows.min()) / 2.0 - half)))
        r1 = min(trav.shape[0], int(math.ceil((agent[0] + rows.max()) / 2.0 + half)) + 1)
        c0 = max(0, int(math.floor((agent[1] + cols.min()) / 2.0 - half)))
        c1 = min(trav.shape[1], int(math.ceil((agent[1] + cols.max()) / 2.0 + half)) + 1)
        src = sources[r0:r1, c0:c1]
        to_src = fp.cv2.distanceTransform((~src).astype(np.uint8), fp.cv2.DIST_L2,
                                          fp.cv2.DIST_MASK_PRECISE)
        yy, xx = np.ogrid[r0 - agent[0]:r1 - agent[0], c0 - agent[1]:c1 - agent[1]]
        ellipse = to_src + np.sqrt(yy * yy + xx * xx) <= bound / self.res + 2.0
        out = np.full(trav.shape, np.inf, dtype=np.float32)
        out[r0:r1, c0:c1] = fp.distance_field(trav[r0:r1, c0:c1] & ellipse, src, self.res,
                                              bound)
        return out

    def _visit(self, rc: tuple[int, int], shape: tuple[int, int]) -> None:
        """Add the 4-connected line from the last planned cell to ``rc`` to :attr:`visited`
        (SemExp's visited map; ``PlanningConfig.visited_traversable``)."""
        if self.visited is None or self.visited.shape != shape:
            self.visited, self._last_rc = np.zeros(shape, dtype=bool), None
        last = self._last_rc if self._last_rc is not None else rc
        # drawn in place: a bool array viewed as uint8 takes cv2's 1s as True
        fp.cv2.line(self.visited.view(np.uint8), (last[1], last[0]), (rc[1], rc[0]), 1, 1,
                    lineType=4)
        self._last_rc = rc

    def _plan_on(self, win: fp.Window, obstacle: np.ndarray, explored: np.ndarray,
                 goal: np.ndarray, agent_rc: tuple[int, int], rows: np.ndarray,
                 cols: np.ndarray, narrow: bool = False) -> _Plan:
        assert self.collisions is not None
        kernel, radius = self.narrow if narrow and self.narrow else (self.kernel,
                                                                     self.dilation_cells)
        sources = goal[win.slices].copy()
        clamped = bool(sources.sum() < rows.size)
        gap = 0.0
        if not sources.any():
            k = int(np.argmin((rows - agent_rc[0]) ** 2 + (cols - agent_rc[1]) ** 2))
            pr, pc = fp.clamp_goal_cell(win, agent_rc, (int(rows[k]), int(cols[k])))
            sources[win.local(pr, pc)] = True
            gap = math.hypot(rows[k] - pr, cols[k] - pc) * self.res
        trav, raw = fp.traversable_window(obstacle, explored, self.collisions.grid, win,
                                          kernel, self.config.unexplored_traversable)
        band = fp.cv2.dilate(sources.astype(np.uint8), kernel).astype(bool)
        trav |= band & ~raw
        if self.visited is not None:
            trav |= self.visited[win.slices]  # SemExp: the visited map wins over the obstacles
        a = win.local(*agent_rc)
        fp.free_agent_cell(trav, raw, a, radius)
        labels = fp.agent_component(trav, sources, a)
        return _Plan(None, trav, win, sources, fp.same_component(trav, sources, a, labels),
                     gap, clamped, labels)

    def _plan(self, obstacle: np.ndarray, explored: np.ndarray, goal: np.ndarray,
              agent_rc: tuple[int, int], x: float, y: float) -> _Plan:
        rows, cols = fp.mask_cells(goal)
        bbox = (int(rows.min()), int(rows.max()), int(cols.min()), int(cols.max()))
        win = fp.choose_window(obstacle.shape, agent_rc, bbox, self.margin_cells, self.max_cells)
        plan = self._plan_on(win, obstacle, explored, goal, agent_rc, rows, cols)
        full = fp.Window(0, obstacle.shape[0], 0, obstacle.shape[1])
        if not plan.reachable and self.config.full_map_fallback and win != full:
            plan = self._plan_on(full, obstacle, explored, goal, agent_rc, rows, cols)
        if not plan.reachable and self.narrow is not None:
            plan = self._plan_on(plan.win, obstacle, explored, goal, agent_rc, rows, cols,
                                 narrow=True)
        a = plan.win.local(*agent_rc)
        if plan.reachable:
            key = (bbox, int(rows.size), plan.clamped)
            hint = self._hint[1] if self._hint is not None and self._hint[0] == key else None
            plan.dist = self._field(plan.win, plan.trav, plan.sources, a, hint)
            self._hint = (key, float(plan.dist[a]))
            return plan
        target = fp.nearest_reachable_cell(plan.trav, plan.sources, a, plan.labels)
        if target == a and self.config.recovery_clear_radius > 0 and \
                self.collisions.clear_disk(x, y, self.config.recovery_clear_radius):
            return self._plan(obstacle, explored, goal, agent_rc, x, y)  # enclosed by marks
        tmask = np.zeros_like(plan.trav)
        tmask[target] = True
        dist = self._field(plan.win, plan.trav, tmask, a)
        tr, tc = target[0] + plan.win.r0, target[1] + plan.win.c0
        gap = float(np.sqrt(((rows - tr) ** 2 + (cols - tc) ** 2).min())) * self.res
        return _Plan(dist, plan.trav, plan.win, tmask, False, gap, plan.clamped)

    def step(self, obstacle: np.ndarray, explored: np.ndarray,
             pose: tuple[float, float, float], goal: np.ndarray,
             collided_last: bool = False) -> PlanStep:
        """Plan one step (module docstring). ``pose`` is the map-frame ``(x, y, yaw)`` after the
        previous action; ``collided_last``: that action was a FORWARD that was blocked."""
        agent_rc = self._check(obstacle, explored, goal, pose)
        x, y, yaw = (float(v) for v in pose)
        if self.collisions is None or self.collisions.grid.shape != obstacle.shape:
            self.collisions = CollisionMap(obstacle.shape, self.res, self.config)
        if self.config.visited_traversable:
            self._visit(agent_rc, obstacle.shape)
        if self._last_action == Action.FORWARD:
            if collided_last:
                self.collisions.mark_ahead(x, y, yaw)
            else:
                self.collisions.note_success()

        plan = self._plan(obstacle, explored, goal, agent_rc, x, y)
        assert plan.dist is not None
        a = plan.win.local(*agent_rc)
        distance = float(plan.dist[a])
        local_path = fp.descend(plan.dist, a, self.subgoal_cells)
        path = tuple((r + plan.win.r0, c + plan.win.c0) for r, c in local_path)
        if len(path) > 1:
            sr, sc = path[-1]
            subgoal = ((sc + 0.5) * self.res, (sr + 0.5) * self.res)
            action, _ = fp.heading_action(x, y, yaw, *subgoal,
                                          self.config.turn_threshold * self.turn_rad)
        else:  # at the target: turn in place (stopping is the caller's decision)
            subgoal, action = (x, y), Action.LEFT

        reason = self.detector.update(x, y, self._last_action, collided_last, distance)
        if self.recovery.active:
            scripted = self.recovery.next_action(collided_last, self._last_action)
            if scripted is not None:
                action = scripted
            else:
                self.detector.reset()
        elif reason is not None:
            self.recovery.start(reason, plan.trav, y / self.res - plan.win.r0,
                                x / self.res - plan.win.c0, yaw, self.res)
            scripted = self.recovery.next_action(False, None)
            action = scripted if scripted is not None else action
        recovering = self.recovery.active or (reason is not None)
        step = PlanStep(action=action, reachable=plan.reachable, distance=distance,
                        goal_gap=plan.goal_gap, subgoal=subgoal, path=path,
                        recovering=recovering,
                        stuck_reason=self.recovery.reason if recovering else None,
                        goal_clamped=plan.clamped, window=plan.win)
        self._last_action = action
        return step


def planner_step_timing(config: PlanningConfig | None = None, agent: AgentConfig | None = None,
                        map_size: int = 480, resolution: float = 0.05, goal_distance: float = 8.0,
                        n_steps: int = 60, seed: int = 0) -> dict[str, float]:
    """Time :meth:`LocalPlanner.step` (``plan_ms``) on a synthetic ``map_size²`` map: random box
    obstacles, the agent at the centre, a goal ``goal_distance`` m away, the agent moving by the
    planned actions (kinematics only, no noise). Returns median/p10/p90 milliseconds and counts,
    for a benchmark such as ``bench agent``."""
    config = config or PlanningConfig()
    agent = agent or AgentConfig()
    rng = np.random.default_rng(seed)
    obstacle = np.zeros((map_size, map_size), dtype=bool)
    for _ in range(map_size // 8):
        r, c = rng.integers(0, map_size - 12, size=2)
        hh, ww = rng.integers(2, 12, size=2)
        obstacle[r:r + hh, c:c + ww] = True
    mid = map_size * resolution / 2.0
    x, y, yaw = mid, mid, 0.0
    gr = min(map_size - 1, int((mid + goal_distance * 0.6) / resolution))
    gc = min(map_size - 1, int((mid + goal_distance * 0.8) / resolution))
    cm = map_size // 2
    obstacle[cm - 6:cm + 7, cm - 6:cm + 7] = False
    obstacle[gr - 3:gr + 4, gc - 3:gc + 4] = False
    goal = np.zeros_like(obstacle)
    goal[gr - 2:gr + 3, gc - 2:gc + 3] = True
    explored = np.ones_like(obstacle)
    planner = LocalPlanner(config, agent, resolution)
    times = []
    collided = False
    for _ in range(n_steps):
        t0 = time.perf_counter()
        s = planner.step(obstacle, explored, (x, y, yaw), goal, collided)
        times.append(time.perf_counter() - t0)
        collided = False
        if s.action == Action.FORWARD:
            nx = x + agent.forward_step * math.cos(yaw)
            ny = y + agent.forward_step * math.sin(yaw)
            r, c = int(ny / resolution), int(nx / resolution)
            if 0 <= r < map_size and 0 <= c < map_size and not obstacle[r, c]:
                x, y = nx, ny
            else:
                collided = True
        elif s.action == Action.LEFT:
            yaw += math.radians(agent.turn_deg)
        else:
            yaw -= math.radians(agent.turn_deg)
    xs = sorted(times)
    q = statistics.quantiles(xs, n=10) if len(xs) >= 10 else [xs[0]] * 9
    return {"plan_ms": round(1e3 * statistics.median(xs), 4), "plan_p10_ms": round(1e3 * q[0], 4),
            "plan_p90_ms": round(1e3 * q[-1], 4), "steps": float(n_steps),
            "map_size": float(map_size)}
