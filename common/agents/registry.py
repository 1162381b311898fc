"""Agents by name, as ``bench nav --agents`` and the harness workers build them.

``random-actions``: a uniformly random action per step (SemExp's "Random" row, the floor);
``random``, ``frontier``: geometric baselines (random / nearest-frontier long-term goals);
``ssag-prior``: PoE with the heuristic room-type prior only (the paper's "w/o GAT"); ``ssag``:
PoE with the GAT fused with the prior by Eq. (8) (needs a trained reasoner,
:mod:`common.reasoning`); ``oracle-rooms``: PoE with the true room type under each of the
agent's own segments (privileged); ``oracle-graph``: PoE on the TRUE rooms the agent has
explored with their true types (privileged: the ceiling of a perfect room graph,
:mod:`common.agents.oracle_graph`); ``oracle-layout``: PoE on ALL the true rooms, unseen ones
included (privileged: the ceiling of room reasoning that predicts unseen rooms);
``oracle-room-search``: visits the true rooms greedily by P(goal | type) over distance
(privileged: a decisive use of perfect room knowledge); ``oracle-goal``: heads for the true
nearest goal on its own map (privileged: the ceiling of any search with this agent's
navigation and STOP, :mod:`common.agents.oracle_goal`); ``oracle-path``: follows the true
geodesic (privileged: the SPL ceiling); ``oracle-decision``: ``ssag-ppo`` deciding by the
warm start's privileged target (the ceiling of a perfectly learned π_θ,
:mod:`common.agents.oracle_decision`);
``oracle-reachable``: the ``ssag`` PoE's choice among the truly reachable blocks only;
``ssag-ppo`` / ``semexp``: a trained policy with / without the graph stream and
PoE (``policy.checkpoint``, default the packaged warm start of :mod:`common.policy.defaults`);
``ssag-potential``: decides by a learned goal-distance potential (``potential.checkpoint``,
default the packaged network, :mod:`common.agents.potential_agent`); ``oracle-potential``: the
same rule with the true distances (privileged: its ceiling).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar

from common.agents.agent import Agent, Truth
from common.agents.modular import ModularAgent
from common.agents.oracle_decision import OracleDecisionAgent, OracleReachableAgent
from common.agents.oracle_path import OraclePathAgent
from common.agents.random_actions import RandomActionsAgent
from common.agents.room_types import GATRoomTypes, PriorRoomTypes, RoomTypes, TrueRoomTypes
from common.config import SSAGConfig
from common.ssag.cooccurrence import load_cooccurrence


class RandomAgent(ModularAgent):
    name: ClassVar[str] = "random"


class FrontierAgent(ModularAgent):
    name: ClassVar[str] = "frontier"


class PriorAgent(ModularAgent):
    name: ClassVar[str] = "ssag-prior"


class GATAgent(ModularAgent):
    name: ClassVar[str] = "ssag"


class OracleRoomsAgent(ModularAgent):
    """PoE with the true room type under each of the agent's own segments (privileged): its
    :class:`~common.agents.room_types.TrueRoomTypes` are bound to each episode's truth."""

    name: ClassVar[str] = "oracle-rooms"
    privileged: ClassVar[bool] = True

    def reset(self, obs: Mapping[str, Any], truth: Truth | None) -> None:
        from common.mapping.frames import map_from_world
        from common.world.sim.noise import Pose

        if truth is None:
            raise ValueError("oracle-rooms is privileged: it needs the episode's Truth")
        super().reset(obs, truth)
        m = self.perception.map
        frame = map_from_world(Pose(*truth.pose), m.size, m.resolution)
        self.room_types = TrueRoomTypes(truth.scene, frame, m)


def _modular(cls: type[ModularAgent], strategy: str,
             room_types: Callable[[SSAGConfig], RoomTypes] | None = None):
    def factory(cfg: SSAGConfig, seed: int) -> Agent:
        source = room_types(cfg) if room_types is not None else None
        return cls(cfg, load_cooccurrence(), strategy, source, seed=seed)

    return factory


def _random_actions(cfg: SSAGConfig, seed: int) -> Agent:
    return RandomActionsAgent(seed)


def _oracle_graph(cfg: SSAGConfig, seed: int) -> Agent:
    from common.agents.oracle_graph import OracleGraphAgent

    return OracleGraphAgent(cfg, load_cooccurrence(), seed=seed)


def _oracle_layout(cfg: SSAGConfig, seed: int) -> Agent:
    from common.agents.oracle_graph import OracleLayoutAgent

    return OracleLayoutAgent(cfg, load_cooccurrence(), seed=seed)


