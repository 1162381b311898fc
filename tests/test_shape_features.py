"""The six geometric descriptors (v_geo, §3.2.2) against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.ssag.shape_features import (
    GEO_NAMES,
    measure_shape,
    min_area_rect_sides,
    shape_features,
)

RES = 0.05
SQRT2 = math.sqrt(2.0)


def rect(a: int, b: int) -> np.ndarray:
    """An a (rows) × b (columns) block of cells."""
    return np.ones((a, b), dtype=bool)


@pytest.mark.parametrize("a,b", [(1, 1), (1, 7), (3, 5), (20, 20), (10, 100), (37, 4)])
def test_rectangle_measures_are_exact(a: int, b: int) -> None:
    m = measure_shape(rect(a, b))
    assert m.area == a * b
    # perimeter of the union of cells: 2(a + b) exactly (bare arc length: 2(a + b) − 4)
    assert m.perimeter == pytest.approx(2 * (a + b), abs=1e-9)
    assert m.hull_area == pytest.approx(a * b)
    assert m.hull_perimeter == pytest.approx(2 * (a + b), abs=1e-5)
    assert (m.rect_minor, m.rect_major) == pytest.approx((min(a, b), max(a, b)))


def test_square_and_corridor_features() -> None:
    # 20×20 cells = 1 m × 1 m: area 1 m² / 50; perimeter 4 m / 30; aspect 1; convex;
    # compactness 4π·400 / 80² = π/4; complexity 0
    f = shape_features(rect(20, 20), RES, area_norm=50.0, perimeter_norm=30.0)
    assert f == pytest.approx([1 / 50, 4 / 30, 1.0, 1.0, math.pi / 4, 0.0], abs=1e-7)
    # corridor 10 × 100 cells = 0.5 × 5 m: aspect 0.1; P = 220 cells = 11 m;
    # compactness 4π·1000 / 220² = 0.25963
    f = shape_features(rect(10, 100), RES, 50.0, 30.0)
    assert f[GEO_NAMES.index("aspect_ratio")] == pytest.approx(0.1)
    assert f[1] == pytest.approx(11.0 / 30.0)
    assert f[4] == pytest.approx(4 * math.pi * 1000 / 220**2)
    assert f[0] == pytest.approx(1000 * RES * RES / 50.0)


def test_l_shape_by_hand() -> None:
    # 20×20 square minus its 10×10 top-right quarter: 300 cells.
    m_ = rect(20, 20)
    m_[:10, 10:] = False
    m = measure_shape(m_)
    assert m.area == 300
    # the cell outline is 80 cells long; the 8-connected chain cuts the one reflex corner
    # diagonally (√2 instead of 2): P = 80 − (2 − √2)
    assert m.perimeter == pytest.approx(80 - (2 - SQRT2), abs=1e-6)
    # hull over cell corners: (0,0) (10,0) (20,10) (20,20) (0,20): area 400 − 10·10/2 = 350,
    # perimeter 10 + 10√2 + 10 + 20 + 20
    assert m.hull_area == pytest.approx(350.0)
    assert m.hull_perimeter == pytest.approx(60 + 10 * SQRT2, abs=1e-4)
    f = shape_features(m_, RES)
    assert f[3] == pytest.approx(300 / 350)  # convexity = area / hull area = 6/7
    assert f[5] == pytest.approx(1 - (60 + 10 * SQRT2) / (80 - (2 - SQRT2)), abs=1e-6)
    assert f[4] == pytest.approx(4 * math.pi * 300 / (80 - 2 + SQRT2) ** 2, abs=1e-9)


def test_wide_l_shape_aspect() -> None:
    # 20 rows × 30 columns minus a 10 × 15 corner: 450 cells. The minimum-area rectangle is
    # the 20 × 30 box (the hull's slanted edge gives 36.1 × 25.0 = 900 > 600), aspect 2/3.
    m_ = rect(20, 30)
    m_[:10, 15:] = False
    m = measure_shape(m_)
    assert m.area == 450
    assert (m.rect_minor, m.rect_major) == pytest.approx((20.0, 30.0), abs=1e-4)
    assert shape_features(m_, RES)[2] == pytest.approx(2 / 3, abs=1e-5)


def test_rectangle_with_door_protrusion() -> None:
    # 20×20 room with a 6×1 doorway bump on its left side: 406 cells; the bump adds 2 to the
    # outline and makes 2 reflex corners: P = 82 − 2(2 − √2). Hull: 20×20 plus the trapezoid
    # of parallel sides 20 and 6, width 1 (area 13) -> 413; perimeter 60 + 6 + 2√(1 + 7²).
    m_ = np.zeros((20, 21), dtype=bool)
    m_[:, 1:] = True
    m_[7:13, 0] = True
    m = measure_shape(m_)
    assert m.area == 406
    assert m.perimeter == pytest.approx(82 - 2 * (2 - SQRT2), abs=1e-6)
    assert m.hull_area == pytest.approx(413.0)
    assert m.hull_perimeter == pytest.approx(66 + 2 * math.sqrt(50), abs=1e-4)
    assert (m.rect_minor, m.rect_major) == pytest.approx((20.0, 21.0), abs=1e-4)


def test_holes_are_filled_islands_ignored() -> None:
    full = measure_shape(rect(20, 20))
    holed = rect(20, 20)
    holed[5:10, 5:12] = False  # a bed the segmentation left out
    holed[7, 7] = True  # an island inside the hole
    assert measure_shape(holed) == full


def test_two_components_add_perimeters_share_a_hull() -> None:
    m_ = np.zeros((10, 30), dtype=bool)
    m_[0:10, 0:10] = True
    m_[0:10, 20:30] = True
    m = measure_shape(m_)
    assert m.area == 200
    assert m.perimeter == pytest.approx(80.0)
    assert m.hull_area == pytest.approx(300.0)  # the 10 × 30 box
    assert shape_features(m_, RES)[3] == pytest.approx(200 / 300)


def test_disk_is_more_compact_than_a_square() -> None:
    yy, xx = np.mgrid[:101, :101]
    disk = (yy - 50) ** 2 + (xx - 50) ** 2 <= 45**2
    f = shape_features(disk, RES)
    assert math.pi / 4 + 0.05 < f[4] <= 1.0
    assert f[2] == pytest.approx(1.0, abs=0.02)
    assert f[3] > 0.97


def test_empty_and_clipping_and_errors() -> None:
    assert shape_features(np.zeros((5, 5), bool), RES).tolist() == [0.0] * 6
    big = shape_features(rect(200, 200), RES, area_norm=50.0, perimeter_norm=30.0)
    assert big[0] == 1.0 and big[1] == 1.0  # 100 m² and 40 m are clipped
    with pytest.raises(ValueError, match="2-D"):
        measure_shape(np.ones((2, 2, 2)))
    with pytest.raises(ValueError, match="resolution"):
        shape_features(rect(2, 2), 0.0)


@st.composite
def blobs(draw: st.DrawFn) -> np.ndarray:
    h = draw(st.integers(4, 30))
    w = draw(st.integers(4, 30))
    m = np.zeros((h, w), dtype=bool)
    for _ in range(draw(st.integers(1, 4))):
        r0 = draw(st.integers(0, h - 1))
        c0 = draw(st.integers(0, w - 1))
        m[r0:r0 + draw(st.integers(1, h)), c0:c0 + draw(st.integers(1, w))] = True
    return m


@settings(max_examples=60, deadline=None)
@given(blobs(), st.integers(0, 7), st.integers(0, 7))
def test_invariant_under_translation_and_grid_symmetries(m: np.ndarray, dy: int,
                                                         dx: int) -> None:
    f = shape_features(m, RES)
    assert np.all((f >= 0) & (f <= 1))
    moved = np.zeros((m.shape[0] + 9, m.shape[1] + 9), dtype=bool)
    moved[dy:dy + m.shape[0], dx:dx + m.shape[1]] = m
    for other in (moved, m.T, m[::-1], m[:, ::-1], np.rot90(m)):
        np.testing.assert_allclose(shape_features(other, RES), f, atol=1e-5)


def test_tied_minimum_rectangles_take_the_squarest() -> None:
    # The hull of these two blocks has two minimum-area rectangles, 4 × 6 and
    # 3.33 × 7.21 (both 24 cells²), met in a different order by the transposed mask.
    m_ = np.zeros((4, 11), dtype=bool)
    m_[0, 5:8] = True
    m_[2:4, 8:11] = True
    for other in (m_, m_.T, np.rot90(m_)):
        m = measure_shape(other)
        assert (m.rect_minor, m.rect_major) == pytest.approx((4.0, 6.0), abs=1e-9)


def test_min_area_rect_of_a_rotated_rectangle() -> None:
    # a 2 × 5 rectangle turned by 30°: the calipers find its own sides
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    box = np.array([[0, 0], [5, 0], [5, 2], [0, 2]], dtype=float) @ np.array([[c, s], [-s, c]])
    assert min_area_rect_sides(box) == pytest.approx((2.0, 5.0))
