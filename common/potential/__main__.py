"""``python -m common.potential train --out DIR``: collect (or read from the cache) the decision
states of ``potential.training.episodes`` TRAIN episodes, fit the goal-distance network
(:mod:`common.potential.train`), and write ``DIR/potential_default.pt`` (+
``potential_default.metrics.json``, ``potential_default.curve.png``). Settings are
``potential.*`` of the configuration (``--config``, ``--set``); the packaged network is made
with ``--out common/potential/data --set 'potential.training.data_seeds=[0,1]'`` (800 TRAIN
episodes, 13,576 states; 6 min of collection and 21 min of training on the 2 cores).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from common.cli import add_config_args, config_from_args


def cmd_train(args: argparse.Namespace) -> int:
    import torch

    from common.policy.pretrain_data import seeded_decision_states
    from common.potential.checkpoint import save_potential
    from common.potential.model import GoalDistanceNet
    from common.potential.train import fit, history_dict, plot_history

    cfg = config_from_args(args)
    tcfg = cfg.potential.training
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    seeds = tcfg.data_seeds or [tcfg.seed]
    ds = seeded_decision_states(cfg, tcfg.episodes, seeds, args.cache_dir, args.workers,
                                progress=not args.no_progress)
    t_data = time.perf_counter() - t0
    torch.manual_seed(tcfg.seed)
    net = GoalDistanceNet(cfg.potential, cfg.policy.map_input_size, cfg.goals.goal_grid_size)
    t1 = time.perf_counter()
    hist = fit(net, ds, cfg, progress=not args.no_progress)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = history_dict(hist, {
        "command": " ".join(["python -m common.potential"] + sys.argv[1:]),
        "episodes": tcfg.episodes, "data_seeds": seeds, "states_total": int(ds.size),
        "data_seconds": round(t_data, 1), "train_seconds": round(time.perf_counter() - t1, 1),
        "parameters": int(sum(p.numel() for p in net.parameters()))})
    save_potential(out / "potential_default.pt", net, metrics)
    plot_history(hist, out / "potential_default.curve.png",
                 f"goal-distance network, {ds.size} states of {tcfg.episodes * len(seeds)} "
                 "TRAIN episodes")
    best = hist.epochs[hist.best_epoch] if hist.best_epoch >= 0 else {}
    print(f"wrote {out / 'potential_default.pt'}: best epoch {hist.best_epoch}, held-out "
          f"regret {best.get('holdout_regret_m', float('nan')):.2f} m (ssag PoE "
          f"{hist.baseline.get('regret_m', float('nan')):.2f} m), MAE "
          f"{best.get('holdout_mae_m', float('nan')):.2f} m")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m common.potential", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("train", help="fit the goal-distance network on TRAIN scenes")
    add_config_args(p)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--workers", type=int, default=None, help="collection processes")
    p.add_argument("--cache-dir", default=None, help="decision-state cache (default: world "
                   "cache)")
    p.add_argument("--threads", type=int, default=2, help="torch threads for the fit")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_train)
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads: must be >= 1, got {args.threads}")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
