"""Metres per pixel of an R2V plan, from several independent size cues.

R2V plans carry no scale, and their pixel scales differ by a factor of ~5 (median door 24 to
114 px at the 5 and 95 % quantiles). Each cue turns one kind of annotation whose real size is
well known in Japanese apartments into an estimate of ``m_per_px`` (reference sizes in
:class:`~common.config.R2VConfig`):

* ``door``: the ``door_quantile`` (25 %) quantile of door segment lengths = ``door_m`` (a hinged
  interior door; the low quantile skips sliding pairs and balcony windows, which make the
  median drift: over the shipped plans the 25 % quantile scatters 25 % less against the other
  cues than the median does);
* ``bathtub``: median long side of the bathtub boxes = ``bathtub_m``;
* ``toilet``: ``sqrt(toilet_length_m · toilet_width_m / (L · S))`` with the median long and
  short sides ``L``, ``S`` of the toilet boxes;
* ``counter``: median short side (depth) of the cooking-counter boxes = ``counter_depth_m``;
* ``bedroom``: ``sqrt(bedroom_area_m2 / A)`` with ``A`` the median pixel area of the regions
  labelled only ``bedroom``. Regions need a scale to be rasterised; they are taken at the
  log-median of the four object cues (region areas in px² hardly depend on that scale).

Combination (in log space): the cues *agree* when a strict majority of them, and at least
``min_cues``, fit in a window of ratio ``cue_tolerance`` (all within a factor 1.6 of each
other); ``m_per_px`` is the median of that majority, the others are reported as outliers.
Over the shipped plans a typical cue scatters ±10 % (log MAD ≈ 0.1) around the others, and
12 % of the loaded plans have an outlier cue (counter 46, door 22, bathtub 21, toilet 18,
bedroom 12 plans; two outliers in 5): a single odd box does not decide the scale.

Rejections (``reason``): ``"scale_no_cues"`` (fewer than ``min_cues`` cues),
``"scale_inconsistent"`` (no agreeing majority), ``"implausible_area"`` (the enclosed indoor
area outside ``[min_total_area_m2, max_total_area_m2]``, the median bedroom outside
``[min_bedroom_area_m2, max_bedroom_area_m2]``, or the plan wider than ``max_extent_m``, at
the estimated scale; the extent is also checked at the first object-cue estimate, before any
grid is allocated).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import asdict, dataclass

import numpy as np

from common.config import R2VConfig, WorldConfig
from common.world.sources.r2v_parse import PlanRaster, R2VPlan, label_region, rasterise_plan

OBJECT_CUES: tuple[str, ...] = ("door", "bathtub", "toilet", "counter")
CUES: tuple[str, ...] = (*OBJECT_CUES, "bedroom")


@dataclass(frozen=True)
class ScaleEstimate:
    """The scale of one plan and how it was reached.

    ``cues``: cue name → its ``m_per_px`` estimate; ``measures``: what each cue measured (px or
    px², and counts); ``inliers``/``outliers``: the agreeing majority and the rest;
    ``spread``: largest ratio between two inlier cues; areas in m² at ``m_per_px``.
    ``reason`` is ``""`` when ``consistent``, else the rejection code; ``detail`` explains.
    """

    m_per_px: float
    cues: dict[str, float]
    measures: dict[str, float]
    inliers: tuple[str, ...]
    outliers: tuple[str, ...]
    spread: float
    total_area_m2: float
    bedroom_area_m2: float | None
    consistent: bool
    reason: str
    detail: str = ""

    def to_metadata(self) -> dict:
        """JSON-serialisable summary for ``Scene.metadata``."""
        d = asdict(self)
        d["inliers"], d["outliers"] = list(self.inliers), list(self.outliers)
        return d


def object_cues(plan: R2VPlan, cfg: R2VConfig) -> tuple[dict[str, float], dict[str, float]]:
    """``m_per_px`` estimates of the door, bathtub, toilet and counter cues present in the
    plan, and their measurements (px)."""
    cues: dict[str, float] = {}
    meas: dict[str, float] = {}
    doors = [d.length for d in plan.doors if d.length > 0]
    if doors:
        q = float(np.quantile(doors, cfg.door_quantile))
        meas.update(door_px=q, doors=len(doors))
        cues["door"] = cfg.door_m / q
    tubs = [it.box_sides[0] for it in plan.of("bathtub") if it.box_sides[1] > 0]
    if tubs:
        L = float(np.median(tubs))
        meas.update(bathtub_px=L, bathtubs=len(tubs))
        cues["bathtub"] = cfg.bathtub_m / L
    toilets = [it.box_sides for it in plan.of("toilet") if it.box_sides[1] > 0]
    if toilets:
        L = float(np.median([t[0] for t in toilets]))
        S = float(np.median([t[1] for t in toilets]))
        meas.update(toilet_long_px=L, toilet_short_px=S, toilets=len(toilets))
        cues["toilet"] = math.sqrt(cfg.toilet_length_m * cfg.toilet_width_m / (L * S))
    counters = [it.box_sides[1] for it in plan.of("cooking_counter") if it.box_sides[1] > 0]
    if counters:
        S = float(np.median(counters))
        meas.update(counter_px=S, counters=len(counters))
        cues["counter"] = cfg.counter_depth_m / S
    return cues, meas


def region_labels(plan: R2VPlan, raster: PlanRaster) -> dict[int, list[str]]:
    """Region id → the room labels whose box picks it (0 = labels lying on barriers)."""
    out: dict[int, list[str]] = defaultdict(list)
    for it in plan.labels:
        out[label_region(raster, it)].append(it.category)
    return dict(out)


def agreeing_majority(cues: dict[str, float], tolerance: float) -> list[str]:
    """The largest set of cues within a factor ``tolerance`` of each other (ties: the tighter
    set, then the smaller values), or ``[]`` if that set is no strict majority."""
    names = sorted(cues, key=lambda k: cues[k])
    logs = [math.log(cues[k]) for k in names]
    width = math.log(tolerance)
    best: list[str] = []
    best_spread = math.inf
    for i in range(len(names)):
        j = i
        while j + 1 < len(names) and logs[j + 1] - logs[i] <= width + 1e-12:
            j += 1
        spread = logs[j] - logs[i]
        if j - i + 1 > len(best) or (j - i + 1 == len(best) and spread < best_spread - 1e-9):
            best, best_spread = names[i : j + 1], spread
    return best if 2 * len(best) > len(names) else []


def _median_log(values: list[float]) -> float:
    return float(np.exp(np.median(np.log(values))))


def estimate_scale(plan: R2VPlan, world: WorldConfig | None = None) -> ScaleEstimate:
    """Estimate ``m_per_px`` of ``plan`` and judge it (module docstring). Never raises for a
    parsed plan: a failed estimate has ``consistent=False`` and a ``reason``."""
    world = world or WorldConfig()
    cfg = world.r2v
    cues, meas = object_cues(plan, cfg)

    def result(s: float, consistent: bool, reason: str, detail: str, inl=(), outl=(),
               total=0.0, bed=None) -> ScaleEstimate:
        spread = (max(cues[k] for k in inl) / min(cues[k] for k in inl)) if inl else 0.0
        return ScaleEstimate(s, dict(cues), dict(meas), tuple(inl), tuple(outl), spread, total,
                             bed, consistent, reason, detail)

    if not cues:
        return result(0.0, False, "scale_no_cues",
                      f"{plan.path}: no door, bathtub, toilet or cooking counter to measure")
    s0 = _median_log(list(cues.values()))
    x0, y0, x1, y1 = plan.bounds()
    extent = max(x1 - x0, y1 - y0)
    if not extent * s0 <= cfg.max_extent_m:  # before rasterising a huge grid
        return result(s0, False, "implausible_area",
                      f"{plan.path}: the plan would be {extent * s0:.0f} m across at "
                      f"{s0 * 1000:.2f} mm/px (> {cfg.max_extent_m} m)")
    raster = rasterise_plan(plan, s0, world.resolution, world.wall_thickness, cfg.margin_m,
                            cfg.gap_close_m)
    labels = region_labels(plan, raster)
    px2_per_cell = (world.resolution / s0) ** 2
    beds = [raster.area_cells[r] * px2_per_cell for r, labs in labels.items()
            if r and r not in raster.outdoor and labs == ["bedroom"]]
    if beds:
        a = float(np.median(beds))
        meas.update(bedroom_px2=a, bedrooms=len(beds))
        cues["bedroom"] = math.sqrt(cfg.bedroom_area_m2 / a)
    if len(cues) < cfg.min_cues:
        return result(_median_log(list(cues.values())), False, "scale_no_cues",
                      f"{plan.path}: only {len(cues)} scale cue(s) {sorted(cues)}, need "
                      f"{cfg.min_cues}")
    inl = agreeing_majority(cues, cfg.cue_tolerance)
    if not inl:
        text = ", ".join(f"{k} {v * 1000:.2f}" for k, v in sorted(cues.items()))
        return result(_median_log(list(cues.values())), False, "scale_inconsistent",
                      f"{plan.path}: no majority of cues within a factor {cfg.cue_tolerance} "
                      f"(mm/px: {text})")
    outl = sorted(set(cues) - set(inl))
    s = _median_log([cues[k] for k in inl])
    indoor = [r for r in range(1, raster.n_regions) if r not in raster.outdoor
              and not (cfg.balcony_outdoors and set(labels.get(r, ())) == {"balcony"})]
    total = float(raster.area_cells[indoor].sum() * px2_per_cell * s * s)
    bed = float(np.median(beds) * s * s) if beds else None
    if not extent * s <= cfg.max_extent_m:
        return result(s, False, "implausible_area",
                      f"{plan.path}: the plan would be {extent * s:.0f} m across at "
                      f"{s * 1000:.2f} mm/px (> {cfg.max_extent_m} m)", inl, outl, total, bed)
    if not cfg.min_total_area_m2 <= total <= cfg.max_total_area_m2:
        return result(s, False, "implausible_area",
                      f"{plan.path}: enclosed area {total:.1f} m² outside "
                      f"[{cfg.min_total_area_m2}, {cfg.max_total_area_m2}] at "
                      f"{s * 1000:.2f} mm/px", inl, outl, total, bed)
    if bed is not None and not cfg.min_bedroom_area_m2 <= bed <= cfg.max_bedroom_area_m2:
        return result(s, False, "implausible_area",
                      f"{plan.path}: median bedroom {bed:.1f} m² outside "
                      f"[{cfg.min_bedroom_area_m2}, {cfg.max_bedroom_area_m2}] at "
                      f"{s * 1000:.2f} mm/px", inl, outl, total, bed)
    return result(s, True, "", "", inl, outl, total, bed)
