"""Navigation benchmark: agents on held-out episodes (paper Tables 2–6).

``python -m bench nav --agents frontier,ssag-prior,ssag --split val --episodes N --json``

Every agent plays the same deterministic episode set (:func:`~common.agents.harness.
benchmark_episodes`: one episode per scene, scenes round-robin over the sources) in
``--workers`` spawn processes. Reported per agent: SR, SPL, DTS with 95 % percentile-bootstrap
intervals (:func:`common.world.metrics.aggregate`), the same per goal category (Table 6 form)
and per source, wrong stops (STOP called outside the success region), and the number of
episodes. Written to ``--out``: ``nav.md`` (Markdown tables), ``nav.json`` (all per-episode
results) and PNGs of the first ``--pngs`` episodes per agent: the top-down scene with the
trajectory and the success region, and the agent's final semantic map, room segmentation and
room graph with the room types it inferred (paper Fig. 1/5). Default noise: pose and detector
noise on (the config's default presets).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from common.cli import add_scene_args, catalog_from_args, sources_from_args
from common.world.metrics import aggregate

METRICS = ("success", "spl", "dts")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_args(p, default_split="val")
    p.add_argument("--agents", default="frontier,ssag-prior,ssag",
                   help="comma-separated: random, frontier, ssag-prior, ssag, oracle-rooms, "
                        "oracle-path")
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--min-start-distance", type=float, default=0.0,
                   help="m; only episodes starting at least this far from the goal")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--out", default="out/bench_nav")
    p.add_argument("--pngs", type=int, default=3, help="episode PNGs per agent")


def _table(rows: list[tuple[str, dict]], key_name: str) -> list[str]:
    lines = [f"| {key_name} | n | SR | SPL | DTS (m) |", "|---|---|---|---|---|"]
    for key, agg in rows:
        cells = []
        for m in METRICS:
            a = agg[m]
            cells.append(f"{a['mean']:.3f} [{a['ci_low']:.3f}, {a['ci_high']:.3f}]")
        lines.append(f"| {key} | {int(agg['success']['n'])} | " + " | ".join(cells) + " |")
    return lines


def summarise(results) -> dict:
    """Per agent: overall, per goal category and per source aggregates, wrong stops."""
    out = {}
    for agent, rs in results.items():
        ms = [{m: r.metrics[m] for m in METRICS} for r in rs]
        by_goal, by_source = {}, {}
        for r, m in zip(rs, ms, strict=True):
            by_goal.setdefault(r.goal, []).append(m)
            by_source.setdefault(r.source, []).append(m)
        wrong = sum(1 for r in rs if r.stopped and r.metrics["success"] < 0.5)
        out[agent] = {
            "episodes": len(rs),
            "overall": aggregate(ms),
            "per_goal": {g: aggregate(v) for g, v in sorted(by_goal.items())},
            "per_source": {s: aggregate(v) for s, v in sorted(by_source.items())},
            "wrong_stops": wrong,
            "mean_collisions": sum(r.collisions for r in rs) / max(len(rs), 1),
            "mean_wall_s": sum(r.wall_s for r in rs) / max(len(rs), 1),
        }
    return out


def write_markdown(summary: dict, path: Path, header: str) -> None:
    lines = [f"# Navigation benchmark\n\n{header}\n", "## Overall\n"]
    lines += _table([(a, s["overall"]) for a, s in summary.items()], "agent")
    lines.append("\nWrong stops (STOP outside the success region): " + ", ".join(
        f"{a} {s['wrong_stops']}/{s['episodes']}" for a, s in summary.items()))
    for agent, s in summary.items():
        lines += [f"\n## {agent}: per goal category\n"]
        lines += _table(list(s["per_goal"].items()), "goal")
        lines += [f"\n## {agent}: per source\n"]
        lines += _table(list(s["per_source"].items()), "source")
    path.write_text("\n".join(lines) + "\n")


def write_pngs(results, catalog, config, out: Path, per_agent: int) -> list[str]:
    from common.categories import goal_index
    from common.world.draw import save_scene_png
    from common.world.geodesic import goal_field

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


def run(args: argparse.Namespace) -> dict:
    from common.agents.harness import benchmark_episodes, run_many
    from common.agents.registry import AGENTS

    cfg, cat = catalog_from_args(args)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    unknown = [a for a in agents if a not in AGENTS]
    if unknown:
        raise SystemExit(f"error: unknown agent(s) {unknown}; choose from {sorted(AGENTS)}")
    if args.episodes < 1:
        raise SystemExit(f"error: --episodes must be >= 1, got {args.episodes}")
    episodes = benchmark_episodes(cat, cfg, args.split, args.episodes, seed=args.seed,
                                  min_start_distance=args.min_start_distance)
    if not episodes:
        raise SystemExit(f"error: no valid episodes in split {args.split!r} for sources "
                         f"{list(sources_from_args(args))} (min start distance "
                         f"{args.min_start_distance:g} m)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = run_many(agents, cfg, episodes, sources_from_args(args), workers=args.workers,
                       png_dir=str(out), pngs_per_agent=args.pngs)
    summary = summarise(results)
    header = (f"split `{args.split}`, {len(episodes)} episodes (start ≥ "
              f"{args.min_start_distance:g} m), seed {args.seed}, noise "
              f"`{cfg.env.noise.preset}`, detector `{cfg.env.detector.preset}`")
    write_markdown(summary, out / "nav.md", header)
    (out / "nav.json").write_text(json.dumps({
        "summary": summary,
        "episodes": {a: [json.loads(r.to_json()) for r in rs] for a, rs in results.items()},
    }))
    pngs = write_pngs(results, cat, cfg, out, args.pngs)
    compact = {a: {m: round(s["overall"][m]["mean"], 4) for m in METRICS}
               | {f"{m}_ci": [round(s["overall"][m]["ci_low"], 4),
                              round(s["overall"][m]["ci_high"], 4)] for m in METRICS}
               | {"episodes": s["episodes"], "wrong_stops": s["wrong_stops"],
                  "per_goal_success": {g: round(v["success"]["mean"], 3)
                                       for g, v in s["per_goal"].items()}}
               for a, s in summary.items()}
    return {"split": args.split, "episodes": len(episodes), "agents": compact,
            "markdown": str(out / "nav.md"), "json_file": str(out / "nav.json"), "pngs": pngs}
