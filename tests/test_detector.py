"""The simulated detector: ground truth when disabled, and the statistics of its noise model.

Independent facts: recall formula of DetectorConfig's docstring (re-written here by hand),
binomial and Poisson confidence bounds, the bivariate-normal orthant probability
``1/4 + asin(ρ)/2π``, the mean of a clipped normal, and exact erosion of rectangles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.categories import NUM_OBJECT_CLASSES, OBJECT_CLASSES, OTHER_OBJECT, object_index
from common.config import DetectorConfig
from common.world.scene import ObjectInstance
from common.world.sim.detector import (
    CONFIDENCE_FLOOR,
    CONFUSION_TABLE,
    Detections,
    SimulatedDetector,
    confusion_neighbours,
)

H, W = 480, 640


def _objects(categories: list[int]) -> list[ObjectInstance]:
    return [
        ObjectInstance(id=i + 1, category=c, center=(1.0, 1.0), size=(0.5, 0.5), yaw=0.0,
                       z_min=0.0, z_max=1.0)
        for i, c in enumerate(categories)
    ]


def _grid_frame(sides: list[int], depths: list[float], cell: int = 80
                ) -> tuple[np.ndarray, np.ndarray]:
    """Square instances (ids 1..n) of the given sides and depths laid out on a grid."""
    inst = np.zeros((H, W), np.int32)
    depth = np.full((H, W), 2.0, np.float32)
    per_row = W // cell
    for k, (s, d) in enumerate(zip(sides, depths, strict=True)):
        r, c = divmod(k, per_row)
        r0, c0 = r * cell + 5, c * cell + 5
        assert r0 + s < H and c0 + s < W
        inst[r0:r0 + s, c0:c0 + s] = k + 1
        depth[r0:r0 + s, c0:c0 + s] = d
    return inst, depth


def _recall_by_hand(cfg: DetectorConfig, area: float, d: float) -> float:
    x = (math.log2(area) - math.log2(cfg.area50_px)) / cfg.area_softness_log2
    return cfg.max_recall / (1 + math.exp(-x)) * math.exp(-d / cfg.distance_scale_m)


def _binomial_ok(k: int, n: int, p: float, z: float = 4.5) -> bool:
    return abs(k - n * p) <= z * math.sqrt(n * p * (1 - p)) + 1


def _phi(x: float) -> float:
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def _clipped_normal_mean(mu: float, sd: float, lo: float, hi: float) -> float:
    a, b = (lo - mu) / sd, (hi - mu) / sd
    pdf = lambda t: math.exp(-t * t / 2) / math.sqrt(2 * math.pi)  # noqa: E731
    return lo * _phi(a) + hi * (1 - _phi(b)) + mu * (_phi(b) - _phi(a)) + sd * (pdf(a) - pdf(b))


def _check_invariants(det: Detections) -> None:
    assert det.labels.dtype == np.int16 and det.confidence.dtype == np.float32
    np.testing.assert_array_equal(det.labels < 0, det.confidence == 0)
    assert sum(d.area_px for d in det.instances) == int((det.labels >= 0).sum())  # disjoint


# ---- perfect detector ----------------------------------------------------------------------


def test_disabled_is_exact_ground_truth() -> None:
    rng = np.random.default_rng(0)
    cats = [int(c) for c in rng.integers(-1, NUM_OBJECT_CLASSES, size=40)]
    objs = _objects(cats)
    inst = np.zeros((H, W), np.int32)
    for _ in range(60):  # overlapping rectangles: later ones occlude earlier ones
        r, c = rng.integers(0, H - 10), rng.integers(0, W - 10)
        inst[r:r + rng.integers(2, 120), c:c + rng.integers(2, 120)] = rng.integers(1, 41)
    depth = rng.uniform(0.5, 5.0, size=(H, W)).astype(np.float32)
    det = SimulatedDetector(DetectorConfig(preset="off"), objs)
    det.reset(rng)
    out = det.detect(inst, depth, rng)
    lut = np.array([-1] + cats, dtype=np.int16)
    np.testing.assert_array_equal(out.labels, lut[inst])
    np.testing.assert_array_equal(out.confidence, (lut[inst] >= 0).astype(np.float32))
    areas = np.bincount(inst.ravel(), minlength=41)
    expected = {i for i in range(1, 41) if areas[i] and cats[i - 1] >= 0}
    assert {d.instance_id for d in out.instances} == expected
    for d in out.instances:
        assert d.label == d.true_category == cats[d.instance_id - 1]
        assert d.area_px == d.visible_px == areas[d.instance_id] and d.confidence == 1.0
        assert d.depth_m == pytest.approx(float(np.median(depth[inst == d.instance_id])))
    _check_invariants(out)


# ---- recall --------------------------------------------------------------------------------


def test_recall_matches_formula_over_area_and_distance() -> None:
    cfg = DetectorConfig(false_positives_per_frame=0.0)
    sides = [10, 14, 17, 20, 28, 40] * 3
    depths = [1.0] * 6 + [4.0] * 6 + [8.0] * 6
    inst, depth = _grid_frame(sides, depths)
    det = SimulatedDetector(cfg, _objects([0] * len(sides)))
    rng = np.random.default_rng(1)
    n = 1500
    hits = np.zeros(len(sides), int)
    for _ in range(n):  # one frame per episode: independent draws of the difficulty
        det.reset(rng)
        for d in det.detect(inst, depth, rng).instances:
            hits[d.instance_id - 1] += 1
            assert d.visible_px == sides[d.instance_id - 1] ** 2
    for k, (s, d) in enumerate(zip(sides, depths, strict=True)):
        p = _recall_by_hand(cfg, s * s, d)
        assert _binomial_ok(int(hits[k]), n, p), (s, d, hits[k] / n, p)
    # the model really depends on area and distance (the test can fail)
    assert hits[5] > hits[0] + 300 and hits[5] > hits[17] + 300


def test_difficulty_persists_across_frames() -> None:
    # mean recall exactly 1/2: A = area50, depth 0, max_recall 1
    sides, depths = [20] * 12, [0.0] * 12
    inst, depth = _grid_frame(sides, depths)
    rng = np.random.default_rng(2)
    for rho in (0.0, 0.5, 0.9):
        cfg = DetectorConfig(max_recall=1.0, area50_px=400.0, false_positives_per_frame=0.0,
                             difficulty_correlation=rho)
        det = SimulatedDetector(cfg, _objects([1] * 12))
        both = single = 0
        resets = 400
        for _ in range(resets):
            det.reset(rng)
            a = {d.instance_id for d in det.detect(inst, depth, rng).instances}
            b = {d.instance_id for d in det.detect(inst, depth, rng).instances}
            both += len(a & b)
            single += len(a)
        n = resets * 12
        assert _binomial_ok(single, n, 0.5)
        assert _binomial_ok(both, n, 0.25 + math.asin(rho) / (2 * math.pi)), (rho, both / n)


def test_instance_recall_predicts_frequency_within_an_episode() -> None:
    cfg = DetectorConfig(false_positives_per_frame=0.0)
    sides, depths = [18] * 10, [2.0] * 10
    inst, depth = _grid_frame(sides, depths)
    det = SimulatedDetector(cfg, _objects([3] * 10))
    rng = np.random.default_rng(3)
    det.reset(rng)
    n = 800
    hits = np.zeros(10, int)
    for _ in range(n):
        for d in det.detect(inst, depth, rng).instances:
            hits[d.instance_id - 1] += 1
    ps = [det.instance_recall(k + 1, 18 * 18, 2.0) for k in range(10)]
    for k in range(10):
        assert _binomial_ok(int(hits[k]), n, ps[k]), (k, hits[k] / n, ps[k])
    assert max(ps) - min(ps) > 0.3  # instances really differ in difficulty


# ---- confusion, confidences, false positives -----------------------------------------------


def test_confusion_table_is_well_formed() -> None:
    assert set(CONFUSION_TABLE) == set(OBJECT_CLASSES)
    for name, row in CONFUSION_TABLE.items():
        assert row and name not in row and math.isclose(sum(row.values()), 1.0)
        assert set(confusion_neighbours(object_index(name))) == {object_index(k) for k in row}


def test_confusion_only_into_neighbours_at_the_configured_rate() -> None:
    cfg = DetectorConfig(max_recall=1.0, area50_px=1.0, distance_scale_m=1e9,
                         confusion_prob=0.3, false_positives_per_frame=0.0)
    cats = list(range(NUM_OBJECT_CLASSES)) * 2
    inst, depth = _grid_frame([30] * len(cats), [1.0] * len(cats), cell=80)
    det = SimulatedDetector(cfg, _objects(cats))
    rng = np.random.default_rng(4)
    confused, total, chair_to_couch, chair_confused = [], [], 0, 0
    for _ in range(300):
        det.reset(rng)
        c = t = 0
        for _f in range(3):
            for d in det.detect(inst, depth, rng).instances:
                t += 1
                if d.label != d.true_category:
                    c += 1
                    assert d.label in confusion_neighbours(d.true_category), d
                    if d.true_category == 0:
                        chair_confused += 1
                        chair_to_couch += d.label == object_index("couch")
        confused.append(c)
        total.append(t)
    y, m = np.array(confused, float), np.array(total, float)
    rate = y.sum() / m.sum()
    # ratio estimator with a cluster (episode) robust standard error
    se = math.sqrt(((y - rate * m) ** 2).sum() * len(y) / (len(y) - 1)) / m.sum()
    assert abs(rate - 0.3) < 4.5 * se, (rate, se)
    assert 0.5 < chair_to_couch / chair_confused < 0.9  # table weight 0.7


def test_confidence_means_and_threshold() -> None:
    cfg = DetectorConfig(max_recall=1.0, area50_px=1.0, distance_scale_m=1e9,
                         confusion_prob=0.3, false_positives_per_frame=3.0,
                         difficulty_correlation=0.0)
    inst, depth = _grid_frame([30] * 12, [1.0] * 12)
    det = SimulatedDetector(cfg, _objects([0] * 12))
    rng = np.random.default_rng(5)
    tp, cf, fp = [], [], []
    for _ in range(300):
        det.reset(rng)
        out = det.detect(inst, depth, rng)
        _check_invariants(out)
        for d in out.instances:
            (fp if d.is_false_positive else cf if d.is_confused else tp).append(d.confidence)
        np.testing.assert_array_equal(out.above(0.0), out.labels >= 0)
        assert not (out.above(0.9) & (out.confidence <= 0.9)).any()
    for vals, mu, sd in ((tp, 0.95, 0.04), (cf, 0.85, 0.1), (fp, 0.75, 0.1)):
        v = np.array(vals)
        assert len(v) > 500
        assert v.min() >= CONFIDENCE_FLOOR and v.max() <= 1.0
        expected = _clipped_normal_mean(mu, sd, CONFIDENCE_FLOOR, 1.0)
        assert abs(v.mean() - expected) < 4.5 * v.std() / math.sqrt(len(v)), (mu, v.mean())
    with pytest.raises(ValueError, match="threshold"):
        out.above(1.5)


def test_false_positives_per_frame_are_poisson() -> None:
    lam = 1.5
    cfg = DetectorConfig(false_positives_per_frame=lam)
    det = SimulatedDetector(cfg, _objects([0]))
    inst = np.zeros((H, W), np.int32)
    depth = np.full((H, W), 3.0, np.float32)
    rng = np.random.default_rng(6)
    det.reset(rng)
    n = 3000
    counts = np.zeros(n, int)
    labels_seen = set()
    for i in range(n):
        out = det.detect(inst, depth, rng)
        counts[i] = len(out.instances)
        for k, d in enumerate(out.instances):
            assert d.instance_id == 0 and d.true_category == OTHER_OBJECT
            assert d.area_px <= cfg.fp_max_area_px * 1.05
            if k == 0:  # the first blob of a frame is never cut by another
                assert d.area_px >= cfg.fp_min_area_px * 0.85
            labels_seen.add(d.label)
        if i < 200:
            _check_invariants(out)
    assert abs(counts.mean() - lam) < 4.5 * math.sqrt(lam / n)
    assert abs(counts.var(ddof=1) - lam) < 4.5 * math.sqrt((lam + 2 * lam**2) / n)
    assert _binomial_ok(int((counts == 0).sum()), n, math.exp(-lam))
    assert labels_seen == set(range(NUM_OBJECT_CLASSES))


def test_false_positives_avoid_detections_and_other_objects_are_never_detected() -> None:
    cfg = DetectorConfig(max_recall=1.0, area50_px=1.0, distance_scale_m=1e9,
                         false_positives_per_frame=4.0)
    inst = np.zeros((H, W), np.int32)
    inst[40:440, 60:580] = 1  # a huge detected instance
    inst[0:40, :] = 2  # an OTHER object
    depth = np.full((H, W), 1.0, np.float32)
    det = SimulatedDetector(cfg, _objects([3, OTHER_OBJECT]))
    rng = np.random.default_rng(7)
    n_fp = 0
    for _ in range(100):
        det.reset(rng)
        out = det.detect(inst, depth, rng)
        _check_invariants(out)
        assert all(d.instance_id != 2 for d in out.instances)
        true_px = out.labels[41:439, 61:579]
        assert (true_px == 3).all() or any(d.is_confused for d in out.instances)
        n_fp += sum(d.is_false_positive for d in out.instances)
    assert n_fp > 100  # blobs do appear around the detection


# ---- masks ---------------------------------------------------------------------------------


@pytest.mark.parametrize("erode, inner, corner", [(0, 400, 400), (1, 324, 361), (2, 256, 324)])
def test_mask_erosion_of_rectangles(erode: int, inner: int, corner: int) -> None:
    cfg = DetectorConfig(max_recall=1.0, area50_px=1.0, distance_scale_m=1e9,
                         confusion_prob=0.0, false_positives_per_frame=0.0, mask_erode_px=erode)
    inst = np.zeros((H, W), np.int32)
    inst[100:120, 200:220] = 1  # interior: eroded on all four sides
    inst[0:20, 0:20] = 2  # image corner: only the two interior sides erode
    inst[300, 100:200] = 3  # a one-pixel line
    det = SimulatedDetector(cfg, _objects([0, 0, 0]))
    rng = np.random.default_rng(8)
    det.reset(rng)
    out = {d.instance_id: d for d in det.detect(inst, np.ones((H, W), np.float32), rng).instances}
    assert out[1].area_px == inner and out[2].area_px == corner
    assert (3 in out) == (erode == 0)


# ---- determinism and bad input ------------------------------------------------------------


def test_deterministic_given_seed() -> None:
    inst, depth = _grid_frame([12, 16, 20, 25, 30, 40], [1.0, 2.0, 3.0, 4.0, 5.0, 2.5])
    det = SimulatedDetector(DetectorConfig(preset="strong"), _objects([0, 1, 2, 3, 4, 5]))

    def run(seed: int) -> list[Detections]:
        rng = np.random.default_rng(seed)
        det.reset(rng)
        return [det.detect(inst, depth, rng) for _ in range(10)]

    a, b, c = run(9), run(9), run(10)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.labels, y.labels)
        np.testing.assert_array_equal(x.confidence, y.confidence)
        assert x.instances == y.instances
    assert any(x.instances != z.instances for x, z in zip(a, c, strict=True))


def test_bad_input_raises_clear_errors() -> None:
    det = SimulatedDetector(DetectorConfig(), _objects([0, 1]))
    inst = np.zeros((H, W), np.int32)
    inst[10:20, 10:20] = 1
    depth = np.ones((H, W), np.float32)
    rng = np.random.default_rng(10)
    with pytest.raises(RuntimeError, match="reset"):
        det.detect(inst, depth, rng)
    det.reset(rng)
    for bad, where in ((np.nan, "row 5, col 7"), (np.inf, "row 5, col 7"), (-1.0, "-1.0")):
        d = depth.copy()
        d[5, 7] = bad
        with pytest.raises(ValueError, match="depth has 1 non-finite or negative") as e:
            det.detect(inst, d, rng)
        assert where in str(e.value)
    for bad_id in (3, 99, -4):
        i = inst.copy()
        i[30, 40] = bad_id
        with pytest.raises(ValueError, match=f"row 30, col 40\\): id {bad_id}"):
            det.detect(i, depth, rng)
    with pytest.raises(ValueError, match="shape"):
        det.detect(inst, depth[:-1], rng)
    with pytest.raises(ValueError, match="integer ids"):
        det.detect(inst.astype(np.float32), depth, rng)
    with pytest.raises(ValueError, match="2-D"):
        det.detect(inst[None], depth[None], rng)
    with pytest.raises(ValueError, match="duplicate"):
        SimulatedDetector(DetectorConfig(), _objects([0]) * 2)
    # other integer dtypes are accepted
    assert det.detect(inst.astype(np.uint16), depth, rng).labels.shape == (H, W)