def _oracle_room_search(cfg: SSAGConfig, seed: int) -> Agent:
    from common.agents.oracle_room_search import OracleRoomSearchAgent

    return OracleRoomSearchAgent(cfg, load_cooccurrence(), seed=seed)


def _oracle_goal(cfg: SSAGConfig, seed: int) -> Agent:
    from common.agents.oracle_goal import OracleGoalAgent

    return OracleGoalAgent(cfg, load_cooccurrence(), seed=seed)


def _oracle_path(cfg: SSAGConfig, seed: int) -> Agent:
    return OraclePathAgent(cfg.env.agent, cfg.agents.oracle_path)


def _policy_agent(semexp: bool):
    """``ssag-ppo`` (the trained PPO policy + GAT stream + PoE, greedy) or ``semexp`` (the same
    policy without the graph stream and without PoE, Table 2's SemExp-style baseline), from
    ``policy.checkpoint`` (a checkpoint trained with the same switches: ``deploy/local_all.py
    --set policy.use_graph_stream=false --set policy.use_poe=false`` for semexp) or, when it
    is unset, the packaged warm start (:mod:`common.policy.defaults`)."""

    def factory(cfg: SSAGConfig, seed: int) -> Agent:
        from common.agents.policy_agent import PolicyAgent
        from common.policy.network import PolicyNetwork
        from common.policy.ppo import load_policy

        if semexp:
            cfg = cfg.model_copy(update={"policy": cfg.policy.model_copy(
                update={"use_graph_stream": False, "use_poe": False})})
        from common.policy.defaults import default_policy

        name = "semexp" if semexp else "ssag-ppo"
        path = cfg.policy.checkpoint or default_policy(name)
        net = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
        load_policy(path, net, expert_pooling=cfg.policy.expert_pooling)
        agent = PolicyAgent(cfg, load_cooccurrence(), network=net, seed=seed, sample=False)
        agent.name = "semexp" if semexp else "ssag-ppo"
        return agent

    return factory


def _potential_agent(oracle: bool):
    """``ssag-potential`` (the learned goal-distance network of ``potential.checkpoint``, or
    the packaged one) or ``oracle-potential`` (true distances, no network)."""

    def factory(cfg: SSAGConfig, seed: int) -> Agent:
        from common.agents.potential_agent import OraclePotentialAgent, PotentialAgent
        from common.potential.checkpoint import load_potential

        if oracle:  # the network only to scale its errors (potential.oracle_error_share)
            net = load_potential(cfg.potential.checkpoint, cfg.goals.goal_grid_size) \
                if cfg.potential.oracle_error_share > 0 else None
            return OraclePotentialAgent(cfg, load_cooccurrence(), "poe",
                                        GATRoomTypes.from_config(cfg), seed=seed, network=net)
        net = load_potential(cfg.potential.checkpoint, cfg.goals.goal_grid_size)
        return PotentialAgent(cfg, load_cooccurrence(), "poe", GATRoomTypes.from_config(cfg),
                              seed=seed, network=net)

    return factory


#: name → factory(config, seed).
AGENTS: dict[str, Callable[[SSAGConfig, int], Agent]] = {
    "random-actions": _random_actions,
    "random": _modular(RandomAgent, "random"),
    "frontier": _modular(FrontierAgent, "frontier"),
    "ssag-prior": _modular(PriorAgent, "poe", lambda cfg: PriorRoomTypes()),
    "ssag": _modular(GATAgent, "poe", GATRoomTypes.from_config),
    "oracle-rooms": _modular(OracleRoomsAgent, "poe"),
    "oracle-graph": _oracle_graph,
    "oracle-layout": _oracle_layout,
    "oracle-goal": _oracle_goal,
    "oracle-room-search": _oracle_room_search,
    "oracle-path": _oracle_path,
    "oracle-decision": _modular(OracleDecisionAgent, "poe", GATRoomTypes.from_config),
    "oracle-reachable": _modular(OracleReachableAgent, "poe", GATRoomTypes.from_config),
    "ssag-ppo": _policy_agent(semexp=False),
    "semexp": _policy_agent(semexp=True),
    "ssag-potential": _potential_agent(oracle=False),
    "oracle-potential": _potential_agent(oracle=True),
}


def make_agent(name: str, config: SSAGConfig, seed: int = 0) -> Agent:
    """The agent called ``name``; unknown names fail listing the known ones."""
    try:
        factory = AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; known agents: {sorted(AGENTS)}") from None
    return factory(config, seed)
