"""The collision map: cells found blocked by a FORWARD that did not move (SemExp practice, §3.4).

Depth-based mapping misses what the camera does not see (low obstacles, thin legs, cells behind
the field of view); a blocked step is direct evidence. After a blocked FORWARD from pose
``(x, y, yaw)`` the cells whose centres lie in the strip ``collision_near ≤ u ≤ collision_far``
ahead and ``|v| ≤ width/2`` across (``u`` along the heading, ``v`` to the left) are marked: the
agent centre could not enter them. The strip starts ``collision_near`` ahead so the agent's own
cell stays free. As in SemExp, consecutive collisions widen the strip (``+collision_width_growth``
each, up to ``collision_max_width``); a successful FORWARD resets the width. Marks are not dilated
(they already describe where the centre cannot go) and last until :meth:`CollisionMap.reset`,
except that :meth:`CollisionMap.clear_disk` removes them around an agent they have enclosed.
"""

from __future__ import annotations

import math

import numpy as np

from common.config import PlanningConfig


class CollisionMap:
    """A bool grid of blocked cells, grown from blocked FORWARD steps (module docstring)."""

    def __init__(self, shape: tuple[int, int], resolution: float, config: PlanningConfig) -> None:
        self.resolution = float(resolution)
        self.config = config
        self.grid = np.zeros(shape, dtype=bool)
        self.consecutive = 0

    def reset(self, shape: tuple[int, int] | None = None) -> None:
        """Forget every mark (and optionally change the grid shape)."""
        self.grid = np.zeros(shape if shape is not None else self.grid.shape, dtype=bool)
        self.consecutive = 0

    def note_success(self) -> None:
        """A FORWARD moved: the next collision starts a new, narrow strip."""
        self.consecutive = 0

    def current_width(self) -> float:
        """Strip width (m) the next collision will mark."""
        c = self.config
        return min(c.collision_max_width, c.collision_width + c.collision_width_growth
                   * self.consecutive)

    def mark_ahead(self, x: float, y: float, yaw: float) -> int:
        """Mark the strip ahead of ``(x, y, yaw)`` (module docstring); returns how many cells
        became newly blocked."""
        c = self.config
        res = self.resolution
        width = self.current_width()
        self.consecutive += 1
        reach = math.hypot(c.collision_far, width / 2.0)
        h, w = self.grid.shape
        r0 = max(0, int(math.floor((y - reach) / res)))
        r1 = min(h, int(math.floor((y + reach) / res)) + 1)
        c0 = max(0, int(math.floor((x - reach) / res)))
        c1 = min(w, int(math.floor((x + reach) / res)) + 1)
        if r0 >= r1 or c0 >= c1:
            return 0
        rr, cc = np.mgrid[r0:r1, c0:c1]
        dx = (cc + 0.5) * res - x
        dy = (rr + 0.5) * res - y
        u = dx * math.cos(yaw) + dy * math.sin(yaw)
        v = -dx * math.sin(yaw) + dy * math.cos(yaw)
        strip = (u >= c.collision_near) & (u <= c.collision_far) & (np.abs(v) <= width / 2.0)
        block = self.grid[r0:r1, c0:c1]
        new = int((strip & ~block).sum())
        block |= strip
        return new

    def clear_disk(self, x: float, y: float, radius: float) -> int:
        """Remove the marks whose cell centres lie within ``radius`` of ``(x, y)``; returns how
        many were removed."""
        res = self.resolution
        h, w = self.grid.shape
        r0 = max(0, int(math.floor((y - radius) / res)))
        r1 = min(h, int(math.floor((y + radius) / res)) + 1)
        c0 = max(0, int(math.floor((x - radius) / res)))
        c1 = min(w, int(math.floor((x + radius) / res)) + 1)
        if r0 >= r1 or c0 >= c1:
            return 0
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disk = ((cc + 0.5) * res - x) ** 2 + ((rr + 0.5) * res - y) ** 2 <= radius * radius
        block = self.grid[r0:r1, c0:c1]
        n = int((block & disk).sum())
        block &= ~disk
        return n
