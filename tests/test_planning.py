"""The FMM local planner (§3.4) against analytic geometry and a simulated point agent.

The simulator below is independent of the planner: a disk agent (radius 0.18 m) on the TRUE
obstacle grid, FORWARD = 0.25 m blocked (no motion) when the swept disk would overlap an obstacle,
turns of 30°, and a ray-cast sensor (79° field of view, 3 m) that reveals obstacles and explored
cells as they come into view. Obstacles marked ``invisible`` block motion but are never seen,
so only collisions can reveal them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.config import AgentConfig, PlanningConfig, SSAGConfig
from common.planning import (
    CollisionMap,
    LocalPlanner,
    StuckDetector,
    descend,
    distance_field,
    planner_step_timing,
)
from common.planning.fmm_planner import (
    agent_component,
    mask_cells,
    nearest_reachable_cell,
    same_component,
)
from common.planning.stuck import Recovery
from common.world.sim.actions import Action

RES = 0.05
AGENT = AgentConfig()
CFG = PlanningConfig()
TURN = math.radians(AGENT.turn_deg)


class Sim:
    """Kinematic disk agent with blocking collisions and a ray-cast sensor (module docstring)."""

    def __init__(self, walls: np.ndarray, pose: tuple[float, float, float],
                 invisible: np.ndarray | None = None, known: bool = False) -> None:
        self.walls = walls
        self.solid = walls | (invisible if invisible is not None else False)
        self.x, self.y, self.yaw = pose
        h, w = walls.shape
        rr, cc = np.mgrid[0:h, 0:w]
        self.centres = np.stack([(cc + 0.5) * RES, (rr + 0.5) * RES], axis=-1)[self.solid]
        self.obstacle = walls.copy() if known else np.zeros_like(walls)
        self.explored = np.ones_like(walls) if known else np.zeros_like(walls)
        self.known = known
        self.trail = [(self.x, self.y)]
        self.collisions = 0
        self.sense()

    def free(self, x: float, y: float) -> bool:
        d2 = ((self.centres - (x, y)) ** 2).sum(axis=1)
        return bool(d2.size == 0 or d2.min() > AGENT.radius ** 2)

    def act(self, action: Action) -> bool:
        """Apply ``action``; True if it was a blocked FORWARD."""
        assert action != Action.STOP
        if action == Action.LEFT:
            self.yaw += TURN
        elif action == Action.RIGHT:
            self.yaw -= TURN
        else:
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            for f in np.linspace(0.05, AGENT.forward_step, 5):
                if not self.free(self.x + f * c, self.y + f * s):
                    self.collisions += 1
                    return True
            self.x += AGENT.forward_step * c
            self.y += AGENT.forward_step * s
            self.trail.append((self.x, self.y))
        self.sense()
        return False

    def sense(self) -> None:
        if self.known:
            return
        h, w = self.walls.shape
        ang = self.yaw + np.radians(np.linspace(-39.5, 39.5, 120))
        s = np.arange(0.0, 3.0, RES / 2)
        px = self.x + np.cos(ang)[:, None] * s[None, :]
        py = self.y + np.sin(ang)[:, None] * s[None, :]
        r = np.clip((py / RES).astype(int), 0, h - 1)
        c = np.clip((px / RES).astype(int), 0, w - 1)
        hit = self.walls[r, c]
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), s.size)
        keep = np.arange(s.size)[None, :] <= first[:, None]
        self.explored[r[keep], c[keep]] = True
        rows = np.nonzero(first < s.size)[0]
        self.obstacle[r[rows, first[rows]], c[rows, first[rows]]] = True

    def pose(self) -> tuple[float, float, float]:
        return self.x, self.y, self.yaw


def drive(sim: Sim, goal: np.ndarray, goal_xy: tuple[float, float], planner: LocalPlanner,
          max_steps: int, stop_within: float = 0.3):
    """Run the planner until the agent is within ``stop_within`` of ``goal_xy`` (the caller's
    STOP rule); returns (reached, steps, actions, plan steps)."""
    collided = False
    actions, steps = [], []
    for _ in range(max_steps):
        if math.hypot(sim.x - goal_xy[0], sim.y - goal_xy[1]) <= stop_within:
            return True, len(actions), actions, steps
        st_ = planner.step(sim.obstacle, sim.explored, sim.pose(), goal, collided)
        assert st_.action != Action.STOP
        actions.append(st_.action)
        steps.append(st_)
        collided = sim.act(st_.action)
    return False, len(actions), actions, steps


def box(h: int, w: int, t: int = 2) -> np.ndarray:
    walls = np.zeros((h, w), dtype=bool)
    walls[:t, :] = walls[-t:, :] = walls[:, :t] = walls[:, -t:] = True
    return walls


def goal_at(shape: tuple[int, int], x: float, y: float, half: int = 1) -> np.ndarray:
    g = np.zeros(shape, dtype=bool)
    r, c = int(y / RES), int(x / RES)
    g[r - half:r + half + 1, c - half:c + half + 1] = True
    return g


def entries_per_bin(trail: list[tuple[float, float]], size: float = 0.25) -> int:
    """Most times the trail entered one ``size`` grid cell."""
    counts: dict[tuple[int, int], int] = {}
    prev = None
    for x, y in trail:
        b = (int(x // size), int(y // size))
        if b != prev:
            counts[b] = counts.get(b, 0) + 1
            prev = b
    return max(counts.values())


def turn_reversals(actions: list[Action]) -> int:
    turns = [a for a in actions if a in (Action.LEFT, Action.RIGHT)]
    return sum(1 for a, b in zip(actions, actions[1:], strict=False)
               if a in (Action.LEFT, Action.RIGHT) and b in (Action.LEFT, Action.RIGHT)
               and a != b) if turns else 0


# ---- FMM distances against geometry -------------------------------------------------------


def test_empty_map_distance_is_euclidean():
    trav = np.ones((81, 101), dtype=bool)
    src = np.zeros_like(trav)
    src[40, 30] = True
    d = distance_field(trav, src, RES)
    rr, cc = np.mgrid[0:81, 0:101]
    euclid = np.hypot(rr - 40, cc - 30) * RES
    assert np.abs(d - euclid).max() <= 0.5 * RES  # within half a cell (second-order FMM)
    planner = LocalPlanner(CFG, AGENT, RES)
    step = planner.step(~trav, trav.copy(), ((80 + 0.5) * RES, (70 + 0.5) * RES, 0.0), src)
    assert step.reachable and not step.goal_clamped
    assert step.distance == pytest.approx(math.hypot(30, 50) * RES, abs=0.5 * RES)


def test_l_corridor_distance_is_the_analytic_path_length():
    trav = np.zeros((100, 100), dtype=bool)
    trav[10:30, 10:90] = True  # horizontal arm
    trav[10:90, 70:90] = True  # vertical arm
    src = np.zeros_like(trav)
    src[20, 15] = True
    d = distance_field(trav, src, RES)
    # Shortest path from cell centre (20, 15) to (85, 80) bends at the inner corner of the free
    # region, the centre of cell (29, 70) (FMM runs between cell centres).
    a, corner, b = np.array([20, 15]), np.array([29, 70]), np.array([85, 80])
    analytic = (np.linalg.norm(corner - a) + np.linalg.norm(b - corner)) * RES
    assert d[85, 80] == pytest.approx(analytic, abs=1.0 * RES)
    assert d[85, 80] > np.linalg.norm(b - a) * RES + 0.1  # far longer than the straight line


# ---- driving the simulated agent ----------------------------------------------------------


def test_straight_corridor():
    walls = box(40, 200)
    sim = Sim(walls, (0.5, 1.0, 0.0))
    goal = goal_at(walls.shape, 9.0, 1.0)
    ok, n, actions, steps = drive(sim, goal, (9.0, 1.0), LocalPlanner(CFG, AGENT, RES), 60)
    assert ok
    assert n <= math.ceil((8.5 - 0.3) / 0.25) + 3  # forwards + a few corrections
    assert sim.collisions == 0 and all(s.reachable for s in steps)


def test_around_a_wall():
    walls = box(120, 120)
    walls[2:90, 58:62] = True  # wall from the top, gap at the bottom
    sim = Sim(walls, (1.0, 1.0, 0.0))
    goal = goal_at(walls.shape, 5.0, 1.0)
    ok, n, actions, _ = drive(sim, goal, (5.0, 1.0), LocalPlanner(CFG, AGENT, RES), 200)
    assert ok
    crossings = [y for (x0, y), (x1, _) in zip(sim.trail, sim.trail[1:], strict=False)
                 if x0 < 3.0 <= x1]
    assert crossings and all(y > 4.5 for y in crossings)  # passed through the gap only
    assert entries_per_bin(sim.trail) <= 2
    # geodesic via the gap (wall end at y = 4.5, + clearance): ≈ 2 × hypot(2, 3.7) ≈ 8.4 m
    assert sum(a == Action.FORWARD for a in actions) <= 8.4 / 0.25 * 1.3


def test_through_a_door():
    walls = box(100, 160)
    walls[2:-2, 78:82] = True  # dividing wall
    walls[60:76, 78:82] = False  # 0.8 m door at y in [3.0, 3.8]
    sim = Sim(walls, (1.0, 1.0, 0.0))
    goal = goal_at(walls.shape, 7.0, 1.0)
    ok, n, _, _ = drive(sim, goal, (7.0, 1.0), LocalPlanner(CFG, AGENT, RES), 200)
    assert ok
    door_pass = [(x, y) for x, y in sim.trail if 3.9 <= x <= 4.1]
    assert door_pass and all(3.0 <= y <= 3.8 for _, y in door_pass)


def u_trap(invisible_back: bool) -> tuple[np.ndarray, np.ndarray]:
    """A 4 m deep U (inside y ∈ (2.2, 5.8), x ∈ (2.5, 6.5)) opening towards the agent at x = 1,
    between it and the goal at x = 8.5; optionally its back wall is invisible (glass)."""
    walls = box(160, 200)
    glass = np.zeros_like(walls)
    walls[40:44, 50:134] = True  # upper arm, y ∈ [2.0, 2.2]
    walls[116:120, 50:134] = True  # lower arm, y ∈ [5.8, 6.0]
    (glass if invisible_back else walls)[40:120, 130:134] = True  # back wall, x ∈ [6.5, 6.7]
    return walls, glass


def depth_in_trap(trail: list[tuple[float, float]]) -> float:
    return max((x for x, y in trail if 2.2 < y < 5.8 and x > 2.5), default=0.0)


def test_dead_end_trap_without_oscillation():
    # Walls are only known once the ray-cast sensor (3 m) sees them: optimistic planning drives
    # into the U until its back wall comes into view, then must turn back and go round.
    walls, _ = u_trap(invisible_back=False)
    sim = Sim(walls, (1.0, 4.0, 0.0))
    goal = goal_at(walls.shape, 8.5, 4.0)
    ok, n, actions, _ = drive(sim, goal, (8.5, 4.0), LocalPlanner(CFG, AGENT, RES), 400)
    assert ok
    assert depth_in_trap(sim.trail) > 3.25  # it did enter the trap (the test is not vacuous)
    assert entries_per_bin(sim.trail) <= 2  # in and out once: no back-and-forth
    assert turn_reversals(actions) <= 2
    # ≈ 3 m in and back out, then ≈ 10 m round the arm: 13 m = 52 forwards; allow turns
    assert n <= 110


def test_dead_end_trap_with_an_unseen_back_wall():
    # The back wall is found only by bumping into it: the collision map must seal it.
    walls, glass = u_trap(invisible_back=True)
    sim = Sim(walls, (1.0, 4.0, 0.0), invisible=glass)
    goal = goal_at(walls.shape, 8.5, 4.0)
    ok, n, actions, _ = drive(sim, goal, (8.5, 4.0), LocalPlanner(CFG, AGENT, RES), 500)
    assert ok and n <= 400
    assert depth_in_trap(sim.trail) > 6.0 and sim.collisions >= 1
    assert entries_per_bin(sim.trail) <= 3
    assert turn_reversals(actions) <= 2


def test_invisible_obstacle_found_by_collisions():
    walls = box(80, 160)
    glass = np.zeros_like(walls)
    glass[2:58, 80:82] = True  # unseen barrier x = 4.0, open below y = 2.9
    sim = Sim(walls, (1.0, 1.0, 0.0), invisible=glass)
    goal = goal_at(walls.shape, 7.0, 1.0)
    planner = LocalPlanner(CFG, AGENT, RES)
    ok, n, _, steps = drive(sim, goal, (7.0, 1.0), planner, 400)
    assert ok
    assert sim.collisions >= 1 and planner.collisions is not None
    assert planner.collisions.grid[2:58, 78:84].any()  # marks where the barrier is


def test_unreachable_goal_goes_to_the_nearest_reachable_cell():
    walls = box(100, 100)
    walls[40:60, 40:60] = True
    walls[44:56, 44:56] = False  # closed room with the goal inside
    goal = np.zeros_like(walls)
    goal[50, 50] = True
    sim = Sim(walls, (0.5, 0.5, 0.0), known=True)
    planner = LocalPlanner(CFG, AGENT, RES)
    _, _, _, steps = drive(sim, goal, (50.5 * RES, 50.5 * RES), planner, 80, stop_within=0.0)
    assert steps and not any(s.reachable for s in steps)
    # independent: cells whose centre is farther than the agent radius from every wall centre
    rr, cc = np.mgrid[0:100, 0:100]
    wr, wc = np.nonzero(walls)
    mind = np.sqrt(((rr[..., None] - wr) ** 2 + (cc[..., None] - wc) ** 2).min(axis=-1))
    free = mind > AGENT.radius / RES + 1e-9
    free[44:56, 44:56] = False  # the inside cannot be reached from outside
    gap = np.hypot(rr - 50, cc - 50)[free].min() * RES
    assert steps[0].goal_gap == pytest.approx(gap, abs=1e-6)
    assert math.hypot(sim.x - 50.5 * RES, sim.y - 50.5 * RES) == pytest.approx(gap, abs=0.3)


def test_goal_outside_the_window_is_clamped():
    walls = box(40, 300)
    cfg = PlanningConfig(window_max_size=3.0, window_margin=1.0)
    goal = goal_at(walls.shape, 14.0, 1.0)
    planner = LocalPlanner(cfg, AGENT, RES)
    sim = Sim(walls, (0.6, 1.0, 0.0))
    first = planner.step(sim.obstacle, sim.explored, sim.pose(), goal)
    assert first.goal_clamped and first.reachable
    assert max(first.window.shape) <= 60 and first.window.c1 <= 60
    # proxy on the window edge along the direction to the goal: distance + gap = straight line
    assert first.distance + first.goal_gap == pytest.approx(14.0 - 0.6, abs=0.15)
    planner.reset()
    ok, n, _, steps = drive(sim, goal, (14.0, 1.0), planner, 80)
    assert ok and n <= 60
    assert all(max(s.window.shape) <= 60 for s in steps)


# ---- components ----------------------------------------------------------------------------


def test_collision_map_marks_the_strip_ahead():
    cm = CollisionMap((60, 60), RES, CFG)
    assert cm.mark_ahead(1.0, 1.0, 0.0) > 0
    rr, cc = np.nonzero(cm.grid)
    x, y = (cc + 0.5) * RES, (rr + 0.5) * RES
    assert (x >= 1.0 + CFG.collision_near - 1e-9).all() and (x <= 1.0 + CFG.collision_far).all()
    assert (np.abs(y - 1.0) <= CFG.collision_width / 2).all()
    n1 = int(cm.grid.sum())
    cm.mark_ahead(1.0, 1.0, math.pi / 2)  # facing +y: strip below in rows
    rr2, _ = np.nonzero(cm.grid)
    assert cm.grid.sum() > n1 and rr2.max() * RES > 1.0 + CFG.collision_near
    assert cm.current_width() > CFG.collision_width  # consecutive collisions widen the strip
    n = int(cm.grid.sum())
    assert cm.clear_disk(1.0, 1.0, 0.5) == n and not cm.grid.any()  # strips reach ≈ 0.3 m


def test_stuck_detector_conditions():
    det = StuckDetector(CFG)
    reasons = [det.update(1.0, 1.0, a, False, 5.0)
               for a in (None, Action.LEFT, Action.RIGHT, Action.LEFT, Action.RIGHT)]
    assert reasons[-1] == "oscillation" and all(r is None for r in reasons[:-2])
    det.reset()
    out = [det.update(1.0, 1.0, Action.FORWARD, True, 5.0) for _ in range(CFG.stuck_collisions)]
    assert out[-1] == "collisions" and out[-2] is None
    det.reset()
    out = [det.update(1.0, 1.0, Action.LEFT, False, 5.0)
           for _ in range(CFG.stuck_window_steps + 1)]
    assert out[-1] == "no_progress" and all(r is None for r in out[:-1])
    det.reset()  # looping between two revisit cells
    out = [det.update(1.1 if i % 2 else 1.4, 1.1, Action.FORWARD, False, 5.0 - 0.3 * i)
           for i in range(2 * CFG.max_cell_revisits + 1)]
    assert "revisits" in out
    det.reset()  # steady progress is never stuck
    assert all(det.update(1.0 + 0.25 * i, 1.0, Action.FORWARD, False, 9.0 - 0.25 * i) is None
               for i in range(40))


def test_recovery_turns_to_the_open_side_and_backs_off():
    trav = np.zeros((60, 60), dtype=bool)
    trav[28:33, 5:31] = True  # a corridor to the agent's back (-x); facing +x into a wall
    rec = Recovery(CFG, TURN, AGENT.forward_step)
    rec.start("collisions", trav, 30.5, 30.0, 0.0, RES)
    seq = []
    while (a := rec.next_action(False, seq[-1] if seq else None)) is not None:
        seq.append(a)
    turns = [a for a in seq if a != Action.FORWARD]
    assert len(turns) == 6 and len(set(turns)) == 1  # 180° by whole turns, one direction
    assert seq[6:] == [Action.FORWARD] * CFG.recovery_forward_steps


def test_recovery_in_the_planner_after_repeated_collisions():
    walls = box(60, 60)
    glass = np.zeros_like(walls)
    glass[:, 40:42] = True  # an unseen wall closing the room at x = 2.0
    sim = Sim(walls, (1.6, 1.5, 0.0), invisible=glass)
    goal = goal_at(walls.shape, 2.6, 1.5)  # behind the glass: truly unreachable
    planner = LocalPlanner(CFG, AGENT, RES)
    _, _, actions, steps = drive(sim, goal, (2.6, 1.5), planner, 60)
    assert any(s.recovering for s in steps)
    assert all(a != Action.STOP for a in actions)


def test_bad_input_is_refused():
    planner = LocalPlanner(CFG, AGENT, RES)
    obs = np.zeros((50, 50), dtype=bool)
    goal = obs.copy()
    goal[10, 10] = True
    with pytest.raises(ValueError, match="shapes differ"):
        planner.step(obs, np.ones((50, 40), dtype=bool), (1.0, 1.0, 0.0), goal)
    with pytest.raises(ValueError, match="outside"):
        planner.step(obs, obs, (3.0, 1.0, 0.0), goal)
    with pytest.raises(ValueError, match="outside"):
        planner.step(obs, obs, (-0.01, 1.0, 0.0), goal)
    with pytest.raises(ValueError, match="no cells"):
        planner.step(obs, obs, (1.0, 1.0, 0.0), np.zeros_like(obs))
    with pytest.raises(ValueError, match="bool"):
        planner.step(obs.astype(np.uint8), obs, (1.0, 1.0, 0.0), goal)
    with pytest.raises(ValueError, match="finite"):
        planner.step(obs, obs, (1.0, float("nan"), 0.0), goal)
    with pytest.raises(ValueError, match="resolution"):
        LocalPlanner(CFG, AGENT, 0.0)


def test_config_section_and_field_errors():
    assert SSAGConfig().planning == PlanningConfig()
    with pytest.raises(ValueError, match="collision_far"):
        PlanningConfig(collision_near=0.3, collision_far=0.2)
    with pytest.raises(ValueError, match="window_margin"):
        PlanningConfig(window_margin=-1.0)


# ---- properties -----------------------------------------------------------------------------


@st.composite
def box_maps(draw):
    obs = np.zeros((48, 48), dtype=bool)
    for _ in range(draw(st.integers(0, 8))):
        r, c = draw(st.integers(0, 44)), draw(st.integers(0, 44))
        h, w = draw(st.integers(1, 14)), draw(st.integers(1, 14))
        obs[r:r + h, c:c + w] = True
    src = (draw(st.integers(0, 47)), draw(st.integers(0, 47)))
    start = (draw(st.integers(0, 47)), draw(st.integers(0, 47)))
    obs[src] = obs[start] = False
    return obs, src, start


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_maps())
def test_fmm_distance_bounds_and_descent_stays_free(data):
    obs, src, start = data
    goal = np.zeros_like(obs)
    goal[src] = True
    d = distance_field(~obs, goal, RES)
    rr, cc = np.mgrid[0:48, 0:48]
    euclid = np.hypot(rr - src[0], cc - src[1]) * RES
    fin = np.isfinite(d)
    assert (d[fin] >= euclid[fin] - 0.5 * RES).all()
    assert not fin[obs].any()
    if fin[start]:
        path = descend(d, start, 1e9)
        assert path[-1] == src or d[path[-1]] <= 1.5 * RES
        for (r0, c0), (r1, c1) in zip(path, path[1:], strict=False):
            assert max(abs(r1 - r0), abs(c1 - c0)) == 1 and not obs[r1, c1]
            assert not obs[r0, c1] and not obs[r1, c0]  # no corner cutting
            assert d[r1, c1] < d[r0, c0]
    # the planner's own path never enters an obstacle (raw or dilated band)
    planner = LocalPlanner(PlanningConfig(dilation_radius=0.0), AGENT, RES)
    step = planner.step(obs, np.ones_like(obs), ((start[1] + 0.5) * RES, (start[0] + 0.5) * RES,
                                                 0.0), goal)
    assert step.action != Action.STOP
    assert step.reachable == bool(fin[start])
    assert all(not obs[r, c] for r, c in step.path)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_maps(), st.floats(0.06, 3.0))
def test_bounded_march_equals_the_unbounded_field_inside_its_band(data, bound):
    obs, src, start = data
    goal = np.zeros_like(obs)
    goal[src] = True
    full = distance_field(~obs, goal, RES)
    part = distance_field(~obs, goal, RES, max_distance=bound)
    inside = full <= bound - 1e-4
    np.testing.assert_array_equal(part[inside], full[inside])
    assert np.isinf(part[full > bound + 1e-4]).all() and (part[np.isfinite(part)] <= bound).all()
    # reachability by labelling is exactly "the unbounded front reaches the start"
    assert same_component(~obs, goal, start) == bool(np.isfinite(full[start]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_maps(), st.integers(0, 2**32 - 1))
def test_reused_labelling_and_cropped_cells_match_the_plain_computation(data, seed):
    """The planner's shortcuts are exact: ``mask_cells`` is ``np.nonzero`` (same order), and
    the nearest reachable cell from the shared labelling of ``trav | goal`` is the one from a
    fresh labelling of ``trav`` (the agent's component holds no goal cell when unreachable)."""
    obs, src, start = data
    rng = np.random.default_rng(seed)
    goal = np.zeros_like(obs)
    goal[src] = True
    goal |= rng.random(obs.shape) < rng.choice([0.0, 0.002, 0.004, 0.05])
    for got, want in zip(mask_cells(goal), np.nonzero(goal), strict=True):
        np.testing.assert_array_equal(got, want)
    trav = ~obs
    trav[start] = True
    labels = agent_component(trav, goal, start)
    assert labels is not None
    if not same_component(trav, goal, start, labels):
        got = nearest_reachable_cell(trav, goal, start, labels)
        assert got == nearest_reachable_cell(trav, goal, start)
        # the reference: a fresh labelling of trav and the exact Euclidean distance transform
        import cv2

        _, fresh = cv2.connectedComponents(trav.astype(np.uint8), connectivity=4)
        to_goal = cv2.distanceTransform((~goal).astype(np.uint8), cv2.DIST_L2,
                                        cv2.DIST_MASK_PRECISE)
        to_goal = np.where(fresh == fresh[start], to_goal, np.inf)
        assert got == np.unravel_index(int(np.argmin(to_goal)), to_goal.shape)


def test_mask_cells_of_an_empty_and_a_strided_mask():
    assert [a.size for a in mask_cells(np.zeros((5, 7), dtype=bool))] == [0, 0]
    m = np.zeros((6, 8), dtype=bool)
    m[1, 2] = m[4, 6] = m[5, 1] = True
    view = m[::2, 1:]  # not contiguous
    for got, want in zip(mask_cells(view), np.nonzero(view), strict=True):
        np.testing.assert_array_equal(got, want)


def test_planner_field_is_the_unbounded_field_along_its_path():
    """The planner marches only a band around the agent; its distance and path must be those
    of the unbounded field (an L-shaped detour makes the geodesic far longer than the
    straight line, so the first band is too short and must be widened)."""
    obs = np.zeros((120, 120), dtype=bool)
    obs[6:120, 58:62] = True  # a long wall between agent and goal, open at the top only
    goal = np.zeros_like(obs)
    goal[60, 70] = True
    planner = LocalPlanner(PlanningConfig(dilation_radius=0.0, window_max_size=10.0), AGENT, RES)
    step = planner.step(obs, np.ones_like(obs), (50 * RES + RES / 2, 60 * RES + RES / 2, 0.0),
                        goal)
    ref = distance_field(~obs, goal, RES)
    assert step.reachable and step.distance == pytest.approx(float(ref[60, 50]), abs=1e-6)
    assert step.distance > 1.5 * 20 * RES + 2.0  # longer than the first band
    for r, c in step.path:
        d_ref = ref[r, c]
        assert np.isfinite(d_ref)
    assert [ref[rc] for rc in step.path] == sorted((ref[rc] for rc in step.path), reverse=True)


def test_max_distance_must_be_positive_and_finite():
    trav = np.ones((5, 5), bool)
    src = np.zeros_like(trav)
    src[2, 2] = True
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="max_distance"):
            distance_field(trav, src, RES, max_distance=bad)


