"""``python -m common.reasoning {train,evaluate,dataset}``.

* ``train --episodes N --epochs E --out runs/reasoning``: graph sets of N train-split and
  ``--val-episodes`` val-split episodes (cached), trains the GAT on the train set only, writes
  ``model.pt`` + ``config.json`` + ``metrics.json`` + ``learning_curve.png`` under ``--out``;
* ``evaluate --checkpoint PATH --split val``: the accuracy table of prior / GAT / fusion binned
  by observed fraction (Markdown, optionally to ``--markdown FILE``), its JSON as the last line;
* ``dataset --split S --episodes N``: only generate (and cache) a graph set.

The model settings come from ``reasoning.*`` of the configuration (``--config``, ``--set``);
evaluation uses the checkpoint's own model settings.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from common.cli import add_config_args, config_from_args


def _common(p: argparse.ArgumentParser) -> None:
    add_config_args(p)
    p.add_argument("--seed", type=int, default=0, help="episode seed of the graph sets")
    p.add_argument("--workers", type=int, default=None, help="generator processes")
    p.add_argument("--cache-dir", default=None, help="graph-set cache (default: world cache)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--threads", type=int, default=1,
                   help="torch intra-op threads (1: fastest on these small graphs)")


def _graphs(cfg, split: str, episodes: int, args):
    from common.reasoning.dataset import cached_graph_set

    return cached_graph_set(cfg, split, episodes, args.seed, args.cache_dir, args.workers,
                            progress=not args.no_progress)


def cmd_train(args: argparse.Namespace) -> int:
    import numpy as np

    from common.reasoning.evaluate import accuracy_table, markdown_table, room_groups
    from common.reasoning.train import predict, train_model, write_run

    cfg = config_from_args(args)
    rcfg = cfg.reasoning
    if args.train_seed is not None:
        rcfg = rcfg.model_copy(update={"training": rcfg.training.model_copy(
            update={"seed": args.train_seed})})
    n_train = args.episodes or rcfg.dataset.train_episodes
    n_val = args.val_episodes if args.val_episodes is not None else rcfg.dataset.val_episodes
    t0 = time.perf_counter()
    train_set = _graphs(cfg, "train", n_train, args)  # training data: TRAIN split only
    val_set = _graphs(cfg, "val", n_val, args) if n_val > 0 else None
    t_data = time.perf_counter() - t0
    train_graphs = train_set.to_pyg()
    val_graphs = val_set.to_pyg() if val_set is not None else []
    t1 = time.perf_counter()
    result = train_model(train_graphs, rcfg, val_graphs, epochs=args.epochs,
                         progress=not args.no_progress)
    t_train = time.perf_counter() - t1
    metrics = {
        "train": {"split": "train", "episodes": n_train, "seed": args.seed,
                  "graphs": train_set.num_graphs, "nodes": train_set.num_nodes,
                  "labelled": int((train_set.y >= 0).sum())},
        "data_seconds": round(t_data, 1), "train_seconds": round(t_train, 1),
        "epochs": len(result.history),
        "final_train_loss": result.history[-1].train_loss,
    }
    if val_set is not None:
        episode = np.repeat(val_set.episode, np.diff(val_set.node_ptr))
        table = accuracy_table(predict(result.model, val_graphs),
                               groups=room_groups(episode, val_set.room))
        metrics["val"] = {"split": "val", "episodes": n_val, "seed": args.seed,
                          "graphs": val_set.num_graphs, "nodes": val_set.num_nodes,
                          "accuracy": table}
        print(markdown_table(table, f"val split, {n_val} episodes"))
    ckpt = write_run(args.out, result, metrics)
    print(f"wrote {ckpt} ({ckpt.stat().st_size / 1024:.0f} KiB) and "
          f"{Path(args.out) / 'learning_curve.png'}")
    print(json.dumps({"checkpoint": str(ckpt), "final_train_loss": metrics["final_train_loss"],
                      "val_overall": metrics.get("val", {}).get("accuracy", {}).get("overall"),
                      "train_seconds": metrics["train_seconds"]}))
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    from common.reasoning.checkpoint import CheckpointError, load_checkpoint
    from common.reasoning.evaluate import accuracy_table, markdown_table, room_groups
    from common.reasoning.train import predict

    cfg = config_from_args(args)
    try:
        loaded = load_checkpoint(args.checkpoint)
    except CheckpointError as e:
        sys.exit(f"error: {e}")
    episodes = args.episodes or cfg.reasoning.dataset.val_episodes
    gs = _graphs(cfg, args.split, episodes, args)
    lam = loaded.config.fusion_lambda if args.fusion_lambda is None else args.fusion_lambda
    episode = np.repeat(gs.episode, np.diff(gs.node_ptr))
    table = accuracy_table(predict(loaded.model, gs.to_pyg(), lam),
                           groups=room_groups(episode, gs.room))
    md = markdown_table(table, f"{args.split} split, {episodes} episodes (seed {args.seed}), "
                               f"λ = {lam}")
    print(md)
    if args.markdown:
        Path(args.markdown).write_text(md + "\n")
    print(json.dumps({"split": args.split, "episodes": episodes, "seed": args.seed,
                      "lambda": lam, "checkpoint": str(args.checkpoint),
                      "graphs": gs.num_graphs, **table}))
    return 0


def cmd_dataset(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    gs = _graphs(cfg, args.split, args.episodes, args)
    print(json.dumps({"split": args.split, "graphs": gs.num_graphs, "nodes": gs.num_nodes,
                      "labelled": int((gs.y >= 0).sum())}))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m common.reasoning",
                                     description="Room-type reasoning (§3.2.4)")
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train the GAT on train-split graphs")
    _common(t)
    t.add_argument("--episodes", type=int, default=None, help="train-split episodes")
    t.add_argument("--val-episodes", type=int, default=None, help="val-split episodes (0: none)")
    t.add_argument("--epochs", type=int, default=None)
    t.add_argument("--train-seed", type=int, default=None, help="torch / shuffling seed")
    t.add_argument("--out", default="runs/reasoning")
    e = sub.add_parser("evaluate", help="accuracy of prior / GAT / fusion by observed fraction")
    _common(e)
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--split", default="val", choices=("train", "val", "test"))
    e.add_argument("--episodes", type=int, default=None)
    e.add_argument("--lambda", dest="fusion_lambda", type=float, default=None,
                   help="λ of Eq. (8) (default: the checkpoint's)")
    e.add_argument("--markdown", default=None, help="also write the table to this file")
    d = sub.add_parser("dataset", help="generate (cache) a graph set")
    _common(d)
    d.add_argument("--split", default="train", choices=("train", "val", "test"))
    d.add_argument("--episodes", type=int, required=True)
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads must be positive, got {args.threads}")
    import torch

    torch.set_num_threads(args.threads)
    for name in ("episodes", "epochs", "val_episodes", "workers"):
        v = getattr(args, name, None)
        if v is not None and v < (0 if name == "val_episodes" else 1):
            parser.error(f"--{name.replace('_', '-')} must be positive, got {v}")
    if getattr(args, "fusion_lambda", None) is not None and not 0 <= args.fusion_lambda <= 1:
        parser.error(f"--lambda must lie in [0, 1], got {args.fusion_lambda}")
    return {"train": cmd_train, "evaluate": cmd_evaluate, "dataset": cmd_dataset}[
        args.command](args)


if __name__ == "__main__":
    raise SystemExit(main())
