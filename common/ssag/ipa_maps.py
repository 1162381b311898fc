"""Loader of the ipa_room_segmentation test maps (``../shared/data/ipa_room_maps``).

These are real building occupancy maps with a hand-drawn ground-truth room segmentation,
compiled by Bormann et al. (ICRA 2016) for their room-segmentation comparison (data README).
Per map ``NAME`` there are three greyscale PNGs at 0.05 m per pixel:

* ``NAME.png``: the map. Pixel values are anti-aliased, so they are classified by thresholds:
  **free** = value > 250 (the threshold ipa_room_segmentation's own evaluation applies,
  ``cv::threshold(gt_map, bw, 250, 255, THRESH_BINARY)``), **obstacle** = value < 128 (closer to
  black than to white), **unknown** = everything in between (the grey 180/205/211 backgrounds).
* ``NAME_furnitures.png``: the same map with furniture drawn in (black outlines, grey fill);
  furniture is never free, whichever of obstacle/unknown its grey level falls in.
* ``NAME_gt_segmentation.png``: the ground truth: the map's free space with every doorway
  closed by a thin black line, so that each room is one connected white (> 250) region. Rooms
  are labelled as the **4-connected** components of the white pixels (4-connectivity, so that a
  one-pixel diagonal door line still separates; ipa's evaluation flood-fills with
  8-connectivity, which gives the same room count on the three maps here), numbered 1..n in
  raster order of their first pixel; components of at most ``min_gt_room_cells`` pixels (100 px
  = 0.25 m², the size below which ipa's evaluation discards rooms) are specks left over from
  the drawing (lab_d's ground truth has 138 of them, mostly single pixels) and get label 0.

Images are read with OpenCV; a 3- or 4-channel PNG is converted to grey (its alpha channel is
ignored). Grid conventions follow :mod:`common.world.scene`: row = image row (y), column = image
column (x), cell size :data:`IPA_RESOLUTION`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IPA_RESOLUTION = 0.05  #: metres per pixel of every ipa test map (data README)
FREE_ABOVE = 250  #: grey value above which a pixel is free (ipa's evaluation threshold)
OBSTACLE_BELOW = 128  #: grey value below which a pixel is an obstacle
MIN_GT_ROOM_CELLS = 100  #: gt components of at most this many pixels are specks (ipa: <= 100)

_GT_SUFFIX = "_gt_segmentation"
_FURNITURE_SUFFIX = "_furnitures"


def default_ipa_dir() -> Path:
    """``$SSAG_DATA_DIR/ipa_room_maps``, else ``../shared/data/ipa_room_maps`` of the project."""
    env = os.environ.get("SSAG_DATA_DIR")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
    return (root / "ipa_room_maps").resolve()


class IpaMapError(ValueError):
    """A missing, unreadable or inconsistent ipa map file; the message names the file."""


@dataclass(frozen=True)
class IpaMap:
    """One ipa test map: boolean free / unknown / obstacle grids and the labelled ground truth.

    ``gt_rooms`` is int32 with rooms 1..``n_gt_rooms`` and 0 elsewhere (walls, door lines,
    unknown space, specks). ``free``, ``unknown`` and ``obstacle`` partition the grid.
    """

    name: str
    furniture: bool
    free: np.ndarray
    unknown: np.ndarray
    obstacle: np.ndarray
    gt_rooms: np.ndarray
    resolution: float = IPA_RESOLUTION

    @property
    def n_gt_rooms(self) -> int:
        return int(self.gt_rooms.max(initial=0))

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.free.shape[0]), int(self.free.shape[1]))


def _read_grey(path: Path) -> np.ndarray:
    if not path.is_file():
        raise IpaMapError(f"ipa map file not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None or img.ndim != 2 or img.size == 0:
        raise IpaMapError(f"cannot decode ipa map image {path} (not a readable PNG)")
    if img.dtype != np.uint8:
        raise IpaMapError(f"ipa map image {path} has dtype {img.dtype}, expected 8-bit grey")
    return img


def label_gt_rooms(gt_grey: np.ndarray, min_cells: int = MIN_GT_ROOM_CELLS) -> np.ndarray:
    """Label the rooms of a ground-truth image: 4-connected components of pixels > 250.

    Components of at most ``min_cells`` pixels get 0; the others are numbered 1..n in raster
    order of their first pixel. Returns int32 labels of ``gt_grey``'s shape.
    """
    white = (gt_grey > FREE_ABOVE).astype(np.uint8)
    n, comp, stats, _ = cv2.connectedComponentsWithStats(white, connectivity=4, ltype=cv2.CV_32S)
    keep = np.zeros(n, dtype=np.int32)
    big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] > min_cells) + 1
    keep[big] = np.arange(1, len(big) + 1, dtype=np.int32)  # cv2 numbers in raster order
    return keep[comp]


def list_ipa_maps(directory: str | Path) -> list[str]:
    """Names ``NAME`` (sorted) for which both ``NAME.png`` and ``NAME_gt_segmentation.png`` exist.

    Raises :class:`IpaMapError` if ``directory`` is not a directory.
    """
    d = Path(directory)
    if not d.is_dir():
        raise IpaMapError(f"ipa map directory not found: {d}")
    names = []
    for p in d.glob("*.png"):
        stem = p.stem
        if stem.endswith(_GT_SUFFIX) or stem.endswith(_FURNITURE_SUFFIX):
            continue
        if (d / f"{stem}{_GT_SUFFIX}.png").is_file():
            names.append(stem)
    return sorted(names)


def load_ipa_map(directory: str | Path, name: str, furniture: bool = False) -> IpaMap:
    """Load map ``name`` (its ``_furnitures`` variant if ``furniture``) with its ground truth.

    Raises :class:`IpaMapError` naming the file when one is missing or cannot be decoded, or
    when the map and its ground truth differ in shape.
    """
    d = Path(directory)
    map_path = d / f"{name}{_FURNITURE_SUFFIX if furniture else ''}.png"
    gt_path = d / f"{name}{_GT_SUFFIX}.png"
    grey = _read_grey(map_path)
    gt_grey = _read_grey(gt_path)
    if grey.shape != gt_grey.shape:
        raise IpaMapError(
            f"map {map_path} has shape {grey.shape} but its ground truth {gt_path} has "
            f"shape {gt_grey.shape}; they must align pixel for pixel"
        )
    free = grey > FREE_ABOVE
    obstacle = grey < OBSTACLE_BELOW
    unknown = ~(free | obstacle)
    return IpaMap(
        name=name,
        furniture=furniture,
        free=free,
        unknown=unknown,
        obstacle=obstacle,
        gt_rooms=label_gt_rooms(gt_grey),
    )
