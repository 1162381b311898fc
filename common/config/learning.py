"""Policy and learning: the §3.4 network, the Eq. (9–10) reward and PPO (§4.2)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from common.config.base import Strict

# --------------------------------------------------------------------------------------------
# Policy and learning: the §3.4 network, the Eq. (9-10) reward and PPO (§4.2)
# --------------------------------------------------------------------------------------------


PretrainTarget = Literal["horizon", "detour", "potential"]
PretrainObjective = Literal["behaviour", "policy"]


class PretrainConfig(Strict):
    """The supervised warm start of π_θ (``python -m common.policy pretrain``,
    :mod:`common.policy.pretrain`): decision states of TRAIN-split episodes driven by the
    agent itself, labelled from privileged truth (:mod:`common.policy.labels`), cross-entropy
    to the target over the G×G blocks. Not in the paper (§4.2 trains PPO from scratch); the
    warm start follows PONI (object potentials from training maps) and PIRLNav (a supervised
    start before RL), NOTES.md."""

    episodes: int = Field(240, ge=1, le=100_000, description="train-split episodes per round")
    rounds: int = Field(1, ge=1, le=10, description="DAgger rounds: round r > 0 is driven by "
                        "the policy trained on rounds < r")
    chunk_episodes: int = Field(16, ge=1, le=10_000, description="episodes per cache file "
                                "(the unit of resumption)")
    workers: int = Field(2, ge=1, le=64, description="spawned collector processes")
    target: PretrainTarget = Field("horizon", description="'horizon': the block leaving the "
                                   "agent nearest the goal after one decision interval "
                                   "(receding-horizon oracle); 'detour': shortest path "
                                   "through the block; 'potential': PONI's object potential "
                                   "(common/policy/labels.py)")
    # One decision per graph_interval (25) steps of 0.25 m, about a fifth of them turns.
    interval_distance: float = Field(5.0, ge=0, le=100, description="m, L of the 'horizon' "
                                     "target and of the regret that chooses the epoch")
    # Measured (README, "Train π_θ alone"): the experts' log-weights (down to 2·log ε) sit
    # inside the behaviour loss, and the network spends itself undoing them; trained alone and
    # multiplied with the same experts when acting, π_θ learns more of the target (held-out
    # cross-entropy) and plays better (paired SPL over seeds).
    objective: PretrainObjective = Field("policy", description="'policy': cross-entropy of "
                                         "π_θ alone (masked), multiplied with the PoE "
                                         "experts when acting (Eq. 11); 'behaviour': of the "
                                         "distribution the agent samples (π_θ·PoE experts)")
    tau: float = Field(1.0, gt=0, le=100, description="m, temperature of the horizon and "
                       "detour targets")
    potential_horizon: float = Field(10.0, gt=0, description="m, H of PONI's object "
                                     "potential clamp((H − d)/H, 0, 1)")
    potential_tau: float = Field(0.1, gt=0, description="temperature of the potential target")
    state_every: int = Field(5, ge=0, le=1000, description="steps between the extra states "
                             "kept between policy decisions while no goal is on the map "
                             "(what π_θ would decide there, ~9× the states per episode); 0 = "
                             "decision states only")
    snap: float = Field(0.25, ge=0, le=2, description="m, a candidate cell takes the best "
                        "true distance within this radius (pose drift, agent radius)")
    # PONI supervises the potentials of every object category on each map; the goal-distance
    # network (common/potential) has one head per goal category, so one played state can
    # label all six (README, "A learned goal-distance potential")
    all_goal_labels: bool = Field(False, description="also store, per state, the true "
                                  "distance of every block to every goal category's success "
                                  "region (d_goal_all), not only the episode's goal")
    holdout: float = Field(0.15, ge=0, lt=1, description="share of the train scenes held out "
                           "to choose the epoch (never val/test)")
    epochs: int = Field(12, ge=1, le=10_000)
    batch_episodes: int = Field(2, ge=1, le=1024, description="episode sequences per batch "
                                "(2: ~10 states, many small steps on a small set)")
    lr: float = Field(1e-3, gt=0, lt=1, description="Adam learning rate (PONI: 1e-3)")
    weight_decay: float = Field(0.0, ge=0, lt=1)
    seed: int = Field(0, ge=0, description="collection and shuffling seed")
    data_seeds: list[int] = Field(default_factory=list, max_length=9, description="collection "
                                  "seeds of round 0's episodes, each giving its own `episodes` "
                                  "starts ([] = [seed]); `seed` still sets the initial weights "
                                  "and the shuffling")
    augment: bool = Field(True, description="train each batch under a random symmetry of "
                          "the square (maps, pose, priors, targets)")
    freeze_gat: bool = Field(True, description="keep the graph stream at the packaged "
                             "reasoner's weights (it also drives the PoE semantic expert)")

    @model_validator(mode="after")
    def _data_seeds(self) -> PretrainConfig:
        if any(s < 0 for s in self.data_seeds) or len(set(self.data_seeds)) < len(
                self.data_seeds):
            raise ValueError(f"data_seeds must be distinct seeds >= 0, got {self.data_seeds}")
        return self


class PolicyConfig(Strict):
    """The goal-oriented search policy of §3.4 (``common/policy/``): CNN stream over the map,
    GAT stream over the SSAG, goal and pose embeddings, GRU, actor over the G×G goal grid
    (G = ``GoalConfig.goal_grid_size``) and critic."""

    # Map input (ours; SemExp feeds its global policy a 240×240 global map + local map): the
    # whole 480-cell map max-pooled to map_input_size ("global view") and, with local_view, an
    # agent-centred local_crop-cell window max-pooled to the same size ("local view").
    map_input_size: int = Field(120, ge=8, le=1024, description="cells per side of each CNN "
                                "view (ours: 480 -> 120 = 20 cm cells)")
    local_view: bool = Field(True, description="add the agent-centred local view (SemExp)")
    local_crop: int = Field(240, ge=8, le=4096, description="cells of the local window "
                            "(SemExp's 240-cell = 12 m local map)")
    cnn_channels: tuple[int, ...] = Field((32, 64, 128, 64, 32), min_length=1, max_length=8,
                                          description="conv widths (SemExp global policy)")
    hidden_size: int = Field(256, ge=8, le=4096, description="GRU hidden size (§4.2: 256)")
    cnn_features: int = Field(256, ge=8, le=4096, description="CNN stream output (ours)")
    goal_embedding: int = Field(32, ge=1, le=1024, description="goal category embedding (ours)")
    pose_embedding: int = Field(32, ge=1, le=1024, description="pose embedding (ours)")
    use_graph_stream: bool = Field(True, description="GAT stream over the SSAG (§3.4); False = "
                                   "the 'semexp'-style baseline without it")
    block_head: bool = Field(True, description="add per-block logits of a small conv head "
                             "over the map pooled to the goal grid (ours, PONI-style)")
    block_head_channels: int = Field(32, ge=1, le=1024, description="width of the block head")
    block_head_distance: bool = Field(True, description="give the block head each block "
                                      "centre's straight-line distance from the agent (ours: "
                                      "without it the head cannot prefer near blocks; the "
                                      "packaged policies have it)")
    use_poe: bool = Field(True, description="refine π_θ by the PoE of Eq. (11); False = "
                                            "Table 2 'w/o PoE' (π_θ's cell directly)")
    mask_unselectable: bool = Field(True, description="give 0 probability to goal blocks "
                                    "without a reachable traversable cell (either mode)")
    # The pooling of the PoE experts a policy agent decides with (it replaces
    # GoalConfig.pooling for ssag-ppo / semexp): the packaged policies were trained against
    # max-pooled experts, and the packaged ssag-ppo with mean-pooled ones loses SPL (val_std
    # -0.012 [-0.029, +0.006], val_long -0.015; README, "Mean pooling of the experts").
    expert_pooling: Literal["max", "mean"] = Field("max", description="cells -> blocks of "
                                                   "the policy agents' PoE experts")
    # One global decision per long-term-goal interval (§3.4; SemExp: every 25 steps): the
    # policy decides only when the room graph is rebuilt (PerceptionConfig.graph_interval);
    # a goal reached or found unreachable earlier is replaced by the nearest frontier (not a
    # policy decision). False: decide at every goal change (many more, shorter decisions).
    decide_at_interval: bool = Field(True, description="policy decisions only at the interval")
    # Asymmetric actor-critic (ours; Pinto et al. 2018, "Asymmetric Actor Critic for Image-
    # Based Robot Learning"): the critic, used only by the learner, also sees privileged
    # training-time facts that the return depends on but the map does not show: the true
    # geodesic distance to the goal and the time left (common.policy.observation.
    # critic_features). The actor's inputs are unchanged; False = the paper's critic.
    privileged_critic: bool = Field(False, description="add the true goal distance and the "
                                    "time left to the critic's input (training only)")
    checkpoint: str | None = Field(None, min_length=1, description="policy checkpoint file "
                                   "(save_policy) to load; None = the packaged warm "
                                   "start for ssag-ppo / semexp, fresh weights elsewhere")
    pretrain: PretrainConfig = PretrainConfig()

    @model_validator(mode="after")
    def _crop(self) -> PolicyConfig:
        if self.local_crop < self.map_input_size:
            raise ValueError(f"local_crop ({self.local_crop}) must be >= map_input_size "
                             f"({self.map_input_size}): the crop is max-pooled down to it")
        return self


class RewardConfig(Strict):
    """The composite reward of Eq. (10), ``r = r_dist + r_cov + r_room + r_time`` (§3.3), with
    the coefficients of §4.2, summed over the env steps of one global decision."""

    distance_coef: float = Field(0.1, ge=0, description="λ_dist of r_dist = λ(D_{t-1} − D_t) "
                                 "(Eq. 10, §4.2: 0.1)")
    coverage_coef: float = Field(0.02, ge=0, description="λ_cov per m² of newly explored area "
                                 "(Eq. 10, §4.2: 0.02)")
    room_coef: float = Field(0.5, ge=0, description="λ_room of Eq. (9) (§4.2: 0.5)")
    time_penalty: float = Field(0.01, ge=0, description="λ_time, r_time = −λ_time per env step "
                                "(Eq. 10, §4.2: 0.01)")
    use_room_reward: bool = Field(True, description="r_room of Eq. (9); False = Table 2 "
                                  "'w/o Room Reward'")
    room_semantic: bool = Field(True, description="Eq. (9) m_goal·p* scaling; False = a flat "
                                "λ_room per first visit (ours, for a missing M)")
    success_reward: float = Field(0.0, ge=0, description="bonus on a successful STOP (Eq. 10 "
                                  "has none; habitat-lab ObjectNav uses 2.5)")


class PPOConfig(Strict):
    """PPO of §4.2 (cleanrl's recurrent PPO layout: envs are sequences, minibatches over
    envs), with the room-type cross-entropy of the reasoner as an auxiliary loss."""

    lr: float = Field(2.5e-5, gt=0, lt=1, description="Adam learning rate (§4.2: 2.5e-5)")
    adam_eps: float = Field(1e-5, gt=0, description="Adam ε (cleanrl)")
    gamma: float = Field(0.99, ge=0, le=1, description="discount per global step (§4.2: 0.99)")
    gae_lambda: float = Field(0.95, ge=0, le=1, description="GAE λ (ours: the usual 0.95)")
    clip_coef: float = Field(0.2, gt=0, lt=1, description="PPO clip ε (§4.2: 0.2)")
    clip_value: bool = Field(True, description="clip the value loss too (cleanrl)")
    epochs: int = Field(4, ge=1, le=1000, description="epochs per update (§4.2: 4)")
    num_minibatches: int = Field(2, ge=1, le=4096, description="minibatches per epoch "
                                 "(over envs; must divide the env count)")
    entropy_coef: float = Field(1e-4, ge=0, description="entropy bonus (§4.2: 1e-4)")
    value_coef: float = Field(0.5, ge=0, description="value loss weight (ours: cleanrl 0.5)")
    aux_coef: float = Field(0.1, ge=0, description="room-type cross-entropy weight (ours)")
    max_grad_norm: float = Field(0.5, gt=0, description="global grad-norm clip (cleanrl 0.5)")
    normalize_advantages: bool = Field(True, description="per-minibatch advantage norm.")
    critic_warmup_updates: int = Field(0, ge=0, le=100_000, description="first updates that "
                                       "train only the critic head, the actor and the shared "
                                       "trunk frozen (PIRLNav's critic warm-up before "
                                       "fine-tuning a warm start; 0 = §4.2, none)")
    anneal_updates: int = Field(0, ge=0, le=10_000_000, description="linear learning-rate "
                                "decay to 0 over this many updates, cleanrl's anneal_lr "
                                "(update u steps with lr·max(0, 1 − u/N)); 0 = §4.2's "
                                "constant rate")
    target_kl: float | None = Field(None, gt=0, description="stop the epochs early above "
                                    "this approx. KL (None: never)")
    init_from: str | None = Field(None, min_length=1, description="policy file (save_policy) "
                                  "whose weights a fresh run starts from, e.g. the warm start "
                                  "common/policy/data/ssag-ppo-warmstart.pt (ignored when "
                                  "resuming)")


