"""Agents by name, as ``bench nav --agents`` and the harness workers build them.

``random-actions``: a uniformly random action per step (SemExp's "Random" row, the floor);
``random``, ``frontier``: geometric baselines (random / nearest-frontier long-term goals);
``ssag-prior``: PoE with the heuristic room-type prior only (the paper's "w/o GAT"); ``ssag``:
PoE with the GAT fused with the prior by Eq. (8) (needs a trained reasoner,
:mod:`common.reasoning`); ``oracle-rooms``: PoE with the true room type under each of the
agent's own segments (privileged); ``oracle-graph``: PoE on the TRUE rooms the agent has
explored with their true types (privileged: the ceiling of a perfect room graph,
:mod:`common.agents.oracle_graph`); ``oracle-path``: follows the true geodesic (privileged: the
SPL ceiling); ``ssag-ppo`` / ``semexp``: a trained policy with / without the graph stream and
PoE (``policy.checkpoint``, default the packaged warm start of :mod:`common.policy.defaults`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from common.agents.agent import Agent, Truth
from common.agents.modular import ModularAgent
from common.agents.oracle_path import OraclePathAgent
from common.agents.random_actions import RandomActionsAgent
from common.categories import NUM_ROOM_CLASSES
from common.config import SSAGConfig
from common.ssag.cooccurrence import load_cooccurrence
from common.ssag.room_graph import RoomGraph


class RandomAgent(ModularAgent):
    name: ClassVar[str] = "random"


class FrontierAgent(ModularAgent):
    name: ClassVar[str] = "frontier"


class PriorAgent(ModularAgent):
    name: ClassVar[str] = "ssag-prior"


class GATAgent(ModularAgent):
    name: ClassVar[str] = "ssag"


class OracleRoomsAgent(ModularAgent):
    name: ClassVar[str] = "oracle-rooms"
    privileged: ClassVar[bool] = True


def heuristic_room_probs(graph: RoomGraph, agent: ModularAgent, truth: Truth | None
                         ) -> np.ndarray:
    """P(room_c | R_i) = the heuristic prior p^h of Eq. (6)."""
    return graph.prior.astype(np.float64)


def true_room_probs(graph: RoomGraph, agent: ModularAgent, truth: Truth | None) -> np.ndarray:
    """One-hot true room type under each node (nodes over no true room: the prior)."""
    from common.mapping.frames import map_from_world
    from common.reasoning.labels import node_truth
    from common.world.noise import Pose

    start = agent.start_truth
    if start is None or truth is None:
        raise ValueError("oracle-rooms is privileged: it needs the episode's Truth")
    m = agent.perception.map
    frame = map_from_world(Pose(*start.pose), m.size, m.resolution)
    t = node_truth(graph, m.grid, truth.scene, frame)
    probs = graph.prior.astype(np.float64).copy()
    ok = t.label >= 0
    probs[ok] = np.eye(NUM_ROOM_CLASSES)[t.label[ok]]
    return probs


def gat_room_probs_factory(cfg: SSAGConfig
                           ) -> Callable[[RoomGraph, ModularAgent, Truth | None], np.ndarray]:
    """Eq. (8) fusion of the trained GAT (``cfg.reasoning.checkpoint``, default the shipped
    ``common/reasoning/data/gat_default.pt``) with the prior, λ =
    ``cfg.reasoning.fusion_lambda`` (Tables 3-4 sweep it)."""
    import torch

    from common.reasoning import load_default_reasoner
    from common.reasoning.checkpoint import load_checkpoint

    if cfg.reasoning.checkpoint:
        model = load_checkpoint(cfg.reasoning.checkpoint).model
    else:
        model = load_default_reasoner()
    model.eval()
    lam = float(cfg.reasoning.fusion_lambda)
    # The graph only changes when perception rebuilds it (a new RoomGraph object every
    # graph_interval steps) while goals are re-selected far more often: one inference per graph.
    cache: dict[str, Any] = {"graph": None, "probs": None, "hits": 0, "misses": 0}

    def probs(graph: RoomGraph, agent: ModularAgent, truth: Truth | None) -> np.ndarray:
        if cache["graph"] is not graph:
            with torch.no_grad():
                out = model.fused(graph.to_pyg(), lam=lam).double().numpy()
            cache.update(graph=graph, probs=out)
            cache["misses"] += 1
        else:
            cache["hits"] += 1
        return cache["probs"].copy()

    probs.cache = cache  # type: ignore[attr-defined]  # for tests and profiling
    return probs


def _modular(cls: type[ModularAgent], strategy: str, probs=None):
    def factory(cfg: SSAGConfig, seed: int) -> Agent:
        p = probs(cfg) if probs is gat_room_probs_factory else probs
        return cls(cfg, load_cooccurrence(), strategy, p, seed=seed)

    return factory


def _random_actions(cfg: SSAGConfig, seed: int) -> Agent:
    return RandomActionsAgent(seed)


def _oracle_graph(cfg: SSAGConfig, seed: int) -> Agent:
    from common.agents.oracle_graph import OracleGraphAgent

    return OracleGraphAgent(cfg, load_cooccurrence(), seed=seed)


def _oracle_path(cfg: SSAGConfig, seed: int) -> Agent:
    return OraclePathAgent(cfg.env.agent)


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
        load_policy(path, net)
        agent = PolicyAgent(cfg, load_cooccurrence(), network=net, seed=seed, sample=False)
        agent.name = "semexp" if semexp else "ssag-ppo"
        return agent

    return factory


#: name → factory(config, seed).
AGENTS: dict[str, Callable[[SSAGConfig, int], Agent]] = {
    "random-actions": _random_actions,
    "random": _modular(RandomAgent, "random"),
    "frontier": _modular(FrontierAgent, "frontier"),
    "ssag-prior": _modular(PriorAgent, "poe", heuristic_room_probs),
    "ssag": _modular(GATAgent, "poe", gat_room_probs_factory),
    "oracle-rooms": _modular(OracleRoomsAgent, "poe", true_room_probs),
    "oracle-graph": _oracle_graph,
    "oracle-path": _oracle_path,
    "ssag-ppo": _policy_agent(semexp=False),
    "semexp": _policy_agent(semexp=True),
}


def make_agent(name: str, config: SSAGConfig, seed: int = 0) -> Agent:
    """The agent called ``name``; unknown names fail listing the known ones."""
    try:
        factory = AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; known agents: {sorted(AGENTS)}") from None
    return factory(config, seed)
