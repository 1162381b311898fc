"""The agents' own settings beyond goal selection (``common/agents/``): the privileged
shortest-path follower and the benchmark harness. The modular agents' long-term-goal settings
are in :class:`~common.config.navigation.GoalConfig`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from common.config.base import Strict


class OraclePathConfig(Strict):
    """``oracle-path`` (:mod:`common.agents.oracle_path`): the SPL ceiling, following the true
    geodesic (ours; it has no counterpart in the paper)."""

    # A forward move that collided is not tried again from the same cell and heading bin.
    heading_bins: int = Field(72, ge=4, le=3600, description="heading bins per full turn of "
                              "the blocked-move memory (72: 5°)")
    # A heading is open when points along its forward step all have a finite geodesic.
    step_samples: int = Field(5, ge=2, le=100, description="points checked along a step")
    step_first_sample: float = Field(0.05, gt=0, description="m; the first point checked "
                                     "ahead (the last is the step's end)")
    turn_tie_break: float = Field(1e-3, ge=0, description="m of geodesic added per turn step: "
                                  "among equal headings the smaller turn wins")


class OracleRoomSearchConfig(Strict):
    """``oracle-room-search`` (:mod:`common.agents.oracle_room_search`, ours): which knowledge
    of the true rooms' types it searches by. The rooms' places and sizes are always true."""

    # "true": the rooms' true types; "area": only what each room's floor area says of its type
    # (P(type | area) over the training houses, common.ssag.room_sizes); "uniform": every room
    # worth the same (nearest room first).
    room_types: Literal["true", "area", "uniform"] = Field(
        "true", description="the room-type knowledge of each room's value")


class AgentsConfig(Strict):
    """The agents and their harness (``common/agents/``)."""

    oracle_path: OraclePathConfig = OraclePathConfig()
    oracle_room_search: OracleRoomSearchConfig = OracleRoomSearchConfig()
    # benchmark_episodes(min_start_distance > 0): episodes drawn per scene before keeping the
    # first ones far enough from the goal.
    long_episode_candidates: int = Field(24, ge=1, le=1000, description="episodes drawn per "
                                         "scene for a long-episode benchmark set")
    worker_scene_cache: int = Field(16, ge=1, le=1000, description="scenes a harness worker "
                                    "process keeps loaded (a few MB each)")
