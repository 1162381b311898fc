"""Persistent room ids: growth, splits, merges, fresh ids, visits, and a growing real map."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import SegmentationConfig
from common.ssag.room_tracking import RoomTracker
from common.ssag.segmentation import segment_rooms

RES = 0.05


def blocks(shape, *items):
    out = np.zeros(shape, dtype=np.int32)
    for (r0, r1, c0, c1), v in items:
        out[r0:r1, c0:c1] = v
    return out


def ids_in(ids: np.ndarray, r: int, c: int) -> int:
    return int(ids[r, c])


def test_growing_room_keeps_its_id():
    t = RoomTracker()
    first = t.update(blocks((50, 50), ((0, 5, 0, 5), 3)))
    assert first[0, 0] == 1 and t.first_seen(1) == 0
    for k in range(6, 50, 4):  # IoU with the previous, smaller self drops below 0.2 quickly
        out = t.update(blocks((50, 50), ((0, k, 0, k), 1 + k % 3)))
        assert (out[:k, :k] == 1).all()
    assert t.current_ids == (1,) and t.records[1].last_seen == t.step


def test_split_keeps_the_id_for_the_larger_part():
    t = RoomTracker()
    t.update(blocks((20, 40), ((0, 20, 0, 40), 1)))
    out = t.update(blocks((20, 40), ((0, 20, 0, 15), 1), ((0, 20, 15, 40), 2)))
    assert ids_in(out, 0, 30) == 1  # the larger part (25 columns)
    assert ids_in(out, 0, 0) == 2
    assert t.records[2].split_from == 1 and t.first_seen(2) == 1


def test_merge_keeps_the_older_id_even_when_it_is_smaller():
    t = RoomTracker()
    t.update(blocks((20, 40), ((0, 20, 0, 10), 1)))  # id 1 at step 0
    t.update(blocks((20, 40), ((0, 20, 0, 10), 1), ((0, 20, 12, 40), 2)))  # id 2 at step 1
    out = t.update(blocks((20, 40), ((0, 20, 0, 40), 1)))  # merged; id 2 overlaps far more
    assert (out == 1).all()
    assert t.records[2].retired_into == 1 and t.records[1].merged == [2]
    # splitting again never revives the retired id
    out = t.update(blocks((20, 40), ((0, 20, 0, 10), 1), ((0, 20, 12, 40), 2)))
    assert ids_in(out, 0, 0) == 1 or ids_in(out, 0, 30) == 1
    assert set(np.unique(out).tolist()) == {0, 1, 3}


def test_unmatched_regions_get_fresh_ids_never_reused():
    t = RoomTracker()
    t.update(blocks((30, 30), ((0, 10, 0, 10), 1)))
    out = t.update(blocks((30, 30), ((20, 30, 20, 30), 1)))  # elsewhere: a new room
    assert ids_in(out, 25, 25) == 2
    out = t.update(blocks((30, 30), ((0, 10, 0, 10), 1)))  # room 1's place again: still new
    assert ids_in(out, 5, 5) == 3
    assert [t.first_seen(i) for i in (1, 2, 3)] == [0, 1, 2]
    assert t.history == [(1,), (2,), (3,)]


def test_weak_overlap_is_not_a_match():
    t = RoomTracker(SegmentationConfig(match_min_iou=0.2, match_min_containment=0.5))
    t.update(blocks((40, 40), ((0, 10, 0, 10), 1)))  # 100 cells
    # new region overlaps 30 cells of it: IoU = 30/370 < 0.2, containment 0.3 < 0.5
    out = t.update(blocks((40, 40), ((7, 37, 0, 10), 1)))
    assert ids_in(out, 20, 5) == 2
    # 60 % of the old room inside a much larger region: containment 0.6 >= 0.5 -> same room
    t2 = RoomTracker()
    t2.update(blocks((40, 40), ((0, 10, 0, 10), 1)))
    out = t2.update(blocks((40, 40), ((4, 40, 0, 40), 1)))
    assert ids_in(out, 20, 20) == 1


def test_visits_count_once_and_survive_merges():
    t = RoomTracker()
    t.update(blocks((20, 40), ((0, 20, 0, 15), 1), ((0, 20, 20, 40), 2)))
    assert t.visit(2) is True and t.visit(2) is False
    t.update(blocks((20, 40), ((0, 20, 0, 40), 1)))  # merged into the older id 1
    assert t.visit(1) is False  # one of its parts was visited
    with pytest.raises(KeyError):
        t.visit(99)


def test_bad_input():
    t = RoomTracker()
    t.update(np.zeros((5, 5), np.int32))
    with pytest.raises(ValueError, match="shape"):
        t.update(np.zeros((6, 5), np.int32))
    with pytest.raises(ValueError, match="integers"):
        t.update(np.zeros((5, 5), np.float32))
    with pytest.raises(ValueError, match=">= 0"):
        t.update(np.full((5, 5), -1, np.int32))
    with pytest.raises(ValueError, match="2-D"):
        t.update(np.zeros(5, np.int32))
    t.reset()
    assert t.update(np.zeros((6, 5), np.int32)).shape == (6, 5) and t.step == 0


@settings(max_examples=30, deadline=None)
@given(perm=st.permutations(list(range(1, 6))), seed=st.integers(0, 10_000))
def test_relabelling_does_not_change_ids(perm, seed):
    """The same partition with permuted label numbers keeps every id."""
    rng = np.random.default_rng(seed)
    cuts = np.sort(rng.choice(np.arange(5, 95), size=4, replace=False))
    base = np.zeros((20, 100), np.int32)
    for k, (a, b) in enumerate(zip(np.r_[0, cuts], np.r_[cuts, 100], strict=True)):
        base[:, a:b] = k + 1
    t = RoomTracker()
    first = t.update(base)
    lut = np.array([0, *perm], dtype=np.int32)
    second = t.update(lut[base])
    assert (first == second).all()


# --------------------------------------------------------------------------------------------
# a growing multi-room map, segmented online
# --------------------------------------------------------------------------------------------


def apartment() -> tuple[np.ndarray, list[tuple[slice, slice]]]:
    """A 1.5 m x 12 m corridor with three 4 m x 4 m rooms on each side, 0.9 m doors."""
    m, wt = 5, 3
    h = m + 80 + wt + 30 + wt + 80 + m
    f = np.zeros((h, m + 240 + m), dtype=bool)
    rooms = []
    corr_r0 = m + 80 + wt
    for k in range(3):
        c0 = m + k * 80 + (wt if k else 0)
        for r0, door_r in ((m, m + 80), (corr_r0 + 30 + wt, corr_r0 + 30)):
            sl = (slice(r0, r0 + 80), slice(c0, m + (k + 1) * 80))
            f[sl] = True
            rooms.append(sl)
            f[door_r : door_r + wt, m + k * 80 + 31 : m + k * 80 + 49] = True
    corr = (slice(corr_r0, corr_r0 + 30), slice(m, m + 240))
    f[corr] = True
    return f, [corr, *rooms]


@pytest.mark.parametrize("mode", ["paper", "adaptive"])
def test_ids_stay_stable_while_the_map_is_explored(mode):
    """Exploration reveals the corridor, then every room in two halves (door half first), in an
    order that keeps changing the raster-order numbering of segment_rooms: the tracked id of
    every room must not change from the moment its first half is seen."""
    free, rooms = apartment()
    corr, *side_rooms = rooms
    cfg = SegmentationConfig(mode=mode)
    explored = np.zeros_like(free)
    explored[corr] = True
    explored[:, :] |= False
    reveals = []
    for k in (5, 0, 3, 2, 1, 4):  # bottom-right, top-left, bottom-middle, ...
        rs, cs = side_rooms[k]
        top = rs.start < corr[0].start  # top rooms have their door at the bottom
        mid = (rs.start + rs.stop) // 2
        near = (slice(mid, rs.stop + 3), cs) if top else (slice(rs.start - 3, mid), cs)
        far = (slice(rs.start, mid), cs) if top else (slice(mid, rs.stop), cs)
        reveals += [(k, near), (k, far)]
    t = RoomTracker(cfg)
    ids = t.update(segment_rooms(free & explored, RES, cfg))
    corridor_id = int(np.unique(ids[corr])[0])
    raw_changed = False
    first: dict[int, int] = {}
    prev_raw = None
    for k, sl in reveals:
        explored[sl] = True
        raw = segment_rooms(free & explored, RES, cfg)
        ids = t.update(raw)
        assert np.unique(ids[corr]).tolist() == [corridor_id]
        rs, cs = side_rooms[k]
        vals = np.unique(ids[rs, cs][(free & explored)[rs, cs]])
        assert len(vals) == 1 and vals[0] not in (0, corridor_id)
        first.setdefault(k, int(vals[0]))
        for j, rid in first.items():  # every room seen so far keeps its id
            rsj, csj = side_rooms[j]
            assert np.unique(ids[rsj, csj][(free & explored)[rsj, csj]]).tolist() == [rid]
        if prev_raw is not None and raw[corr][0, 0] != prev_raw[corr][0, 0]:
            raw_changed = True  # the per-map numbering moved: tracking was needed
        prev_raw = raw
    assert raw_changed
    assert len(set(first.values())) == len(side_rooms)
    assert sorted(t.records) == list(range(1, len(rooms) + 1))  # no spurious ids
