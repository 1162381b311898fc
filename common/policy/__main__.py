"""``python -m common.policy pretrain --out DIR``: the supervised warm start of π_θ.

Collects (and caches) decision states of ``policy.pretrain.episodes`` TRAIN-split episodes
per collection seed (``policy.pretrain.data_seeds``, default the one ``seed``;
:mod:`common.policy.pretrain_data`), trains the ``ssag-ppo`` network on them
(:mod:`common.policy.pretrain`; as configured: graph stream + PoE by default, Table 2's
ablations with ``--set policy.use_graph_stream=false`` (PoE on the heuristic prior, which then
also drives the collection) or ``policy.use_poe=false``), runs ``policy.pretrain.rounds − 1``
DAgger rounds (new episodes driven by the policy just trained, added to the data, training
continued), then trains the ``semexp`` network (no graph stream, no PoE, π_θ alone) on all the
data. Writes under ``--out``: ``ssag-ppo.pt`` and ``semexp.pt``
(:func:`~common.policy.ppo.save_policy`, float16 weights), ``<name>.metrics.json`` (per-epoch
loss and held-out greedy regret, the uniform-π baseline, data sizes, the command) and
``<name>.curve.png``. The packaged defaults in ``common/policy/data/`` are this command's output
with ``--out common/policy/data``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from common.cli import add_config_args, config_from_args


def _pretrain_config(cfg, args):
    upd = {k: v for k, v in (("episodes", args.episodes), ("rounds", args.rounds),
                             ("epochs", args.epochs), ("workers", args.workers),
                             ("target", args.target), ("objective", args.objective))
           if v is not None}
    if not upd:
        return cfg
    pre = cfg.policy.pretrain.model_copy(update=upd)
    pre = type(pre).model_validate(pre.model_dump())  # re-check the CLI values
    return cfg.model_copy(update={"policy": cfg.policy.model_copy(update={"pretrain": pre})})


def _variant(cfg, name: str):
    """The config of ``ssag-ppo`` (as configured: by default graph stream + PoE; Table 2's
    ablations switch ``policy.use_graph_stream`` / ``policy.use_poe`` off) or ``semexp``
    (neither, π_θ alone)."""
    if name == "ssag-ppo":
        return cfg
    pre = cfg.policy.pretrain.model_copy(update={"objective": "policy"})
    pol = cfg.policy.model_copy(update={"use_graph_stream": False, "use_poe": False,
                                        "pretrain": pre})
    return cfg.model_copy(update={"policy": pol})


def _network(cfg):
    """The network to warm-start, initialised from ``policy.pretrain.seed`` (so that the same
    command on the same states trains the same weights), the graph stream from the reasoner."""
    import torch

    from common.policy.network import PolicyNetwork
    from common.reasoning import load_reasoner

    torch.manual_seed(cfg.policy.pretrain.seed)
    net = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
    if net.gat is not None:
        net.gat.load_state_dict(load_reasoner(cfg.reasoning.checkpoint).state_dict())
    return net


def _round0(cfg, cache_dir, progress: bool):
    """Round 0's decision states: ``episodes`` episodes for each of ``data_seeds`` (default
    ``[seed]``), :func:`~common.policy.pretrain_data.seeded_decision_states`."""
    from common.policy.pretrain_data import seeded_decision_states

    pcfg = cfg.policy.pretrain
    return seeded_decision_states(cfg, pcfg.episodes, pcfg.data_seeds or [pcfg.seed],
                                  cache_dir, progress=progress)


def _train(cfg, name: str, ds, out: Path, net, extra: dict, progress: bool) -> Path:
    from common.policy.ppo import save_policy
    from common.policy.pretrain import fit, history_json, plot_history

    t0 = time.perf_counter()
    path = out / f"{name}.pt"

    def write(model, hist) -> None:  # at every new best: an interrupted run keeps its best
        save_policy(path, model, counters={"pretrain_best_epoch": hist.best_epoch,
                                           "pretrain_states": ds.size,
                                           "goal_grid_size": cfg.goals.goal_grid_size},
                    half=True, expert_pooling=cfg.policy.expert_pooling)
        info = dict(extra, train_seconds=time.perf_counter() - t0, states=ds.size,
                    episodes=len(ds.sequences()), pretrain=cfg.policy.pretrain.model_dump())
        (out / f"{name}.metrics.json").write_text(history_json(hist, info) + "\n")

    hist = fit(net, ds, cfg, progress=progress, on_best=write)
    write(net, hist)
    plot_history(hist, out / f"{name}.curve.png", f"{name} warm start ({ds.size} states)")
    best = hist.epochs[hist.best_epoch] if hist.best_epoch >= 0 else {}
    print(json.dumps({"variant": name, "baseline": hist.baseline, "best": best}), flush=True)
    return path


def cmd_pretrain(args: argparse.Namespace) -> int:
    import torch

    from common.policy.pretrain_data import DecisionSet, cached_decision_set

    torch.set_num_threads(args.threads)
    cfg = _pretrain_config(config_from_args(args), args)
    pcfg = cfg.policy.pretrain
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.no_progress
    extra = {"command": " ".join(["python -m common.policy"] + sys.argv[1:])}
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = set(variants) - {"ssag-ppo", "semexp"}
    if unknown or not variants:
        raise ValueError(f"--variants: expected ssag-ppo and/or semexp, got {args.variants!r}")
    t0 = time.perf_counter()
    full = _variant(cfg, "ssag-ppo")
    sets = [_round0(full, args.cache_dir, progress)]
    extra["collect_seconds"] = [time.perf_counter() - t0]
    if "ssag-ppo" in variants:
        net = _network(full)
        path = _train(full, "ssag-ppo", sets[0], out, net, extra, progress)
    for r in range(1, pcfg.rounds if "ssag-ppo" in variants else 1):
        driver = out / f"ssag-ppo.round{r - 1}.pt"
        driver.write_bytes(path.read_bytes())
        t1 = time.perf_counter()
        sets.append(cached_decision_set(full, pcfg.episodes, pcfg.seed + r, r, str(driver),
                                        args.cache_dir, progress=progress))
        extra["collect_seconds"].append(time.perf_counter() - t1)
        path = _train(full, "ssag-ppo", DecisionSet.join(sets), out, net, extra, progress)
    if "semexp" in variants:
        semexp = _variant(cfg, "semexp")
        data = sets[0] if len(sets) == 1 else DecisionSet.join(sets)
        _train(semexp, "semexp", data, out, _network(semexp), extra, progress)
    print(f"wrote {out} in {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m common.policy", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("pretrain", help="supervised warm start of π_θ (TRAIN split only)")
    add_config_args(p)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--episodes", type=int, default=None, help="policy.pretrain.episodes")
    p.add_argument("--rounds", type=int, default=None, help="policy.pretrain.rounds (DAgger)")
    p.add_argument("--epochs", type=int, default=None, help="policy.pretrain.epochs")
    p.add_argument("--workers", type=int, default=None, help="policy.pretrain.workers")
    p.add_argument("--target", choices=("horizon", "detour", "potential"), default=None)
    p.add_argument("--objective", choices=("behaviour", "policy"), default=None)
    p.add_argument("--variants", default="ssag-ppo,semexp", help="which networks to train "
                   "(ssag-ppo: as configured, by default graph stream + PoE; semexp: neither)")
    p.add_argument("--cache-dir", default=None, help="decision-set cache (default: world "
                   "cache)")
    p.add_argument("--threads", type=int, default=2, help="torch threads for training")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=cmd_pretrain)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as e:  # bad data files, bad settings: name them and stop
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
