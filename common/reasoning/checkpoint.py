"""Reasoner checkpoints: weights, the :class:`~common.config.ReasoningConfig` they were built
with, and training metrics, in one ``torch.save`` file that loads with ``weights_only=True``.

Layout: ``{"format": FORMAT, "state_dict": {name: tensor}, "config": JSON str,
"metrics": JSON str}``. :func:`load_checkpoint` raises :class:`CheckpointError` naming the file
and what is wrong (unreadable, not a reasoner checkpoint, bad config, mismatched weights).
The packaged default (:func:`load_default_reasoner`) lives at ``data/gat_default.pt`` with its
metrics JSON beside it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from common.config import ReasoningConfig
from common.reasoning.model import RoomTypeGAT
from common.torch_files import read_format_file, write_atomically

FORMAT = "ssag.reasoning/1"
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "data" / "gat_default.pt"

__all__ = ["DEFAULT_CHECKPOINT", "FORMAT", "CheckpointError", "LoadedReasoner",
           "load_checkpoint", "load_default_reasoner", "load_reasoner", "reasoner_digest",
           "save_checkpoint"]


class CheckpointError(ValueError):
    """A reasoner checkpoint that cannot be used; the message names the file."""


@dataclass(frozen=True)
class LoadedReasoner:
    """A model in eval mode with its config and the metrics stored beside its weights."""

    model: RoomTypeGAT
    config: ReasoningConfig
    metrics: dict[str, Any]


def save_checkpoint(path: str | os.PathLike[str], model: RoomTypeGAT,
                    metrics: dict[str, Any] | None = None) -> None:
    """Write ``model`` (its weights and config) and ``metrics`` atomically to ``path``."""
    blob = {
        "format": FORMAT,
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "config": model.config.model_dump_json(),
        "metrics": json.dumps(metrics or {}),
    }
    write_atomically(path, blob)


def load_checkpoint(path: str | os.PathLike[str]) -> LoadedReasoner:
    """Read a checkpoint of :func:`save_checkpoint` (``torch.load(weights_only=True)``)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    blob = read_format_file(path, "checkpoint", FORMAT, "reasoner checkpoint",
                            {"state_dict": dict, "config": str, "metrics": str},
                            CheckpointError)
    try:
        config = ReasoningConfig.model_validate_json(blob["config"])
    except ValidationError as e:
        raise CheckpointError(f"checkpoint {path}: invalid config: {e}") from None
    try:
        metrics = json.loads(blob["metrics"])
    except json.JSONDecodeError as e:
        raise CheckpointError(f"checkpoint {path}: metrics are not JSON: {e}") from None
    model = RoomTypeGAT(config)
    try:
        model.load_state_dict(blob["state_dict"], strict=True)
    except RuntimeError as e:
        raise CheckpointError(f"checkpoint {path}: weights do not fit the model of its "
                              f"config: {str(e).splitlines()[0]}") from None
    model.eval()
    return LoadedReasoner(model, config, metrics)


def load_default_reasoner() -> RoomTypeGAT:
    """The packaged reasoner trained on the train split (``data/gat_default.pt``), in eval
    mode; its config is ``.config`` and its training metrics ``.metrics`` (also
    ``data/gat_default.metrics.json``)."""
    if not DEFAULT_CHECKPOINT.is_file():
        raise CheckpointError(f"no packaged reasoner at {DEFAULT_CHECKPOINT}; train one with "
                              "`python -m common.reasoning train`")
    loaded = load_checkpoint(DEFAULT_CHECKPOINT)
    loaded.model.metrics = loaded.metrics
    return loaded.model


def load_reasoner(checkpoint: str | os.PathLike[str] | None) -> RoomTypeGAT:
    """The reasoner of ``ReasoningConfig.checkpoint``: the file ``checkpoint`` (its own model
    settings) or, when it is None, the packaged one (:func:`load_default_reasoner`); in eval
    mode."""
    if checkpoint is None:
        return load_default_reasoner()
    model = load_checkpoint(checkpoint).model
    model.eval()
    return model


def reasoner_digest(checkpoint: str | os.PathLike[str] | None) -> str:
    """Content hash (16 hex) of the reasoner file :func:`load_reasoner` reads, for cache keys."""
    import hashlib

    path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError as e:
        raise CheckpointError(f"reasoning.checkpoint {path}: cannot read it ({e.strerror})"
                              ) from None
