"""Room segmentation (§3.2.1 and our modes) against hand-built maps and the real ipa maps."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import SegmentationConfig
from common.ssag.ipa_maps import list_ipa_maps, load_ipa_map
from common.ssag.segmentation import segment_rooms
from common.ssag.segmentation_morphology import distance_levels, width_to_radius
from common.ssag.segmentation_scoring import score_segmentation
from common.world.raster import disk

RES = 0.05
MODES = ("paper", "iterative", "adaptive")
DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()
IPA_DIR = DATA / "ipa_room_maps"


def cfg(mode: str, **kw: float) -> SegmentationConfig:
    return SegmentationConfig(mode=mode, **kw)


def cells(m: float) -> int:
    return int(round(m / RES))


def two_rooms(width_a: float, width_b: float, height: float, door: float,
              wall: float = 0.15) -> tuple[np.ndarray, tuple[slice, slice], tuple[slice, slice]]:
    """Rooms A (left) and B (right) side by side, a vertical wall between with a centred door
    of ``door`` metres; 0.25 m of non-free margin around. Returns (free, A slices, B slices)."""
    m, wa, wb, hh, wt, dw = 5, cells(width_a), cells(width_b), cells(height), cells(wall), cells(
        door)
    f = np.zeros((hh + 2 * m, wa + wt + wb + 2 * m), dtype=bool)
    a = (slice(m, m + hh), slice(m, m + wa))
    b = (slice(m, m + hh), slice(m + wa + wt, m + wa + wt + wb))
    f[a] = f[b] = True
    r0 = m + hh // 2 - dw // 2
    f[r0 : r0 + dw, m + wa : m + wa + wt] = True
    return f, a, b


def uniform_label(labels: np.ndarray, sl: tuple[slice, slice]) -> int:
    vals = np.unique(labels[sl])
    assert len(vals) == 1, f"room split into labels {vals.tolist()}"
    assert vals[0] > 0
    return int(vals[0])


# --------------------------------------------------------------------------------------------
# metric conversions
# --------------------------------------------------------------------------------------------


def test_width_to_radius_cuts_exactly_the_openings_up_to_the_width():
    r = width_to_radius(0.9, RES)  # 18 cells -> radius 9.5
    assert r == pytest.approx(9.5)
    for w_cells in (17, 18, 19):
        f = np.zeros((60, 40), np.uint8)
        f[5:55, 10 : 10 + w_cells] = 1  # a corridor w cells wide
        core = cv2.erode(f, disk(r), borderType=cv2.BORDER_CONSTANT, borderValue=0)
        assert bool(core.any()) == (w_cells > 18), w_cells
        # the same cut read from the distance levels: a cell survives radius k iff level >= k
        assert int(distance_levels(f).max()) == (w_cells - 1) // 2


def test_disk_is_the_euclidean_disk():
    k = disk(2.0)
    assert k.shape == (5, 5) and k.sum() == 13  # offsets with dx²+dy² <= 4
    assert disk(0.5).sum() == 1


# --------------------------------------------------------------------------------------------
# hand-made maps with known answers
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["paper", "adaptive"])
def test_two_rooms_joined_by_a_door_are_two_rooms(mode):
    f, a, b = two_rooms(3.75, 4.0, 4.5, door=0.8)
    lab = segment_rooms(f, RES, cfg(mode))
    assert lab.max() == 2
    la, lb = uniform_label(lab, a), uniform_label(lab, b)
    assert la != lb
    assert set(np.unique(lab[f]).tolist()) == {1, 2}  # door cells belong to one of the two
    assert (lab[~f] == 0).all()


def test_iterative_keeps_a_small_pair_whole_and_splits_a_large_one():
    # Bormann's area window: a region is kept as soon as its ERODED area is <= max_room_area
    # (47 m²): two 17 m² rooms (union 34 m²) stay one room; two 7 m x 6 m rooms split, since
    # eroded by 0.35 m (one step before the 0.8 m door is cut) they still cover 67 m².
    f, a, b = two_rooms(3.75, 4.0, 4.5, door=0.8)
    lab = segment_rooms(f, RES, cfg("iterative"))
    assert lab.max() == 1
    f, a, b = two_rooms(7.0, 7.0, 6.0, door=0.8)
    lab = segment_rooms(f, RES, cfg("iterative"))
    assert lab.max() == 2 and uniform_label(lab, a) != uniform_label(lab, b)


def test_opening_wider_than_the_prior():
    # 1.6 m opening (wider than the 0.9 m doorway prior) between two 7 m x 6 m rooms.
    # paper: the erosion by the prior does not cut it -> one room (the known under-segmentation);
    # iterative: eroded by 0.75 m (a step before the cut) the union still covers 49.5 m² >
    # max_room_area, so the deeper erosion cuts it -> two;
    # adaptive: the opening is < 0.8 of the rooms' width -> two, whatever the rooms' size.
    f, a, b = two_rooms(7.0, 7.0, 6.0, door=1.6)
    assert segment_rooms(f, RES, cfg("paper")).max() == 1
    for mode in ("iterative", "adaptive"):
        lab = segment_rooms(f, RES, cfg(mode))
        assert lab.max() == 2, mode
        assert uniform_label(lab, a) != uniform_label(lab, b)
    # small rooms (union 18 m²): only adaptive splits them
    f, a, b = two_rooms(3.0, 3.0, 3.0, door=1.6)
    assert segment_rooms(f, RES, cfg("iterative")).max() == 1
    lab = segment_rooms(f, RES, cfg("adaptive"))
    assert lab.max() == 2 and uniform_label(lab, a) != uniform_label(lab, b)


def corridor_with_rooms() -> tuple[np.ndarray, list[tuple[slice, slice]]]:
    """A 1.5 m x 12 m corridor with four 3 m x 3 m rooms off its top side, 0.9 m doors."""
    m, wt = 5, 3
    f = np.zeros((m + 60 + wt + 30 + m, m + 240 + m), dtype=bool)
    rooms = []
    for k in range(4):
        sl = (slice(m, m + 60), slice(m + k * 60 + (wt if k else 0), m + (k + 1) * 60))
        f[sl] = True
        rooms.append(sl)
        c0 = m + k * 60 + 21
        f[m + 60 : m + 60 + wt, c0 : c0 + 18] = True  # door
    corr = (slice(m + 60 + wt, m + 60 + wt + 30), slice(m, m + 240))
    f[corr] = True
    return f, rooms + [corr]


@pytest.mark.parametrize("mode", MODES)
def test_corridor_with_rooms(mode):
    # the whole complex covers 54 m², still 24 m² when eroded to one step before the doors are
    # cut: the iterative mode needs max_room_area below that (its area window), others ignore it
    f, rooms = corridor_with_rooms()
    lab = segment_rooms(f, RES, cfg(mode, max_room_area=20.0))
    ids = [uniform_label(lab, sl) for sl in rooms]
    assert len(set(ids)) == 5 and lab.max() == 5


@pytest.mark.parametrize("mode", MODES)
def test_l_shaped_room_is_one_room(mode):
    f = np.zeros((120, 120), dtype=bool)
    f[5:115, 5:45] = True  # 2 m wide, 5.5 m long arm
    f[75:115, 5:115] = True  # 2 m wide, 5.5 m long arm
    lab = segment_rooms(f, RES, cfg(mode))
    assert lab.max() == 1 and (lab[f] == 1).all()


def alcove_map() -> tuple[np.ndarray, tuple[slice, slice], tuple[slice, slice], np.ndarray]:
    """Rooms A and B joined by a door; an 0.4 m wide alcove leaves A's bottom and runs under B,
    behind B's 0.4 m bottom wall: Euclidean-nearest to B, geodesically reachable through A."""
    f = np.zeros((112, 190), dtype=bool)
    a = (slice(10, 84), slice(10, 90))
    b = (slice(10, 84), slice(100, 180))
    f[a] = f[b] = True
    f[20:38, 90:100] = True  # 0.9 m door between A and B
    alcove = np.zeros_like(f)
    alcove[84:100, 80:88] = True  # down from A's bottom edge...
    alcove[92:100, 80:178] = True  # ...and right, under B (B's bottom wall: rows 84..91)
    f |= alcove
    return f, a, b, alcove


