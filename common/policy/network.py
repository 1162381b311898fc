"""The dual-stream recurrent actor-critic of §3.4 (Fig. 4).

:class:`PolicyNetwork`, for a :class:`~common.policy.observation.PolicyBatch`:

* CNN stream over the map views (SemExp's global-policy trunk): ``maps / 255`` →
  [MaxPool 2 → Conv 3×3 → ReLU] for every width of ``PolicyConfig.cnn_channels`` but the last,
  then Conv 3×3 → ReLU with the last width, flatten → Linear → ReLU (``cnn_features``);
* GAT stream (``use_graph_stream``): :class:`~common.reasoning.model.RoomTypeGAT` over the SSAG
  (Eq. 7), its node embeddings pooled per graph by ``graph_embedding`` (mean ‖ max, ``2d``;
  a 0-node graph gives zeros); the node room-type logits are returned for the auxiliary loss;
* goal-category embedding (``nn.Embedding(6, goal_embedding)``) and pose embedding
  (``Linear(4, pose_embedding) → ReLU``);
* concatenation → ``GRUCell`` (hidden ``PolicyConfig.hidden_size`` = 256, §4.2);
* actor head ``Linear(H, G²)``: logits of π_θ(g | s_t) over the G×G goal grid, row-major
  (index ``i·G + j`` = block ``(i, j)``); critic head ``Linear(H, 1)``: V(s_t); with
  ``privileged_critic`` (ours, an asymmetric actor-critic) V(s_t) adds
  ``Linear(3, 32) → ReLU → Linear(32, 1)`` of the batch's privileged critic inputs
  (:func:`~common.policy.observation.critic_features`: true goal distance, time left; zeros
  when the batch has none, as when acting for evaluation), its last layer zero at init, so
  the value starts as the plain critic's and nothing of it reaches the actor;
* with ``PolicyConfig.block_head`` (ours, after PONI's fully convolutional potentials) a
  block head adds per-block logits computed locally: the global view (19 channels) max-pooled
  onto the G×G grid plus the goal category's channel (and, with ``block_head_distance``, each
  block centre's distance from the agent) → Conv 3×3 → ReLU → Conv 3×3 → ReLU →
  Conv 1×1 (last layer zero at init). A linear head from one 256-d state must learn every
  block's evidence separately; the convolution shares it across blocks (and symmetries).

Recurrence follows cleanrl's recurrent PPO: ``starts[t, b] = 1`` when observation ``t`` of env
``b`` is the first of an episode; the hidden state is zeroed before that step.

Parameter counts with the defaults (K = 120, both views, G = 24, reasoning d = 64, 4 heads,
L = 2, block head with the distance channel): 1,332,585 in total: CNN stream 597,248 (flatten
32·7·7 = 1568 → 256), GAT stream (RoomTypeGAT) 29,127, GRU 542,208, actor 148,032 (256 → 576),
block head 15,361, critic 257, embeddings 352; the ``semexp`` variant
(``use_graph_stream=False``) has 1,205,154 and no GAT parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from common.categories import NUM_GOAL_CLASSES
from common.config import PolicyConfig, ReasoningConfig
from common.mapping.channels import NUM_CHANNELS, SEMANTIC_START
from common.policy.observation import CRITIC_DIM, POSE_DIM, PolicyBatch, map_channels
from common.reasoning.model import RoomTypeGAT

__all__ = ["PRIVILEGED_WIDTH", "PolicyNetwork", "PolicyOutput", "block_max", "count_parameters"]

#: hidden width of the privileged critic term
PRIVILEGED_WIDTH = 32


@dataclass(frozen=True)
class PolicyOutput:
    """``logits`` (B, G²) of π_θ, ``value`` (B,), ``hidden`` (B, H) after the step(s),
    ``room_logits`` (N, 7) of the batch's graph nodes (None without the graph stream)."""

    logits: Tensor
    value: Tensor
    hidden: Tensor
    room_logits: Tensor | None


