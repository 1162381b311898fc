"""A simulated instance-segmentation detector standing in for Mask R-CNN (§4.1).

Input per frame: the rendered instance image (int32 ``H×W`` of :class:`ObjectInstance` ids,
``0`` = no object) and depth (float32 ``H×W``, m). Output: :class:`Detections` — a label image
(int16, ``-1`` = nothing, else an ``OBJECT_CLASSES`` index), a confidence image (float32, ``0``
exactly where the label is ``-1``) and one :class:`Detection` record per mask. Consumers apply the
0.9 confidence threshold of §4.1 themselves (:meth:`Detections.above`).

Model (fields of :class:`common.config.DetectorConfig`):

* **Recall.** A visible instance of a class (category ≥ 0) with ``A`` visible pixels at median
  depth ``d`` (taken over at most ``MEDIAN_SAMPLE`` regularly spaced pixels) has mean recall
  ``p̄ = max_recall · σ((log2 A − log2 area50_px) / area_softness_log2) ·
  exp(−d / distance_scale_m)``. Persistence: at :meth:`reset` each
  instance draws a difficulty ``z ~ N(0, 1)``; in a frame it is detected iff
  ``Φ(√ρ·z + √(1−ρ)·ε) < p̄`` with a fresh ``ε ~ N(0, 1)`` and ``ρ = difficulty_correlation``.
  The latent is standard normal, so the per-frame probability averaged over instances is
  exactly ``p̄`` (a Gaussian copula), while a hard instance (large ``z``) is missed frame after
  frame: its recall is ``Φ((Φ⁻¹(p̄) − √ρ·z)/√(1−ρ))``. Two frames of one instance are both
  detected with probability ``Φ₂(Φ⁻¹(p̄), Φ⁻¹(p̄); ρ)`` (``1/4 + asin(ρ)/2π`` at ``p̄ = ½``).
* **Confusion.** The same copula with its own persistent latent gives a per-frame confusion
  probability of exactly ``confusion_prob``; a confused detection takes the instance's confused
  class, drawn once per episode from :data:`CONFUSION_TABLE` (weights below).
* **Confidence.** One score per mask, ``clip(N(mean, std), 0.001, 1)`` with
  ``tp_confidence_mean/std`` for correct labels, ``confused_confidence_mean`` and
  ``fp_confidence_mean`` with ``other_confidence_std`` for confused labels and false positives
  (the config means are the means *before* clipping).
* **Masks.** The visible pixels eroded by a disk of radius ``mask_erode_px`` (3×3 cross at 1);
  the image border is not an object boundary and is not eroded. A mask eroded to nothing is
  dropped.
* **False positives.** ``Poisson(false_positives_per_frame)`` blobs per frame: filled ellipses of
  log-uniform area in ``[fp_min_area_px, fp_max_area_px]`` (aspect 1–2.5, any orientation, centre
  uniform where the ellipse fits in the image), of a uniformly random class, drawn only on pixels
  with no detection; a centre that falls on a detection is redrawn (up to 10 times, then the blob
  is dropped). ``OTHER_OBJECT`` instances (−1) are never detected as themselves and are not
  special for false positives: blobs land on them in proportion to their image area like on walls
  and floor. A false positive has ``instance_id`` 0 and ``true_category`` −1.
* ``enabled=False`` is a perfect detector: every visible non-OTHER instance with its true class,
  unchanged mask, confidence 1, no false positives.

Confusion table (``CONFUSION_TABLE``, weights per row). Our judgement of the mix-ups typical of a
COCO-trained Mask R-CNN indoors, by visual and functional similarity — not a measured confusion
matrix: upholstered furniture of similar shape (chair/couch/bed; chairs tucked under a dining
table share its mask), white bathroom ceramics (toilet/sink), kitchen appliance fronts
(oven/refrigerator; an oven's black glass door/tv), small shelf clutter of similar silhouette
(vase/bottle/cup, a potted plant's pot/vase, flat or round wall and shelf items book/clock/tv)::

    chair → couch .7, dining table .3      couch → chair .6, bed .4
    potted plant → vase 1                   bed → couch 1
    toilet → sink 1                         tv → oven .6, clock .4
    dining table → chair 1                  oven → refrigerator .6, tv .4
    sink → toilet 1                         refrigerator → oven 1
    book → tv .5, clock .5                  clock → tv .5, book .5
    vase → potted plant .5, bottle .3, cup .2
    cup → bottle .5, vase .5                bottle → cup .5, vase .5

Cost: one numba pass over the frame (areas, bounding boxes, input checks), then work on each
visible instance's bounding-box crop only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numba import njit

from common.categories import NUM_OBJECT_CLASSES, OBJECT_CLASSES, OTHER_OBJECT, object_index
from common.config import DetectorConfig
from common.world.scene import ObjectInstance
from common.world.sim.buffers import BlockPool

#: Masks larger than this take their median depth from a regular subsample of this many pixels
#: (the quantile error of such a sample is ~0.4 %; the exact median of 300k px costs ~3 ms).
MEDIAN_SAMPLE = 16384

#: Output blocks (labels + confidence, 1.8 MB at 640 × 480) a detector keeps for reuse.
POOL_BLOCKS = 4

#: Lowest confidence a mask can have, so that confidence 0 always means "no detection".
CONFIDENCE_FLOOR = 1e-3

CONFUSION_TABLE: dict[str, dict[str, float]] = {
    "chair": {"couch": 0.7, "dining table": 0.3},
    "couch": {"chair": 0.6, "bed": 0.4},
    "potted plant": {"vase": 1.0},
    "bed": {"couch": 1.0},
    "toilet": {"sink": 1.0},
    "tv": {"oven": 0.6, "clock": 0.4},
    "dining table": {"chair": 1.0},
    "oven": {"refrigerator": 0.6, "tv": 0.4},
    "sink": {"toilet": 1.0},
    "refrigerator": {"oven": 1.0},
    "book": {"tv": 0.5, "clock": 0.5},
    "clock": {"tv": 0.5, "book": 0.5},
    "vase": {"potted plant": 0.5, "bottle": 0.3, "cup": 0.2},
    "cup": {"bottle": 0.5, "vase": 0.5},
    "bottle": {"cup": 0.5, "vase": 0.5},
}


def _confusion_arrays() -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    rows = []
    for name in OBJECT_CLASSES:
        row = CONFUSION_TABLE[name]
        idx = np.array([object_index(k) for k in row], dtype=np.int64)
        w = np.array(list(row.values()), dtype=np.float64)
        if not math.isclose(float(w.sum()), 1.0) or object_index(name) in idx:
            raise AssertionError(f"CONFUSION_TABLE[{name!r}] must sum to 1 and exclude itself")
        rows.append((idx, np.cumsum(w)))
    return tuple(rows)


_CONFUSION = _confusion_arrays()


def confusion_neighbours(category: int) -> tuple[int, ...]:
    """Indices of the classes ``category`` can be confused into."""
    return tuple(int(i) for i in _CONFUSION[category][0])


@dataclass(frozen=True)
class Detection:
    """One output mask. ``instance_id`` 0 and ``true_category`` −1 mark a false positive;
    ``area_px`` is the size of the output (eroded) mask, ``visible_px`` the instance's visible
    pixels (a false positive's drawn blob), ``depth_m`` their median depth, ``bbox`` the
    (row0, col0, row1, col1) half-open box of the visible pixels."""

    instance_id: int
    true_category: int
    label: int
    confidence: float
    area_px: int
    visible_px: int
    depth_m: float
    bbox: tuple[int, int, int, int]

    @property
    def is_false_positive(self) -> bool:
        return self.instance_id == 0

    @property
    def is_confused(self) -> bool:
        return self.instance_id != 0 and self.label != self.true_category


@dataclass(frozen=True, eq=False)
class Detections:
    """Per-pixel labels (int16, −1 = none), confidences (float32, 0 = none) and the masks."""

    labels: np.ndarray
    confidence: np.ndarray
    instances: list[Detection] = field(default_factory=list)

    def above(self, threshold: float) -> np.ndarray:
        """Bool ``H×W``: pixels whose detection confidence is strictly above ``threshold``
        (``above(0)`` is every detected pixel)."""
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"confidence threshold must be in [0, 1], got {threshold}")
        return self.confidence > threshold


@njit(cache=True)
def _scan(inst, depth, lut):  # pragma: no cover - compiled
    """Areas and bounding boxes per object index, plus the first bad depth / id.

    Per row: a branch-free count of the bad depths (vectorised; the row is searched only when
    it holds one), then the ids run by run (an object's pixels of one row are mostly one run),
    so each run costs one lookup and one box update."""
    h, w = inst.shape
    n = lut.max() + 1 if lut.size else 0
    area = np.zeros(n, np.int64)
    box = np.empty((n, 4), np.int64)  # r0, c0, r1, c1 (half-open)
    box[:, 0] = h
    box[:, 1] = w
    box[:, 2] = 0
    box[:, 3] = 0
    bad_depth = np.full(3, -1.0)  # row, col, value
    bad_id = np.full(3, -1, np.int64)  # row, col, id
    n_bad_depth = 0
    n_bad_id = 0
    nl = lut.size
    for r in range(h):
        drow = depth[r]
        n_bad_row = 0
        for c in range(w):
            d = drow[c]
            n_bad_row += np.int64(not ((d >= 0.0) & (d < np.inf)))  # NaN fails both
        if n_bad_row:
            if n_bad_depth == 0:
                for c in range(w):
                    d = drow[c]
                    if not (d >= 0.0 and d < np.inf):
                        bad_depth[0] = r
                        bad_depth[1] = c
                        bad_depth[2] = d
                        break
            n_bad_depth += n_bad_row
        irow = inst[r]
        c = 0
        while c < w:
            v = irow[c]
            c1 = c + 1
            while c1 < w and irow[c1] == v:
                c1 += 1
            if v != 0:
                k = lut[v] if 0 < v < nl else -1
                if k < 0:
                    if n_bad_id == 0:
                        bad_id[0] = r
                        bad_id[1] = c
                        bad_id[2] = v
                    n_bad_id += c1 - c
                else:
                    area[k] += c1 - c
                    if r < box[k, 0]:
                        box[k, 0] = r
                    if c < box[k, 1]:
                        box[k, 1] = c
                    if r + 1 > box[k, 2]:
                        box[k, 2] = r + 1
                    if c1 > box[k, 3]:
                        box[k, 3] = c1
            c = c1
    return area, box, n_bad_depth, bad_depth, n_bad_id, bad_id


def _phi(x: float) -> float:
    """Standard normal CDF."""
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


class SimulatedDetector:
    """The detector of one scene's ``objects``; call :meth:`reset` at each episode start and
    :meth:`detect` every step (model: module docstring)."""

    def __init__(self, config: DetectorConfig, objects: Sequence[ObjectInstance]) -> None:
        self.config = config
        self.objects = tuple(objects)
        ids = np.array([o.id for o in self.objects], dtype=np.int64)
        if len(set(ids.tolist())) != len(ids):
            raise ValueError("SimulatedDetector: duplicate object ids in objects")
        if len(ids) and ids.max() >= 2**31 - 1:
            raise ValueError(f"SimulatedDetector: object id {ids.max()} does not fit int32")
        self._ids = ids
        self._cats = np.array([o.category for o in self.objects], dtype=np.int64)
        self._lut = np.full(int(ids.max()) + 1 if len(ids) else 1, -1, dtype=np.int32)
        self._lut[ids] = np.arange(len(ids), dtype=np.int32)
        self._order = np.argsort(ids, kind="stable")  # process instances by ascending id
        r = config.mask_erode_px
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        self._z_det: np.ndarray | None = None
        self._z_conf = np.zeros(len(ids))
        self._confused_to = np.full(len(ids), -1, dtype=np.int64)
        self._pool: BlockPool | None = None  # output images, made at the first frame's shape
        self._pool_shape = (0, 0)

    # ---- episode state ---------------------------------------------------------------------

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode: draw every instance's persistent detection and confusion latents
        and its confused class (draw order: detection latents, confusion latents, class
        uniforms, each one per object in ``objects`` order)."""
        n = len(self.objects)
        self._z_det = rng.standard_normal(n)
        self._z_conf = rng.standard_normal(n)
        u = rng.random(n)
        confused_to = np.full(n, -1, dtype=np.int64)
        for k in range(n):
            c = int(self._cats[k])
            if c >= 0:
                idx, cum = _CONFUSION[c]
                confused_to[k] = idx[min(int(np.searchsorted(cum, u[k], side="right")),
                                         len(idx) - 1)]
        self._confused_to = confused_to

    def instance_recall(self, instance_id: int, visible_px: float, depth_m: float) -> float:
        """This episode's recall of one instance at a given visible area and depth: the mean
        recall ``p̄`` moved by the instance's persistent difficulty (module docstring)."""
        k = self._index(instance_id)
        p = self.mean_recall(visible_px, depth_m)
        rho = self.config.difficulty_correlation
        if p <= 0.0 or p >= 1.0:
            return p
        if rho >= 1.0:
            return 1.0 if _phi(self._z_det_or_raise()[k]) < p else 0.0
        t = _inv_phi(p)
        return _phi((t - math.sqrt(rho) * self._z_det_or_raise()[k]) / math.sqrt(1.0 - rho))

    def mean_recall(self, visible_px: float | np.ndarray, depth_m: float | np.ndarray
                    ) -> np.ndarray | float:
        """``p̄(A, d)`` of DetectorConfig: the recall averaged over instance difficulty."""
        cfg = self.config
        a = np.maximum(np.asarray(visible_px, dtype=np.float64), 1e-12)
        x = (np.log2(a) - math.log2(cfg.area50_px)) / cfg.area_softness_log2
        fall = np.exp(-np.asarray(depth_m, dtype=np.float64) / cfg.distance_scale_m)
        p = cfg.max_recall / (1.0 + np.exp(-x)) * fall
        return float(p) if p.ndim == 0 else p

    def _z_det_or_raise(self) -> np.ndarray:
        if self._z_det is None:
            raise RuntimeError("SimulatedDetector: call reset(rng) at the start of the episode")
        return self._z_det

    def _index(self, instance_id: int) -> int:
        if not 0 < instance_id < self._lut.size or self._lut[instance_id] < 0:
            raise ValueError(f"instance id {instance_id} is not one of this scene's objects")
        return int(self._lut[instance_id])

    # ---- per frame -------------------------------------------------------------------------

    def _check(self, instance_image: np.ndarray, depth: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        inst = np.asarray(instance_image)
        dep = np.asarray(depth)
        if inst.ndim != 2:
            raise ValueError(f"instance_image must be 2-D (H, W), got shape {inst.shape}")
        if dep.shape != inst.shape:
            raise ValueError(f"depth shape {dep.shape} != instance_image shape {inst.shape}")
        if not np.issubdtype(inst.dtype, np.integer):
            raise ValueError(f"instance_image must hold integer ids, got dtype {inst.dtype}")
        if not np.issubdtype(dep.dtype, np.floating):
            raise ValueError(f"depth must be floating point (m), got dtype {dep.dtype}")
        if inst.dtype != np.int32:
            lo, hi = int(inst.min()), int(inst.max())
            if lo < -(2**31) or hi >= 2**31:
                raise ValueError(f"instance_image ids {lo}..{hi} do not fit int32")
            inst = inst.astype(np.int32)
        return np.ascontiguousarray(inst), np.ascontiguousarray(dep, dtype=np.float32)

    def detect(self, instance_image: np.ndarray, depth: np.ndarray,
               rng: np.random.Generator) -> Detections:
        """Detections of one frame (model: module docstring). Raises ``ValueError`` for a depth
        with NaN/inf/negative values, an id that is not one of ``objects``, or shapes/dtypes
        that do not match; ``RuntimeError`` before the first :meth:`reset`."""
        z_det = self._z_det_or_raise()
        inst, dep = self._check(instance_image, depth)
        area, box, n_bad_d, bad_d, n_bad_id, bad_id = _scan(inst, dep, self._lut)
        if n_bad_d:
            raise ValueError(
                f"depth has {n_bad_d} non-finite or negative value(s); first at (row "
                f"{int(bad_d[0])}, col {int(bad_d[1])}): {bad_d[2]}"
            )
        if n_bad_id:
            raise ValueError(
                f"instance_image has {n_bad_id} pixel(s) with ids that are not one of the "
                f"{len(self.objects)} scene objects; first at (row {bad_id[0]}, col "
                f"{bad_id[1]}): id {bad_id[2]}"
            )
        cfg = self.config
        order = self._order[(area[self._order] > 0) & (self._cats[self._order] >= 0)]
        depth_m = np.array([self._median_depth(inst, dep, box[k], int(self._ids[k]))
                            for k in order], dtype=np.float64)
        if not cfg.enabled:
            return self._perfect(inst, order, area, box, depth_m)

        labels, conf = self._empty_outputs(inst.shape)
        m = len(order)
        eps_det = rng.standard_normal(m)
        eps_conf = rng.standard_normal(m)
        noise = rng.standard_normal(m)
        p_bar = np.atleast_1d(self.mean_recall(area[order], depth_m)) if m else np.zeros(0)
        rho = cfg.difficulty_correlation
        a_p, a_e = math.sqrt(rho), math.sqrt(1.0 - rho)
        out: list[Detection] = []
        for j, k in enumerate(order):
            if not _phi(a_p * z_det[k] + a_e * eps_det[j]) < p_bar[j]:
                continue
            cat = int(self._cats[k])
            confused = _phi(a_p * self._z_conf[k] + a_e * eps_conf[j]) < cfg.confusion_prob
            if confused:
                label = int(self._confused_to[k])
                c = cfg.confused_confidence_mean + cfg.other_confidence_std * noise[j]
            else:
                label = cat
                c = cfg.tp_confidence_mean + cfg.tp_confidence_std * noise[j]
            c = float(np.float32(min(max(c, CONFIDENCE_FLOOR), 1.0)))
            n_px = self._paint(inst, box[k], int(self._ids[k]), labels, conf, label, c)
            if n_px:
                bb = tuple(int(v) for v in box[k])
                out.append(Detection(int(self._ids[k]), cat, label, c, n_px, int(area[k]),
                                     float(depth_m[j]), bb))  # type: ignore[arg-type]
        out.extend(self._false_positives(dep, labels, conf, rng))
        return Detections(labels, conf, out)

    def _empty_outputs(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """A label image of −1 (int16) and a confidence image of 0 (float32) of ``shape``,
        views of one pooled block that no earlier, still referenced detection uses."""
        h, w = shape
        n = h * w
        if self._pool is None or self._pool_shape != (h, w):
            self._pool = BlockPool(6 * n, POOL_BLOCKS)
            self._pool_shape = (h, w)
        block = self._pool.take()
        conf = block[: 4 * n].view(np.float32).reshape(h, w)
        labels = block[4 * n :].view(np.int16).reshape(h, w)
        conf.fill(0.0)
        labels.fill(-1)
        return labels, conf

    def _median_depth(self, inst: np.ndarray, dep: np.ndarray, b: np.ndarray, iid: int) -> float:
        r0, c0, r1, c1 = (int(v) for v in b)
        vals = dep[r0:r1, c0:c1][inst[r0:r1, c0:c1] == iid]
        if vals.size > MEDIAN_SAMPLE:  # a regular subsample (raster order) of large masks
            vals = vals[:: -(-vals.size // MEDIAN_SAMPLE)]
        return float(np.median(vals))

    def _paint(self, inst: np.ndarray, b: np.ndarray, iid: int, labels: np.ndarray,
               conf: np.ndarray, label: int, c: float, erode: bool = True) -> int:
        """Write the (eroded) mask of instance ``iid``; returns its pixel count."""
        e = self.config.mask_erode_px if erode else 0
        h, w = inst.shape
        r0, c0 = max(int(b[0]) - e, 0), max(int(b[1]) - e, 0)
        r1, c1 = min(int(b[2]) + e, h), min(int(b[3]) + e, w)
        mask = (inst[r0:r1, c0:c1] == iid).view(np.uint8)
        if e > 0:
            # default border value of erode is "+inf": the image edge does not erode the mask
            mask = cv2.erode(mask, self._kernel)
        sel = mask.view(bool)
        n_px = int(np.count_nonzero(sel))
        if n_px:
            labels[r0:r1, c0:c1][sel] = label
            conf[r0:r1, c0:c1][sel] = c
        return n_px

    def _perfect(self, inst: np.ndarray, order: np.ndarray, area: np.ndarray, box: np.ndarray,
                 depth_m: np.ndarray) -> Detections:
        labels, conf = self._empty_outputs(inst.shape)
        out = []
        for j, k in enumerate(order):
            cat = int(self._cats[k])
            self._paint(inst, box[k], int(self._ids[k]), labels, conf, cat, 1.0, erode=False)
            out.append(Detection(int(self._ids[k]), cat, cat, 1.0, int(area[k]), int(area[k]),
                                 float(depth_m[j]), tuple(int(v) for v in box[k])))  # type: ignore[arg-type]
        return Detections(labels, conf, out)

    def _false_positives(self, dep: np.ndarray, labels: np.ndarray, conf: np.ndarray,
                         rng: np.random.Generator) -> list[Detection]:
        cfg = self.config
        h, w = labels.shape
        out: list[Detection] = []
        for _ in range(int(rng.poisson(cfg.false_positives_per_frame))):
            area = math.exp(rng.uniform(math.log(cfg.fp_min_area_px),
                                        math.log(cfg.fp_max_area_px)))
            aspect = rng.uniform(1.0, 2.5)
            theta = rng.uniform(0.0, math.pi)
            label = int(rng.integers(NUM_OBJECT_CLASSES))
            c = cfg.fp_confidence_mean + cfg.other_confidence_std * rng.standard_normal()
            c = float(np.float32(min(max(c, CONFIDENCE_FLOOR), 1.0)))
            ax = math.sqrt(area * aspect / math.pi)  # semi-axes (px)
            ay = math.sqrt(area / (aspect * math.pi))
            # half extents of the rotated ellipse's bounding box
            hx = math.sqrt((ax * math.cos(theta)) ** 2 + (ay * math.sin(theta)) ** 2)
            hy = math.sqrt((ax * math.sin(theta)) ** 2 + (ay * math.cos(theta)) ** 2)
            centre = None
            for _try in range(10):
                cx = rng.uniform(min(hx, w / 2), max(w - hx, w / 2))
                cy = rng.uniform(min(hy, h / 2), max(h - hy, h / 2))
                if labels[min(int(cy), h - 1), min(int(cx), w - 1)] < 0:
                    centre = (cx, cy)
                    break
            if centre is None:
                continue
            cx, cy = centre
            r0, r1 = max(int(math.floor(cy - hy)), 0), min(int(math.ceil(cy + hy)) + 1, h)
            c0, c1 = max(int(math.floor(cx - hx)), 0), min(int(math.ceil(cx + hx)) + 1, w)
            yy, xx = np.mgrid[r0:r1, c0:c1]
            dx, dy = xx + 0.5 - cx, yy + 0.5 - cy  # pixel centres
            u = dx * math.cos(theta) + dy * math.sin(theta)
            v = -dx * math.sin(theta) + dy * math.cos(theta)
            blob = (u / ax) ** 2 + (v / ay) ** 2 <= 1.0
            blob &= labels[r0:r1, c0:c1] < 0
            n_px = int(np.count_nonzero(blob))
            if n_px == 0:
                continue
            labels[r0:r1, c0:c1][blob] = label
            conf[r0:r1, c0:c1][blob] = c
            rows, cols = np.nonzero(blob)
            bb = (r0 + int(rows.min()), c0 + int(cols.min()),
                  r0 + int(rows.max()) + 1, c0 + int(cols.max()) + 1)
            d = float(np.median(dep[r0:r1, c0:c1][blob]))
            out.append(Detection(0, OTHER_OBJECT, label, c, n_px, n_px, d, bb))
        return out


def _inv_phi(p: float) -> float:
    """Inverse standard normal CDF by bisection on :func:`_phi` (used for reporting only)."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _phi(mid) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