@pytest.mark.parametrize("mode", MODES)
def test_unassigned_cells_join_the_geodesically_nearest_room(mode):
    f, a, b, alcove = alcove_map()
    lab = segment_rooms(f, RES, cfg(mode, max_room_area=12.0))  # A ∪ B eroded: 17 m²
    la, lb = uniform_label(lab, a), uniform_label(lab, b)
    assert la != lb
    # the far end of the alcove is 0.4 m from B through the wall, > 4 m from B through A
    assert (lab[alcove] == la).all()
    far_end = (slice(92, 100), slice(170, 178))
    assert (lab[far_end] == la).all()


@pytest.mark.parametrize("mode", MODES)
def test_rooms_below_min_area_are_dropped_and_joined_geodesically(mode):
    # a 1.2 m x 1.2 m closet (1.44 m²) behind a 0.6 m door, with S_r = 2 m²
    f, a, b = two_rooms(6.0, 1.2, 1.2, door=0.6)
    f[:, : a[1].start] = False
    big = np.zeros_like(f)
    big[a[0].start : a[0].start + cells(5.0), a[1]] = True
    f |= big
    lab = segment_rooms(f, RES, cfg(mode, min_room_area=2.0))
    assert lab.max() == 1
    assert (lab[b] == 1).all()
    # with S_r = 1 m² the closet is a room of its own in paper and adaptive mode; the iterative
    # mode compares the ERODED area with S_r, and eroded to its doorway's level (0.3 m) the
    # closet covers only 0.36 m², so it is never kept
    lab = segment_rooms(f, RES, cfg(mode, min_room_area=1.0, max_room_area=20.0))
    if mode == "iterative":
        assert lab.max() == 1
    else:
        assert lab.max() == 2 and uniform_label(lab, b) != uniform_label(lab, a)


