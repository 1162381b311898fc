"""Navigation benchmark: agents on held-out episodes, compared paired (paper Tables 2–6).

``python -m bench nav --agents frontier,ssag-prior,ssag
--episodes-file bench/episodes/val_std.json``

Episodes: a standard set from a file (``--episodes-file``, written by ``python -m common.world
episode-set``; its header is checked against the scenes and settings of this run, and
``--episodes N`` takes its first N, a representative subsample since files are shuffled), or
generated (:func:`~common.agents.harness.benchmark_episodes`: one per scene, sources
round-robin; ``--min-start-distance``). Every agent plays the same episodes in ``--workers``
spawn processes; a progress bar shows each agent's running SR / SPL.

Reported: per agent SR, SPL, DTS with 95 % bootstrap intervals, per goal category and per
source, wrong stops; for every pair of agents (or each against the ``--baseline`` agents) the
mean difference of SR, SPL and DTS on the same episodes with a 95 % *paired* bootstrap interval
and the ratio of SPL means; SR and SPL against start distance (table and
``spl_by_distance.png``). Written to ``--out``: ``nav.md``, ``nav.json`` (schema
``ssag.bench_nav/1``: the run record with git commit and full config, summaries, paired table,
every per-episode result), ``progress.jsonl`` (each result as it arrives: ``--resume`` continues
an interrupted run without replaying finished episodes, may add agents, and refuses a run of
other settings) and
PNGs of the first ``--pngs`` episodes per agent (trajectory; final map, rooms and graph).

``--compare A/nav.json B/nav.json`` plays nothing: it sets two runs side by side on their common
episodes, paired, and writes ``compare.md`` / ``compare.json`` to ``--out``. ``--arms
NAME=RUN/nav.json:AGENT,... NAME2=...`` plays nothing either: arms of runs (seeds of a recipe),
each averaged per episode, the later arms paired against the first (:mod:`bench.nav_arms`),
into ``arms.md`` / ``arms.json``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from bench.nav_report import (
    NAV_SCHEMA,
    compare_runs,
    config_differences,
    distance_table,
    git_commit,
    paired_lines,
    save_distance_png,
    write_compare_markdown,
    write_markdown,
)
from common.agents.harness import EpisodeResult
from common.agents.summary import METRICS, comparison_pairs, paired_table, summarise
from common.cli import add_scene_args, catalog_from_args, sources_from_args

PROGRESS_SCHEMA = "ssag.bench_nav.progress/1"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_args(p, default_split="val")
    p.add_argument("--agents", default="frontier,ssag-prior,ssag",
                   help="comma-separated, e.g. random-actions, random, frontier, ssag-prior, "
                        "ssag, oracle-rooms, oracle-path")
    p.add_argument("--episodes-file", default=None,
                   help="a standard episode set (bench/episodes/val_std.json, val_long.json)")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes to play (default: all of --episodes-file, else 30)")
    p.add_argument("--skip", type=int, default=0,
                   help="start after the first K episodes (a held-out slice of the same set)")
    p.add_argument("--seed", type=int, default=0, help="generated episodes only")
    p.add_argument("--min-start-distance", type=float, default=0.0,
                   help="m; generated episodes only: starts at least this far from the goal")
    p.add_argument("--baseline", default=None,
                   help="comma-separated: compare every agent against each of these "
                        "(default: every pair)")
    p.add_argument("--arms", nargs="+", metavar="NAME=NAV_JSON:AGENT,...", default=None,
                   help="arms of runs averaged per episode, the later paired against the "
                   "first (e.g. seeds of two recipes); plays nothing")
    p.add_argument("--compare", nargs=2, metavar=("A_NAV_JSON", "B_NAV_JSON"), default=None,
                   help="compare two runs' nav.json on their common episodes; plays nothing")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out (same settings), skipping finished episodes")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="out/bench_nav")
    p.add_argument("--pngs", type=int, default=3, help="episode PNGs per agent")


# ---- episodes ------------------------------------------------------------------------------


def _digest(episodes) -> str:
    return hashlib.sha256(json.dumps([asdict(e) for e in episodes],
                                     sort_keys=True).encode()).hexdigest()


def _episodes(args: argparse.Namespace, cfg, cat) -> tuple[list, dict[str, Any], dict[str, Any]]:
    """The episodes to play, where they come from (the whole file or generator: a setting of
    the run, so a resumed run may play more or fewer of them) and which of them (count and
    digest, for the run record)."""
    from common.agents.harness import benchmark_episodes

    if args.episodes is not None and args.episodes < 1:
        raise SystemExit(f"error: --episodes must be >= 1, got {args.episodes}")
    if args.skip < 0:
        raise SystemExit(f"error: --skip must be >= 0, got {args.skip}")
    end = None if args.episodes is None else args.skip + args.episodes
    if args.episodes_file:
        from common.world.task.episode_sets import check_episode_set
        from common.world.task.episodes import EpisodeFileError, load_episode_file

        try:
            episodes, meta = load_episode_file(args.episodes_file)
            check_episode_set(meta, args.episodes_file, episodes,
                              lambda name: cat.load(cat.find(name)), cfg)
        except EpisodeFileError as e:
            raise SystemExit(f"error: {e}") from None
        source = {"file": str(args.episodes_file), "protocol": meta["protocol"],
                  "split": meta.get("split"), "file_sha256": _digest(episodes)}
        if args.skip >= len(episodes):
            raise SystemExit(f"error: --skip {args.skip} leaves no episodes of "
                             f"{args.episodes_file} ({len(episodes)} in all)")
        episodes = episodes[args.skip:end]
    else:
        episodes = benchmark_episodes(cat, cfg, args.split, args.skip + (args.episodes or 30),
                                      seed=args.seed,
                                      min_start_distance=args.min_start_distance)[args.skip:]
        source = {"generated": True, "split": args.split, "seed": args.seed,
                  "min_start_distance": args.min_start_distance}
    if not episodes:
        raise SystemExit(f"error: no valid episodes ({source}) for sources "
                         f"{list(sources_from_args(args))}")
    return episodes, source, {"count": len(episodes), "sha256": _digest(episodes)}


# ---- progress file (resume) -----------------------------------------------------------------


def _read_progress(path: Path, settings: dict[str, Any]
                   ) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """The header and results already in ``path``; refuse a file of other settings (naming
    what differs)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    try:
        head = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        head = None
    if not isinstance(head, dict) or head.get("schema") != PROGRESS_SCHEMA:
        raise SystemExit(f"error: {path} is not a bench nav progress file ({PROGRESS_SCHEMA}); "
                         "run without --resume to start over")
    commit = git_commit()["commit"]
    if head.get("commit") != commit:
        print(f"warning: --resume: {path} was started at commit {head.get('commit')}, this is "
              f"{commit}; results of both are mixed (nav.json records this commit)")
    diff = config_differences(head.get("settings", {}), settings)
    if diff:
        raise SystemExit(f"error: --resume: the run in {path.parent} was made with other "
                         f"settings ({', '.join(diff[:8])}{' ...' if len(diff) > 8 else ''}); "
                         "use another --out or the same settings")
    done = []
    for k, line in enumerate(lines[1:], start=2):
        try:
            done.append(EpisodeResult.from_json(line))
        except (json.JSONDecodeError, TypeError, KeyError):
            if k == len(lines):  # the line being written when the run was interrupted
                print(f"note: {path}: ignoring the incomplete last line {k}")
                continue
            raise SystemExit(f"error: {path}: line {k} is not an episode result") from None
    return head, done