def count_parameters(module: nn.Module) -> int:
    """Number of trainable scalars."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def block_max(codes: Tensor, k: int) -> Tensor:
    """Max over the non-overlapping ``k×k`` blocks of the last two axes (a trailing partial
    block is dropped): exactly ``F.max_pool2d(codes, k)``, also for the uint8 map codes, for
    which torch's CPU max-pool is not vectorised (38×120² codes of 16 observations: ≈ 66 ms
    there, ≈ 3.6 ms as the strided maxima here). Not for tensors that need a gradient:
    where values tie, ``torch.maximum`` splits it, ``max_pool2d`` gives it to one cell."""
    h, w = codes.shape[-2] // k * k, codes.shape[-1] // k * k
    x = codes[..., :h, :w]
    rows = x[..., 0::k, :]
    for i in range(1, k):
        rows = torch.maximum(rows, x[..., i::k, :])
    out = rows[..., 0::k]
    for j in range(1, k):
        out = torch.maximum(out, rows[..., j::k])
    return out


def _layer_init(layer: nn.Linear, std: float) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, std)
    nn.init.zeros_(layer.bias)
    return layer


class MapEncoder(nn.Module):
    """The CNN stream (module docstring)."""

    def __init__(self, in_channels: int, size: int, widths: tuple[int, ...], out: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = in_channels
        for k, w in enumerate(widths):
            if k < len(widths) - 1:
                layers.append(nn.MaxPool2d(2))
            layers += [nn.Conv2d(c, w, 3, padding=1), nn.ReLU()]
            c = w
        layers.append(nn.Flatten())
        self.trunk = nn.Sequential(*layers)
        with torch.no_grad():
            flat = self.trunk(torch.zeros(1, in_channels, size, size)).shape[1]
        if flat == 0:
            raise ValueError(f"map_input_size {size} is too small for {len(widths) - 1} "
                             "2× poolings")
        self.fc = nn.Sequential(nn.Linear(flat, out), nn.ReLU())
        self.flat_size = flat
        #: convolve in NHWC (:meth:`PolicyNetwork.to_channels_last`)
        self.channels_last = False

    def forward(self, maps: Tensor) -> Tensor:
        first = self.trunk[0]
        if isinstance(first, nn.MaxPool2d):
            # max commutes with the increasing x / 255: pool the uint8 codes first (a quarter
            # of the values to convert; the same numbers, no gradient flows into the maps)
            x, trunk = block_max(maps, first.kernel_size).float() / 255.0, self.trunk[1:]
        else:
            x, trunk = maps.float() / 255.0, self.trunk
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return self.fc(trunk(x))


class PolicyNetwork(nn.Module):
    """Actor-critic of §3.4 (module docstring); ``goal_grid_size`` = ``GoalConfig.
    goal_grid_size`` (G)."""

    def __init__(self, config: PolicyConfig, reasoning: ReasoningConfig,
                 goal_grid_size: int) -> None:
        super().__init__()
        if goal_grid_size < 1:
            raise ValueError(f"goal_grid_size: must be >= 1, got {goal_grid_size}")
        self.config = config
        self.goal_grid_size = int(goal_grid_size)
        self.num_actions = self.goal_grid_size ** 2
        self.map_channels = map_channels(config)
        self.map_size = config.map_input_size
        self.cnn = MapEncoder(self.map_channels, config.map_input_size, config.cnn_channels,
                              config.cnn_features)
        width = config.cnn_features + config.goal_embedding + config.pose_embedding
        self.gat: RoomTypeGAT | None = None
        if config.use_graph_stream:
            self.gat = RoomTypeGAT(reasoning)
            width += self.gat.embedding_size
        self.goal_embed = nn.Embedding(NUM_GOAL_CLASSES, config.goal_embedding)
        self.pose_embed = nn.Sequential(nn.Linear(POSE_DIM, config.pose_embedding), nn.ReLU())
        self.gru = nn.GRUCell(width, config.hidden_size)
        for name, p in self.gru.named_parameters():
            if "bias" in name:
                nn.init.zeros_(p)
            else:
                nn.init.orthogonal_(p, 1.0)
        # cleanrl's heads: a small actor init keeps π_θ near uniform at the start.
        self.actor = _layer_init(nn.Linear(config.hidden_size, self.num_actions), 0.01)
        self.block_head: nn.Sequential | None = None
        if config.block_head:
            w = config.block_head_channels
            self.block_head = nn.Sequential(
                nn.Conv2d(NUM_CHANNELS + 1 + int(config.block_head_distance), w, 3,
                          padding=1), nn.ReLU(),
                nn.Conv2d(w, w, 3, padding=1), nn.ReLU(), nn.Conv2d(w, 1, 1))
            nn.init.zeros_(self.block_head[-1].weight)  # starts at 0: π_θ near uniform
            nn.init.zeros_(self.block_head[-1].bias)
        self.critic = _layer_init(nn.Linear(config.hidden_size, 1), 1.0)
        self.critic_privileged: nn.Sequential | None = None
        if config.privileged_critic:
            self.critic_privileged = nn.Sequential(
                nn.Linear(CRITIC_DIM, PRIVILEGED_WIDTH), nn.ReLU(),
                nn.Linear(PRIVILEGED_WIDTH, 1))
            nn.init.zeros_(self.critic_privileged[-1].weight)  # V starts as the plain critic's
            nn.init.zeros_(self.critic_privileged[-1].bias)
        self.input_size = width

    @property
    def hidden_size(self) -> int:
        return self.config.hidden_size

    def to_channels_last(self) -> PolicyNetwork:
        """Keep every convolution's weights (CNN stream and block head) and the CNN stream's
        map views in NHWC (``channels_last``), oneDNN's faster CPU layout for them: one
        learner update (4 epochs × 2 minibatches of 16 decisions, the same 4 actor chunks,
        interleaved in one process) 1.29 → 1.17 s and 1.56 → 1.44 s (medians of 5 and 6;
        −7 to −9 %), the same numbers up to float rounding (weights after an update within
        2e-8). Only the layout changes: the state dict's names, shapes and values, the
        checkpoints and the published weights are as before."""
        self.to(memory_format=torch.channels_last)
        self.cnn.channels_last = True
        return self

    def initial_hidden(self, batch_size: int) -> Tensor:
        """Zero GRU state (B, H)."""
        return torch.zeros(batch_size, self.hidden_size, device=self.actor.weight.device)

    def _check(self, batch: PolicyBatch) -> None:
        shape = (self.map_channels, self.map_size, self.map_size)
        if tuple(batch.maps.shape[1:]) != shape:
            raise ValueError(f"maps: expected (B, {shape[0]}, {shape[1]}, {shape[2]}) "
                             f"(PolicyConfig), got {tuple(batch.maps.shape)}")
        if batch.graph.num_graphs != batch.size:
            raise ValueError(f"graph: {batch.graph.num_graphs} graphs for {batch.size} maps")

    def encode(self, batch: PolicyBatch) -> tuple[Tensor, Tensor | None]:
        """GRU inputs (B, F) and node room-type logits (N, 7) (None without the GAT)."""
        self._check(batch)
        parts = [self.cnn(batch.maps), self.goal_embed(batch.goal),
                 self.pose_embed(batch.pose)]
        room_logits = None
        if self.gat is not None:
            g = batch.graph
            out = self.gat(g.x, g.edge_index, g.edge_attr)
            parts.append(self.gat.graph_embedding(out.embeddings, g.batch, batch.size))
            room_logits = out.logits
        return torch.cat(parts, dim=1), room_logits

    def block_logits(self, batch: PolicyBatch) -> Tensor | None:
        """The block head's logits (B, G²) (None without it): the global view max-pooled onto
        the G×G goal grid plus the goal category's semantic channel, through the convolutions
        (module docstring)."""
        if self.block_head is None:
            return None
        g = self.goal_grid_size
        codes = batch.maps[:, :NUM_CHANNELS]
        if self.map_size % g == 0:  # equal blocks: the same maxima, pooled as codes
            view = block_max(codes, self.map_size // g).float() / 255.0
        else:
            view = F.adaptive_max_pool2d(codes.float() / 255.0, g)
        rows = torch.arange(view.shape[0], device=view.device)
        parts = [view, view[rows, SEMANTIC_START + batch.goal].unsqueeze(1)]
        if self.config.block_head_distance:
            parts.append(self.block_distance(batch.pose).unsqueeze(1))
        return self.block_head(torch.cat(parts, dim=1)).reshape(-1, g * g)

    def block_distance(self, pose: Tensor) -> Tensor:
        """(B, G, G) straight-line distance from the agent to every block centre, in map sides
        (``pose`` (B, 4): x = column, y = row, normalised to the map side; blocks of equal
        size, as the goal grid is when G divides the map)."""
        g = self.goal_grid_size
        centre = (torch.arange(g, dtype=pose.dtype, device=pose.device) + 0.5) / g
        dy = centre.view(1, g, 1) - pose[:, 1].view(-1, 1, 1)
        dx = centre.view(1, 1, g) - pose[:, 0].view(-1, 1, 1)
        return torch.sqrt(dx * dx + dy * dy)

    def forward(self, batch: PolicyBatch, hidden: Tensor, starts: Tensor) -> PolicyOutput:
        """One global step for B envs: ``hidden`` (B, H) from the previous step, ``starts``
        (B,) 1 where this observation begins an episode (hidden zeroed first)."""
        return self.forward_sequence(batch, hidden, starts.reshape(1, -1))

    def forward_sequence(self, batch: PolicyBatch, hidden: Tensor,
                         starts: Tensor) -> PolicyOutput:
        """T steps of B envs: ``batch`` holds T·B observations time-major (row ``t·B + b``),
        ``hidden`` (B, H) before step 0, ``starts`` (T, B). Outputs are (T·B, ·) in the same
        order; ``hidden`` is the state after step T−1."""
        if starts.ndim != 2:
            raise ValueError(f"starts: expected (T, B), got {tuple(starts.shape)}")
        t_len, b = starts.shape
        if batch.size != t_len * b:
            raise ValueError(f"batch: {batch.size} observations for T·B = {t_len}·{b}")
        if tuple(hidden.shape) != (b, self.hidden_size):
            raise ValueError(f"hidden: expected ({b}, {self.hidden_size}), got "
                             f"{tuple(hidden.shape)}")
        x, room_logits = self.encode(batch)
        x = x.reshape(t_len, b, -1)
        keep = 1.0 - starts.to(x.dtype)
        h = hidden
        outs = []
        for t in range(t_len):
            h = self.gru(x[t], h * keep[t].unsqueeze(1))
            outs.append(h)
        seq = torch.cat(outs, dim=0)
        logits = self.actor(seq)
        block = self.block_logits(batch)
        if block is not None:
            logits = logits + block
        return PolicyOutput(logits, self.value(seq, batch), h, room_logits)

    def value(self, states: Tensor, batch: PolicyBatch) -> Tensor:
        """V(s) (B,) from the GRU states (B, H), plus the privileged term (module docstring)."""
        v = self.critic(states).squeeze(1)
        if self.critic_privileged is None:
            return v
        extra = batch.critic
        if extra is None:
            extra = states.new_zeros(states.shape[0], CRITIC_DIM)
        elif tuple(extra.shape) != (states.shape[0], CRITIC_DIM):
            raise ValueError(f"critic inputs: expected ({states.shape[0]}, {CRITIC_DIM}), got "
                             f"{tuple(extra.shape)}")
        return v + self.critic_privileged(extra.to(states.dtype)).squeeze(1)

    def goal_grid(self, logits: Tensor) -> Tensor:
        """π_θ(g | s) as (B, G, G) probabilities (the PoE's policy expert)."""
        g = self.goal_grid_size
        return torch.softmax(logits, dim=-1).reshape(-1, g, g)