def test_free_components_without_a_room():
    f = np.zeros((80, 80), dtype=bool)
    f[5:45, 5:45] = True  # a 2 m x 2 m room
    f[60:70, 60:70] = True  # an isolated 0.25 m² speck: below A_min -> 0
    for mode in MODES:
        lab = segment_rooms(f, RES, cfg(mode))
        assert lab.max() == 1 and (lab[5:45, 5:45] == 1).all() and (lab[60:70, 60:70] == 0).all()
    # a 0.7 m x 3 m passage: no core survives the 0.9 m erosion, but it is >= A_min (2.1 m²)
    g = np.zeros((80, 80), dtype=bool)
    g[5:19, 5:65] = True
    assert (segment_rooms(g, RES, cfg("paper"))[g] == 1).all()


def test_paper_closing_fills_noise_holes():
    f, a, b = two_rooms(3.75, 4.0, 4.5, door=0.8)
    rng = np.random.default_rng(0)
    noisy = f.copy()
    rr = rng.integers(a[0].start, a[0].stop, 40)
    cc = rng.integers(a[1].start, a[1].stop, 40)
    noisy[rr, cc] = False  # single-cell sensor speckle inside room A
    for mode in ("paper", "adaptive"):
        lab = segment_rooms(noisy, RES, cfg(mode))
        assert lab.max() == 2, mode
        assert (lab[~noisy] == 0).all()  # labels only on free cells


def test_adaptive_ignores_furniture_but_not_walls():
    f, a, b = two_rooms(4.0, 4.0, 4.0, door=0.9)
    furnished = f.copy()
    # a 1 m x 2 m table in room A leaving 0.75 m passages around it, chairs in room B
    furnished[a[0].start + 20 : a[0].start + 60, a[1].start + 15 : a[1].start + 35] = False
    for k in range(4):  # 0.5 m chairs 0.5 m apart
        furnished[b[0].start + 10 + 20 * k : b[0].start + 20 + 20 * k, b[1].start + 40 :
                   b[1].start + 50] = False
    lab = segment_rooms(furnished, RES, cfg("adaptive"))
    assert lab.max() == 2
    assert len(np.unique(lab[a][furnished[a]])) == 1 and len(np.unique(lab[b][furnished[b]])) == 1
    # a 1-cell wall is a wall: the closing of the paper mode deletes it, adaptive keeps it
    g = np.zeros((90, 170), dtype=bool)
    g[5:85, 5:165] = True
    g[5:85, 85] = False  # thin wall from side to side, with a 0.9 m door
    g[36:54, 85] = True
    assert segment_rooms(g, RES, cfg("adaptive")).max() == 2
    assert segment_rooms(g, RES, cfg("paper")).max() == 1