def test_step_timing_entry_point_reports_plan_ms():
    out = planner_step_timing(map_size=96, goal_distance=2.0, n_steps=12)
    assert set(out) >= {"plan_ms", "plan_p10_ms", "plan_p90_ms", "steps"}
    assert 0 < out["plan_p10_ms"] <= out["plan_ms"] <= out["plan_p90_ms"] and out["steps"] == 12


def test_narrow_fallback_passes_a_gap_that_the_map_drew_too_narrow():
    """A 0.5 m gap (passable for the 0.36 m agent) that the map draws 0.3 m wide: closed under
    the 0.18 m dilation, open under the 0.1 m ``narrow_fallback_radius`` (6 − 2·2 cells)."""
    walls = box(100, 100)
    walls[48:52, :] = True
    walls[48:52, 45:55] = False  # the real gap: 10 cells
    goal = goal_at(walls.shape, 2.5, 4.0)
    results = {}
    for radius in (0.0, 0.1):
        sim = Sim(walls, (2.5, 1.0, math.pi / 2), known=True)
        sim.obstacle[48:52, 45:47] = sim.obstacle[48:52, 53:55] = True  # drawn 6 cells wide
        cfg = CFG.model_copy(update={"narrow_fallback_radius": radius})
        ok, _, _, steps = drive(sim, goal, (2.5, 4.0), LocalPlanner(cfg, AGENT, RES), 120)
        results[radius] = (ok, steps[0].reachable)
    assert results[0.0] == (False, False)  # the nearest reachable cell, then stuck recoveries
    assert results[0.1] == (True, True)


