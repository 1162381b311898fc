"""The ipa map loader (common/ssag/ipa_maps.py): synthetic maps written to tmp_path with known
pixel classes and rooms, corrupt and missing files, and the three real maps of the data folder
(read only)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from common.ssag.ipa_maps import (
    IPA_RESOLUTION,
    IpaMapError,
    default_ipa_dir,
    label_gt_rooms,
    list_ipa_maps,
    load_ipa_map,
)
from common.ssag.segmentation_scoring import score_segmentation

IPA_DIR = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" /
           "ipa_room_maps").resolve()
REAL_COUNTS = {"Freiburg52_scan": 10, "lab_a_scan": 46, "lab_d_scan": 15}  # counted by hand


def write_map(d: Path, name: str, shape=(40, 50), gt_shape=None) -> np.ndarray:
    """Two rooms (x 5..23 and 26..44, y 5..34) split by a 2-px wall with a 10-px door, grey
    205 unknown around; furniture variant with a 4×4 grey-150 table in the left room. The gt
    closes the door with a one-pixel line. Returns the plain map image."""
    img = np.full(shape, 205, np.uint8)
    img[5:35, 5:45] = 254
    img[5:35, 24:26] = 0
    img[15:25, 24:26] = 254  # door
    cv2.imwrite(str(d / f"{name}.png"), img)
    furn = img.copy()
    furn[10:14, 10:14] = 150
    cv2.imwrite(str(d / f"{name}_furnitures.png"), furn)
    gt = img.copy()
    gt[15:25, 24] = 0
    if gt_shape is not None:
        gt = np.full(gt_shape, 205, np.uint8)
    cv2.imwrite(str(d / f"{name}_gt_segmentation.png"), gt)
    return img


def test_label_gt_rooms_uses_4_connectivity_and_drops_specks():
    g = np.zeros((30, 30), np.uint8)
    g[1:14, 1:14] = 255
    g[14:28, 14:28] = 255  # touches the first block only diagonally
    g[20:25, 2:6] = 255  # 20 px speck
    lab = label_gt_rooms(g)
    assert lab.dtype == np.int32
    assert lab.max() == 2 and lab[5, 5] == 1 and lab[20, 20] == 2 and lab[22, 3] == 0
    assert label_gt_rooms(g, min_cells=10)[22, 3] == 3  # raster order of first pixel
    g[5, 5] = 240  # not > 250: not free in the ground truth
    assert label_gt_rooms(g)[5, 5] == 0


def test_synthetic_map_pixel_classes_and_rooms(tmp_path):
    img = write_map(tmp_path, "tiny")
    (tmp_path / "orphan.png").write_bytes(b"")  # no ground truth: not listed
    assert list_ipa_maps(tmp_path) == ["tiny"]
    m = load_ipa_map(tmp_path, "tiny")
    assert m.name == "tiny" and not m.furniture
    assert m.shape == (40, 50) and m.resolution == IPA_RESOLUTION == 0.05
    np.testing.assert_array_equal(m.free, img == 254)
    np.testing.assert_array_equal(m.obstacle, img == 0)
    np.testing.assert_array_equal(m.unknown, img == 205)
    assert m.free.sum() == 30 * 40 - 30 * 2 + 10 * 2
    # free / unknown / obstacle partition the grid
    assert (m.free.astype(int) + m.unknown + m.obstacle == 1).all()
    # the door line splits the free space into the two rooms, left one first (raster order)
    assert m.n_gt_rooms == 2
    assert (m.gt_rooms[5:35, 5:24] == 1).all() and (m.gt_rooms[5:35, 26:45] == 2).all()
    assert (m.gt_rooms[15:25, 24] == 0).all() and (m.gt_rooms[15:25, 25] == 2).all()
    assert (m.gt_rooms[~m.free] == 0).all()


def test_furniture_variant_is_never_free(tmp_path):
    write_map(tmp_path, "tiny")
    f = load_ipa_map(tmp_path, "tiny", furniture=True)
    assert f.furniture
    assert not f.free[10:14, 10:14].any() and f.unknown[10:14, 10:14].all()
    plain = load_ipa_map(tmp_path, "tiny")
    assert (plain.free & ~f.free).sum() == 16
    np.testing.assert_array_equal(f.gt_rooms, plain.gt_rooms)  # same ground truth file


def test_colour_png_is_read_as_grey(tmp_path):
    img = write_map(tmp_path, "rgb")
    cv2.imwrite(str(tmp_path / "rgb.png"), np.dstack([img, img, img]))
    m = load_ipa_map(tmp_path, "rgb")
    np.testing.assert_array_equal(m.free, img == 254)


def test_missing_files_name_the_file(tmp_path):
    with pytest.raises(IpaMapError, match="not found"):
        list_ipa_maps(tmp_path / "nope")
    with pytest.raises(IpaMapError, match="missing_map.png"):
        load_ipa_map(tmp_path, "missing_map")
    write_map(tmp_path, "nogt")
    (tmp_path / "nogt_gt_segmentation.png").unlink()
    assert list_ipa_maps(tmp_path) == []
    with pytest.raises(IpaMapError, match="nogt_gt_segmentation.png"):
        load_ipa_map(tmp_path, "nogt")
    write_map(tmp_path, "nofurn")
    (tmp_path / "nofurn_furnitures.png").unlink()
    assert load_ipa_map(tmp_path, "nofurn").n_gt_rooms == 2  # plain needs no furniture file
    with pytest.raises(IpaMapError, match="nofurn_furnitures.png"):
        load_ipa_map(tmp_path, "nofurn", furniture=True)


@pytest.mark.parametrize("which", ["", "_gt_segmentation", "_furnitures"])
@pytest.mark.parametrize("content", [b"not a png at all", b"", b"\x89PNG\r\n\x1a\n\x00\x00"])
def test_corrupt_files_name_the_file(tmp_path, which, content):
    write_map(tmp_path, "bad")
    (tmp_path / f"bad{which}.png").write_bytes(content)
    with pytest.raises(IpaMapError, match=f"bad{which}.png"):
        load_ipa_map(tmp_path, "bad", furniture=which == "_furnitures")


def test_truncated_png_names_the_file(tmp_path):
    write_map(tmp_path, "cut")
    path = tmp_path / "cut.png"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(IpaMapError, match="cut.png"):
        load_ipa_map(tmp_path, "cut")


def test_shape_mismatch_names_both_files(tmp_path):
    write_map(tmp_path, "skew", gt_shape=(41, 50))
    with pytest.raises(IpaMapError, match="shape") as e:
        load_ipa_map(tmp_path, "skew")
    assert "skew.png" in str(e.value) and "skew_gt_segmentation.png" in str(e.value)


def test_default_dir_follows_the_data_env(monkeypatch, tmp_path):
    monkeypatch.setenv("SSAG_DATA_DIR", str(tmp_path))
    assert default_ipa_dir() == (tmp_path / "ipa_room_maps").resolve()
    monkeypatch.delenv("SSAG_DATA_DIR")
    assert default_ipa_dir() == IPA_DIR


@pytest.fixture(scope="module")
def real_dir() -> Path:
    if not IPA_DIR.is_dir():
        pytest.skip(f"ipa room maps not found at {IPA_DIR}")
    return IPA_DIR


def test_the_three_real_maps_load_with_known_room_counts(real_dir):
    assert list_ipa_maps(real_dir) == sorted(REAL_COUNTS)
    for name, n in REAL_COUNTS.items():
        plain = load_ipa_map(real_dir, name)
        furn = load_ipa_map(real_dir, name, furniture=True)
        assert plain.n_gt_rooms == furn.n_gt_rooms == n
        assert plain.shape == furn.shape == plain.gt_rooms.shape
        # furniture only removes free space (the drawings differ by < 1 % elsewhere)
        assert (furn.free & ~plain.free).sum() < 0.01 * plain.free.sum()
        assert (plain.free & ~furn.free).sum() > 5000
        # the ground truth is the map's free space cut by door lines: every gt room lies in
        # free space, and together they cover nearly all of it (door lines, specks < 2 %)
        gt = plain.gt_rooms
        assert plain.free[gt > 0].all()
        assert (gt > 0).sum() > 0.98 * plain.free.sum()
        # labels are 1..n, each room a single 4-connected region of more than 100 px
        assert set(np.unique(gt)) == set(range(n + 1))
        for k in range(1, n + 1):
            room = (gt == k).astype(np.uint8)
            assert room.sum() > 100
            assert cv2.connectedComponents(room, connectivity=4)[0] == 2
        s = score_segmentation(gt, gt)
        assert s.precision == s.recall == 1.0