def _open_progress(out: Path, settings: dict[str, Any], resume: bool
                   ) -> tuple[list[EpisodeResult], Any]:
    path = out / "progress.jsonl"
    head = {"schema": PROGRESS_SCHEMA, "commit": git_commit()["commit"], "settings": settings}
    done: list[EpisodeResult] = []
    if resume and path.exists():
        head, done = _read_progress(path, settings)
    if resume and not path.exists():
        print(f"note: --resume: no {path} yet, starting a new run")
    if not resume and path.exists():  # a new run never overwrites an old one's results
        stamp, k = time.strftime("%Y%m%d-%H%M%S"), 0
        kept = path.with_name(f"progress.{stamp}.jsonl")
        while kept.exists():
            k += 1
            kept = path.with_name(f"progress.{stamp}-{k}.jsonl")
        path.replace(kept)
        print(f"note: the previous run's results in {path} were moved to {kept}")
    if done:
        text = "\n".join([json.dumps(head)]
                         + [r.to_json() for r in done]) + "\n"
        path.write_text(text, encoding="utf-8")  # drops an incomplete last line
        f = path.open("a", encoding="utf-8")
    else:
        f = path.open("w", encoding="utf-8")
        f.write(json.dumps(head) + "\n")
        f.flush()
    return done, f


