"""The one typed configuration of SSAG.

Every setting of every stage lives here as a pydantic model whose defaults are the paper's values
(section or equation beside each field) or, where the paper is silent, the ObjectNav standard of
habitat-lab / SemExp (``../shared/reference/NOTES.md``). Models are frozen and forbid unknown keys,
so a typo or a wrong value fails at start with a message naming the field::

    >>> load_config(overrides=["env.sensor.hfov_deg=-3"])
    Traceback (most recent call last):
    ...
    common.config.ConfigError: invalid configuration: env.sensor.hfov_deg: Input should be ...

Load from a JSON or TOML file with :func:`load_config`, override with ``dotted.key=value``
strings (values parsed as JSON where they parse, else taken as strings).
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _default_data_dir() -> Path:
    env = os.environ.get("SSAG_DATA_DIR")
    return Path(env) if env else (PROJECT_ROOT / ".." / "shared" / "data").resolve()


def _default_cache_dir() -> Path:
    env = os.environ.get("SSAG_CACHE_DIR")
    return Path(env) if env else PROJECT_ROOT / ".cache" / "ssag"


class ConfigError(ValueError):
    """An invalid configuration value, file or override; the message names the field."""


class Strict(BaseModel):
    """Base of every config model: frozen, no unknown keys, defaults validated too."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


# --------------------------------------------------------------------------------------------
# World: scenes and their sources
# --------------------------------------------------------------------------------------------


class SplitConfig(Strict):
    """Scene-level train/val/test fractions (frozen rule: ``common/world/splits.py``)."""

    train: float = Field(0.7, gt=0, lt=1)
    val: float = Field(0.15, gt=0, lt=1)

    @model_validator(mode="after")
    def _sums(self) -> SplitConfig:
        if self.train + self.val >= 1.0:
            raise ValueError("train + val must leave a non-empty test fraction")
        return self


class WorldConfig(Strict):
    """Scene model and scene sources (issue: the world)."""

    resolution: float = Field(0.05, gt=0, le=0.2, description="m per cell (§4.1: 5 cm)")
    ceiling_height: float = Field(2.6, gt=1.0, le=6.0, description="m; walls reach it")
    wall_thickness: float = Field(0.15, ge=0.05, le=0.4, description="m, R2V/generator walls")
    r2v_dir: Path = Field(default_factory=lambda: _default_data_dir() / "r2v")
    procthor_dir: Path = Field(default_factory=lambda: _default_data_dir() / "procthor")
    cache_dir: Path = Field(default_factory=_default_cache_dir)
    generated_scenes: int = Field(150, ge=0, le=100_000, description="procedural houses")
    generator_seed: int = Field(0, ge=0)
    furnish_seed: int = Field(0, ge=0, description="seed of the placement model")
    splits: SplitConfig = SplitConfig()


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
                    pose_yaw_std_deg=0.5),
    "strong": dict(forward_std=0.05, drift_std=0.03, turn_std_deg=4.0, pose_xy_std=0.03,
                   pose_yaw_std_deg=1.5),
}


class NoiseConfig(Strict):
    """Actuation and pose-sensor noise, Gaussian per step.

    ``preset`` (off / default / strong) fills every field not given explicitly. Defaults are of
    the order of habitat's LoCoBot actuation model and SemExp's sensor noise: a 0.25 m step
    lands with 2 cm std along and 1 cm across the heading, a 30° turn with 1.5° std; the pose
    sensor reports each true motion with 1 cm / 0.5° std, so dead reckoning drifts as a random
    walk (≈ 0.2 m after 500 steps at the default).
    """

    preset: NoiseLevel = "default"
    forward_std: float = Field(0.02, ge=0, description="m along heading per FORWARD")
    drift_std: float = Field(0.01, ge=0, description="m across heading per FORWARD")
    turn_std_deg: float = Field(1.5, ge=0, description="deg per action (turns and forward)")
    pose_xy_std: float = Field(0.01, ge=0, description="m per step of the odometry reading")
    pose_yaw_std_deg: float = Field(0.5, ge=0, description="deg per step of the odometry")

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

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if isinstance(data, dict):
            preset = data.get("preset", "default")
            if preset in _DETECTOR_PRESETS:
                return {**_DETECTOR_PRESETS[preset], **data}
        return data


class EnvConfig(Strict):
    """The ObjectNav gymnasium environment ``SSAG/ObjectNav-v0``."""

    sensor: SensorConfig = SensorConfig()
    agent: AgentConfig = AgentConfig()
    task: TaskConfig = TaskConfig()
    noise: NoiseConfig = NoiseConfig()
    detector: DetectorConfig = DetectorConfig()
    render_rgb: bool = True


# --------------------------------------------------------------------------------------------
# Root
# --------------------------------------------------------------------------------------------


class SSAGConfig(Strict):
    """Root configuration: one field per stage."""

    world: WorldConfig = WorldConfig()
    env: EnvConfig = EnvConfig()
    seed: int = Field(0, ge=0)


def _format_validation_error(err: ValidationError) -> str:
    parts = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<root>"
        parts.append(f"{loc}: {e['msg']} (got {e.get('input')!r})")
    return "invalid configuration: " + "; ".join(parts)


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _set_dotted(tree: dict[str, Any], dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node = tree
    for k in keys[:-1]:
        child = node.setdefault(k, {})
        if not isinstance(child, dict):
            raise ConfigError(f"override {dotted!r}: {k!r} is a value, not a section")
        node = child
    node[keys[-1]] = value


def read_config_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a JSON (``.json``) or TOML (``.toml``) config file into a plain dict."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"cannot read config file {p}: {e.strerror}") from e
    try:
        if p.suffix.lower() == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        elif p.suffix.lower() == ".json":
            data = json.loads(raw.decode("utf-8"))
        else:
            raise ConfigError(f"config file {p}: unknown format {p.suffix!r} (use .json or .toml)")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"config file {p} is not valid {p.suffix[1:].upper()}: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"config file {p}: top level must be a table/object")
    return data


def load_config(
    path: str | os.PathLike[str] | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    base: dict[str, Any] | None = None,
) -> SSAGConfig:
    """Build the configuration from defaults, an optional file and ``key=value`` overrides.

    Raises :class:`ConfigError` naming the field on any invalid value.
    """
    tree: dict[str, Any] = dict(base or {})
    if path is not None:
        tree = _deep_merge(tree, read_config_file(path))
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form dotted.key=value")
        key, value = item.split("=", 1)
        _set_dotted(tree, key.strip(), _parse_value(value.strip()))
    try:
        return SSAGConfig.model_validate(tree)
    except ValidationError as e:
        raise ConfigError(_format_validation_error(e)) from None


def _deep_merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out