def test_the_visited_path_keeps_open_a_gap_that_the_map_later_draws_too_narrow():
    """Through the 0.5 m gap while the map draws it right, then back after the map has drawn
    it 0.3 m wide (as drift thickens walls): with ``visited_traversable`` (SemExp's visited
    map) the way back runs along the agent's own path; without it the gap is closed."""
    walls = box(100, 100)
    walls[48:52, :] = True
    walls[48:52, 45:55] = False
    there, back = goal_at(walls.shape, 2.5, 4.0), goal_at(walls.shape, 2.5, 1.0)
    results = {}
    for visited in (False, True):
        sim = Sim(walls, (2.5, 1.0, math.pi / 2), known=True)
        planner = LocalPlanner(CFG.model_copy(update={"visited_traversable": visited}), AGENT,
                               RES)
        ok, *_ = drive(sim, there, (2.5, 4.0), planner, 120)
        assert ok
        sim.obstacle[48:52, 45:47] = sim.obstacle[48:52, 53:55] = True
        ok, _, _, steps = drive(sim, back, (2.5, 1.0), planner, 120)
        results[visited] = (ok, steps[0].reachable)
        if visited:  # the path is one 4-connected line from the start's cell to the last
            v = planner.visited
            assert v[int(1.0 / RES), int(2.5 / RES)] and v[48:52, 45:55].any(axis=1).all()
            assert not v[:, :40].any() and not v[:, 60:].any()
    assert results[False] == (False, False)
    assert results[True] == (True, True)
    planner.reset()
    assert planner.visited is None
