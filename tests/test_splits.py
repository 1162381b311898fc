"""Frozen scene-level splits: the documented rule, its counts on the shipped data, stability."""

from __future__ import annotations

import hashlib
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.config import SplitConfig
from common.world.splits import check_split, split_of

DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()


def _reference_rule(source: str, name: str) -> str:
    """The rule written out independently of the module: sha256, 48 bits, 0.70 / 0.85."""
    u = int(hashlib.sha256(f"{source}/{name}".encode()).hexdigest()[:12], 16) / 2**48
    return "train" if u < 0.70 else ("val" if u < 0.85 else "test")


@given(st.sampled_from(["r2v", "procthor", "generated"]), st.text(min_size=1, max_size=30))
def test_rule_matches_its_documentation(source, name):
    assert split_of(source, name) == _reference_rule(source, name)


def test_frozen_assignments_of_known_scenes():
    # Frozen: these must never change once results have been reported with them.
    assert split_of("procthor", "house_0") == "train"
    assert split_of("procthor", "house_1") == "test"
    assert split_of("procthor", "house_9") == "val"
    assert split_of("procthor", "house_14") == "val"
    assert split_of("procthor", "house_18") == "test"
    gen = Counter(split_of("generated", f"gen_{i:05d}") for i in range(150))
    assert gen == {"train": 111, "val": 14, "test": 25}


def test_r2v_counts_on_the_shipped_plans():
    d = DATA / "r2v"
    if not d.is_dir():
        pytest.skip(f"R2V data not found at {d}")
    names = [p.stem for p in d.glob("*.txt") if not p.name.startswith("LICENSE")]
    counts = Counter(split_of("r2v", n) for n in names)
    assert counts == {"train": 729, "val": 152, "test": 151}


def test_fractions_are_configurable_and_validated():
    s = SplitConfig(train=0.5, val=0.25)
    names = [f"n{i}" for i in range(4000)]
    c = Counter(split_of("r2v", n, s) for n in names)
    assert abs(c["train"] / 4000 - 0.5) < 0.03 and abs(c["val"] / 4000 - 0.25) < 0.03
    with pytest.raises(ValueError):
        check_split("dev")
