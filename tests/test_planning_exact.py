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
