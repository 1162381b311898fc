"""Room-type reasoning (§3.2.4): the edge-aware GATv2 of Eq. (7), the fusion of Eq. (8), its
data sets of partially explored train-split scenes, training and evaluation.

Public API: :class:`~common.reasoning.model.RoomTypeGAT` (node embeddings, room-type logits,
pooled graph embedding: the policy's graph stream), :func:`~common.reasoning.model.fuse`,
:func:`~common.reasoning.checkpoint.load_checkpoint` / ``save_checkpoint`` /
``load_default_reasoner`` / ``load_reasoner`` (the configured one). Commands:
``python -m common.reasoning {train,evaluate,dataset}``.
"""

from __future__ import annotations

from common.reasoning.checkpoint import (
    CheckpointError,
    LoadedReasoner,
    load_checkpoint,
    load_default_reasoner,
    load_reasoner,
    save_checkpoint,
)
from common.reasoning.model import ReasonerOutput, RoomTypeGAT, fuse

__all__ = ["CheckpointError", "LoadedReasoner", "ReasonerOutput", "RoomTypeGAT", "fuse",
           "load_checkpoint", "load_default_reasoner", "load_reasoner", "save_checkpoint"]
