"""``python -m common.ssag``: the Situational Semantic Augmented Graph's commands.

* ``cooccurrence --show [--presence]``: print the rows of the packaged object–room
  co-occurrence matrix M (§3.2.2) with the counts behind them;
* ``cooccurrence --write [--split train]``: estimate M from the scenes of a split (never
  ``test``) and write the packaged data file (``common/ssag/data/cooccurrence.json``);
* ``room-sizes --write [--split train]`` / ``room-sizes``: count room types per floor-area bin
  over a split's scenes and write / print the packaged file
  (``common/ssag/data/room_type_by_area.json``, :mod:`common.ssag.room_sizes`);
* ``show SCENE --episode N --step T --out graph.png``: play episode N of the scene for T steps
  with a random exploring agent, then draw the semantic map, the room segmentation and the room
  graph over it with each node's top room types.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from common.cli import add_scene_args, catalog_from_args, load_scene_or_exit
from common.ssag.cooccurrence import (
    DEFAULT_PATH,
    CooccurrenceError,
    estimate_cooccurrence,
    format_cooccurrence,
    load_cooccurrence,
    write_cooccurrence,
)


def _prior_scenes(args: argparse.Namespace) -> tuple[list, list]:
    """The loaded and rejected scenes of ``--split`` to estimate a prior from (never test)."""
    if args.split == "test":
        sys.exit("error: --split test: the test split is never used to estimate priors")
    _, cat = catalog_from_args(args)
    scenes, rejected = cat.load_many(cat.refs(args.split), progress=True)
    if not scenes:
        sys.exit(f"error: no scenes loaded from split {args.split!r}")
    return scenes, rejected


def cmd_cooccurrence(args: argparse.Namespace) -> int:
    path = Path(args.path) if args.path else DEFAULT_PATH
    if args.write:
        scenes, rejected = _prior_scenes(args)
        write_cooccurrence(path, estimate_cooccurrence(scenes, split=args.split))
        print(f"wrote {path} from {len(scenes)} {args.split} scenes "
              f"({len(rejected)} rejected)")
    if args.show or not args.write:
        try:
            cooc = load_cooccurrence(path)
        except CooccurrenceError as e:
            sys.exit(f"error: {e}")
        print(format_cooccurrence(cooc, "presence" if args.presence else "room_given_object"))
    return 0


def cmd_room_sizes(args: argparse.Namespace) -> int:
    from common.categories import ROOM_CLASSES
    from common.ssag import room_sizes as rs

    path = Path(args.path) if args.path else rs.DEFAULT_PATH
    if args.write:
        scenes, _ = _prior_scenes(args)
        rs.write_room_sizes(path, rs.count_room_types_by_area(scenes), args.split, len(scenes))
        print(f"wrote {path} from {len(scenes)} {args.split} scenes")
    try:
        counts = rs.load_room_sizes(path)
    except rs.RoomSizesError as e:
        sys.exit(f"error: {e}")
    print("area (m²)  rooms  " + "  ".join(f"{t[:8]:>8}" for t in ROOM_CLASSES))
    for b in range(rs.NUM_AREA_BINS):
        lo, hi = rs.AREA_EDGES_M2[b], rs.AREA_EDGES_M2[b + 1]
        p = rs.type_given_area(counts, lo)
        print(f"{lo:4.0f}-{hi:<4.0f} {counts[b].sum():6d}  " + "  ".join(f"{v:8.2f}" for v in p))
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from common.ssag.draw import save_perception_png
    from common.ssag.perception import SSAGPerception
    from common.world.demo import random_action
    from common.world.sim.env import ObjectNavEnv
    from common.world.task.episodes import generate_episodes

    cfg, cat = catalog_from_args(args)
    ref, scene = load_scene_or_exit(cat, args.scene)
    eps = generate_episodes(scene, ref.split, args.episode + 1, args.seed, cfg.env.agent,
                            cfg.env.task, cfg.world.cache_dir / "geodesic")
    if len(eps) <= args.episode:
        sys.exit(f"error: scene {scene.name} has only {len(eps)} valid episodes")
    try:
        cooc = load_cooccurrence()
    except CooccurrenceError as e:
        sys.exit(f"error: {e}")
    env = ObjectNavEnv(cfg, scenes=[scene], episodes=[eps[args.episode]])
    perception = SSAGPerception(cfg.perception, cfg.env.sensor, cooc.matrix)
    obs, info = env.reset(seed=args.seed)
    perception.reset(obs)
    rng = np.random.default_rng(args.seed)
    for _ in range(args.step):
        obs, _, terminated, truncated, info = env.step(random_action(rng))
        perception.step(obs)
        if terminated or truncated:
            break
    graph = perception.refresh()
    out = save_perception_png(
        perception.map.grid, perception.rooms, graph, args.out,
        title=f"{scene.source}/{scene.name} episode {args.episode}, step {perception.steps}: "
              f"find {info['goal_name']} (random agent; node labels: heuristic prior, Eq. 6)")
    print(f"wrote {out}: {graph.num_nodes} rooms, {graph.num_edges // 2} edges")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m common.ssag", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)

    s = sub.add_parser("cooccurrence", help="show or (re)estimate the co-occurrence matrix M")
    add_scene_args(s, default_split="train")
    s.add_argument("--show", action="store_true", help="print M's rows (the default)")
    s.add_argument("--presence", action="store_true",
                   help="print P(object present | room type) instead of M")
    s.add_argument("--write", action="store_true", help="estimate from --split and write")
    s.add_argument("--path", default=None, help=f"data file (default {DEFAULT_PATH})")
    s.set_defaults(func=cmd_cooccurrence)

    s = sub.add_parser("room-sizes", help="show or (re)count room types per floor-area bin")
    add_scene_args(s, default_split="train")
    s.add_argument("--write", action="store_true", help="count over --split and write")
    s.add_argument("--path", default=None, help="data file (default: the packaged one)")
    s.set_defaults(func=cmd_room_sizes)

    s = sub.add_parser("show", help="draw the semantic map, rooms and graph of an episode")
    add_scene_args(s, default_split="all")
    s.add_argument("scene")
    s.add_argument("--episode", type=int, default=0)
    s.add_argument("--step", type=int, default=100, help="env steps before drawing")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True)
    s.set_defaults(func=cmd_show)

    args = p.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
