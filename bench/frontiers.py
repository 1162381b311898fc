"""``bench frontiers``: are the map's frontier cells real? (the geometric expert's support, Eq. 13)

A frontier cell (:func:`common.goals.frontier.frontier_mask`: explored, obstacle-free,
next to unknown space, not retired by the agent) is where the PoE and the frontier agent send
the agent; the cells sorted are the agent's own (its retired cells left out, as it does). This plays
episodes of an episode file with an agent (``--agents``, same episodes for each) and every
``--every`` steps maps each frontier cell of the agent's map into the scene through the TRUE
start pose (the map frame's origin) and sorts it into one class of the scene's truth:

* ``wall``: on a wall cell;
* ``outside``: off the scene's floor and not a wall (outdoors, beyond the plan);
* ``object``: on the footprint of a blocking object (furniture starting below the agent's
  height: it cannot stand there);
* ``free-far``: on free floor, but farther than ``--snap`` m from any cell the agent's
  centre may occupy (a gap narrower than the agent);
* ``navigable``: within ``--snap`` m of a navigable cell: a goal the agent can reach.

It reports the share of each class over all sampled frontier cells (and per source), the
cells' count, SR/SPL of the episodes, and the objects whose footprints hold the most frontier
cells. With pose noise the map drifts from the true frame, so compare settings with the same
``--set env.noise.preset=...``; ``off`` isolates what the mapping itself gets wrong.
"""

from __future__ import annotations

import argparse
import multiprocessing
from collections import Counter
from dataclasses import dataclass, field

import cv2
import numpy as np
from tqdm import tqdm

from common.cli import add_scene_args, config_from_args, sources_from_args

CLASSES = ("navigable", "free-far", "object", "wall", "outside")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_args(p, default_split="val")
    p.add_argument("--agents", default="ssag")
    p.add_argument("--episodes-file", default="bench/episodes/val_std.json")
    p.add_argument("--episodes", type=int, default=20, help="the file's first N episodes")
    p.add_argument("--every", type=int, default=25, help="steps between samples of the map")
    p.add_argument("--snap", type=float, default=0.25,
                   help="m: a frontier cell this close to a navigable cell counts as navigable")
    p.add_argument("--workers", type=int, default=2)


@dataclass(frozen=True)
class SceneTruth:
    """What :func:`classify_cells` reads of a scene, at the scene's resolution."""

    resolution: float
    outside: np.ndarray  # bool: not floor
    walls: np.ndarray  # bool
    object_id: np.ndarray  # int: id of the blocking object covering the cell, 0 = none
    to_navigable: np.ndarray  # float32: m from the cell to the nearest navigable cell
    labels: dict[int, str] = field(default_factory=dict)  # object id → label

    @classmethod
    def of(cls, scene, agent_radius: float, agent_height: float) -> SceneTruth:
        from common.world.scene import object_footprint

        ids = np.zeros(scene.shape, dtype=np.int64)
        for o in scene.blocking_objects(agent_height):
            ids[object_footprint(o, scene.shape, scene.resolution)] = o.id
        nav = scene.navigable_map(agent_radius, agent_height)
        dist = cv2.distanceTransform((~nav).astype(np.uint8), cv2.DIST_L2,
                                     cv2.DIST_MASK_PRECISE) * scene.resolution
        return cls(scene.resolution, ~scene.floor, scene.walls.copy(), ids,
                   dist.astype(np.float32),
                   {o.id: (o.label or str(o.category)) for o in scene.objects})


def classify_cells(world_xy: tuple[np.ndarray, np.ndarray], truth: SceneTruth,
                   snap: float) -> tuple[Counter, Counter]:
    """Counts per class of :data:`CLASSES` of the world points ``(x, y)`` (module docstring,
    in that order of precedence: wall, outside, object, free-far, navigable) and the count of
    ``object`` points per object label."""
    x, y = (np.asarray(v, dtype=np.float64) for v in world_xy)
    h, w = truth.walls.shape
    r = np.floor(y / truth.resolution).astype(np.int64)
    c = np.floor(x / truth.resolution).astype(np.int64)
    inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    r, c = np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)
    wall = inside & truth.walls[r, c]
    outside = ~wall & (~inside | truth.outside[r, c])
    oid = np.where(outside | wall, 0, truth.object_id[r, c])
    obj = oid > 0
    rest = ~(outside | wall | obj)
    far = rest & (truth.to_navigable[r, c] > snap)
    counts = Counter({"outside": int(outside.sum()), "wall": int(wall.sum()),
                      "object": int(obj.sum()), "free-far": int(far.sum()),
                      "navigable": int((rest & ~far).sum())})
    labels = Counter(truth.labels.get(int(i), "?") for i in oid[obj])
    return counts, labels


