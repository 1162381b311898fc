"""Arms of runs averaged per episode: ``bench nav --arms`` (several seeds of one recipe against
several seeds of another).

One run of a trained recipe is one draw of its seed: between two seeds of the same warm start
the paired SPL difference reached +0.026 on 200 episodes (README, issue 8), as large as the
differences between recipes. An arm is a list of ``nav.json`` files, each with the agent to
read from it (``NAME=RUN/nav.json:AGENT,RUN2/nav.json:AGENT``); per episode the arm's value of
a metric is the mean over its members. Every later arm is compared with the first on the
episodes ALL members share (same id, scene, goal and start distance): the mean difference
per metric with the 95 % paired bootstrap interval of
:func:`common.agents.summary.paired_difference` (episodes resampled jointly) and the ratio of
the SPL means. An arm of one member is a single run, so ``--arms`` also pairs a run's agent
against another run's different agent, which ``--compare`` does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.nav_report import episode_key, nav_results, paired_lines
from common.agents.summary import METRICS, paired_difference


@dataclass(frozen=True)
class Arm:
    """A named list of ``(nav.json path, agent)`` members."""

    name: str
    members: tuple[tuple[str, str], ...]


def parse_arm(spec: str) -> Arm:
    """``NAME=PATH:AGENT[,PATH:AGENT...]``; a malformed spec is refused naming it."""
    name, sep, rest = spec.partition("=")
    if not sep or not name.strip() or not rest.strip():
        raise SystemExit(f"error: --arms {spec!r}: expected NAME=RUN/nav.json:AGENT[,...]")
    members = []
    for part in rest.split(","):
        path, sep, agent = part.strip().rpartition(":")
        if not sep or not path or not agent:
            raise SystemExit(f"error: --arms {spec!r}: member {part!r} is not PATH:AGENT")
        members.append((path, agent))
    return Arm(name.strip(), tuple(members))


def arm_values(arms: Sequence[Arm]) -> tuple[list[tuple], dict[str, dict[str, np.ndarray]]]:
    """The episodes every member of every arm played (sorted keys) and, per arm and metric,
    the per-episode mean over the arm's members on them."""
    loaded: dict[str, dict] = {}
    per_member: list[list[dict]] = []
    for arm in arms:
        rows = []
        for path, agent in arm.members:
            if path not in loaded:
                loaded[path] = nav_results(path)
            if agent not in loaded[path]:
                raise SystemExit(f"error: --arms {arm.name}: {path} has no agent {agent!r} "
                                 f"(it has {sorted(loaded[path])})")
            rows.append({episode_key(r): r for r in loaded[path][agent]})
        per_member.append(rows)
    keys = set.intersection(*(set(m) for rows in per_member for m in rows))
    if not keys:
        raise SystemExit("error: --arms: the members share no episode")
    common = sorted(keys, key=str)
    values = {arm.name: {m: np.mean([[rows[k].metrics[m] for k in common] for rows in members],
                                    axis=0)
                         for m in METRICS}
              for arm, members in zip(arms, per_member, strict=True)}
    return common, values


def compare_arms(arms: Sequence[Arm]) -> dict[str, Any]:
    """Every arm after the first against the first (module docstring): ``{"arms": {name:
    {metric: mean}}, "paired": {"B − A": {"episodes": n, metric: paired_difference}}}``."""
    if len(arms) < 2:
        raise SystemExit("error: --arms needs at least two arms (the first is the baseline)")
    names = [a.name for a in arms]
    if len(set(names)) != len(names):
        raise SystemExit(f"error: --arms: arm names must differ, got {names}")
    common, values = arm_values(arms)
    base = values[arms[0].name]
    paired = {f"{arm.name} − {arms[0].name}": {
        "episodes": len(common),
        **{m: paired_difference(list(values[arm.name][m]), list(base[m])) for m in METRICS}}
        for arm in arms[1:]}
    return {"arms": {a.name: {"members": [f"{p}:{g}" for p, g in a.members],
                              **{m: float(values[a.name][m].mean()) for m in METRICS}}
                     for a in arms},
            "episodes": len(common), "paired": paired}


def write_arms_markdown(cmp: dict[str, Any], path: Path) -> None:
    """``arms.md``: each arm's members and means, then the paired table."""
    lines = ["# Arms of bench nav runs, averaged per episode\n",
             f"{cmp['episodes']} episodes played by every member.\n",
             "| arm | members | SR | SPL | DTS (m) |", "|---|---|---|---|---|"]
    for name, a in cmp["arms"].items():
        lines.append(f"| {name} | {', '.join(f'`{m}`' for m in a['members'])} | "
                     f"{a['success']:.3f} | {a['spl']:.3f} | {a['dts']:.2f} |")
    lines += ["", *paired_lines(cmp["paired"])]
    path.write_text("\n".join(lines) + "\n")
