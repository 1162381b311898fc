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
import os
import tomllib
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError

from common.config.agents import (  # noqa: F401
    AgentsConfig,
    OraclePathConfig,
    OracleRoomSearchConfig,
)
from common.config.base import (  # noqa: F401
    PROJECT_ROOT,
    ConfigError,
    Strict,
    _default_cache_dir,
    _default_data_dir,
)
from common.config.env import (  # noqa: F401
    AgentConfig,
    DetectorConfig,
    EnvConfig,
    EnvRewardConfig,
    NoiseConfig,
    NoiseLevel,
    SensorConfig,
    TaskConfig,
)
from common.config.learning import (  # noqa: F401
    PolicyConfig,
    PPOConfig,
    PretrainConfig,
    RewardConfig,
)
from common.config.navigation import (  # noqa: F401
    GoalConfig,
    GoalSelectionMode,
    ObjectGivenRoom,
    OutsideRoomValue,
    PlanningConfig,
    PoolingMode,
)
from common.config.perception import (  # noqa: F401
    GraphConfig,
    MappingConfig,
    PerceptionConfig,
    PriorEvidence,
    SegmentationConfig,
    SegmentationMode,
)
from common.config.potential import PotentialConfig, PotentialTrainingConfig  # noqa: F401
from common.config.reasoning import (  # noqa: F401
    ReasoningConfig,
    ReasoningDatasetConfig,
    ReasoningTrainingConfig,
)
from common.config.transport import (  # noqa: F401
    ServicesConfig,
    TLSConfig,
    TransportConfig,
)
from common.config.world import (  # noqa: F401
    GeneratorConfig,
    PlacementConfig,
    ProcTHORConfig,
    R2VConfig,
    SplitConfig,
    WorldConfig,
)

# --------------------------------------------------------------------------------------------
# Root
# --------------------------------------------------------------------------------------------


class SSAGConfig(Strict):
    """Root configuration: one field per stage."""

    world: WorldConfig = WorldConfig()
    env: EnvConfig = EnvConfig()
    perception: PerceptionConfig = PerceptionConfig()
    goals: GoalConfig = GoalConfig()
    planning: PlanningConfig = PlanningConfig()
    reasoning: ReasoningConfig = ReasoningConfig()
    policy: PolicyConfig = PolicyConfig()
    potential: PotentialConfig = PotentialConfig()
    reward: RewardConfig = RewardConfig()
    ppo: PPOConfig = PPOConfig()
    transport: TransportConfig = TransportConfig()
    services: ServicesConfig = ServicesConfig()
    agents: AgentsConfig = AgentsConfig()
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
