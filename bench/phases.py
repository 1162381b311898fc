"""``bench phases``: where in an episode room reasoning can act at all (issue 9's "why").

Room reasoning (the graph, its room types, the semantic heatmap of Eq. 12) can change the
agent's choice only while it searches for a goal it has not seen yet AND knows part of a room
that holds the goal; before that no explored room is a goal room, after it the agent plans to
the goal blob and no long-term goal is chosen. So every step of every episode falls in one
PHASE, from the world's truth on the agent's own map:

* ``room-unknown``: no goal room (a true room holding a goal-class instance) has
  ``segmentation.min_room_area`` m² explored on the agent's map (the node threshold of
  ``oracle-graph``): a perfect graph has no goal-room node;
* ``room-known``: some goal room has, but the agent has not seen the goal yet (its first
  accepted goal blob, ``goal_seen_at``): the only phase in which a perfect graph can point at
  the goal's room;
* ``goal-seen``: from the agent's first accepted goal blob to the end (approach, look before
  STOP, and the search again after a rejected false blob).

Per agent (``--agents``, same episodes for all: paired), ``bench phases`` reports the mean steps
in each phase over episodes, the share of the search (the first two phases) that is
``room-known``, the share of episodes whose start lies in a goal room, the steps from the goal
room being known to the goal being seen, and SR/SPL. Per source too. If ``room-known`` is a
small part of the search for every agent, even a perfect room graph has little to act on: the
lever is then what lies beyond the explored map (the policy's job, §3.4), not room types.

For the PoE agents it also reads every new long-term-goal selection (:func:`selection_facts`,
per phase): whether the agent's reachable frontier was empty (the agent walled in by its map,
or all of it explored or retired; ``no_frontier_share_of_search`` is the share of search steps
that chase a goal chosen so; at the end, ``retired_unexplored_ratio`` says how far retired
disks have flooded unknown space, and ``retired_flood_share`` in how many episodes past the
explored area itself), whether any of it lay in a goal room, whether the chosen
block does, and whether the block changes when the semantic expert of Eq. (12) is left out of
Eq. (11) (the same pooled experts, the argmax of the rest): how often the room graph changes a
choice at all, and whether it sends the agent into the goal room when it could.

The map drifts with pose noise while the true rooms are placed by the true start pose (as for
``oracle-graph``): goal-room cells are counted where the TRUE rooms land on the agent's map.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from common.cli import add_scene_args, config_from_args, sources_from_args

PHASES = ("room-unknown", "room-known", "goal-seen")
#: what :func:`selection_facts` counts, per phase, over an episode's selections
SELECTION_FACTS = ("selections", "no_frontier", "goal_room_frontier", "chose_goal_room",
                   "semantic_changed", "nosem_goal_room", "chose_given_frontier",
                   "nosem_given_frontier")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_args(p, default_split="val")
    p.add_argument("--agents", default="frontier,ssag-prior,ssag,oracle-graph")
    p.add_argument("--episodes-file", default="bench/episodes/val_std.json")
    p.add_argument("--episodes", type=int, default=60, help="N episodes of the file")
    p.add_argument("--skip", type=int, default=0, help="start after the first K (a second run)")
    p.add_argument("--min-start-distance", type=float, default=0.0,
                   help="m: only episodes of the file starting at least this far")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="out/bench_phases",
                   help="folder of phases.jsonl: one line per (agent, episode)")


@dataclass
class EpisodePhases:
    """Steps per phase of one episode, and what happened at the phase changes."""

    agent: str
    source: str
    episode_id: str = ""
    steps: dict[str, int] = field(default_factory=lambda: dict.fromkeys(PHASES, 0))
    start_in_goal_room: bool = False
    known_at: int | None = None  # first step of room-known (or of goal-seen if it came first)
    seen_at: int | None = None
    success: float = 0.0
    spl: float = 0.0
    #: phase → counts of :data:`SELECTION_FACTS` over the PoE selections made in it
    selections: dict[str, dict[str, int]] = field(default_factory=dict)
    #: phase → steps driven by a PoE selection made with no reachable frontier
    no_frontier_steps: dict[str, int] = field(default_factory=dict)
    #: at the end: the agent's retired cells that the map has not explored, per explored cell
    #: (``goals.retired_are_explored``: how far retired disks have flooded unknown space)
    retired_unexplored_ratio: float = 0.0


def goal_room_mask(scene, goal: int, frame) -> np.ndarray:
    """bool (S, S): map cells whose centre lies in a true room holding a goal-class object."""
    from common.reasoning.labels import true_room_labels

    rooms = {o.room for o in scene.objects if o.category == goal and o.room >= 0}
    every = np.ones((frame.map_size, frame.map_size), dtype=bool)
    labels = true_room_labels(scene, frame, every).labels
    return np.isin(labels, [r + 1 for r in rooms]) if rooms else np.zeros_like(every)


def selection_facts(sel, mask: np.ndarray, agent_cell: tuple[int, int], eps: float,
                    cell_of) -> dict[str, int]:
    """One PoE selection (:class:`~common.goals.poe.GoalSelection` with a chosen block) read
    against the goal-room ``mask``: counts (0/1) of :data:`SELECTION_FACTS` (module doc).
    ``cell_of(block)``: the goal cell rule 6 of :func:`~common.goals.poe.poe_goal` takes in
    ``block`` (``None`` when it has none), for the block chosen without the semantic expert."""
    from common.goals.poe import argmax_block_without

    frontier = sel.frontier if sel.frontier is not None else np.zeros_like(mask)
    nosem = argmax_block_without(sel, "semantic", eps, agent_cell)
    chose = sel.goal_cell is not None and bool(mask[sel.goal_cell])
    other_cell = None if nosem is None else (sel.goal_cell if nosem == sel.block
                                              else cell_of(nosem))
    other = other_cell is not None and bool(mask[other_cell])
    goal_frontier = bool((frontier & mask).any())
    return {"selections": 1, "no_frontier": int(not frontier.any()),
            "goal_room_frontier": int(goal_frontier), "chose_goal_room": int(chose),
            "semantic_changed": int(nosem != sel.block), "nosem_goal_room": int(other),
            "chose_given_frontier": int(goal_frontier and chose),
            "nosem_given_frontier": int(goal_frontier and other)}


def _rule6_cell(agent, sel, block: tuple[int, int]) -> tuple[int, int] | None:
    """The goal cell the agent's PoE would take in ``block`` of ``sel`` (rule 6)."""
    from common.policy.actions import block_goal_cell

    m = agent.perception.map
    g = sel.distribution.shape[0]
    cell, _ = block_goal_cell(m.grid, sel, block[0] * g + block[1], m.pose, m.resolution,
                              agent.config.goals, agent._retired_explored(),
                              agent.planner.visited)
    return cell