# --------------------------------------------------------------------------------------------
# robustness
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_degenerate_inputs(mode):
    c = cfg(mode)
    for shape in ((0, 0), (0, 7), (5, 0)):
        out = segment_rooms(np.zeros(shape, bool), RES, c)
        assert out.shape == shape and out.dtype == np.int32
    z = segment_rooms(np.zeros((40, 30), bool), RES, c)
    assert z.dtype == np.int32 and not z.any()
    full = segment_rooms(np.ones((60, 90), bool), RES, c)
    assert full.max() == 1 and (full == 1).all()
    tiny = np.zeros((30, 30), bool)
    tiny[10:20, 10:20] = True  # 0.25 m² < A_min
    assert not segment_rooms(tiny, RES, c).any()
    one = np.ones((1, 1), bool)
    assert segment_rooms(one, 1.0, c).tolist() == [[1]]  # 1 m² at 1 m per cell


def test_bad_arguments_name_the_argument():
    good = np.ones((10, 10), bool)
    with pytest.raises(ValueError, match="free"):
        segment_rooms(good.astype(np.uint8), RES)
    with pytest.raises(ValueError, match="free"):
        segment_rooms(np.ones((3, 3, 3), bool), RES)
    with pytest.raises(ValueError, match="free"):
        segment_rooms([[True]], RES)  # type: ignore[arg-type]
    for res in (0.0, -1.0, float("nan"), float("inf"), True, "0.05"):
        with pytest.raises(ValueError, match="resolution"):
            segment_rooms(good, res)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="config"):
        segment_rooms(good, RES, {"mode": "paper"})  # type: ignore[arg-type]


@st.composite
def rectangle_layouts(draw):
    """A rows x cols grid of rectangular rooms (2.5-5 m sides), 0.15 m walls, 0.7-0.9 m doors
    on the walls of a random spanning tree, so every room is reachable."""
    nr, nc = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    hs = [cells(draw(st.floats(2.5, 5.0))) for _ in range(nr)]
    ws = [cells(draw(st.floats(2.5, 5.0))) for _ in range(nc)]
    m, wt = 5, 3
    rows = np.cumsum([m] + [h + wt for h in hs])
    cols = np.cumsum([m] + [w + wt for w in ws])
    f = np.zeros((rows[-1] - wt + m, cols[-1] - wt + m), dtype=bool)
    rooms = {}
    for i in range(nr):
        for j in range(nc):
            sl = (slice(rows[i], rows[i] + hs[i]), slice(cols[j], cols[j] + ws[j]))
            f[sl] = True
            rooms[(i, j)] = sl
    cells_all = [(i, j) for i in range(nr) for j in range(nc)]
    seen = {draw(st.sampled_from(cells_all))}
    while len(seen) < len(cells_all):  # grow a random spanning tree of doors
        frontier = sorted(c for c in cells_all if c not in seen and any(
            abs(c[0] - s[0]) + abs(c[1] - s[1]) == 1 for s in seen))
        i, j = draw(st.sampled_from(frontier))
        nbrs = sorted(n for n in seen if abs(n[0] - i) + abs(n[1] - j) == 1)
        ni, nj = draw(st.sampled_from(nbrs))
        door = cells(draw(st.floats(0.7, 0.9)))
        if ni != i:  # horizontal wall between rows min(i, ni) and max(i, ni)
            r = rows[max(i, ni)] - wt
            c0 = cols[j] + (ws[j] - door) // 2
            f[r : r + wt, c0 : c0 + door] = True
        else:
            c = cols[max(j, nj)] - wt
            r0 = rows[i] + (hs[i] - door) // 2
            f[r0 : r0 + door, c : c + wt] = True
        seen.add((i, j))
    return f, list(rooms.values())


