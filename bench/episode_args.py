"""The ``--episodes-file`` and ``--agents`` arguments the episode-playing benchmarks share
(``bench phases``, ``bench frontiers``; ``bench table2``'s ``--variants`` too): read and
checked, with an error naming the option."""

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


def known_names(spec: str, option: str, known) -> list[str]:
    """The comma-separated names of ``option``, each one of ``known`` (else ``SystemExit``
    naming the option, the unknown names and the known ones)."""
    names = [a.strip() for a in spec.split(",") if a.strip()]
    unknown = sorted(set(names) - set(known))
    if not names or unknown:
        raise SystemExit(f"error: {option}: unknown {unknown or 'none given'}; known: "
                         f"{sorted(known)}")
    return names


def agent_names(spec: str) -> list[str]:
    """The comma-separated agent names of ``--agents``, all registered (else ``SystemExit``)."""
    from common.agents.registry import AGENTS

    return known_names(spec, "--agents", AGENTS)
