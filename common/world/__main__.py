"""``python -m common.world``: the world's commands.

* ``stats``: per source, how many scenes loaded and how many were rejected and why
  (``--json``: one JSON object on the last line with ``loaded`` and ``rejected`` per source);
* ``show SCENE --out scene.png [--episode N]``: a top-down drawing; with ``--episode`` also the
  first-person RGB / depth / semantic frames of that episode's start and a turn in place;
* ``episodes --split S --per-scene K --seed N --out FILE``: write an episode set (JSON);
* ``episode-set --protocol semexp|habitat|long --split S --count N --out FILE``: a standard
  episode set (:mod:`common.world.task.episode_sets`) with its header, and a PNG of its
  start-distance distribution against SemExp's;
* ``demo --out DIR``: one episode of a random agent, written as PNGs, with its metrics.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from common.categories import GOAL_CLASSES
from common.cli import add_scene_args, catalog_from_args, load_scene_or_exit


def _catalog(args: argparse.Namespace):
    return catalog_from_args(args)


def cmd_stats(args: argparse.Namespace) -> int:
    _, cat = _catalog(args)
    stats = cat.stats(args.split, workers=args.workers, progress=not args.json)
    for src, s in stats.items():
        pct = 100.0 * s["loaded"] / s["listed"] if s["listed"] else 0.0
        print(f"{src:10s} listed {s['listed']:5d}  loaded {s['loaded']:5d} ({pct:5.1f} %)  "
              f"rejected {s['rejected']:4d}  {s['reasons']}")
    if args.json:
        print(json.dumps({"split": args.split, "sources": stats,
                          "loaded": {k: v["loaded"] for k, v in stats.items()},
                          "rejected": {k: v["rejected"] for k, v in stats.items()}}))
    return 0


def _episodes_for(scene, cfg, split: str, count: int, seed: int):
    from common.world.task.episodes import generate_episodes

    return generate_episodes(scene, split, count, seed, cfg.env.agent, cfg.env.task,
                             cfg.world.cache_dir / "geodesic")


def cmd_show(args: argparse.Namespace) -> int:
    from common.world.draw import save_frames_png, save_scene_png
    from common.world.task.geodesic import goal_field

    cfg, cat = _catalog(args)
    ref, scene = load_scene_or_exit(cat, args.scene)
    out = Path(args.out)
    kwargs = {}
    if args.episode is not None:
        eps = _episodes_for(scene, cfg, ref.split, args.episode + 1, args.seed)
        if len(eps) <= args.episode:
            sys.exit(f"error: scene {scene.name} has only {len(eps)} valid episodes")
        ep = eps[args.episode]
        field = goal_field(scene, ep.goal, cfg.env.agent, cfg.env.task,
                           cfg.world.cache_dir / "geodesic")
        kwargs = dict(success_region=field.success_region, start=ep.start,
                      title=f"{scene.source}/{scene.name} episode {args.episode}: find "
                            f"{GOAL_CLASSES[ep.goal]} ({ep.start_distance:.1f} m)")
        _write_episode_frames(scene, cfg, ep, out, save_frames_png)
    save_scene_png(scene, out, **kwargs)
    print(f"wrote {out}")
    return 0


def _write_episode_frames(scene, cfg, ep, out: Path, save_frames_png) -> None:
    import math

    from common.world.sim.render import Renderer

    renderer = Renderer(scene, cfg.env.sensor)
    x, y, yaw = ep.start
    for k in range(4):
        a = yaw + k * math.pi / 2
        f = renderer.render(x, y, a)
        p = out.with_name(f"{out.stem}_ep_view{k}.png")
        save_frames_png(f.rgb, f.depth, f.semantic, p,
                        title=f"{scene.name} start view {k} (yaw {math.degrees(a):.0f}°)")
        print(f"wrote {p}")


def cmd_episodes(args: argparse.Namespace) -> int:
    from common.world.task.episodes import save_episodes

    cfg, cat = _catalog(args)
    scenes, rejected = cat.load_many(cat.refs(args.split), progress=True)
    episodes = []
    for i, scene in enumerate(scenes):
        split = cat.find(scene.name).split
        episodes += _episodes_for(scene, cfg, split, args.per_scene, args.seed + i)
    save_episodes(args.out, episodes)
    print(f"wrote {len(episodes)} episodes from {len(scenes)} scenes to {args.out} "
          f"({len(rejected)} scenes rejected)")
    return 0


def cmd_episode_set(args: argparse.Namespace) -> int:
    from common.world.task.episode_sets import (
        SEMEXP_STATS,
        episode_set_meta,
        get_protocol,
        save_distribution_png,
        select_episodes,
        start_distance_summary,
    )
    from common.world.task.episodes import save_episodes

    if args.count < 1:
        sys.exit(f"error: --count must be >= 1, got {args.count}")
    try:
        protocol = get_protocol(args.protocol)
    except ValueError as e:
        sys.exit(f"error: {e}")
    cfg, cat = _catalog(args)
    scenes, rejected = cat.load_many(cat.refs(args.split), progress=True)
    episodes = select_episodes(scenes, args.split, args.count, protocol, cfg, seed=args.seed,
                               progress=True)
    command = (f"python -m common.world episode-set --protocol {args.protocol} --split "
               f"{args.split} --count {args.count} --seed {args.seed} --sources {args.sources} "
               f"--out {args.out}")
    meta = episode_set_meta(protocol, args.split, tuple(args.sources.split(",")), args.seed,
                            episodes, scenes, cfg, command)
    save_episodes(args.out, episodes, meta)
    png = Path(args.out).with_suffix(".png")
    summary = start_distance_summary(episodes)
    save_distribution_png(episodes, png, f"{Path(args.out).name}: {protocol.name} protocol, "
                          f"{args.split}, {len(episodes)} episodes, mean "
                          f"{summary.get('mean', 0):.2f} m (SemExp {SEMEXP_STATS['mean']} m)")
    print(f"wrote {len(episodes)} episodes ({args.count} asked) from "
          f"{len({e.scene for e in episodes})} scenes to {args.out} and {png}")
    print(json.dumps({"protocol": protocol.name, "split": args.split, "episodes": len(episodes),
                      "start_distance": {k: round(v, 3) for k, v in summary.items()},
                      "semexp": SEMEXP_STATS,
                      "per_goal": {GOAL_CLASSES[g]: sum(1 for e in episodes if e.goal == g)
                                   for g in sorted({e.goal for e in episodes})},
                      "per_source": {s: sum(1 for e in episodes if e.source == s)
                                     for s in sorted({e.source for e in episodes})}}))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from common.world.demo import run_random_agent_demo

    cfg, cat = _catalog(args)
    result = run_random_agent_demo(cfg, cat, Path(args.out), seed=args.seed, split=args.split,
                                   frames_every=args.frames_every)
    print(json.dumps(result))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m common.world", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)

    s = sub.add_parser("stats", help="scenes loaded / rejected per source")
    add_scene_args(s, default_split="all")
    s.add_argument("--json", action="store_true")
    s.add_argument("--workers", type=int, default=None)
    s.set_defaults(func=cmd_stats)

    s = sub.add_parser("show", help="draw a scene top-down")
    add_scene_args(s, default_split="all")
    s.add_argument("scene")
    s.add_argument("--out", required=True)
    s.add_argument("--episode", type=int, default=None)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("episodes", help="write an episode set")
    add_scene_args(s)
    s.add_argument("--per-scene", type=int, default=10)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_episodes)

    s = sub.add_parser("episode-set", help="write a standard episode set (protocol)")
    add_scene_args(s)
    s.add_argument("--protocol", default="semexp", help="semexp, habitat or long")
    s.add_argument("--count", type=int, default=300)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_episode_set)

    s = sub.add_parser("demo", help="one episode of a random agent, as PNGs")
    add_scene_args(s)
    s.add_argument("--out", default="out/demo")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--frames-every", type=int, default=25)
    s.set_defaults(func=cmd_demo)

    args = p.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