def _job(job) -> dict:
    from common.agents.harness import EpisodeHooks, EpisodeRun, _worker_scene
    from common.agents.registry import make_agent
    from common.config import SSAGConfig
    from common.goals.frontier import frontier_mask
    from common.mapping.frames import map_from_world
    from common.world.sim.env import ObjectNavEnv
    from common.world.sim.noise import Pose

    cfg_json, sources, ep, name, every, snap = job
    cfg = SSAGConfig.model_validate_json(cfg_json)
    scene = _worker_scene(cfg, sources, ep.scene)
    truth = SceneTruth.of(scene, cfg.env.agent.radius, cfg.env.agent.height)
    m = cfg.perception.mapping
    frame = map_from_world(Pose(*ep.start), m.map_size_cells, m.resolution)
    counts, labels = Counter(), Counter()

    class Sample(EpisodeHooks):
        def stepped(self, run: EpisodeRun) -> None:
            if run.steps % every:
                return
            per = run.agent.perception
            retired = getattr(run.agent, "_retired_mask", lambda: None)()
            fr = frontier_mask(per.map.grid, per.resolution, cfg.goals.frontier_min_length,
                               cfg.goals.clearance, retired)  # the frontier the agent uses
            rr, cc = np.nonzero(fr)
            xw, yw = frame.map_to_world((cc + 0.5) * per.resolution,
                                        (rr + 0.5) * per.resolution)
            k, lab = classify_cells((xw, yw), truth, snap)
            counts.update(k)
            labels.update(lab)

    env = ObjectNavEnv(cfg, scenes=[scene], episodes=[ep])
    run = EpisodeRun(env, make_agent(name, cfg, seed=ep.seed), ep, keep_trajectory=False,
                     hooks=Sample())
    while not run.step():
        pass
    res = run.result()
    return {"agent": name, "source": ep.source, "counts": dict(counts),
            "labels": dict(labels), "success": res.metrics["success"],
            "spl": res.metrics["spl"]}


def _shares(counts: Counter) -> dict:
    total = sum(counts[k] for k in CLASSES)
    return {"cells": total, **{k: round(counts[k] / total, 4) if total else None
                               for k in CLASSES}}


def run(args: argparse.Namespace) -> dict:
    from bench.episode_args import agent_names, file_episodes
    from common.agents.harness import _init_worker

    cfg = config_from_args(args)
    episodes = file_episodes(args.episodes_file)
    if args.episodes < 1 or args.every < 1 or not args.snap >= 0:
        raise SystemExit("error: --episodes and --every must be >= 1, --snap >= 0")
    episodes = episodes[:args.episodes]
    agents = agent_names(args.agents)
    jobs = [(cfg.model_dump_json(), list(sources_from_args(args)), ep, name, args.every,
             args.snap) for ep in episodes for name in agents]
    ctx = multiprocessing.get_context("spawn")
    rows = []
    with ctx.Pool(max(1, args.workers), initializer=_init_worker, initargs=(1,)) as pool:
        for r in tqdm(pool.imap(_job, jobs), total=len(jobs), desc="frontiers", unit="ep"):
            rows.append(r)
    out: dict = {"episodes_file": args.episodes_file, "episodes": len(episodes),
                 "every": args.every, "snap_m": args.snap,
                 "noise": cfg.env.noise.preset,
                 "explored_high_points": cfg.perception.mapping.explored_high_points,
                 "agents": {}}
    for name in agents:
        mine = [r for r in rows if r["agent"] == name]
        total, labels, by_source = Counter(), Counter(), {}
        for r in mine:
            total.update(r["counts"])
            labels.update(r["labels"])
            by_source.setdefault(r["source"], Counter()).update(r["counts"])
        out["agents"][name] = {
            "all": _shares(total),
            "by_source": {s: _shares(c) for s, c in sorted(by_source.items())},
            "top_objects": dict(labels.most_common(8)),
            "sr": round(float(np.mean([r["success"] for r in mine])), 3),
            "spl": round(float(np.mean([r["spl"] for r in mine])), 3)}
        a = out["agents"][name]["all"]
        print(f"{name}: {a['cells']} frontier cells; " + ", ".join(
            f"{k} {a[k]:.3f}" for k in CLASSES if a[k] is not None))
    return out