def play(env, agent, episode, min_cells: int) -> EpisodePhases:
    """One episode through the harness's loop, classifying every step (module docstring)."""
    from common.agents.harness import EpisodeRun
    from common.mapping.channels import EXPLORED
    from common.mapping.frames import map_from_world
    from common.world.sim.noise import Pose

    run = EpisodeRun(env, agent, episode, keep_trajectory=False)
    m = agent.perception.map
    frame = map_from_world(Pose(*run.info["pose"]), m.size, m.resolution)
    mask = goal_room_mask(env.scene, episode.goal, frame)
    out = EpisodePhases(agent.name, episode.source, episode.episode_id,
                        start_in_goal_room=bool(mask[m.agent_cell]))
    eps = agent.config.goals.eps
    last = None
    while True:
        done = run.step()
        k = run.steps
        seen = agent.goal_seen_at is not None
        if seen:
            phase = "goal-seen"
            out.seen_at = agent.goal_seen_at if out.seen_at is None else out.seen_at
        elif np.count_nonzero(mask & (m.grid[EXPLORED] > 0.5)) >= min_cells:
            phase = "room-known"
        else:
            phase = "room-unknown"
        if phase != "room-unknown" and out.known_at is None:
            out.known_at = k
        out.steps[phase] += 1
        sel = getattr(agent, "selection", None)
        if sel is not None and sel is not last and sel.block is not None:
            counts = out.selections.setdefault(phase, dict.fromkeys(SELECTION_FACTS, 0))
            # the map's pose is still the one the selection was made from: the agent integrates
            # the step's observation at its next act
            facts = selection_facts(sel, mask, m.agent_cell, eps,
                                    lambda b, s=sel: _rule6_cell(agent, s, b))
            for key, v in facts.items():
                counts[key] += v
        last = sel
        if sel is not None and phase != "goal-seen" and agent.searching \
                and (sel.frontier is None or not sel.frontier.any()):
            out.no_frontier_steps[phase] = out.no_frontier_steps.get(phase, 0) + 1
        if done:
            break
    metrics = run.info["metrics"]
    out.success, out.spl = float(metrics["success"]), float(metrics["spl"])
    retired = getattr(agent, "retired", None)
    if retired is not None:
        explored = m.grid[EXPLORED] > 0.5
        out.retired_unexplored_ratio = round(float((retired & ~explored).sum())
                                             / max(int(explored.sum()), 1), 4)
    return out