@settings(max_examples=25, deadline=None)
@given(layout=rectangle_layouts(), mode=st.sampled_from(["paper", "adaptive"]))
def test_random_rectangle_layouts_recover_every_room(layout, mode):
    f, rooms = layout
    reachable = np.zeros_like(f)
    for sl in rooms:
        reachable[sl] = True
    lab = segment_rooms(f, RES, cfg(mode))
    ids = [uniform_label(lab, sl) for sl in rooms]
    assert len(set(ids)) == len(rooms)
    assert lab.max() == len(rooms)
    assert (lab[~f] == 0).all()


# --------------------------------------------------------------------------------------------
# the real ipa maps (Bormann et al. 2016)
# --------------------------------------------------------------------------------------------

# Per-room (headline) precision / recall averaged over the three maps, a little below what was
# measured (see the report of the segmentation issue), so that a regression fails.
THRESHOLDS = {  # (mode, furniture): (precision, recall)
    ("paper", False): (0.85, 0.97),
    ("paper", True): (0.85, 0.84),
    ("iterative", False): (0.72, 0.93),
    ("iterative", True): (0.77, 0.87),
    ("adaptive", False): (0.90, 0.97),
    ("adaptive", True): (0.89, 0.90),
}


@pytest.fixture(scope="module")
def ipa_maps():
    if not IPA_DIR.is_dir():
        pytest.skip(f"ipa room maps not found at {IPA_DIR}")
    names = list_ipa_maps(IPA_DIR)
    assert names == ["Freiburg52_scan", "lab_a_scan", "lab_d_scan"]
    return {(n, fur): load_ipa_map(IPA_DIR, n, fur) for n in names for fur in (False, True)}


def test_ipa_maps_scores_per_mode(ipa_maps):
    means = {}
    for mode in MODES:
        for fur in (False, True):
            scores = [score_segmentation(segment_rooms(m.free, m.resolution, cfg(mode)),
                                         m.gt_rooms)
                      for (n, f), m in ipa_maps.items() if f == fur]
            p = float(np.mean([s.precision for s in scores]))
            r = float(np.mean([s.recall for s in scores]))
            means[(mode, fur)] = (p, r)
            tp, tr = THRESHOLDS[(mode, fur)]
            assert p >= tp and r >= tr, (mode, fur, p, r)
    # the adaptive mode is at least as good as the iterative one on both variants
    for fur in (False, True):
        assert means[("adaptive", fur)][0] >= means[("iterative", fur)][0]
        assert means[("adaptive", fur)][1] >= means[("iterative", fur)][1]


def test_ipa_freiburg52_adaptive_finds_every_room(ipa_maps):
    m = ipa_maps[("Freiburg52_scan", False)]
    s = score_segmentation(segment_rooms(m.free, m.resolution, cfg("adaptive")), m.gt_rooms)
    assert s.n_segments == s.n_gt_rooms == 10
    assert s.precision > 0.98 and s.recall > 0.98


def test_adaptive_door_lines_split_open_front_cubicles_but_not_a_corridor():
    # a 12 m × 1.5 m corridor with a row of four 2.5 m × 2 m cubicles along its south side,
    # each open to the corridor over 1.9 m between two 0.3 m wall stubs: the openings are about
    # as wide as the cubicles are deep, so only the door lines separate them
    m, wall = 5, 3
    h, w = m + cells(1.5) + wall + cells(2.0) + m, 2 * m + 4 * cells(2.5) + 5 * wall
    f = np.zeros((h, w), dtype=bool)
    top = m
    row = top + cells(1.5) + wall
    f[top:top + cells(1.5), m:w - m] = True
    x = m + wall
    cubicles = []
    for _ in range(4):
        f[row:row + cells(2.0), x:x + cells(2.5)] = True
        f[row - wall:row, x + cells(0.3):x + cells(2.5) - cells(0.3)] = True  # the opening
        cubicles.append((slice(row, row + cells(2.0)), slice(x, x + cells(2.5))))
        x += cells(2.5) + wall
    lab = segment_rooms(f, RES, cfg("adaptive"))
    ids = [np.unique(lab[c]) for c in cubicles]
    assert all(len(i) == 1 and i[0] > 0 for i in ids), ids
    assert len({int(i[0]) for i in ids}) == 4
    corridor = np.unique(lab[top:top + cells(1.5), m:w - m])
    assert len(corridor) == 1 and corridor[0] not in {int(i[0]) for i in ids}
    # without door lines the cubicles are not separated from each other and the corridor
    off = segment_rooms(f, RES, cfg("adaptive", door_line_max_width=0.0))
    assert off.max() < 5


