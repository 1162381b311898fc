"""The 8 symmetries of the square on maps and goal grids (the training's augmentation of
:mod:`common.policy.pretrain` and :mod:`common.potential.train`, and the goal-distance
network's test-time mean, :meth:`common.potential.model.GoalDistanceNet.for_goals`)."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["SYMMETRIES", "dihedral", "dihedral_pose", "undo_dihedral"]


def dihedral(t: Tensor, transform: tuple[bool, bool, bool]) -> Tensor:
    """One of the 8 symmetries of the square on the last two axes of ``t``: transpose
    (rows ↔ columns), then flip the rows, then the columns, each when its flag is set."""
    transpose, flip_rows, flip_cols = transform
    if transpose:
        t = t.transpose(-1, -2)
    if flip_rows:
        t = t.flip(-2)
    if flip_cols:
        t = t.flip(-1)
    return t


def dihedral_pose(pose: Tensor, transform: tuple[bool, bool, bool]) -> Tensor:
    """The pose vector ``(x, y, sin yaw, cos yaw)`` (x = column, y = row, normalised to the
    map side) under :func:`dihedral`'s map symmetry."""
    x, y, s, c = pose.unbind(1)
    transpose, flip_rows, flip_cols = transform
    if transpose:
        x, y, s, c = y, x, c, s
    if flip_rows:
        y, s = 1.0 - y, -s
    if flip_cols:
        x, c = 1.0 - x, -c
    return torch.stack([x, y, s, c], dim=1)


#: The 8 symmetries of the square as (transpose, flip rows, flip columns), in the order test-
#: time augmentation takes them: identity, the two mirrors' composition (a half turn) and the
#: transpose first, so that 2 and 4 are each closed sets (groups).
SYMMETRIES: tuple[tuple[bool, bool, bool], ...] = (
    (False, False, False), (False, True, True), (True, False, False), (True, True, True),
    (False, True, False), (False, False, True), (True, True, False), (True, False, True))


def undo_dihedral(t: Tensor, s: tuple[bool, bool, bool]) -> Tensor:
    """The inverse of :func:`dihedral` ``s``."""
    transpose, flip_rows, flip_cols = s
    if flip_cols:
        t = t.flip(-1)
    if flip_rows:
        t = t.flip(-2)
    if transpose:
        t = t.transpose(-1, -2)
    return t