def _mean(v) -> float | None:
    v = [x for x in v if x is not None]
    return round(float(np.mean(v)), 3) if v else None


def summarise(rows: list[EpisodePhases]) -> dict:
    """Mean steps per phase, the room-known share of the search, and the phase changes."""
    steps = {p: _mean([r.steps[p] for r in rows]) for p in PHASES}
    search = sum(r.steps["room-unknown"] + r.steps["room-known"] for r in rows)
    known = sum(r.steps["room-known"] for r in rows)
    lead = [r.seen_at - r.known_at for r in rows
            if r.seen_at is not None and r.known_at is not None]
    return {
        "episodes": len(rows),
        "sr": _mean([r.success for r in rows]),
        "spl": _mean([r.spl for r in rows]),
        "steps": steps,
        "room_known_share_of_search": round(known / search, 3) if search else None,
        "start_in_goal_room": _mean([float(r.start_in_goal_room) for r in rows]),
        "room_known_before_seen": _mean([float(r.known_at is not None and (
            r.seen_at is None or r.known_at < r.seen_at)) for r in rows]),
        "known_to_seen_steps_median": float(np.median(lead)) if lead else None,
        "known_to_seen_steps_mean": _mean(lead),
        "selections": {p: _selection_shares(rows, p) for p in PHASES[:2]},
        "no_frontier_share_of_search": round(sum(
            sum(r.no_frontier_steps.values()) for r in rows) / search, 3) if search else None,
        "retired_unexplored_ratio_median": _median([r.retired_unexplored_ratio for r in rows]),
        "retired_flood_share": _mean([float(r.retired_unexplored_ratio > 1) for r in rows]),
    }


def _median(v) -> float | None:
    return round(float(np.median(v)), 3) if v else None


def _selection_shares(rows: list[EpisodePhases], phase: str) -> dict:
    """The PoE selections of ``phase`` over ``rows``: their count per episode and the share of
    each fact (``chose`` / ``nosem_given_frontier`` among those with a goal-room frontier)."""
    tot = dict.fromkeys(SELECTION_FACTS, 0)
    for r in rows:
        for k, v in r.selections.get(phase, {}).items():
            tot[k] += v
    n, nf = tot["selections"], tot["goal_room_frontier"]
    out = {"per_episode": round(n / len(rows), 2) if rows else None}
    for k in ("no_frontier", "goal_room_frontier", "chose_goal_room", "semantic_changed",
              "nosem_goal_room"):
        out[k] = round(tot[k] / n, 3) if n else None
    for k in ("chose_given_frontier", "nosem_given_frontier"):
        out[k] = round(tot[k] / nf, 3) if nf else None
    return out


def _job(job) -> EpisodePhases:
    from common.agents.harness import _worker_scene
    from common.agents.registry import make_agent
    from common.config import SSAGConfig
    from common.world.sim.env import ObjectNavEnv

    cfg_json, sources, ep, name, min_cells = job
    cfg = SSAGConfig.model_validate_json(cfg_json)
    env = ObjectNavEnv(cfg, scenes=[_worker_scene(cfg, sources, ep.scene)], episodes=[ep])
    return play(env, make_agent(name, cfg, seed=ep.seed), ep, min_cells)