# --------------------------------------------------------------------------------------------
# the frame segmentation works in: crop to F (exact), turn square to the walls
# --------------------------------------------------------------------------------------------


@settings(max_examples=12, deadline=None)
@given(layout=rectangle_layouts(), mode=st.sampled_from(["paper", "iterative", "adaptive"]),
       offset=st.tuples(st.integers(0, 120), st.integers(0, 120)))
def test_cropping_to_free_space_gives_the_labels_of_the_whole_grid(layout, mode, offset):
    f, _ = layout
    big = np.zeros((f.shape[0] + 160, f.shape[1] + 160), dtype=bool)
    big[offset[0]:offset[0] + f.shape[0], offset[1]:offset[1] + f.shape[1]] = f
    big[3:20, 3:30] = True  # a second patch far away: the box spans both
    whole = segment_rooms(big, RES, cfg(mode, crop_to_free=False))
    np.testing.assert_array_equal(segment_rooms(big, RES, cfg(mode)), whole)


def test_cropping_is_exact_on_an_ipa_map_in_a_large_grid(ipa_maps):
    m = ipa_maps[("Freiburg52_scan", True)]
    h, w = m.free.shape
    big = np.zeros((h + 300, w + 200), dtype=bool)
    big[250:250 + h, 20:20 + w] = m.free
    for mode in ("paper", "adaptive"):
        whole = segment_rooms(big, m.resolution, cfg(mode, crop_to_free=False))
        np.testing.assert_array_equal(segment_rooms(big, m.resolution, cfg(mode)), whole)


@pytest.mark.parametrize("deg", [0.0, 12.0, 30.0, -37.0])
def test_wall_angle_of_a_rotated_house(deg):
    from common.ssag.segmentation_frame import wall_angle

    f, _, _ = two_rooms(4.0, 3.0, 3.0, 0.9)
    big = np.zeros((400, 400), np.uint8)
    big[150:150 + f.shape[0], 100:100 + f.shape[1]] = f
    rot = cv2.warpAffine(big, cv2.getRotationMatrix2D((200, 200), deg, 1.0), (400, 400),
                         flags=cv2.INTER_NEAREST)
    assert np.degrees(wall_angle(rot)) == pytest.approx(-deg, abs=1.0)


def _cubicle_row() -> np.ndarray:
    """The corridor with four open-front cubicles of the door-line test above."""
    m, wall = 5, 3
    h, w = m + cells(1.5) + wall + cells(2.0) + m, 2 * m + 4 * cells(2.5) + 5 * wall
    f = np.zeros((h, w), dtype=bool)
    row = m + cells(1.5) + wall
    f[m:m + cells(1.5), m:w - m] = True
    x = m + wall
    for _ in range(4):
        f[row:row + cells(2.0), x:x + cells(2.5)] = True
        f[row - wall:row, x + cells(0.3):x + cells(2.5) - cells(0.3)] = True
        x += cells(2.5) + wall
    return f


def test_aligned_door_lines_cut_open_front_cubicles_at_any_angle():
    """On the plan adaptive's axis-aligned door lines give 5 rooms (4 cubicles, 1 corridor);
    turned by 30° (as an online map is) only with align_to_walls. The rotation never opens a
    wall: no label falls outside F."""
    f = _cubicle_row().astype(np.uint8)
    big = np.zeros((480, 480), np.uint8)
    big[200:200 + f.shape[0], 100:100 + f.shape[1]] = f
    rot = cv2.warpAffine(big, cv2.getRotationMatrix2D((240, 240), 30.0, 1.0), (480, 480),
                         flags=cv2.INTER_NEAREST).astype(bool)
    assert segment_rooms(big.astype(bool), RES, cfg("adaptive")).max() == 5
    assert segment_rooms(rot, RES, cfg("adaptive")).max() < 5
    lab = segment_rooms(rot, RES, cfg("adaptive", align_to_walls=True))
    assert lab.max() == 5 and (lab[~rot] == 0).all() and (lab[rot] > 0).mean() > 0.99
