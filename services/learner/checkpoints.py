"""Checkpoint files of the learner: ``<run>/checkpoints/policy_v<version>.pt``.

Each file is :func:`common.policy.ppo.save_policy`'s atomic write of the model, the Adam
state and the training counters (version, updates, env steps, samples, reject counts); the
newest one is what ``python -m services.learner --resume`` continues from, and its SHA-256 is
the ``content_hash`` of the :class:`~common.transport.messages.CheckpointNotice`.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import torch
from torch import nn

from common.policy.ppo import load_policy, save_policy

PATTERN = re.compile(r"^policy_v(\d{6,})\.pt$")


def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def checkpoint_path(run_dir: Path, version: int) -> Path:
    return checkpoint_dir(run_dir) / f"policy_v{int(version):06d}.pt"


def list_checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """``(version, path)`` of every checkpoint file, oldest first."""
    d = checkpoint_dir(run_dir)
    if not d.is_dir():
        return []
    found = []
    for p in d.iterdir():
        m = PATTERN.match(p.name)
        if m and p.is_file():
            found.append((int(m.group(1)), p))
    return sorted(found)


def newest_checkpoint(run_dir: Path) -> Path | None:
    found = list_checkpoints(run_dir)
    return found[-1][1] if found else None


def quarantine(path: Path) -> Path:
    """Move an unreadable checkpoint to ``checkpoints/corrupt/`` (kept for inspection, out of
    :func:`list_checkpoints` and of the pruning); its new path."""
    folder = Path(path).parent / "corrupt"
    folder.mkdir(exist_ok=True)
    target = folder / Path(path).name
    n = 1
    while target.exists():
        target = folder / f"{Path(path).name}.{n}"
        n += 1
    Path(path).replace(target)
    return target


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_checkpoint(run_dir: Path, version: int, model: nn.Module,
                     optimizer: torch.optim.Optimizer,
                     counters: dict[str, int | float], keep: int,
                     expert_pooling: str | None = None) -> tuple[Path, str]:
    """Save atomically (recording ``expert_pooling``, :func:`~common.policy.ppo.save_policy`),
    delete all but the newest ``keep`` files; ``(path, sha256)``."""
    path = checkpoint_path(run_dir, version)
    save_policy(path, model, optimizer, counters, expert_pooling=expert_pooling)
    digest = file_sha256(path)
    for _, old in list_checkpoints(run_dir)[:-keep]:
        old.unlink(missing_ok=True)
    return path, digest


def read_checkpoint(path: Path, model: nn.Module,
                    optimizer: torch.optim.Optimizer | None) -> dict[str, int | float]:
    """Load a checkpoint into ``model`` / ``optimizer``; its counters (``ValueError`` naming
    the file when it is not one of ours)."""
    counters = load_policy(path, model, optimizer)
    for key in ("version", "updates", "env_steps"):
        if key not in counters:
            raise ValueError(f"checkpoint {path}: counters lack {key!r}")
    return counters
