"""Frozen scene-level train/val/test splits.

The rule (version 1, never changed once results were reported with it): a scene's split is
drawn from the first 48 bits of ``sha256("<source>/<name>")`` read as a number
``u ∈ [0, 1)``: ``train`` if ``u < splits.train`` (0.70), ``val`` if ``u < train + val``
(0.85), else ``test``. It depends only on the source and the scene's name (the file stem for
R2V and ProcTHOR, ``gen_NNNNN`` for generated houses), so

* a scene never changes split when other files are added or removed;
* other plan sets in the same formats get the same treatment (or are evaluated whole with
  ``--split all``);
* test scenes are never used for training or tuning: the training code asks for ``train`` only.

With the shipped data this gives R2V 729 / 152 / 151, ProcTHOR 9 / 2 / 3 and the first 150
generated houses 111 / 14 / 25 (checked by ``tests/test_splits.py``).
"""

from __future__ import annotations

import hashlib
from typing import Literal

from common.config import SplitConfig

Split = Literal["train", "val", "test"]
SPLITS: tuple[Split, ...] = ("train", "val", "test")
SPLIT_CHOICES = ("train", "val", "test", "all")
SPLIT_RULE_VERSION = 1


def split_fraction(source: str, name: str) -> float:
    """The scene's position ``u ∈ [0, 1)`` in the hash order."""
    digest = hashlib.sha256(f"{source}/{name}".encode()).hexdigest()
    return int(digest[:12], 16) / float(16**12)


def split_of(source: str, name: str, splits: SplitConfig | None = None) -> Split:
    """Which split a scene belongs to (see the module docstring for the rule)."""
    s = splits or SplitConfig()
    u = split_fraction(source, name)
    if u < s.train:
        return "train"
    if u < s.train + s.val:
        return "val"
    return "test"


def check_split(split: str) -> str:
    """Validate a ``--split`` value (``train``, ``val``, ``test`` or ``all``)."""
    if split not in SPLIT_CHOICES:
        raise ValueError(f"unknown split {split!r}; expected one of {list(SPLIT_CHOICES)}")
    return split
