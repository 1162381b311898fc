"""``bench clearance``: which episodes need a gap barely wider than the agent? (the world)

The agent is a disk of radius 0.18 m that turns by 30° and steps 0.25 m without sliding. A
gap just wider than 0.36 m is navigable, but hard to thread with those actions. For each
episode of ``--episodes-file`` this asks whether an agent ``--margin`` m wider in radius
could still reach the goal. "Reach" means: some cell within ``--near`` m of the start has a
finite geodesic distance to the success region, on the navigable map of the wider disk, so a
start merely close to a wall does not count. An episode that fails is **cut off**. Its
bottleneck is then sorted:
- ``structure``: the wider agent is cut off even with every object but the goal's removed
  (walls and door openings);
- ``furniture``: the objects close the route.

With ``--runs NAME=PATH:AGENT`` (``bench nav`` JSON files of the same episode file, paired on
episode id + start distance), it also reports each run's success rate on the cut-off episodes
and on the rest. ``cut_off_episodes`` lists the cut-off episodes' ids with their cause.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections import Counter

import numpy as np
from tqdm import tqdm

from common.cli import add_config_args, config_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_args(p)
    p.add_argument("--episodes-file", default="bench/episodes/val_long2.json")
    p.add_argument("--margin", type=float, default=0.05,
                   help="m added to the agent's radius (default 0.05: a 0.46 m wide agent)")
    p.add_argument("--near", type=float, default=0.25,
                   help="m around the start searched for a cell that reaches the goal")
    p.add_argument("--runs", action="append", default=[],
                   help="NAME=PATH:AGENT, a bench nav result to split by cut-off (repeatable)")


def reaches(field, x: float, y: float, near: float) -> bool:
    """True if a cell within ``near`` m (a square window) of ``(x, y)`` has a finite distance
    to the success region of ``field`` (a :class:`~common.world.task.geodesic.GoalField`)."""
    rc = field.cell(x, y)
    if rc is None:
        return False
    k = int(math.ceil(near / field.resolution))
    r, c = rc
    d = field.distance_to_success
    return bool(np.isfinite(d[max(r - k, 0):r + k + 1, max(c - k, 0):c + k + 1]).any())


def bottleneck(scene, goal: int, start: tuple[float, float], agent, task,
               near: float) -> str | None:
    """``None`` if the agent ``agent`` reaches the goal from ``start`` (:func:`reaches`), else
    ``"structure"`` or ``"furniture"`` (module docstring)."""
    from common.world.task.geodesic import compute_goal_field

    if reaches(compute_goal_field(scene, goal, agent, task), *start, near):
        return None
    bare = dataclasses.replace(scene, objects=tuple(o for o in scene.objects
                                                    if o.category == goal))
    return "furniture" if reaches(compute_goal_field(bare, goal, agent, task), *start,
                                  near) else "structure"


def _load_run(spec: str) -> tuple[str, dict[tuple[str, float], float]]:
    try:
        name, rest = spec.split("=", 1)
        path, agent = rest.rsplit(":", 1)
    except ValueError:
        raise SystemExit(f"error: --runs {spec!r}: expected NAME=PATH:AGENT") from None
    with open(path, encoding="utf-8") as f:
        episodes = json.load(f)["episodes"]
    if agent not in episodes:
        raise SystemExit(f"error: --runs {spec!r}: {path} has no agent {agent!r} "
                         f"(it has {sorted(episodes)})")
    return name, {(e["episode_id"], round(e["start_distance"], 4)): e["metrics"]["success"]
                  for e in episodes[agent]}


def run(args: argparse.Namespace) -> dict:
    from common.world.catalog import SceneCatalog
    from common.world.task.episodes import load_episode_file

    if not (math.isfinite(args.margin) and args.margin > 0):
        raise SystemExit(f"error: --margin must be > 0 m, got {args.margin}")
    cfg = config_from_args(args)
    episodes, _ = load_episode_file(args.episodes_file)
    runs = dict(_load_run(s) for s in args.runs)
    catalog = SceneCatalog(cfg.world)
    wide = cfg.env.agent.model_copy(update={"radius": cfg.env.agent.radius + args.margin})
    causes: Counter = Counter()
    cut: list[bool] = []
    ids: list[str] = []
    scenes: dict[str, object] = {}
    for e in tqdm(episodes, desc="episodes", unit="ep"):
        if e.scene not in scenes:
            scenes.clear()  # episode files group poorly by scene; keep one in memory
            scenes[e.scene] = catalog.load(catalog.find(e.scene))
        kind = bottleneck(scenes[e.scene], e.goal, e.start[:2], wide, cfg.env.task, args.near)
        cut.append(kind is not None)
        if kind is not None:
            causes[(e.source, kind)] += 1
            ids.append(f"{e.episode_id} ({kind})")
    keys = [(e.episode_id, round(e.start_distance, 4)) for e in episodes]
    split = {}
    for name, sr in runs.items():
        inside = [sr[k] for k, c in zip(keys, cut, strict=True) if c and k in sr]
        outside = [sr[k] for k, c in zip(keys, cut, strict=True) if not c and k in sr]
        split[name] = {"sr_cut_off": float(np.mean(inside)) if inside else None,
                       "sr_rest": float(np.mean(outside)) if outside else None,
                       "episodes": len(inside) + len(outside)}
    return {"episodes": len(episodes), "radius_m": wide.radius, "cut_off": int(sum(cut)),
            "cut_off_share": float(np.mean(cut)) if cut else 0.0,
            "causes": {f"{s}/{k}": n for (s, k), n in sorted(causes.items())},
            "runs": split, "cut_off_episodes": ids}
