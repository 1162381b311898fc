"""The room-type reasoner of §3.2.4: an edge-aware GATv2 with residual + LayerNorm (Eq. 7),
a 7-way room-type head and the fusion with the heuristic prior (Eq. 8).

Architecture (:class:`RoomTypeGAT`):

* encoder: ``h^(0) = LN(W_2 · ReLU(W_1 · v_i))`` maps the 31-d node vector of §3.2.2 to ``d``
  (Eq. 7's residual needs ``h^(l)`` and the message in one space; the paper leaves the input
  map unstated);
* ``L`` layers of Eq. (7): ``h^(l+1) = LN(h^(l) + Σ_{j∈N(i)} α_ij W^(l) h_j^(l))`` where the sum
  is torch_geometric's ``GATv2Conv(d, d/heads, heads, concat=True, edge_dim=8)``: the attention
  ``α_ij`` is computed from ``h_i``, ``h_j`` and the edge vector ``e_ij`` of §3.2.3 (edge-aware),
  the heads are concatenated back to ``d``. ``N(i)`` excludes ``i`` unless
  ``ReasoningConfig.self_loops`` (``h_i`` enters through the residual); an isolated node thus
  gets only the layer's bias. Dropout acts on the message and the attention;
* head: ``Linear(d, d) → ReLU → Linear(d, 7)`` gives logits; ``p̂^gnn = softmax(logits)``.

The node embeddings ``h^(L)`` and :meth:`RoomTypeGAT.graph_embedding` (mean ‖ max pooling per
graph, ``2d``) are the policy's graph stream. Empty graphs (0 nodes) give empty outputs and a
zero graph embedding.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torch_geometric.nn import GATv2Conv
from torch_geometric.utils import scatter

from common.categories import NUM_ROOM_CLASSES
from common.config import ReasoningConfig
from common.ssag.edge_features import EDGE_DIM
from common.ssag.node_features import NODE_DIM, PRIOR

__all__ = ["GATLayer", "ReasonerOutput", "RoomTypeGAT", "fuse"]


def fuse(p_gat: Tensor, p_prior: Tensor, lam: float) -> Tensor:
    """Eq. (8): ``p* = λ · p̂^gnn + (1 − λ) · p^h``; ``λ`` weights the GNN term.

    ``p_gat`` and ``p_prior`` are (N, 7) probability rows; the result rows sum to 1 when
    theirs do."""
    if not 0.0 <= float(lam) <= 1.0:
        raise ValueError(f"fusion λ must lie in [0, 1], got {lam}")
    if p_gat.shape != p_prior.shape:
        raise ValueError(f"p_gat shape {tuple(p_gat.shape)} != p_prior shape "
                         f"{tuple(p_prior.shape)}")
    return lam * p_gat + (1.0 - lam) * p_prior


@dataclass(frozen=True)
class ReasonerOutput:
    """One forward pass: ``embeddings`` h^(L) (N, d), ``logits`` (N, 7), ``probs`` p̂^gnn."""

    embeddings: Tensor
    logits: Tensor
    probs: Tensor


class GATLayer(nn.Module):
    """One update of Eq. (7): ``LN(h + GATv2Conv(h, edge_index, e))``."""

    def __init__(self, dim: int, heads: int, edge_dim: int | None, dropout: float,
                 self_loops: bool) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"dim {dim} must be a multiple of heads {heads}")
        self.conv = GATv2Conv(dim, dim // heads, heads=heads, concat=True, edge_dim=edge_dim,
                              dropout=dropout, add_self_loops=self_loops)
        self.norm = nn.LayerNorm(dim)
        self.dropout = nn.Dropout(dropout)
        self.edge_aware = edge_dim is not None

    def forward(self, h: Tensor, edge_index: Tensor, edge_attr: Tensor | None) -> Tensor:
        if h.shape[0] == 0:
            return self.norm(h)
        message = self.conv(h, edge_index, edge_attr if self.edge_aware else None)
        return self.norm(h + self.dropout(message))


class RoomTypeGAT(nn.Module):
    """Edge-aware GATv2 room-type classifier (module docstring)."""

    def __init__(self, config: ReasoningConfig | None = None) -> None:
        super().__init__()
        cfg = config or ReasoningConfig()
        self.config = cfg
        self.metrics: dict = {}  # training metrics of a loaded checkpoint (checkpoint.py)
        d = cfg.hidden_size
        self.hidden_size = d
        self.encoder = nn.Sequential(nn.Linear(NODE_DIM, d), nn.ReLU(), nn.Linear(d, d),
                                     nn.LayerNorm(d))
        edge_dim = EDGE_DIM if cfg.use_edge_features else None
        self.layers = nn.ModuleList(
            GATLayer(d, cfg.heads, edge_dim, cfg.dropout, cfg.self_loops)
            for _ in range(cfg.num_layers)
        )
        self.head = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, NUM_ROOM_CLASSES))

    @property
    def embedding_size(self) -> int:
        """Width of :meth:`graph_embedding` (mean ‖ max of h^(L)): ``2d``."""
        return 2 * self.hidden_size

    def forward(self, x: Tensor, edge_index: Tensor, edge_attr: Tensor | None = None
                ) -> ReasonerOutput:
        """``x`` (N, 31) node vectors, ``edge_index`` (2, E), ``edge_attr`` (E, 8)."""
        _check_inputs(x, edge_index, edge_attr, self.config.use_edge_features)
        h = self.encoder(x)
        for layer in self.layers:
            h = layer(h, edge_index, edge_attr)
        logits = self.head(h)
        return ReasonerOutput(h, logits, torch.softmax(logits, dim=-1))

    def forward_data(self, data) -> ReasonerOutput:
        """Forward on a ``torch_geometric`` ``Data``/``Batch`` (``x``, ``edge_index``,
        ``edge_attr``), e.g. ``RoomGraph.to_pyg()``."""
        return self(data.x, data.edge_index, data.edge_attr)

    def fused(self, data, lam: float | None = None) -> Tensor:
        """Eq. (8) on a graph: ``p*`` (N, 7) with the prior ``p^h`` taken from the node
        vectors' prior columns (Eq. 6); ``lam`` defaults to ``config.fusion_lambda``."""
        out = self.forward_data(data)
        lam = self.config.fusion_lambda if lam is None else lam
        return fuse(out.probs, data.x[:, PRIOR], lam)

    def graph_embedding(self, embeddings: Tensor, batch: Tensor | None = None,
                        num_graphs: int | None = None) -> Tensor:
        """Pooled graph vector (B, 2d): mean ‖ max of node embeddings per graph; graphs
        without nodes get zeros. ``batch`` (N,) graph index of each node (None: one graph)."""
        n = embeddings.shape[0]
        if batch is None:
            batch = torch.zeros(n, dtype=torch.long, device=embeddings.device)
            num_graphs = 1 if num_graphs is None else num_graphs
        elif num_graphs is None:
            num_graphs = int(batch.max()) + 1 if n else 0
        d = embeddings.shape[1]
        if n == 0:
            return embeddings.new_zeros((num_graphs, 2 * d))
        mean = scatter(embeddings, batch, dim=0, dim_size=num_graphs, reduce="mean")
        mx = scatter(embeddings, batch, dim=0, dim_size=num_graphs, reduce="max")
        return torch.cat([mean, mx], dim=1)


def _check_inputs(x: Tensor, edge_index: Tensor, edge_attr: Tensor | None,
                  edge_aware: bool) -> None:
    if x.ndim != 2 or x.shape[1] != NODE_DIM:
        raise ValueError(f"x: expected node vectors (N, {NODE_DIM}), got {tuple(x.shape)}")
    if edge_index.ndim != 2 or edge_index.shape[0] != 2:
        raise ValueError(f"edge_index: expected (2, E), got {tuple(edge_index.shape)}")
    e = edge_index.shape[1]
    if e and (int(edge_index.min()) < 0 or int(edge_index.max()) >= x.shape[0]):
        raise ValueError(f"edge_index: node indices must lie in 0..{x.shape[0] - 1}")
    if edge_aware:
        if edge_attr is None:
            raise ValueError("edge_attr: required by the edge-aware model "
                             "(ReasoningConfig.use_edge_features)")
        if edge_attr.shape != (e, EDGE_DIM):
            raise ValueError(f"edge_attr: expected ({e}, {EDGE_DIM}), got "
                             f"{tuple(edge_attr.shape)}")
