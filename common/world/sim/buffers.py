"""Reusable output blocks for the per-frame arrays of the renderer and the detector.

A fresh multi-megabyte ``np.empty`` / ``np.full`` per frame is page-faulted in by the OS every
time (measured: ≈ 1.5 ms for the renderer's 3.3 MB, ≈ 0.5 ms for the detector's 1.8 MB at
640 × 480), so each keeps a few blocks and hands one out again once nothing refers to it.
Every numpy view holds a reference to its base block, so a reference count of 3 (the pool's
list, the loop variable, the ``getrefcount`` argument) means that no array, view or buffer
export of an earlier frame is alive: a frame's arrays are never overwritten while in use.
"""

from __future__ import annotations

import sys

import numpy as np


class BlockPool:
    """Up to ``keep`` uint8 blocks of ``n_bytes``; :meth:`take` returns one nobody references
    (contents undefined), or a fresh block when all are in use. Not thread-safe."""

    def __init__(self, n_bytes: int, keep: int) -> None:
        if n_bytes < 0 or keep < 0:
            raise ValueError(f"BlockPool needs n_bytes >= 0 and keep >= 0, got {n_bytes}, {keep}")
        self.n_bytes = int(n_bytes)
        self.keep = int(keep)
        self._blocks: list[np.ndarray] = []

    def take(self) -> np.ndarray:
        for block in self._blocks:
            if sys.getrefcount(block) == 3:
                return block
        block = np.empty(self.n_bytes, dtype=np.uint8)
        if len(self._blocks) < self.keep:
            self._blocks.append(block)
        return block
