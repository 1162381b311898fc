"""``python -m bench table2 --out DIR``: the paper's Table 2 (ablations) as one command.

Every variant is trained with the same budget by the project's own commands, then played on
the same val episodes by ``bench nav`` and compared PAIRED with the full agent:

======================  =======================  ===============================================
variant                 Table 2 row              what it switches off (``--set``)
======================  =======================  ===============================================
``full``                SSAG (full)              nothing: ``ssag-ppo``
``no-gat``              w/o GAT                  ``policy.use_graph_stream=false``: no graph
                                                 stream; the PoE's room types are the heuristic
                                                 prior, in training data and in the agent
``no-room-reward``      w/o Room Reward          ``reward.use_room_reward=false`` (Eq. 9 off);
                                                 its warm start is ``full``'s (no reward in it)
``no-poe``              w/o PoE                  ``policy.use_poe=false``: π_θ's cell directly
``no-edge``             w/o Edge Features        ``reasoning.use_edge_features=false`` with a
                                                 reasoner trained without edges
``semexp``              SemExp-style             both ``policy.use_graph_stream=false`` and
                                                 ``policy.use_poe=false``: π_θ over the map
                                                 alone (the ``semexp`` agent's recipe)
======================  =======================  ===============================================

Stages, in order, each skipped when its output exists, so the same command resumes an
interrupted table (a stage's own caches resume inside it):

1. ``reasoner-edges`` / ``reasoner-no-edges``: ``python -m common.reasoning train`` with and
   without edge features on the same ``--reasoner-episodes`` train-split graph sets (the GAT
   variants use the first, ``no-edge`` the second; ``--packaged-reasoner`` gives the GAT
   variants the shipped ``gat_default.pt`` instead);
2. ``<variant>/warm``: ``python -m common.policy pretrain --variants ssag-ppo`` (the supervised
   warm start, ``--pretrain-episodes`` train-split episodes);
3. ``<variant>/policy.pt``: ``deploy/local_all.py --init-from <warm>`` for
   ``--finetune-updates`` PPO updates (``--max-updates``: the same budget for every variant
   whatever else shares the cores) or ``--finetune-seconds`` (PPO in the Zenoh service,
   learner + ``--actors``, no evaluator); the newest checkpoint. ``--finetune-seconds 0``
   without updates ships the warm start itself and drops ``no-room-reward`` (identical to
   ``full`` without RL);
4. ``<variant>/nav``: ``bench nav --agents ssag-ppo`` with the variant's settings, and
   ``baselines/nav``: ``ssag`` and ``frontier`` on the default settings, all on the first
   ``--episodes`` of ``--episodes-file``.

Writes ``table2.md`` (SR / SPL per row, ΔSPL and ΔSR against ``full`` with 95 % paired
bootstrap intervals, SPL ratio) and ``table2.json``; the last stdout line is the JSON.
``--dry-run`` prints the stage commands without running them. The budget of the packaged
policies is the default (720-episode reasoners, 240-episode warm starts, 30 min of PPO each:
about 4 h on 2 cores); smaller budgets are options.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from common.agents.summary import METRICS, paired_table, summarise


@dataclass(frozen=True)
class Variant:
    """One row of Table 2."""

    name: str
    row: str
    sets: tuple[str, ...] = ()
    edges: bool = True  #: the GAT it uses was trained with edge features
    gat: bool = True  #: it uses a GAT at all
    warm_from: str | None = None  #: another variant whose warm start it shares


VARIANTS: tuple[Variant, ...] = (
    Variant("full", "SSAG (full)"),
    Variant("no-gat", "w/o GAT", ("policy.use_graph_stream=false",), gat=False),
    Variant("no-room-reward", "w/o Room Reward", ("reward.use_room_reward=false",),
            warm_from="full"),
    Variant("no-poe", "w/o PoE", ("policy.use_poe=false",)),
    Variant("no-edge", "w/o Edge Features", ("reasoning.use_edge_features=false",),
            edges=False),
    Variant("semexp", "SemExp-style (no graph stream, no PoE)",
            ("policy.use_graph_stream=false", "policy.use_poe=false"), gat=False),
)
BY_NAME = {v.name: v for v in VARIANTS}
BASELINES = ("ssag", "frontier")
LOCAL_ALL = Path(__file__).resolve().parents[1] / "deploy" / "local_all.py"


@dataclass(frozen=True)
class Stage:
    """A command and the file whose existence means it is done."""

    name: str
    argv: tuple[str, ...]
    done: Path
    after: tuple[str, ...] = field(default=())  #: what to do when it succeeds (see _finish)
    episodes: int = 0  #: a nav stage: done only when every agent in ``done`` played this many


def _py(*args: str) -> tuple[str, ...]:
    return (sys.executable, *args)


def _sets(sets: Sequence[str]) -> list[str]:
    return [a for s in sets for a in ("--set", s)]


def reasoner_path(out: Path, edges: bool) -> Path:
    return out / ("reasoner-edges" if edges else "reasoner-no-edges") / "model.pt"


def variant_sets(v: Variant, out: Path, common: Sequence[str], packaged_reasoner: bool
                 ) -> list[str]:
    """The ``--set`` list that makes variant ``v`` (the common ones first)."""
    sets = list(common) + list(v.sets)
    if v.gat and not (packaged_reasoner and v.edges):
        sets.append(f"reasoning.checkpoint={reasoner_path(out, v.edges)}")
    return sets


def plan(args: argparse.Namespace) -> list[Stage]:
    """Every stage of the table, in order (module docstring)."""
    out = Path(args.out)
    common = list(args.overrides)
    rl = bool(args.finetune_updates) or args.finetune_seconds > 0
    names = [n for n in args.variants if rl or n != "no-room-reward"]
    chosen = [BY_NAME[n] for n in names]
    stages: list[Stage] = []
    needed = {v.edges for v in chosen if v.gat and not (args.packaged_reasoner and v.edges)}
    if not args.packaged_reasoner:
        needed.add(True)  # the baselines' ssag
    for edges in sorted(needed, reverse=True):
        path = reasoner_path(out, edges)
        stages.append(Stage(path.parent.name, _py(
            "-m", "common.reasoning", "train", "--out", str(path.parent),
            "--episodes", str(args.reasoner_episodes), "--no-progress",
            *_sets(common + [f"reasoning.use_edge_features={str(edges).lower()}"])), path))
    for v in chosen:
        sets = variant_sets(v, out, common, args.packaged_reasoner)
        warm_dir = out / (v.warm_from or v.name) / "warm"
        warm = warm_dir / "ssag-ppo.pt"
        if v.warm_from is None:
            stages.append(Stage(f"{v.name}/warm", _py(
                "-m", "common.policy", "pretrain", "--variants", "ssag-ppo", "--out",
                str(warm_dir), "--episodes", str(args.pretrain_episodes), "--no-progress",
                *_sets(sets)), warm))
        policy = out / v.name / "policy.pt"
        if rl:
            run_id = f"table2-{v.name}"
            ppo = [f"ppo.lr={args.lr}", f"ppo.critic_warmup_updates={args.critic_warmup}",
                   f"services.runs_dir={out / 'runs'}"]
            budget = (["--max-updates", str(args.finetune_updates)] if args.finetune_updates
                      else ["--duration", str(args.finetune_seconds)])
            stages.append(Stage(f"{v.name}/finetune", _py(
                str(LOCAL_ALL), "--no-demo", "--no-evaluator", "--init-from", str(warm),
                *budget, "--actors", str(args.actors), "--run-id", run_id,
                *_sets(sets + ppo)), policy, after=("newest", str(out / "runs" / run_id))))
        else:
            stages.append(Stage(f"{v.name}/finetune", (), policy, after=("copy", str(warm))))
        stages.append(Stage(f"{v.name}/nav", _py(*_nav_args(args, out / v.name / "nav"),
                                                  "--agents", "ssag-ppo",
                                                  *_sets(sets + [f"policy.checkpoint={policy}"])),
                            out / v.name / "nav" / "nav.json", episodes=args.episodes))
    # the uniform-π ssag reasons with the full agent's GAT
    base = variant_sets(BY_NAME["full"], out, common, args.packaged_reasoner)
    stages.append(Stage("baselines/nav", _py(*_nav_args(args, out / "baselines" / "nav"),
                                              "--agents", ",".join(BASELINES), *_sets(base)),
                        out / "baselines" / "nav" / "nav.json", episodes=args.episodes))
    return stages


def _nav_args(args: argparse.Namespace, nav_out: Path) -> list[str]:
    # --resume: a larger --episodes later plays only the episodes not yet played
    return ["-m", "bench", "nav", "--episodes-file", args.episodes_file, "--episodes",
            str(args.episodes), "--workers", str(args.workers), "--pngs", "0", "--resume",
            "--out", str(nav_out)]


def is_done(stage: Stage) -> bool:
    """``stage.done`` exists (and, for a nav stage, holds ``stage.episodes`` per agent)."""
    if not stage.done.exists():
        return False
    if not stage.episodes:
        return True
    from bench.nav_report import nav_results

    return all(len(rs) >= stage.episodes for rs in nav_results(stage.done).values())


def _finish(stage: Stage) -> None:
    """Make ``stage.done`` from what the stage left: the newest learner checkpoint of a run
    folder, or a copy of the warm start."""
    if not stage.after:
        return
    how, src = stage.after
    if how == "newest":
        from services.learner.checkpoints import newest_checkpoint

        path = newest_checkpoint(Path(src))
        if path is None:
            raise SystemExit(f"error: stage {stage.name}: no checkpoint in {src}/checkpoints")
    else:
        path = Path(src)
    stage.done.parent.mkdir(parents=True, exist_ok=True)
    tmp = stage.done.with_suffix(".tmp")
    shutil.copyfile(path, tmp)
    tmp.replace(stage.done)
    (stage.done.parent / "policy.source.txt").write_text(f"{path}\n")


def _set_aside(run_dir: Path) -> None:
    """An interrupted fine-tune's run folder (checkpoints but no policy.pt) is moved aside,
    never deleted: ``local_all`` refuses a run folder that already has checkpoints."""
    if run_dir.exists():
        dest = run_dir.with_name(f"{run_dir.name}.interrupted-{time.strftime('%Y%m%d-%H%M%S')}")
        run_dir.rename(dest)
        print(f"[table2] moved the interrupted run {run_dir} to {dest}", flush=True)


def run_stages(stages: Sequence[Stage], dry_run: bool) -> None:
    for st in stages:
        if is_done(st):
            print(f"[table2] {st.name}: done ({st.done})", flush=True)
            continue
        if dry_run:
            print(f"[table2] {st.name}: {' '.join(st.argv) or st.after}", flush=True)
            continue
        if st.after and st.after[0] == "newest":
            _set_aside(Path(st.after[1]))
        t0 = time.perf_counter()
        print(f"[table2] {st.name}: {' '.join(st.argv) or 'copy ' + st.after[1]}", flush=True)
        if st.argv:
            rc = subprocess.call(list(st.argv))
            if rc != 0:
                raise SystemExit(f"error: stage {st.name} failed (exit {rc}); rerun the same "
                                 "command to resume")
        _finish(st)
        if not is_done(st):
            raise SystemExit(f"error: stage {st.name} ended without writing {st.done}")
        print(f"[table2] {st.name}: {time.perf_counter() - t0:.0f} s", flush=True)


def table(out: Path, names: Sequence[str]) -> dict:
    """Rows of the table from the nav runs: per variant its ``ssag-ppo`` results, plus the
    baselines; paired against ``full`` (or the first variant)."""
    from bench.nav_report import nav_results

    results = {}
    for n in names:
        results[BY_NAME[n].row] = nav_results(out / n / "nav" / "nav.json")["ssag-ppo"]
    base_file = out / "baselines" / "nav" / "nav.json"
    base = nav_results(base_file) if base_file.exists() else {}
    for b in BASELINES:
        if b in base:
            results[f"{b} (uniform π)" if b == "ssag" else b] = base[b]
    ref = BY_NAME[names[0]].row
    summary = summarise(results)
    paired = paired_table(results, [(r, ref) for r in results if r != ref])
    return {"reference": ref, "summary": summary, "paired": paired}


def write_markdown(tab: dict, path: Path, command: str) -> None:
    from bench.nav_report import paired_lines, signed_interval

    ref = tab["reference"]
    lines = [f"# Table 2 (ablations), paired against {ref}", "", f"`{command}`", "",
             "| row | episodes | SR | SPL | ΔSPL vs " + ref + " | ΔSR vs " + ref
             + " | SPL ratio |", "|---|---|---|---|---|---|---|"]
    for row, s in tab["summary"].items():
        o = s["overall"]
        p = tab["paired"].get(f"{row} - {ref}")
        if p is None:
            cells = ["—", "—", "—"]
        else:
            d = p["spl"]
            cells = [signed_interval(d), signed_interval(p["success"]),
                     f"{d['ratio']:.2f}× [{d['ratio_ci_low']:.2f}, {d['ratio_ci_high']:.2f}]"]
        lines.append(f"| {row} | {int(o['success']['n'])} | {o['success']['mean']:.3f} | "
                     f"{o['spl']['mean']:.3f} | " + " | ".join(cells) + " |")
    lines += ["", "All pairs (95 % paired bootstrap intervals):", ""]
    lines += paired_lines(tab["paired"])
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _variants(spec: str) -> list[str]:
    from bench.episode_args import known_names

    return known_names(spec, "--variants", BY_NAME)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/table2", help="output folder (resumable)")
    p.add_argument("--variants", type=_variants, default=[v.name for v in VARIANTS],
                   help="comma-separated rows; the first is the reference (default: all)")
    p.add_argument("--episodes-file", default="bench/episodes/val_std.json")
    p.add_argument("--episodes", type=int, default=100, help="first N episodes of the file")
    p.add_argument("--workers", type=int, default=2, help="bench nav workers")
    p.add_argument("--reasoner-episodes", type=int, default=720,
                   help="train-split episodes of the reasoners' graph sets")
    p.add_argument("--packaged-reasoner", action="store_true",
                   help="the GAT variants use the shipped gat_default.pt (no-edge still trains)")
    p.add_argument("--pretrain-episodes", type=int, default=240,
                   help="train-split episodes of each warm start")
    p.add_argument("--finetune-seconds", type=float, default=1800,
                   help="PPO wall seconds per variant (0: the warm starts alone)")
    p.add_argument("--finetune-updates", type=int, default=None,
                   help="PPO updates per variant instead of seconds: the same budget whatever "
                   "else shares the cores")
    p.add_argument("--actors", type=int, default=1, help="actors of each fine-tune")
    p.add_argument("--lr", type=float, default=2.5e-4,
                   help="ppo.lr of the fine-tunes (PIRLNav's 2.5e-4; the paper's 2.5e-5)")
    p.add_argument("--critic-warmup", type=int, default=8,
                   help="ppo.critic_warmup_updates of the fine-tunes")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   help="a config override for every stage (repeatable)")
    p.add_argument("--dry-run", action="store_true", help="print the stages, run none")


def run(args: argparse.Namespace) -> dict:
    for name in ("episodes", "reasoner_episodes", "pretrain_episodes", "actors", "workers"):
        if getattr(args, name) < 1:
            raise SystemExit(f"error: --{name.replace('_', '-')} must be >= 1")
    if args.finetune_seconds < 0:
        raise SystemExit("error: --finetune-seconds must be >= 0")
    if args.finetune_updates is not None and args.finetune_updates < 1:
        raise SystemExit("error: --finetune-updates must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    stages = plan(args)
    run_stages(stages, args.dry_run)
    if args.dry_run:
        return {"stages": [s.name for s in stages]}
    names = [n for n in args.variants if (out / n / "nav" / "nav.json").exists()]
    if not names:
        raise SystemExit(f"error: no variant of {args.variants} has a nav run in {out}")
    tab = table(out, names)
    command = " ".join(["python -m bench table2"] + sys.argv[2:])
    write_markdown(tab, out / "table2.md", command)
    report = {"reference": tab["reference"], "command": command,
              "wall_s": round(time.perf_counter() - t0, 1),
              "rows": {r: {m: round(s["overall"][m]["mean"], 4) for m in METRICS}
                       for r, s in tab["summary"].items()},
              "paired": {k: {m: {q: round(v[m][q], 4) for q in ("diff", "ci_low", "ci_high")}
                             for m in ("spl", "success")} for k, v in tab["paired"].items()}}
    (out / "table2.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print((out / "table2.md").read_text(encoding="utf-8"), flush=True)
    return report
