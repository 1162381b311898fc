"""Agents by name, as ``bench nav --agents`` and the harness workers build them."""

from __future__ import annotations

from collections.abc import Callable

from common.agents.agent import Agent
from common.agents.oracle_path import OraclePathAgent
from common.config import SSAGConfig


def _oracle_path(cfg: SSAGConfig, seed: int) -> Agent:
    return OraclePathAgent(cfg.env.agent)


#: name → factory(config, seed).
AGENTS: dict[str, Callable[[SSAGConfig, int], Agent]] = {
    "oracle-path": _oracle_path,
}


def make_agent(name: str, config: SSAGConfig, seed: int = 0) -> Agent:
    """The agent called ``name``; unknown names fail listing the known ones."""
    try:
        factory = AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; known agents: {sorted(AGENTS)}") from None
    return factory(config, seed)
