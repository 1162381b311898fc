"""Room-type reasoning: the edge-aware GATv2 (§3.2.4, Eq. 7–8), its data and training."""

from __future__ import annotations

from pydantic import Field, model_validator

from common.config.base import Strict

# --------------------------------------------------------------------------------------------
# Room-type reasoning: the edge-aware GATv2 (§3.2.4, Eq. 7-8), its data set and training
# --------------------------------------------------------------------------------------------


class ReasoningDatasetConfig(Strict):
    """Room graphs of partially explored scenes with true room types (``common/reasoning``).

    A privileged waypoint follower (true pose, true navigable grid) drives ObjectNavEnv
    episodes with the default noise; the perception stage builds the graphs the agent would
    see, and a snapshot of the graph is kept every ``snapshot_every`` graph updates."""

    episode_steps: int = Field(300, ge=1, le=100_000, description="env steps per episode "
                               "(<= T_max 500, §4.1: graphs of partial exploration)")
    snapshot_every: int = Field(1, ge=1, description="graph updates (every "
                                "PerceptionConfig.graph_interval = 25 steps) between snapshots")
    min_room_share: float = Field(0.5, gt=0, le=1, description="share of a node's cells "
                                  "over a true room needed for a label (else -1, ignored)")
    waypoint_min_distance: float = Field(2.0, ge=0, description="m, geodesic distance of a "
                                         "new random waypoint from the agent (driver)")
    waypoint_reach: float = Field(0.3, gt=0, description="m, waypoint counts as reached")
    spin_prob: float = Field(0.5, ge=0, le=1, description="P(a 360° look-around at a "
                             "reached waypoint) (driver)")
    train_episodes: int = Field(720, ge=1, description="episodes of the train split")
    val_episodes: int = Field(80, ge=1, description="episodes of the val split (reporting)")
    workers: int = Field(2, ge=1, le=64, description="spawned generator processes")


class ReasoningTrainingConfig(Strict):
    """Supervised training of the GAT on the data set (cross-entropy of p̂^gnn, Eq. 7)."""

    # epochs / dropout / weight decay chosen on held-out TRAIN-split episodes (100-119 of 120,
    # then 300-359 of 360): their loss rises after ~5-10 epochs (near-duplicate snapshots).
    epochs: int = Field(10, ge=1, le=10_000)
    batch_size: int = Field(32, ge=1, description="graphs per batch")
    lr: float = Field(3e-3, gt=0, lt=1, description="AdamW learning rate")
    weight_decay: float = Field(0.05, ge=0, lt=1, description="AdamW weight decay")
    seed: int = Field(0, ge=0, description="torch / shuffling seed")
    # Node weights of the loss (ours; the paper trains plain cross-entropy). Rooms seen < 25 %
    # are ~3 % of the nodes, so the loss barely sees the case the reasoner exists for.
    observed_balance: float = Field(0.0, ge=0, le=1, description="weight a node by "
                                    "(share of its observed-fraction bin)^-power, the bins of "
                                    "common.reasoning.evaluate (0: unweighted, 1: every bin "
                                    "weighs the same)")
    class_balance: float = Field(0.0, ge=0, le=1, description="weight a node by (share of "
                                 "its true room type)^-power (0: unweighted)")
    # 0.2 (ours): the snapshots of one episode are near-duplicates and plain cross-entropy
    # makes the GAT over-confident on barely observed rooms (val, rooms < 25 % observed:
    # fusion 51 -> 60 %, 3 seeds, 720 train episodes; common/reasoning/data/*.metrics.json).
    label_smoothing: float = Field(0.2, ge=0, lt=1, description="label smoothing of the "
                                   "cross-entropy (0: the paper's plain cross-entropy)")


class ReasoningConfig(Strict):
    """The room-type reasoner of §3.2.4: GATv2 message passing with residual + LayerNorm
    (Eq. 7) over the 31-d nodes (§3.2.2) and 8-d edges (§3.2.3), fused with p^h (Eq. 8)."""

    num_layers: int = Field(2, ge=1, le=16, description="L message-passing layers (§3.2.4: "
                            "L = 2 best)")
    hidden_size: int = Field(64, ge=4, le=4096, description="d of h_i^(l) (§3.2.4; "
                             "unstated in the paper)")
    heads: int = Field(4, ge=1, le=64, description="GATv2 attention heads, concatenated to d "
                       "(§3.2.4; unstated in the paper)")
    dropout: float = Field(0.3, ge=0, lt=1, description="dropout on h and attention (ours)")
    fusion_lambda: float = Field(0.6, ge=0, le=1, description="λ of Eq. (8): weight of the "
                                 "GNN term, p* = λ p̂^gnn + (1 - λ) p^h (§3.2.4: 0.6)")
    # The trained reasoner the ``ssag`` agent uses: None = the packaged one
    # (common/reasoning/data/gat_default.pt). Ablations of L and of the edge features
    # (Tables 2-4) train their own with ``python -m common.reasoning train --set ...``.
    checkpoint: str | None = Field(None, description="path of a reasoner checkpoint")
    use_edge_features: bool = Field(True, description="edge-aware attention with e_ij "
                                    "(§3.2.3; False = Table 2 'w/o Edge Features')")
    self_loops: bool = Field(False, description="add i to N(i); Eq. (7) sums over "
                             "neighbours only, h_i enters through the residual")
    dataset: ReasoningDatasetConfig = ReasoningDatasetConfig()
    training: ReasoningTrainingConfig = ReasoningTrainingConfig()

    @model_validator(mode="after")
    def _heads_divide(self) -> ReasoningConfig:
        if self.hidden_size % self.heads:
            raise ValueError(f"hidden_size ({self.hidden_size}) must be a multiple of heads "
                             f"({self.heads}): the heads are concatenated to d")
        return self


