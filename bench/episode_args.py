"""The ``--episodes-file`` and ``--agents`` arguments the episode-playing benchmarks share
(``bench phases``, ``bench frontiers``): read and checked, with an error naming the option."""

from __future__ import annotations


def file_episodes(path: str) -> list:
    """The episodes of the standard episode set ``path`` (``SystemExit`` naming it if it cannot
    be read)."""
    from common.world.task.episodes import EpisodeFileError, load_episode_file

    try:
        episodes, _ = load_episode_file(path)
    except (EpisodeFileError, OSError) as e:
        raise SystemExit(f"error: --episodes-file {path}: {e}") from None
    return episodes


def agent_names(spec: str) -> list[str]:
    """The comma-separated agent names of ``--agents``, all registered (else ``SystemExit``)."""
    from common.agents.registry import AGENTS

    agents = [a.strip() for a in spec.split(",") if a.strip()]
    unknown = sorted(set(agents) - set(AGENTS))
    if not agents or unknown:
        raise SystemExit(f"error: --agents: unknown {unknown or 'none given'}; known agents: "
                         f"{sorted(AGENTS)}")
    return agents
