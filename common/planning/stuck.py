"""Stuck detection and recovery for the local planner (the dead-end oscillation of §4.4).

The paper lists "dead-end oscillation under the discrete action space" among SSAG's failure
modes (§4.4) and notes that a retreat needs consecutive turns then FORWARDs (§3.1 task
definition). :class:`StuckDetector` watches the executed actions and the estimated positions and
names one of four conditions:

* ``"collisions"``: ``stuck_collisions`` blocked FORWARDs with no successful FORWARD between;
* ``"no_progress"``: over the last ``stuck_window_steps`` steps the agent moved less than
  ``stuck_min_progress`` from where it was AND the planner's distance to the goal fell by less
  than that;
* ``"oscillation"``: ``oscillation_reversals`` immediate LEFT↔RIGHT reversals within the window;
* ``"revisits"``: the agent entered one ``revisit_cell_size`` grid cell more than
  ``max_cell_revisits`` times (looping between places).

:class:`Recovery` then takes over for a few steps: it scans the headings reachable by whole
turns (12 for 30°) along the traversable map, turns to the most open one (a blocked heading
after collisions is excluded, fewer turns break ties) and drives up to
``recovery_forward_steps`` FORWARDs along it, aborting at a collision. Planning resumes after.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from common.config import PlanningConfig
from common.world.sim.actions import Action


class StuckDetector:
    """Names a stuck condition from the executed actions and positions (module docstring)."""

    def __init__(self, config: PlanningConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget all history (new episode, or after a recovery)."""
        n = self.config.stuck_window_steps + 1
        self._positions: deque[tuple[float, float]] = deque(maxlen=n)
        self._distances: deque[float] = deque(maxlen=n)
        self._turns: deque[Action | None] = deque(maxlen=self.config.stuck_window_steps)
        self._collisions = 0
        self._entries: dict[tuple[int, int], int] = {}
        self._cell: tuple[int, int] | None = None

    def update(self, x: float, y: float, last_action: Action | None, collided: bool,
               distance: float) -> str | None:
        """Record one step (pose after ``last_action``, ``collided`` = that FORWARD was blocked,
        ``distance`` = the planner's current distance to its target) and return the stuck
        condition it completes, or ``None``. A detected condition clears the history."""
        c = self.config
        if last_action == Action.FORWARD:
            self._collisions = self._collisions + 1 if collided else 0
        self._turns.append(last_action if last_action in (Action.LEFT, Action.RIGHT) else None)
        self._positions.append((x, y))
        self._distances.append(distance)
        cell = (int(math.floor(x / c.revisit_cell_size)), int(math.floor(y / c.revisit_cell_size)))
        if cell != self._cell:
            self._entries[cell] = self._entries.get(cell, 0) + 1
            self._cell = cell
        reason = self._reason(cell)
        if reason is not None:
            self.reset()
        return reason

    def _reason(self, cell: tuple[int, int]) -> str | None:
        c = self.config
        if self._collisions >= c.stuck_collisions:
            return "collisions"
        turns = list(self._turns)
        reversals = sum(1 for a, b in zip(turns, turns[1:], strict=False)
                        if a is not None and b is not None and a != b)
        if reversals >= c.oscillation_reversals:
            return "oscillation"
        if self._entries.get(cell, 0) > c.max_cell_revisits:
            return "revisits"
        if len(self._positions) == self._positions.maxlen:
            (x0, y0), (x1, y1) = self._positions[0], self._positions[-1]
            d0, d1 = self._distances[0], self._distances[-1]
            gained = d0 - d1 if math.isfinite(d0) and math.isfinite(d1) else 0.0
            if math.hypot(x1 - x0, y1 - y0) < c.stuck_min_progress and \
                    gained < c.stuck_min_progress:
                return "no_progress"
        return None


def free_run(trav: np.ndarray, r: float, c: float, heading: float, max_cells: float) -> float:
    """Cells travelled from the continuous window position ``(r, c)`` (cell units, row = y) along
    ``heading`` before leaving ``trav`` or the window, sampled every half cell, at most
    ``max_cells``."""
    h, w = trav.shape
    dr, dc = math.sin(heading), math.cos(heading)
    s = 0.5
    while s <= max_cells:
        rr, cc = int(math.floor(r + s * dr)), int(math.floor(c + s * dc))
        if not (0 <= rr < h and 0 <= cc < w) or not trav[rr, cc]:
            return s - 0.5
        s += 0.5
    return max_cells


class Recovery:
    """A short scripted escape: turn to the most open heading, then FORWARD (module docstring)."""

    def __init__(self, config: PlanningConfig, turn_rad: float, step_m: float) -> None:
        self.config = config
        self.turn_rad = turn_rad
        self.step_m = step_m
        self._queue: deque[Action] = deque()
        self.reason: str | None = None

    @property
    def active(self) -> bool:
        return bool(self._queue)

    def cancel(self) -> None:
        self._queue.clear()
        self.reason = None

    def start(self, reason: str, trav: np.ndarray, r: float, c: float, yaw: float,
              res: float) -> None:
        """Plan the escape from window position ``(r, c)`` (cells) heading ``yaw`` on ``trav``."""
        n = max(1, int(round(2 * math.pi / self.turn_rad)))
        max_cells = self.config.recovery_scan_range / res
        best: tuple[float, int] | None = None
        for k in range(-(n // 2) + 1, n // 2 + 1):
            if k == 0 and reason == "collisions":
                continue  # the heading that keeps being blocked
            run = free_run(trav, r, c, yaw + k * self.turn_rad, max_cells)
            score = (run, -abs(k))
            if best is None or score > (best[0], -abs(best[1])):
                best = (run, k)
        assert best is not None
        run_m, k = best[0] * res, best[1]
        self._queue.clear()
        turn = Action.LEFT if k > 0 else Action.RIGHT
        self._queue.extend([turn] * abs(k))
        forwards = min(self.config.recovery_forward_steps, int(run_m // self.step_m))
        self._queue.extend([Action.FORWARD] * forwards)
        if not self._queue:  # nowhere open: turn in place (new views may reveal a way)
            self._queue.append(Action.LEFT)
        self.reason = reason

    def next_action(self, collided_last: bool, last_action: Action | None) -> Action | None:
        """The next scripted action, or ``None`` once done or aborted (a blocked FORWARD)."""
        if collided_last and last_action == Action.FORWARD:
            self.cancel()
            return None
        if not self._queue:
            self.reason = None
            return None
        return self._queue.popleft()
