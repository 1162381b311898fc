"""Where segmentation works: the free space's bounding box, turned square to the walls (ours).

Two steps of ours around every segmentation mode (:func:`common.ssag.segmentation.
segment_rooms`):

* :func:`free_box`: the rows/columns of the grid that hold free cells, plus a margin. An
  online map is mostly unknown (a 480×480 map holds a few rooms early on); every mode only
  looks at F and treats everything outside it as blocked, and every neighbourhood it uses is
  at most ``margin`` cells wide, so segmenting the box and pasting the labels back gives the
  same labels as segmenting the whole grid (tested), in time proportional to the box.
* :func:`wall_angle` / :func:`to_wall_frame` (``SegmentationConfig.align_to_walls``): the map
  of an episode is in the frame of the start pose, at any angle to the house's walls, while
  the door lines of the adaptive mode (step 2b) are axis-aligned. The dominant wall direction
  (mod 90°) is the 4-fold circular mean of the free space's edge normals, 0.25·arg Σ |∇|·e^{4iφ}
  on a Gaussian-smoothed F; F is rotated by it (bilinear on the BLOCKED map, a cell is free
  only where no blocked cell contributes, so a 1-cell wall never opens), segmented, and the
  labels rotated back by nearest neighbour; the common post-processing then runs on the
  original F (:func:`~common.ssag.segmentation.postprocess` fills the cells the rotation lost).
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def free_box(free: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1): the bounding box of the free cells grown by ``margin``, clipped."""
    rows = np.flatnonzero(free.any(axis=1))
    cols = np.flatnonzero(free.any(axis=0))
    h, w = free.shape
    return (max(int(rows[0]) - margin, 0), min(int(rows[-1]) + margin + 1, h),
            max(int(cols[0]) - margin, 0), min(int(cols[-1]) + margin + 1, w))


def wall_angle(free_u8: np.ndarray) -> float:
    """The dominant wall direction of F, radians in [-π/4, π/4) (module docstring)."""
    f = cv2.GaussianBlur(free_u8.astype(np.float32), (5, 5), 1.2)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)
    on = mag > 0.05 * float(mag.max()) if mag.size and mag.max() > 0 else None
    if on is None or not on.any():
        return 0.0
    phi = np.arctan2(gy[on], gx[on]).astype(np.float64)
    z = np.sum(mag[on] * np.exp(4j * phi))
    if abs(z) < 1e-9:
        return 0.0
    a = float(np.angle(z)) / 4.0
    return (a + math.pi / 4) % (math.pi / 2) - math.pi / 4


def to_wall_frame(free_u8: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """F rotated by ``-angle`` into a canvas that holds all of it (uint8 0/1), and the 2×3
    affine matrix from the ORIGINAL grid to the canvas (for :func:`from_wall_frame`)."""
    h, w = free_u8.shape
    c, s = abs(math.cos(angle)), abs(math.sin(angle))
    nw, nh = int(math.ceil(w * c + h * s)) + 2, int(math.ceil(w * s + h * c)) + 2
    m = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), math.degrees(angle), 1.0)
    m[0, 2] += (nw - w) / 2.0
    m[1, 2] += (nh - h) / 2.0
    blocked = (1 - free_u8).astype(np.float32)
    rot = cv2.warpAffine(blocked, m, (nw, nh), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
    return (rot <= 1e-3).astype(np.uint8), m


def from_wall_frame(labels: np.ndarray, m: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Canvas labels (int32) back on the original grid of ``shape`` (nearest neighbour)."""
    h, w = shape
    return cv2.warpAffine(labels, m, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
