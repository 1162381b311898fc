"""The planner's shortcuts give exactly the plain computation's results.

``nearest_reachable_cell`` searches only a box around the goal cells; the reference here is
the whole grid by brute force: every cell of the agent's 4-connected component, its exact
integer squared distance to every goal cell, the first minimum in row-major order, and the
same with the whole-grid exact distance transform.
"""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from common.planning.fmm_planner import FEW_GOAL_CELLS, nearest_reachable_cell


def nearest_reference(trav: np.ndarray, goal: np.ndarray, agent: tuple[int, int]):
    _, labels = cv2.connectedComponents(trav.astype(np.uint8), connectivity=4)
    cr, cc = np.nonzero(labels == labels[agent])
    gr, gc = np.nonzero(goal)
    d2 = ((cr[:, None] - gr[None, :]) ** 2 + (cc[:, None] - gc[None, :]) ** 2).min(axis=1)
    k = int(np.argmin(d2))
    return int(cr[k]), int(cc[k])


@st.composite
def unreachable_maps(draw):
    h, w = draw(st.integers(8, 70)), draw(st.integers(8, 70))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    trav = rng.random((h, w)) > draw(st.sampled_from([0.1, 0.3, 0.45]))
    # a walled-off goal region (a blob of 1..60 cells) somewhere
    gr, gc = int(rng.integers(h)), int(rng.integers(w))
    rad = draw(st.integers(0, 4))
    yy, xx = np.mgrid[:h, :w]
    goal = (yy - gr) ** 2 + (xx - gc) ** 2 <= rad * rad
    goal &= rng.random((h, w)) < draw(st.sampled_from([0.3, 1.0]))
    goal[gr, gc] = True
    agent = (int(rng.integers(h)), int(rng.integers(w)))
    trav[agent] = True
    return trav, goal, agent


@settings(max_examples=300, deadline=None)
@given(unreachable_maps())
def test_nearest_reachable_cell_equals_whole_grid_brute_force(data) -> None:
    trav, goal, agent = data
    got = nearest_reachable_cell(trav, goal, agent)
    assert got == nearest_reference(trav, goal, agent)
    assert trav[got]


def test_nearest_reachable_cell_many_goal_cells_far_agent() -> None:
    """A goal blob of more than FEW_GOAL_CELLS cells (the distance-transform branch) walled off
    away from the agent: the nearest cell outside the wall, the first among equals."""
    trav = np.ones((120, 150), dtype=bool)
    trav[60:90, 100] = False
    trav[60, 100:130] = False
    trav[90, 100:130] = False
    trav[60:91, 130] = False
    goal = np.zeros_like(trav)
    goal[70:80, 110:120] = True
    trav &= ~goal
    assert goal.sum() > FEW_GOAL_CELLS
    agent = (5, 3)
    got = nearest_reachable_cell(trav, goal, agent)
    assert got == nearest_reference(trav, goal, agent)
    # 11 cells from the blob both north of the wall, (59, 110), and west of it, (70, 99):
    # the first in row-major order
    assert got == (59, 110)


_NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


def descend_reference(dist: np.ndarray, start: tuple[int, int], max_length_cells: float):
    """The steepest descent of fmm_planner as of 717d90d, in plain Python (verbatim)."""
    import math

    h, w = dist.shape
    path = [start]
    r, c = start
    length = 0.0
    while length < max_length_cells - 1e-9:
        best, best_rc = dist[r, c], None
        for dr, dc in _NEIGHBOURS:
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w) or not np.isfinite(dist[rr, cc]):
                continue
            if dr and dc and not (np.isfinite(dist[r, cc]) and np.isfinite(dist[rr, c])):
                continue
            if dist[rr, cc] < best:
                best, best_rc = dist[rr, cc], (rr, cc)
        if best_rc is None:
            break
        length += math.hypot(best_rc[0] - r, best_rc[1] - c)
        r, c = best_rc
        path.append(best_rc)
    return path


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 30), st.integers(1, 30), st.integers(0, 2**32 - 1),
       st.sampled_from([0.5, 1.0, 5.0, 7.3, 1e9, float("inf")]), st.booleans())
def test_descend_equals_the_python_reference(h, w, seed, length, ties) -> None:
    from common.planning.fmm_planner import descend

    rng = np.random.default_rng(seed)
    dist = rng.uniform(0, 10, (h, w)).astype(np.float32)
    if ties:  # plateaus and equal neighbours: the first lowest neighbour must win
        dist = np.round(dist / 3).astype(np.float32)
    dist[rng.random((h, w)) < 0.2] = np.inf
    start = (int(rng.integers(h)), int(rng.integers(w)))
    assert descend(dist, start, length) == descend_reference(dist, start, length)


def test_descend_real_field_long_path() -> None:
    """A long path down a true FMM field (more cells than the production subgoal length)."""
    from common.planning.fmm_planner import descend, distance_field

    trav = np.ones((60, 80), dtype=bool)
    trav[10:50, 40] = False
    goal = np.zeros_like(trav)
    goal[30, 70] = True
    d = distance_field(trav, goal, 0.05)
    path = descend(d, (30, 5), 1e9)
    assert path == descend_reference(d, (30, 5), 1e9)
    assert path[-1] == (30, 70) and len(path) > 60