def paired_phase_steps(base: list[EpisodePhases], other: list[EpisodePhases]) -> dict:
    """Per phase, ``other − base`` mean steps on their common episodes with the 95 % paired
    bootstrap interval (:func:`common.agents.summary.paired_difference`)."""
    from common.agents.summary import paired_difference

    b = {r.episode_id: r for r in base}
    pairs = [(b[r.episode_id], r) for r in other if r.episode_id in b]
    out = {}
    for phase in PHASES:
        d = paired_difference([o.steps[phase] for _, o in pairs],
                              [x.steps[phase] for x, _ in pairs])
        out[phase] = {"diff": round(d["diff"], 2), "ci": [round(d["ci_low"], 2),
                                                          round(d["ci_high"], 2)]}
    out["episodes"] = len(pairs)
    return out


def run(args: argparse.Namespace) -> dict:
    from bench.episode_args import agent_names, file_episodes
    from common.agents.harness import _init_worker

    cfg = config_from_args(args)
    episodes = file_episodes(args.episodes_file)
    episodes = [e for e in episodes if e.start_distance >= args.min_start_distance]
    if args.skip < 0 or args.episodes < 1:
        raise SystemExit("error: --skip must be >= 0 and --episodes >= 1")
    episodes = episodes[args.skip: args.skip + args.episodes]
    if not episodes:
        raise SystemExit("error: no episodes (check --episodes-file and --min-start-distance)")
    agents = agent_names(args.agents)
    res = cfg.perception.mapping.resolution
    min_cells = int(math.ceil(cfg.perception.segmentation.min_room_area / (res * res) - 1e-9))
    jobs = [(cfg.model_dump_json(), list(sources_from_args(args)), ep, name, min_cells)
            for ep in episodes for name in agents]
    rows: dict[str, list[EpisodePhases]] = defaultdict(list)
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(max(1, args.workers), initializer=_init_worker, initargs=(1,)) as pool:
        for r in tqdm(pool.imap(_job, jobs), total=len(jobs), desc="phases", unit="ep"):
            rows[r.agent].append(r)
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "phases.jsonl", "w", encoding="utf-8") as f:
        for rs in rows.values():
            f.writelines(json.dumps(asdict(r)) + "\n" for r in rs)
    out: dict = {"episodes_file": args.episodes_file, "rows": str(folder / "phases.jsonl"),
                 "episodes": len(episodes), "min_start_distance": args.min_start_distance,
                 "agents": {}}
    for name, rs in rows.items():
        per_source = {s: summarise([r for r in rs if r.source == s])
                      for s in sorted({r.source for r in rs})}
        out["agents"][name] = {"all": summarise(rs), "by_source": per_source}
    out["paired_vs"] = agents[0]
    out["paired"] = {name: paired_phase_steps(rows[agents[0]], rows[name]) for name in agents[1:]}
    for name, a in out["agents"].items():
        s = a["all"]
        print(f"{name:14s} SR {s['sr']} SPL {s['spl']}  steps {s['steps']}  room-known share "
              f"of search {s['room_known_share_of_search']}  start in goal room "
              f"{s['start_in_goal_room']}  known→seen median {s['known_to_seen_steps_median']}"
              f"  search steps without a reachable frontier {s['no_frontier_share_of_search']}"
              f"  retired-unexplored / explored at the end: median "
              f"{s['retired_unexplored_ratio_median']}, > 1 in {s['retired_flood_share']}")
        for phase, sh in s["selections"].items():
            if sh["per_episode"]:
                print(f"{'':14s} {phase} selections: " + ", ".join(f"{k} {v}"
                                                                  for k, v in sh.items()))
    for name, d in out["paired"].items():
        print(f"{name} − {agents[0]} steps: " + ", ".join(
            f"{p} {d[p]['diff']:+.1f} [{d[p]['ci'][0]:+.1f}, {d[p]['ci'][1]:+.1f}]"
            for p in PHASES))
    return out
