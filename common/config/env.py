"""The environment: sensors, agent, task, noise, detector, env reward."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, model_validator

from common.config.base import Strict

# --------------------------------------------------------------------------------------------
# Environment: sensors, agent, task, noise, detector
# --------------------------------------------------------------------------------------------


class SensorConfig(Strict):
    """Egocentric RGB-D camera (§4.1; habitat-lab ObjectNav)."""

    width: int = Field(640, ge=16, le=4096, description="px (§4.1)")
    height: int = Field(480, ge=16, le=4096, description="px (§4.1)")
    hfov_deg: float = Field(79.0, gt=0, lt=180, description="horizontal FOV (§4.1)")
    camera_height: float = Field(0.88, gt=0, description="m above the floor (§4.1)")
    min_depth: float = Field(0.5, ge=0, description="m, depth clipped below (habitat)")
    max_depth: float = Field(5.0, gt=0, description="m, depth clipped above (habitat)")
    render_range: float = Field(15.0, gt=0, description="m, farthest surface drawn in RGB")

    @model_validator(mode="after")
    def _depth_range(self) -> SensorConfig:
        if self.min_depth >= self.max_depth:
            raise ValueError("min_depth must be below max_depth")
        return self

    @property
    def focal_px(self) -> float:
        """Focal length in pixels of the pinhole camera: ``(W/2) / tan(HFOV/2)``."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)


class AgentConfig(Strict):
    """The embodiment and its discrete actions (§4.2; habitat-lab ObjectNav)."""

    radius: float = Field(0.18, gt=0, le=1.0, description="m (habitat)")
    height: float = Field(0.88, gt=0, description="m; objects starting lower block motion")
    forward_step: float = Field(0.25, gt=0, le=2.0, description="m per FORWARD (§4.2)")
    turn_deg: float = Field(30.0, gt=0, le=180, description="deg per LEFT/RIGHT (§4.2)")


class TaskConfig(Strict):
    """ObjectNav episode definition (§4.1–4.2)."""

    max_steps: int = Field(500, ge=1, description="T_max (§4.1)")
    success_distance: float = Field(1.0, gt=0, description="m geodesic to the object (§4.1)")
    min_start_distance: float = Field(1.0, ge=0, description="m geodesic to success region")
    max_start_distance: float = Field(30.0, gt=0, description="m geodesic to success region")

    @model_validator(mode="after")
    def _range(self) -> TaskConfig:
        if self.min_start_distance >= self.max_start_distance:
            raise ValueError("min_start_distance must be below max_start_distance")
        return self


NoiseLevel = Literal["off", "default", "strong"]

_NOISE_PRESETS: dict[str, dict[str, float]] = {
    "off": dict(forward_std=0.0, drift_std=0.0, turn_std_deg=0.0, pose_xy_std=0.0,
                pose_yaw_std_deg=0.0),
    "default": dict(forward_std=0.02, drift_std=0.01, turn_std_deg=1.5, pose_xy_std=0.01,
                    pose_yaw_std_deg=0.1),
    "strong": dict(forward_std=0.05, drift_std=0.03, turn_std_deg=4.0, pose_xy_std=0.03,
                   pose_yaw_std_deg=0.3),
}


class NoiseConfig(Strict):
    """Actuation and pose-sensor noise, Gaussian per step.

    ``preset`` (off / default / strong) fills every field not given explicitly. Actuation
    defaults are of the order of habitat's LoCoBot model: a 0.25 m step lands with 2 cm std
    along and 1 cm across the heading, a 30° turn with 1.5° std. The pose sensor reports each
    true motion with 1 cm (x, y) and 0.1° (yaw) std, so dead reckoning drifts as derived in
    :func:`common.world.sim.noise.predicted_position_errors`: heading errors dominate (each rotates
    the rest of the path): a 500-step random walk (60 % forward) drifts ≈ 0.45 m RMS at the
    default and ≈ 1.4 m at ``strong`` (3 cm / 0.3° per step).
    """

    preset: NoiseLevel = "default"
    forward_std: float = Field(0.02, ge=0, description="m along heading per FORWARD")
    drift_std: float = Field(0.01, ge=0, description="m across heading per FORWARD")
    turn_std_deg: float = Field(1.5, ge=0, description="deg per action (turns and forward)")
    pose_xy_std: float = Field(0.01, ge=0, description="m per step of the odometry reading")
    pose_yaw_std_deg: float = Field(0.1, ge=0, description="deg per step of the odometry")

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict):
            preset = data.get("preset", "default")
            if preset in _NOISE_PRESETS:
                return {**_NOISE_PRESETS[preset], **data}
        return data