# ---- the run -------------------------------------------------------------------------------


def _compact(summary: dict, paired: dict) -> dict[str, Any]:
    agents = {a: {m: round(s["overall"][m]["mean"], 4) for m in METRICS}
              | {f"{m}_ci": [round(s["overall"][m]["ci_low"], 4),
                             round(s["overall"][m]["ci_high"], 4)] for m in METRICS}
              | {"episodes": s["episodes"], "wrong_stops": s["wrong_stops"],
                 "per_goal_success": {g: round(v["success"]["mean"], 3)
                                      for g, v in s["per_goal"].items()}}
              for a, s in summary.items()}
    return {"agents": agents, "paired": {name: _pair_json(p) for name, p in paired.items()}}


def _pair_json(p: dict) -> dict[str, Any]:
    """One paired comparison for the JSON line: episodes, ``d_<metric>`` as [diff, low, high],
    the SPL ratio as [ratio, low, high]."""
    return {"episodes": p["episodes"],
            **{f"d_{m}": [round(p[m][k], 4) for k in ("diff", "ci_low", "ci_high")]
               for m in METRICS},
            "spl_ratio": [round(p["spl"][k], 3)
                          for k in ("ratio", "ratio_ci_low", "ratio_ci_high")]}


def run(args: argparse.Namespace) -> dict:
    if args.compare and args.arms:
        raise SystemExit("error: --compare and --arms: give one of them")
    if args.compare:
        return _run_compare(args)
    if args.arms:
        return _run_arms(args)
    from common.agents.harness import run_many
    from common.agents.registry import AGENTS

    cfg, cat = catalog_from_args(args)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    unknown = [a for a in agents if a not in AGENTS]
    if unknown:
        raise SystemExit(f"error: unknown agent(s) {unknown}; choose from {sorted(AGENTS)}")
    baselines = [b.strip() for b in (args.baseline or "").split(",") if b.strip()]
    missing = [b for b in baselines if b not in agents]
    if missing:
        raise SystemExit(f"error: --baseline {missing} not among --agents {agents}")
    episodes, episode_source, chosen = _episodes(args, cfg, cat)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sources = list(sources_from_args(args))
    # agents are not settings: a resumed run may add agents (or report on fewer)
    settings = {"config": cfg.model_dump(mode="json"), "episodes": episode_source,
                "sources": sources}
    done, progress = _open_progress(out, settings, args.resume)
    wanted = {e.episode_id for e in episodes}
    done = [r for r in done if r.episode_id in wanted]  # a resumed run may play fewer

    def record(r: EpisodeResult) -> None:
        progress.write(r.to_json() + "\n")
        progress.flush()

    t0 = time.perf_counter()
    try:
        new = run_many(agents, cfg, episodes, sources, workers=args.workers, png_dir=str(out),
                       pngs_per_agent=args.pngs, skip={(r.agent, r.episode_id) for r in done},
                       on_result=record)
    finally:
        progress.close()
    wall = time.perf_counter() - t0
    order = {e.episode_id: i for i, e in enumerate(episodes)}
    results = {a: sorted([r for r in done if r.agent == a] + new[a],  # agents asked for only
                         key=lambda r: order[r.episode_id]) for a in agents}
    summary = summarise(results)
    paired = paired_table(results, comparison_pairs(agents, baselines))
    by_distance = distance_table(results)
    desc = (f"`{episode_source['file']}` ({episode_source['protocol']})"
            if "file" in episode_source else
            f"generated, split `{args.split}`, start ≥ {args.min_start_distance:g} m, "
            f"seed {args.seed}")
    header = (f"{len(episodes)} episodes: {desc}; noise `{cfg.env.noise.preset}`, detector "
              f"`{cfg.env.detector.preset}`; commit {git_commit()['commit']}")
    write_markdown(summary, paired, by_distance, out / "nav.md", header)
    png = save_distance_png(by_distance, out / "spl_by_distance.png",
                            f"SR and SPL against start distance ({len(episodes)} episodes)")
    (out / "nav.json").write_text(json.dumps({
        "schema": NAV_SCHEMA,
        "run": {"git": git_commit(), "created": time.time(), "wall_s": wall,
                "workers": args.workers, "agents": agents, **settings,
                "episodes": {**episode_source, **chosen}},
        "summary": summary, "paired": paired, "by_distance": by_distance,
        "episodes": {a: [json.loads(r.to_json()) for r in rs] for a, rs in results.items()},
    }))
    pngs = _write_episode_pngs(results, cat, cfg, out, args.pngs)
    print("\n".join(paired_lines(paired)) if paired else "")
    cpu = sum(r.cpu_s for rs in results.values() for r in rs)
    return {"split": episode_source.get("split"), "episodes": len(episodes),
            "episode_set": {**episode_source, **chosen},
            "wall_s": round(wall, 1), "resumed": sum(1 for r in done if r.agent in agents),
            # the run's cost on a machine of its own: CPU seconds spread over the workers
            "cpu_s": round(cpu, 1), "quiet_wall_s_estimate": round(cpu / max(args.workers, 1), 1),
            **_compact(summary, paired), "markdown": str(out / "nav.md"),
            "json_file": str(out / "nav.json"), "distance_png": str(png), "pngs": pngs}


