"""Agent speed: milliseconds per env step of a full agent, and its parts, on one core.

``agent_step_ms``: per episode, (time in ``env.step`` — rendering, noise, detector — plus time
in ``agent.act`` — map update, rooms + graph + room reasoning at the graph interval, goal
selection, planner) / steps, median over ``--episodes`` episodes of the val split. Parts, each
the median per call and amortised per env step: ``env_step_ms``, ``map_ms`` (map update on a
step without a graph rebuild), ``graph_update_ms`` (map update + segmentation + tracking + room
graph on a rebuild step; amortised = ÷ graph_interval), ``goal_ms`` (detection, and goal
selection incl. GAT + PoE when due), ``plan_ms``. Must be ≤ 40 ms (25 Hz); goal ≤ 10 ms.

``agent_step_cpu_ms``: the same per-episode median in process CPU time (``time.process_time``
over the whole episode loop, harness included) instead of wall time: on a machine shared with
other work, wall time also counts the time the pinned core spent on other processes, CPU time
does not (caches are still shared), so A/B comparisons under load use this figure.
"""

from __future__ import annotations

import argparse
import statistics
import time

from bench.timing import pin_one_core
from common.cli import add_scene_args, catalog_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_args(p, default_split="val")
    p.add_argument("--agent", default="ssag")
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> dict:
    from common.agents.harness import EpisodeRun, benchmark_episodes
    from common.agents.registry import make_agent
    from common.world.sim.env import ObjectNavEnv

    cfg, cat = catalog_from_args(args)
    episodes = benchmark_episodes(cat, cfg, args.split, args.episodes, seed=args.seed)
    core = pin_one_core()
    agent = make_agent(args.agent, cfg, seed=args.seed)
    per_episode, env_ms, cpu_ms, steps_total = [], [], [], 0
    for ep in episodes:
        scene = cat.load(cat.find(ep.scene))
        env = ObjectNavEnv(cfg, scenes=[scene], episodes=[ep])
        timings: dict[str, list[float]] = {}
        run = EpisodeRun(env, agent, ep, keep_trajectory=False, timings=timings)
        cpu0 = time.process_time()
        while not run.step():
            pass
        cpu_ms.append(1e3 * (time.process_time() - cpu0) / run.steps)
        steps_total += run.steps
        env_ms += timings["env"]
        per_episode.append((sum(timings["env"]) + sum(timings["act"])) / run.steps)
    stats = agent.stats() if hasattr(agent, "stats") else {}
    interval = cfg.perception.graph_interval
    parts = {
        "env_step_ms": round(statistics.median(env_ms), 3),
        "map_ms": round(stats.get("map_ms", float("nan")), 3),
        "graph_update_ms": round(stats.get("graph_ms", float("nan")), 3),
        "graph_update_ms_amortised": round(stats.get("graph_ms", float("nan")) / interval, 3),
        "goal_ms": round(stats.get("goal_ms", float("nan")), 3),
        "plan_ms": round(stats.get("plan_ms", float("nan")), 3),
    }
    return {"core": core, "agent": args.agent, "episodes": len(episodes), "steps": steps_total,
            "agent_step_ms": round(statistics.median(per_episode), 3),
            "agent_step_ms_per_episode": [round(v, 2) for v in per_episode],
            "agent_step_cpu_ms": round(statistics.median(cpu_ms), 3),
            "graph_interval": interval, "segmentation_mode": cfg.perception.segmentation.mode,
            "parts": parts}
