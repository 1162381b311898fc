"""Where a PoE agent's room types come from: P(room_c | R_i), one row per node of the room
graph, the ``room_probs`` of Eq. (12) (:func:`common.goals.poe.poe_goal`).

One interface, :class:`RoomTypes` (``probs(graph)``); each source is built with what it needs
and uses all of it:

* :class:`PriorRoomTypes` — the heuristic prior p^h of Eq. (6) (``ssag-prior``);
* :class:`GATRoomTypes` — the trained GAT fused with the prior by Eq. (8) (``ssag``), one
  inference per graph;
* :class:`NetworkRoomTypes` — the policy network's own GAT stream fused with the prior
  (``ssag-ppo``), or the prior when the network has none (``semexp``);
* :class:`TrueRoomTypes` — the true room type under each node (``oracle-rooms``, privileged:
  built per episode from the scene, the true start frame and the agent's live map).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from common.categories import NUM_ROOM_CLASSES
from common.config import SSAGConfig
from common.ssag.room_graph import RoomGraph


class RoomTypes(Protocol):
    """A source of P(room_c | R_i) for the PoE."""

    def probs(self, graph: RoomGraph) -> np.ndarray:
        """(n, 7) float64, rows on the simplex, row ``i`` for node ``i`` of ``graph``."""
        ...


class PriorRoomTypes:
    """P(room_c | R_i) = the heuristic prior p^h of Eq. (6), carried by the graph."""

    def probs(self, graph: RoomGraph) -> np.ndarray:
        return graph.prior.astype(np.float64)


class GATRoomTypes:
    """Eq. (8): the trained GAT ``model`` fused with the prior by ``lam``. The graph only
    changes when perception rebuilds it (a new :class:`RoomGraph` every ``graph_interval``
    steps) while goals are re-selected more often: one inference per graph object, cached
    (``hits`` / ``misses`` count the reuse)."""

    def __init__(self, model: Any, lam: float) -> None:
        self.model = model
        self.lam = float(lam)
        self._graph: RoomGraph | None = None
        self._probs: np.ndarray | None = None
        self.hits = self.misses = 0

    @classmethod
    def from_config(cls, cfg: SSAGConfig) -> GATRoomTypes:
        """The GAT of ``cfg.reasoning.checkpoint`` (default the shipped
        ``common/reasoning/data/gat_default.pt``) with λ = ``cfg.reasoning.fusion_lambda``
        (Tables 3-4 sweep it)."""
        from common.reasoning import load_reasoner

        return cls(load_reasoner(cfg.reasoning.checkpoint), cfg.reasoning.fusion_lambda)

    def probs(self, graph: RoomGraph) -> np.ndarray:
        import torch

        if self._graph is not graph or self._probs is None:
            with torch.no_grad():
                self._probs = self.model.fused(graph.to_pyg(), lam=self.lam).double().numpy()
            self._graph = graph
            self.misses += 1
        else:
            self.hits += 1
        return self._probs.copy()  # callers may write into theirs; the cache stays intact


class NetworkRoomTypes:
    """The policy network's GAT stream fused with the prior (Eq. 8, the network's own λ), or
    the prior alone when the network has no graph stream."""

    def __init__(self, network: Any) -> None:
        self.network = network

    def probs(self, graph: RoomGraph) -> np.ndarray:
        import torch

        gat = getattr(self.network, "gat", None)
        if gat is None or graph.num_nodes == 0:
            return graph.prior.astype(np.float64)
        with torch.no_grad():
            return gat.fused(graph.to_pyg()).double().numpy()


class TrueRoomTypes:
    """One-hot true room type under each node (nodes over no true room keep the prior): the
    episode's ``scene``, the map frame of the true start pose ``frame`` and the agent's live
    semantic ``map`` (whose grid the nodes are measured on)."""

    def __init__(self, scene: Any, frame: Any, semantic_map: Any) -> None:
        self.scene, self.frame, self.map = scene, frame, semantic_map

    def probs(self, graph: RoomGraph) -> np.ndarray:
        from common.reasoning.labels import node_truth

        t = node_truth(graph, self.map.grid, self.scene, self.frame)
        probs = graph.prior.astype(np.float64).copy()
        ok = t.label >= 0
        probs[ok] = np.eye(NUM_ROOM_CLASSES)[t.label[ok]]
        return probs