def _run_compare(args: argparse.Namespace) -> dict:
    cmp = compare_runs(*args.compare)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_compare_markdown(cmp, out / "compare.md")
    (out / "compare.json").write_text(json.dumps(cmp))
    print((out / "compare.md").read_text())
    return {"compare": args.compare, "commits": cmp["commits"],
            "config_differences": cmp["config_differences"],
            "per_agent": {a: _pair_json(p) for a, p in cmp["per_agent"].items()},
            "markdown": str(out / "compare.md")}


def _run_arms(args: argparse.Namespace) -> dict:
    from bench.nav_arms import compare_arms, parse_arm, write_arms_markdown

    cmp = compare_arms([parse_arm(s) for s in args.arms])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_arms_markdown(cmp, out / "arms.md")
    (out / "arms.json").write_text(json.dumps(cmp))
    print((out / "arms.md").read_text())
    return {"arms": {n: {m: round(a[m], 4) for m in METRICS} for n, a in cmp["arms"].items()},
            "episodes": cmp["episodes"],
            "paired": {n: _pair_json(p) for n, p in cmp["paired"].items()},
            "markdown": str(out / "arms.md")}


def _write_episode_pngs(results, catalog, config, out: Path, per_agent: int) -> list[str]:
    from common.categories import goal_index
    from common.world.draw import save_scene_png
    from common.world.task.geodesic import goal_field

    written = []
    for agent, rs in results.items():
        for r in rs[:per_agent]:
            scene = catalog.load(catalog.find(r.scene))
            field = goal_field(scene, goal_index(r.goal), config.env.agent, config.env.task,
                               config.world.cache_dir / "geodesic")
            p = out / f"{agent}_{r.episode_id.replace(':', '_')}.png"
            save_scene_png(scene, p, trajectory=r.trajectory,
                           success_region=field.success_region,
                           title=f"{agent} on {r.source}/{r.scene}: find {r.goal} — success "
                                 f"{r.metrics['success']:.0f}, SPL {r.metrics['spl']:.2f}")
            written.append(str(p))
    return written
