"""The numba Fast Marching port against scikit-fmm (bit for bit) and against hand values."""

from __future__ import annotations

import numpy as np
import pytest
import skfmm
from hypothesis import given, settings
from hypothesis import strategies as st

from common.world.task.fast_marching import march_from_sources
from common.world.task.geodesic import _has_front


def skfmm_outside(domain: np.ndarray, sources: np.ndarray, narrow: float) -> np.ndarray:
    """scikit-fmm's raw distance on the non-source domain cells, inf elsewhere."""
    phi = np.ma.MaskedArray(np.where(sources, -1.0, 1.0), mask=~domain)
    d = skfmm.distance(phi, dx=1.0, order=2, narrow=narrow)
    return np.where(np.ma.getmaskarray(d) | sources | ~domain, np.inf, np.ma.getdata(d))


@st.composite
def grids(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, float]:
    h = draw(st.integers(2, 40))
    w = draw(st.integers(2, 40))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    domain = rng.random((h, w)) > draw(st.floats(0.0, 0.5))
    sources = np.zeros((h, w), dtype=bool)
    for _ in range(draw(st.integers(1, 4))):
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        sources[r:r + int(rng.integers(1, 5)), c:c + int(rng.integers(1, 5))] = True
    domain |= sources
    narrow = draw(st.one_of(st.just(0.0), st.floats(1.0, 40.0)))
    return domain, sources, narrow


@settings(max_examples=150, deadline=None)
@given(grids())
def test_bit_identical_to_scikit_fmm(g: tuple[np.ndarray, np.ndarray, float]) -> None:
    domain, sources, narrow = g
    if not _has_front(sources, domain & ~sources):  # skfmm refuses a field with no zero level
        return
    np.testing.assert_array_equal(march_from_sources(domain, sources, narrow),
                                  skfmm_outside(domain, sources, narrow))


def test_straight_corridor_by_hand() -> None:
    # a 1-cell corridor: the zero level half a cell from the source, then one cell per cell
    domain = np.ones((1, 8), dtype=bool)
    sources = np.zeros_like(domain)
    sources[0, 0] = True
    d = march_from_sources(domain, sources)
    assert d[0, 0] == np.inf
    np.testing.assert_allclose(d[0, 1:], np.arange(7) + 0.5, atol=1e-12)
    # the narrow band stops the march past 3 cells
    d = march_from_sources(domain, sources, narrow=3.0)
    np.testing.assert_allclose(d[0, 1:4], [0.5, 1.5, 2.5], atol=1e-12)
    assert np.isinf(d[0, 4:]).all()


def test_walls_block_and_corner_cell_starts_nearer() -> None:
    domain = np.ones((5, 5), dtype=bool)
    domain[:, 2] = False  # a wall: the right half is unreachable
    sources = np.zeros_like(domain)
    sources[0, 0] = True
    d = march_from_sources(domain, sources)
    assert np.isinf(d[:, 2:]).all()
    assert d[0, 1] == 0.5 and d[1, 0] == 0.5
    # (1, 1) touches no source: second order from its two 0.5 neighbours
    assert d[1, 1] == pytest.approx(0.5 + np.sqrt(0.5), abs=1e-12)


def test_empty_and_mismatched_inputs() -> None:
    assert march_from_sources(np.zeros((0, 3), bool), np.zeros((0, 3), bool)).shape == (0, 3)
    with pytest.raises(ValueError, match="one 2-D shape"):
        march_from_sources(np.ones((3, 3), bool), np.ones((3, 4), bool))


def test_a_grid_beyond_the_kept_scratch_is_marched_alike(monkeypatch: pytest.MonkeyPatch) -> None:
    import common.world.task.fast_marching as fm

    rng = np.random.default_rng(3)
    domain = rng.random((30, 40)) > 0.2
    sources = np.zeros_like(domain)
    sources[10:12, 5:9] = True
    domain |= sources
    kept = march_from_sources(domain, sources)
    monkeypatch.setattr(fm, "KEEP_CELLS", 100)  # below this grid's (30+4)·(40+4) cells
    np.testing.assert_array_equal(march_from_sources(domain, sources), kept)
    np.testing.assert_array_equal(kept, skfmm_outside(domain, sources, 0.0))
