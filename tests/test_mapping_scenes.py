"""Semantic map (§3.1) on rendered scenes against ground truth: walls, objects, pose noise.

The map sees only the env's observation (depth, detector labels, noisy odometry); the truth
(scene grids, true poses from ``info``) is brought into the map frame with
:class:`common.mapping.frames.MapFrame` of the episode's true start pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
import pytest

from common.config import AgentConfig, WorldConfig, load_config
from common.mapping.channels import EXPLORED, OBSTACLE, semantic_channel
from common.mapping.frames import MapFrame, map_from_world
from common.mapping.semantic_map import SemanticMap
from common.world.scene import object_footprint
from common.world.sim.env import ObjectNavEnv
from common.world.sim.noise import Pose, predicted_position_errors, relative_motion, wrap_angle
from common.world.sources.generator import generate_furnished_house

RES = 0.05
OBS_LO, OBS_HI = 0.25, 0.89  # MappingConfig defaults: 0.25 m .. camera 0.88 m + 0.01 m


@cache
def house():
    return generate_furnished_house(3, WorldConfig(), AgentConfig())


@dataclass
class Run:
    smap: SemanticMap
    frame: MapFrame
    true_poses: list[Pose]  # world frame, one per map pose (reset + each step)


def actions(seed: int, n: int) -> list[int]:
    """A full turn on the spot, then a seeded walk (70 % FORWARD, else LEFT/RIGHT)."""
    rng = np.random.default_rng(seed)
    walk = [1 if a < 0.7 else (2 if a < 0.85 else 3) for a in rng.random(n)]
    return [2] * 12 + walk


def run(seed: int, noise: str = "off", detector: str = "off", downscale: int = 1,
        steps: int = 12) -> Run:
    cfg = load_config(overrides=[f"env.noise.preset={noise}", f"env.detector.preset={detector}",
                                 "env.render_rgb=false",
                                 f"perception.mapping.frame_downscale={downscale}"])
    env = ObjectNavEnv(cfg, scenes=[house()], split="test")
    obs, info = env.reset(seed=seed)
    mapping = cfg.perception.mapping
    frame = map_from_world(Pose(*env.episode.start), mapping.map_size_cells, mapping.resolution)
    smap = SemanticMap(mapping, cfg.env.sensor)
    smap.observe(obs, first=True)
    poses = [Pose(*info["pose"])]
    for a in actions(seed, steps):
        obs, _, term, trunc, info = env.step(a)
        smap.observe(obs)
        poses.append(Pose(*info["pose"]))
    return Run(smap, frame, poses)


def true_obstacles(scene) -> np.ndarray:
    """What the obstacle slice can see: structure, and objects reaching into 0.25–0.89 m."""
    out = scene.walls | ~scene.floor
    for o in scene.objects:
        if o.z_min <= OBS_HI and o.z_max >= OBS_LO:
            out |= object_footprint(o, scene.shape, scene.resolution)
    return out


def distance_to(mask_map: np.ndarray) -> np.ndarray:
    """Distance (cells) from every map cell to the nearest True cell of ``mask_map``."""
    return cv2.distanceTransform((~mask_map).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def wall_stats(r: Run) -> tuple[float, float, np.ndarray]:
    """(share of mapped obstacle cells within 2 cells of a true one, mean offset in cells,
    the true obstacle grid in the map frame)."""
    truth = r.frame.world_grid_to_map(true_obstacles(house()), RES, fill=True)
    mapped = r.smap.grid[OBSTACLE] > 0
    d = distance_to(truth)[mapped]
    return float((d <= 2.0).mean()), float(d.mean()), truth


@pytest.fixture(scope="module")
def perfect() -> list[Run]:
    return [run(seed, steps=20) for seed in (0, 1, 2)]


def test_perfect_pose_reproduces_the_walls(perfect):
    for r in perfect:
        assert r.smap.grid[OBSTACLE].sum() > 300
        precision, offset, truth = wall_stats(r)
        assert precision >= 0.98, precision
        assert offset <= 0.5
        # recall: wall faces (structure cells next to free space) within 2 cells of truly
        # free cells the map has explored are mapped within 2 cells; misses are faces hidden
        # behind furniture or seen only past a door frame
        structure = r.frame.world_grid_to_map(house().walls | ~house().floor, RES, fill=True)
        faces = structure & (cv2.dilate((~structure).astype(np.uint8), np.ones((3, 3),
                                                                                np.uint8)) > 0)
        seen = faces & (distance_to((r.smap.grid[EXPLORED] > 0) & ~truth) <= 2.0)
        recall = (distance_to(r.smap.grid[OBSTACLE] > 0)[seen] <= 2.0).mean()
        assert seen.sum() > 300 and recall >= 0.8, recall


def test_map_pose_is_the_true_pose_without_noise(perfect):
    for r in perfect:
        for est, true in zip(r.smap.trajectory, r.true_poses, strict=True):
            t = r.frame.world_pose_to_map(true)
            assert math.hypot(est.x - t.x, est.y - t.y) < 1e-5  # float32 odometry only
            assert abs(wrap_angle(est.yaw - t.yaw)) < 1e-5


def test_semantic_cells_land_on_their_objects(perfect):
    scene = house()
    seen = set()
    for r in perfect:
        grid = r.smap.grid
        for k in range(15):
            sem = grid[semantic_channel(k)] > 0
            if not sem.any():
                continue
            seen.add(k)
            foot = np.zeros(scene.shape, bool)
            for o in scene.objects:
                if o.category == k:
                    foot |= object_footprint(o, scene.shape, scene.resolution)
            near = distance_to(r.frame.world_grid_to_map(foot, RES))[sem]
            assert (near <= 2.0).mean() >= 0.95, (k, (near <= 2.0).mean())
            assert np.all(grid[semantic_channel(k)][sem] == 1.0)  # perfect detector: conf 1
    assert len(seen) >= 4


def test_downscale_4_maps_the_same_walls_and_area(perfect):
    full = perfect[0]
    small = run(0, downscale=4, steps=20)
    precision, _, _ = wall_stats(small)
    assert precision >= 0.98
    a = (full.smap.grid[EXPLORED] > 0).sum()
    b = (small.smap.grid[EXPLORED] > 0).sum()
    assert abs(a - b) / a < 0.1  # gap filling keeps the explored area at 160×120
    wall_full = distance_to(full.smap.grid[OBSTACLE] > 0)[small.smap.grid[OBSTACLE] > 0]
    assert (wall_full <= 2).mean() > 0.95


def test_default_detector_keeps_only_confident_cells():
    r = run(0, detector="default", steps=10)
    sem = r.smap.grid[4:]
    assert np.all((sem == 0) | (sem > 0.9)) and (sem > 0).any()


SEEDS = range(6)
STEPS = 60


@pytest.fixture(scope="module")
def noisy() -> dict[str, list[Run]]:
    return {noise: [run(seed, noise=noise, steps=STEPS) for seed in SEEDS]
            for noise in ("off", "default", "strong")}


def true_motions(r: Run) -> list:
    """The true per-step motions of a run (what the pose sensor read, before its noise)."""
    return [relative_motion(a, b) for a, b in zip(r.true_poses[:-1], r.true_poses[1:],
                                                  strict=True)]


def final_errors(r: Run) -> tuple[float, float]:
    est = r.smap.pose
    true = r.frame.world_pose_to_map(r.true_poses[-1])
    return math.hypot(est.x - true.x, est.y - true.y), abs(wrap_angle(est.yaw - true.yaw))


def test_pose_drift_grows_as_the_noise_model_predicts(noisy):
    """RMS over episodes of the final position / heading error of the map's estimate against
    :func:`predicted_position_errors` of each true path, and ``√n·σθ``."""
    for noise in ("default", "strong"):
        cfg = load_config(overrides=[f"env.noise.preset={noise}"]).env.noise
        runs = noisy[noise]
        measured = np.array([final_errors(r) for r in runs])
        predicted = []
        for r in runs:
            motions = true_motions(r)
            predicted.append(predicted_position_errors(motions, cfg)[-1])
        rms_pos = math.sqrt(np.mean(measured[:, 0] ** 2))
        rms_pred = math.sqrt(np.mean(np.square(predicted)))
        assert 0.5 * rms_pred <= rms_pos <= 1.8 * rms_pred, (noise, rms_pos, rms_pred)
        n = len(runs[0].true_poses) - 1
        rms_yaw = math.sqrt(np.mean(measured[:, 1] ** 2))
        yaw_pred = math.sqrt(n) * math.radians(cfg.pose_yaw_std_deg)
        assert 0.5 * yaw_pred <= rms_yaw <= 1.8 * yaw_pred, (noise, rms_yaw, yaw_pred)


def test_wall_offset_grows_with_the_pose_error(noisy):
    """The mapped walls move off the true ones as the estimate drifts. Measured: the mean
    distance (cells) of mapped obstacle cells to the nearest true one. Predicted: the mean over
    steps of the RMS position error (:func:`predicted_position_errors`) plus the heading error
    ``√k·σθ`` over a typical 2.5 m range. The offset grows from off to default to strong, never
    exceeds the predicted displacement (a nearest-wall distance sees only part of it), and
    grows between the presets in proportion to the prediction (within a factor 3)."""
    offset, predicted = {}, {}
    for noise, runs in noisy.items():
        cfg = load_config(overrides=[f"env.noise.preset={noise}"]).env.noise
        offset[noise] = float(np.mean([wall_stats(r)[1] for r in runs]))
        per_run = []
        for r in runs:
            motions = true_motions(r)
            pos = predicted_position_errors(motions, cfg)
            yaw = np.sqrt(np.arange(1, len(pos) + 1)) * math.radians(cfg.pose_yaw_std_deg)
            per_run.append(float(np.mean(pos + 2.5 * yaw)) / RES)
        predicted[noise] = float(np.mean(per_run))
    assert offset["off"] < 0.5 and predicted["off"] == 0.0
    assert offset["off"] < offset["default"] < offset["strong"], offset
    grow = {k: offset[k] - offset["off"] for k in ("default", "strong")}
    for k in grow:
        assert grow[k] <= predicted[k], (grow, predicted)
    ratio = grow["strong"] / grow["default"]
    want = predicted["strong"] / predicted["default"]
    assert want / 3 <= ratio <= want * 3, (ratio, want)