_DETECTOR_PRESETS: dict[str, dict[str, Any]] = {
    "off": dict(enabled=False),
    "default": dict(enabled=True),
    "strong": dict(enabled=True, max_recall=0.85, area50_px=600.0, distance_scale_m=5.0,
                   confusion_prob=0.15, false_positives_per_frame=0.3),
}


class DetectorConfig(Strict):
    """Simulated instance-segmentation detector standing in for Mask R-CNN (§4.1).

    An instance with ``A`` visible pixels at median depth ``d`` is detected with probability
    ``max_recall * sigmoid((log2 A - log2 area50_px) / area_softness_log2) * exp(-d /
    distance_scale_m)``; a detection takes a similar class with ``confusion_prob``; Poisson(
    ``false_positives_per_frame``) blobs of a random class appear on other surfaces; each has a
    confidence, and consumers keep pixels above ``confidence_threshold`` (0.9, §4.1).
    ``enabled=False`` is a perfect detector (every visible instance, confidence 1).
    """

    preset: NoiseLevel = "default"
    enabled: bool = True
    max_recall: float = Field(0.95, ge=0, le=1)
    area50_px: float = Field(300.0, gt=0, description="visible px at which recall halves")
    area_softness_log2: float = Field(1.0, gt=0)
    distance_scale_m: float = Field(8.0, gt=0)
    confusion_prob: float = Field(0.08, ge=0, le=1)
    false_positives_per_frame: float = Field(0.1, ge=0)
    tp_confidence_mean: float = Field(0.95, ge=0, le=1)
    tp_confidence_std: float = Field(0.04, ge=0)
    confused_confidence_mean: float = Field(0.85, ge=0, le=1)
    fp_confidence_mean: float = Field(0.75, ge=0, le=1)
    other_confidence_std: float = Field(0.1, ge=0)
    mask_erode_px: int = Field(1, ge=0, le=10, description="mask boundary imprecision")
    confidence_threshold: float = Field(0.9, ge=0, le=1, description="§4.1")
    # Share of the detection latent's variance that is per instance and persists over an
    # episode (common/world/sim/detector.py): 0 = independent frames, 1 = the same outcome every
    # frame at a given mean recall. 0.5 (our choice): real detectors miss the same atypical or
    # occluded instance over many frames, yet viewpoint changes still matter.
    difficulty_correlation: float = Field(0.5, ge=0, le=1, description="per-instance persistence")
    # False-positive blob size (px at 640x480): from a few-cm patch up to about a 50x60 px
    # region, the range of spurious Mask R-CNN masks on walls and clutter (our choice).
    fp_min_area_px: float = Field(150.0, gt=0, description="smallest false-positive blob")
    fp_max_area_px: float = Field(3000.0, gt=0, description="largest false-positive blob")

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict):
            preset = data.get("preset", "default")
            if preset in _DETECTOR_PRESETS:
                return {**_DETECTOR_PRESETS[preset], **data}
        return data

    @model_validator(mode="after")
    def _fp_area_range(self) -> DetectorConfig:
        if self.fp_min_area_px > self.fp_max_area_px:
            raise ValueError("fp_min_area_px must not exceed fp_max_area_px")
        return self


class EnvRewardConfig(Strict):
    """The environment's own reward: the privileged terms of Eq. (10).

    ``r = distance_coef · (D_{t-1} − D_t) − time_penalty (+ success_reward on a successful
    STOP)`` with ``D_t`` the geodesic distance to the success region. The map-derived terms of
    Eq. (10) (coverage, room reward of Eq. 9) are added by the agent side, which owns the map.
    """

    distance_coef: float = Field(0.1, ge=0, description="λ_dist (§4.2, Eq. 10)")
    time_penalty: float = Field(0.01, ge=0, description="λ_time (§4.2, Eq. 10)")
    success_reward: float = Field(2.5, ge=0, description="habitat-lab ObjectNav success reward")


class EnvConfig(Strict):
    """The ObjectNav gymnasium environment ``SSAG/ObjectNav-v0``."""

    reward: EnvRewardConfig = EnvRewardConfig()
    sensor: SensorConfig = SensorConfig()
    agent: AgentConfig = AgentConfig()
    task: TaskConfig = TaskConfig()
    noise: NoiseConfig = NoiseConfig()
    detector: DetectorConfig = DetectorConfig()
    render_rgb: bool = Field(True, description="render the colour image obs['rgb'] (no agent "
                             "reads it; training actors turn it off, services/actor)")
    loaded_scenes: int = Field(4, ge=1, le=100_000, description="scenes (with their renderers) "
                               "an env sampling from a catalog keeps in memory, least recently "
                               "used dropped first; scenes given to the env are always kept "
                               "(ours: a training actor over ~850 scenes grew by ~50 MB/min)")


