"""The learned goal-distance potential (:mod:`common.potential`, ours, after PONI).

PONI (Ramakrishnan et al. 2022) learns, by supervision on training-scene maps and without RL,
per-cell "potentials" of where an object is from a partial map. Here a fully convolutional
network predicts, for every block of the G×G goal grid and every goal category, the TRUE
geodesic distance from the block's goal cell to the category's success region; the
``ssag-potential`` agent then takes the block with the least predicted remaining distance
after one decision interval. The paper has no such stage: every default here is ours or
PONI's, said beside it.
"""

from __future__ import annotations

from pydantic import Field, field_validator

from common.config.base import Strict


class PotentialTrainingConfig(Strict):
    """``python -m common.potential train``: data (decision states of TRAIN episodes,
    :mod:`common.policy.pretrain_data`, the warm start's cache) and the fit."""

    episodes: int = Field(400, ge=1, le=100_000, description="TRAIN episodes of decision "
                          "states")
    seed: int = Field(0, ge=0, description="collection seed (the episodes) and weight seed")
    data_seeds: list[int] = Field(default_factory=list, max_length=9, description="collection "
                                  "seeds, each giving its own `episodes` starts ([] = [seed])")
    epochs: int = Field(8, ge=1, le=1000, description="passes over the training states")
    batch_size: int = Field(32, ge=1, le=4096, description="states per gradient step")
    lr: float = Field(1e-3, gt=0, le=1.0, description="Adam learning rate (PONI's 1e-3)")
    weight_decay: float = Field(1e-5, ge=0, le=1.0, description="AdamW weight decay")
    holdout: float = Field(0.15, gt=0, lt=1, description="share of TRAIN scenes held out to "
                           "choose the epoch (by scene name hash)")
    augment: bool = Field(True, description="each batch under one of the 8 symmetries of "
                          "the square")
    # PONI supervises every category's potential on each map. A state collected with
    # policy.pretrain.all_goal_labels also labels the five categories it is not searching for
    # (their own heads of the one network; categories absent from the scene are not labelled)
    other_goals_weight: float = Field(0.0, ge=0, le=100, description="weight of the other "
                                      "goal categories' mean Huber loss beside the episode "
                                      "goal's (states with d_goal_all only; 0: own goal only)")
    # DAgger (Ross et al. 2011): round r's states are visited by ssag-potential driving with
    # round r-1's network, labelled with the same true distances, added to all before, and the
    # network is trained on them all from round r-1's weights
    dagger_rounds: int = Field(0, ge=0, le=9, description="DAgger rounds after the fit on "
                               "the ssag-PoE-driven states (0: none)")
    dagger_seeds: list[int] = Field(default_factory=list, max_length=9, description="collection "
                                    "seeds of every DAgger round, each giving `episodes` "
                                    "starts ([] = the round-0 seeds: the same starts)")
    dagger_epochs: int = Field(4, ge=1, le=1000, description="epochs of each DAgger round's "
                               "fit (from the last round's weights)")

    @field_validator("data_seeds", "dagger_seeds")
    @classmethod
    def _distinct(cls, v: list[int]) -> list[int]:
        if any(s < 0 for s in v) or len(set(v)) < len(v):
            raise ValueError(f"must be distinct seeds >= 0, got {v}")
        return v


class PotentialConfig(Strict):
    """The goal-distance network and the agent's rule (module docstring)."""

    checkpoint: str | None = Field(None, min_length=1, description="goal-distance network "
                                   "file (None: the packaged one, common/potential/data)")
    width: int = Field(48, ge=4, le=1024, description="channels of every block-level layer")
    # residual 3×3 convolutions on the G×G grid; with the default the receptive field is
    # 1 + 2·(1+2+4+8+1+2) = 37 blocks: every block sees the whole 24 m map
    dilations: tuple[int, ...] = Field((1, 2, 4, 8, 1, 2), min_length=1, max_length=32,
                                       description="dilation of each residual block")
    distance_cap: float = Field(20.0, gt=0, le=1000, description="m; targets (and "
                                "predictions) are min(distance, cap); a cell on no true path "
                                "counts as the cap")
    interval_distance: float = Field(5.0, ge=0, le=100, description="m, L: the path one "
                                     "decision interval covers (as policy.pretrain's)")
    # 1.0 (measured on val_long2 with the first network: SR 0.890 -> 0.940, SPL 0.547 -> 0.570
    # against 0)
    expert_weight: float = Field(1.0, ge=0, le=1000, description="m per nat, λ: the PoE "
                                 "experts' log weight (Eq. 11) subtracted from the predicted "
                                 "remaining distance (0: the distance alone)")
    # 1 (measured on the packaged network's 1,744 held-out round-0 states, paired: 2, 4 and 8
    # change the mean regret by +0.13 [+0.00, +0.26], +0.06 [-0.08, +0.20] and +0.09
    # [-0.04, +0.23] m; no gain for their forward passes)
    symmetries: int = Field(1, description="test-time augmentation: the agent's prediction "
                            "is the mean over this many of the 8 symmetries of the square (1, "
                            "2, 4 or 8; each costs one more forward pass)")
    oracle_error_share: float = Field(0.0, ge=0.0, le=1.0, description="oracle-potential "
                                      "only: d = true + share · (network − true), the "
                                      "network's own errors scaled down (0: the truth, 1: "
                                      "ssag-potential's prediction), to measure what a better "
                                      "network would pay")
    commitment: float = Field(2.0, ge=0, le=100, description="m: the previous decision's "
                              "block counts this much nearer (hysteresis against turning back "
                              "and forth)")
    # False (measured: oracle-potential on val_long2 SPL 0.595 at the interval only): decide
    # whenever a long-term goal is needed, also when the last one is reached
    decide_at_interval: bool = Field(False, description="decide only at graph rebuilds (the "
                                     "nearest frontier in between), as ssag-ppo does")

    @field_validator("symmetries")
    @classmethod
    def _group(cls, v: int) -> int:
        if v not in (1, 2, 4, 8):
            raise ValueError(f"must be 1, 2, 4 or 8 (a group of the square's symmetries), "
                             f"got {v}")
        return v

    @field_validator("dilations")
    @classmethod
    def _positive(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(d < 1 for d in v):
            raise ValueError(f"every dilation must be >= 1, got {v}")
        return v

    training: PotentialTrainingConfig = PotentialTrainingConfig()


__all__ = ["PotentialConfig", "PotentialTrainingConfig"]
