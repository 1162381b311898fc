"""Checkpoint files as the evaluator receives them: read once, SHA-256-checked against the
learner's notice, then loaded from those very bytes (no second read of the file).

:func:`load_verified_policy` raises :class:`CheckpointRejected` naming the evaluator counter
to raise (``rejected_missing_file``, ``rejected_hash_mismatch``, ``rejected_unloadable``)."""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import Any

from common.config import SSAGConfig


class CheckpointRejected(Exception):
    """A checkpoint that cannot be evaluated: ``reason`` is the counter, the message why."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason
        self.detail = detail


def sha256_hex(data: bytes) -> str:
    """SHA-256 of ``data`` as 64 lowercase hex digits (the notice's ``content_hash``)."""
    return hashlib.sha256(data).hexdigest()


class _NamedBytes(io.BytesIO):
    """Checkpoint bytes that print as the file they came from (in load errors)."""

    def __init__(self, data: bytes, name: str) -> None:
        super().__init__(data)
        self.label = name

    def __str__(self) -> str:
        return self.label


def read_verified(path: Path, content_hash: str) -> bytes:
    """The bytes of ``path`` if their SHA-256 is ``content_hash``, else
    :class:`CheckpointRejected` (``rejected_missing_file`` / ``rejected_hash_mismatch``)."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise CheckpointRejected("rejected_missing_file", f"cannot read {path}: {e}") from None
    digest = sha256_hex(data)
    if digest != content_hash:
        raise CheckpointRejected("rejected_hash_mismatch", f"{path}: SHA-256 {digest[:12]}… "
                                 f"!= notice {content_hash[:12]}…")
    return data


def load_verified_policy(config: SSAGConfig, path: Path, content_hash: str
                         ) -> tuple[Any, dict[str, int | float]]:
    """``(network in eval mode, the checkpoint's training counters)`` of the policy
    checkpoint ``path`` whose bytes hash to ``content_hash`` (:func:`read_verified`);
    :class:`CheckpointRejected` with ``rejected_unloadable`` if those bytes are not a policy
    of this configuration's architecture."""
    return load_verified_bytes(config, read_verified(path, content_hash), content_hash,
                               str(path))


def load_verified_bytes(config: SSAGConfig, data: bytes, content_hash: str, label: str
                        ) -> tuple[Any, dict[str, int | float]]:
    """:func:`load_verified_policy` of checkpoint bytes (fetched from the learner); ``label``
    names them in errors."""
    from common.policy.network import PolicyNetwork
    from common.policy.ppo import load_policy

    digest = sha256_hex(data)
    if digest != content_hash:
        raise CheckpointRejected("rejected_hash_mismatch", f"{label}: SHA-256 {digest[:12]}… "
                                 f"!= notice {content_hash[:12]}…")
    network = PolicyNetwork(config.policy, config.reasoning, config.goals.goal_grid_size)
    try:
        # load_policy hands its argument to torch.load(weights_only=True), which reads a file
        # object as well as a path: these are exactly the bytes that were hashed.
        counters = load_policy(_NamedBytes(data, label), network,  # type: ignore[arg-type]
                               expert_pooling=config.policy.expert_pooling)
    except ValueError as e:
        raise CheckpointRejected("rejected_unloadable", str(e)) from None
    import torch

    bad = [k for k, v in network.state_dict().items()
           if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise CheckpointRejected("rejected_unloadable", f"{label}: non-finite weights in "
                                 f"{bad[:3]}")
    network.eval()
    return network, counters


__all__ = ["CheckpointRejected", "load_verified_bytes", "load_verified_policy",
           "read_verified", "sha256_hex"]
