"""Straight motion on the navigable grid: the collision rule of the environment and the
mobility of an episode start.

* :func:`segment_navigable` is the rule :class:`~common.world.sim.env.ObjectNavEnv` applies to
  every FORWARD: the straight path from ``a`` to ``b`` is sampled at ``n = max(1, ⌈|ab| /
  (δ/2)⌉)`` evenly spaced points after ``a`` (``b`` included, ``a`` not), and the move is free
  only if each point's cell (``⌊y/δ⌋, ⌊x/δ⌋``) is on the grid and navigable.
* :func:`can_move` asks whether a FORWARD of ``step`` metres from ``(x, y)`` is free for at
  least one of ``headings`` evenly spaced headings. A navigable cell can still fail it: a
  single navigable cell at the end of a navigable strip one cell wide (a corridor exactly as
  wide as the agent plus one cell) has navigable neighbours, so its geodesic distance to the goal
  is finite, yet every straight step of 0.25 m from it crosses a cell the agent's body may not
  enter. An agent started there cannot move at all (one such start in the 800 episodes of the
  shipped sets, ``03_26_cde2…_0001:semexp-001`` in ``val_std``: 500 steps, path length 0 for
  every agent). Episode generation redraws such starts
  (:func:`common.world.task.episodes.generate_episodes`: the episodes of training, of the
  collectors and of ``bench nav`` without an episode file). The standard sets of
  :mod:`common.world.task.episode_sets` do not check it: their files are frozen, so that every
  paired figure measured on them stays comparable, and the one immobile start among them is
  pinned by ``tests/test_motion.py``. Add the check to ``scene_candidates`` when the sets are
  next regenerated.
"""

from __future__ import annotations

import math

import numpy as np

#: Headings tried by :func:`can_move` (every 2°): finer than the actuation noise of a turn.
MOBILITY_HEADINGS = 180


def segment_navigable(navigable: np.ndarray, resolution: float, x0: float, y0: float,
                      x1: float, y1: float) -> bool:
    """True if every sample of the straight path (x0, y0) → (x1, y1) lies on a navigable cell
    of ``navigable`` (bool ``H×W``, cells of ``resolution`` m); the sampling is the module
    docstring's."""
    n = max(1, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / (resolution / 2.0))))
    h, w = navigable.shape
    for k in range(1, n + 1):
        t = k / n
        x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        r, c = int(math.floor(y / resolution)), int(math.floor(x / resolution))
        if not (0 <= r < h and 0 <= c < w) or not navigable[r, c]:
            return False
    return True


def can_move(navigable: np.ndarray, resolution: float, x: float, y: float, step: float,
             headings: int = MOBILITY_HEADINGS) -> bool:
    """True if a straight move of ``step`` m from (x, y) is free (:func:`segment_navigable`)
    for at least one of ``headings`` headings ``2πk / headings``."""
    if headings < 1:
        raise ValueError(f"headings must be >= 1, got {headings}")
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step must be a finite length > 0 m, got {step}")
    for k in range(headings):
        t = 2.0 * math.pi * k / headings
        if segment_navigable(navigable, resolution, x, y, x + step * math.cos(t),
                             y + step * math.sin(t)):
            return True
    return False
