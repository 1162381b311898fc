"""The base of every configuration section: strict frozen models, the error type, default
folders (``$SSAG_DATA_DIR`` or ``../shared/data``; ``$SSAG_CACHE_DIR`` or ``.cache/ssag``)."""

from __future__ import annotations

import os
from pathlib import Path

from pydantic import BaseModel, ConfigDict

PROJECT_ROOT = Path(__file__).resolve().parents[2]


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


