"""``python -m common.potential train --out DIR``: collect (or read from the cache) the decision
states of ``potential.training.episodes`` TRAIN episodes per collection seed, fit the
goal-distance network (:mod:`common.potential.train`), and write ``DIR/potential_default.pt``
(+ ``potential_default.metrics.json``, ``potential_default.curve.png``). Settings are
``potential.*`` of the configuration (``--config``, ``--set``).

DAgger (``potential.training.dagger_rounds`` = R ≥ 1): after the fit on the states the
``ssag`` PoE drove to, round r writes the network as ``DIR/potential_round<r-1>.pt``, lets
``ssag-potential`` drive the episodes of ``dagger_seeds`` with it (collecting the states it
decides in, labelled with the same true distances), measures the network on those states of
held-out scenes before it learns them (``dagger_rounds`` in the metrics: regret of the
network, the ``ssag`` PoE and the constant), adds them to all states before, and trains on all
``dagger_epochs`` more epochs from its present weights. ``--init-from FILE`` takes round 0's
network from a file instead of fitting it (the same states, fitted before). From round 1 on,
the maps of all states are kept in ``DIR/.states-round<r>.maps.npy``, memory-mapped (19
channels × 120² B per state: 1,600 episodes are ≈ 8 GB).

The packaged network is remade by (6 min of collection and 21 min of training on the 2
cores)::

    python -m common.potential train --out common/potential/data \
        --set 'potential.training.data_seeds=[0,1]'

One DAgger round on top of it (``--init-from common/potential/data/potential_default.pt --set
potential.training.dagger_rounds=1 --set 'potential.training.dagger_seeds=[2,3]'``: 15,848
more states, 17 min of collection and 21 min of training) was measured and is not packaged:
paired against the packaged network, +0.021 [−0.009, +0.050] SPL on ``val_long2`` and −0.013
[−0.032, +0.006] on ``val_std`` (README, "A learned goal-distance potential").
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from common.cli import add_config_args, config_from_args


def cmd_train(args: argparse.Namespace) -> int:
    import torch

    from common.mapping.channels import NUM_CHANNELS
    from common.policy.pretrain_data import DecisionSet, seeded_decision_states
    from common.potential.checkpoint import load_potential, save_potential
    from common.potential.model import GoalDistanceNet
    from common.potential.train import fit, held_out_figures, history_dict, plot_history

    cfg = config_from_args(args)
    tcfg = cfg.potential.training
    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = tcfg.data_seeds or [tcfg.seed]
    collect = {"episodes": tcfg.episodes, "cache_dir": args.cache_dir,
               "workers": args.workers, "progress": not args.no_progress,
               "channels": NUM_CHANNELS}
    t0 = time.perf_counter()
    ds = seeded_decision_states(cfg, seeds=seeds, **collect)
    t_data = time.perf_counter() - t0
    torch.manual_seed(tcfg.seed)
    t_train = 0.0
    rounds: list[dict] = []
    if args.init_from:  # round 0's network from a file (the fit of the same states before)
        net = load_potential(args.init_from, cfg.goals.goal_grid_size)
        hist = None
    else:
        net = GoalDistanceNet(cfg.potential, cfg.policy.map_input_size,
                              cfg.goals.goal_grid_size)
        t1 = time.perf_counter()
        hist = fit(net, ds, cfg, progress=not args.no_progress)
        t_train += time.perf_counter() - t1
    rounds.append({"round": 0, "states": int(ds.size), "driver": "ssag PoE",
                   "init_from": args.init_from, **_best(hist)})
    for r in range(1, tcfg.dagger_rounds + 1):
        driver = out / f"potential_round{r - 1}.pt"
        save_potential(driver, net, {"round": r - 1})
        t0 = time.perf_counter()
        new = seeded_decision_states(cfg, seeds=tcfg.dagger_seeds or seeds, round_=r,
                                     weights=str(driver), driver="potential", **collect)
        t_data += time.perf_counter() - t0
        visited = held_out_figures(net, new, cfg)  # the last network on its own states
        # the joined maps on disk, memory-mapped: every round adds a set's worth of maps
        ds = DecisionSet.join([ds, new], meta=ds.meta,
                              maps_file=out / f".states-round{r}.maps.npy")
        del new
        if r > 1:  # the last round's file (still mapped until its set is gone: safe)
            (out / f".states-round{r - 1}.maps.npy").unlink(missing_ok=True)
        t1 = time.perf_counter()
        hist = fit(net, ds, cfg, progress=not args.no_progress, epochs=tcfg.dagger_epochs)
        t_train += time.perf_counter() - t1
        rounds.append({"round": r, "states": int(ds.size), "driver": driver.name,
                       "driver_on_own_states": visited, **_best(hist)})
        print(f"DAgger round {r}: round {r - 1}'s network on the states it drove to, held-out"
              f" scenes: regret {visited['network']['regret_m']:.2f} m (ssag PoE "
              f"{visited['ssag_poe']['regret_m']:.2f}, constant "
              f"{visited['constant']['regret_m']:.2f})")
    if hist is None:
        raise SystemExit("--init-from without potential.training.dagger_rounds >= 1 trains "
                         "nothing")
    metrics = history_dict(hist, {
        "command": " ".join(["python -m common.potential"] + sys.argv[1:]),
        "episodes": tcfg.episodes, "data_seeds": seeds, "states_total": int(ds.size),
        "dagger_rounds": rounds,
        "data_seconds": round(t_data, 1), "train_seconds": round(t_train, 1),
        "parameters": int(sum(p.numel() for p in net.parameters()))})
    save_potential(out / "potential_default.pt", net, metrics)
    plot_history(hist, out / "potential_default.curve.png",
                 f"goal-distance network, {ds.size} states of TRAIN episodes"
                 + (f" ({tcfg.dagger_rounds} DAgger rounds)" if tcfg.dagger_rounds else ""))
    best = hist.epochs[hist.best_epoch] if hist.best_epoch >= 0 else {}
    print(f"wrote {out / 'potential_default.pt'}: best epoch {hist.best_epoch}, held-out "
          f"regret {best.get('holdout_regret_m', float('nan')):.2f} m (ssag PoE "
          f"{hist.baseline.get('regret_m', float('nan')):.2f} m), MAE "
          f"{best.get('holdout_mae_m', float('nan')):.2f} m")
    return 0


def _best(hist) -> dict:
    if hist is None or hist.best_epoch < 0:
        return {}
    row = hist.epochs[hist.best_epoch]
    return {"best_epoch": hist.best_epoch, "holdout_regret_m": row["holdout_regret_m"],
            "holdout_mae_m": row["holdout_mae_m"], "ssag_poe_regret_m":
            hist.baseline.get("regret_m")}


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
    p.add_argument("--init-from", default=None, help="a goal-distance network file taken as "
                   "round 0's (its fit skipped); with potential.training.dagger_rounds >= 1")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_train)
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads: must be >= 1, got {args.threads}")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
