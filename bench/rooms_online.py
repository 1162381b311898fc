"""``bench rooms --online``: room segmentation scored along the agent's own episodes.

The ``--agent`` (default ``ssag``) plays ``--episodes`` episodes of ``--split`` (default val;
``--min-start-distance`` as ``bench nav``) with the configured segmentation driving it. At the
steps of ``--steps`` (default 25/50/100/200, the graph is rebuilt every 25) and at the episode's
end, the map the agent has built is segmented by every mode of ``--modes`` (the same map for
each mode: a paired comparison; the driving mode's result is the agent's own) and scored:

* ground truth = the scene's TRUE rooms sent into the map frame through the true start pose
  (:func:`common.reasoning.labels.true_room_labels`), restricted to the cells the segmentation
  labels (F plus enclosed unknown pockets, :func:`common.ssag.room_space.
  segmentation_free_space`) — the explored part of each room; every mode is scored on these
  cells only (a mode with ``furniture_is_free`` also labels furniture). A map with no true
  room of more than 100 cells on it is skipped at that step;
* ``precision`` / ``recall``: per-room means (Bormann et al.; as offline ``bench rooms``), then
  means over the (episode, step) maps; ``segments_per_room`` = segments / true rooms summed over
  the maps; ``maps`` = how many maps were scored (episodes still running at that step);
* ``type_accuracy``: the room graph of those rooms (footprints, §3.2.2) and each node's true
  type (:func:`common.reasoning.labels.node_truth`, nodes over no room left out): share of
  nodes whose argmax is right for the prior p^h (Eq. 6), the GAT alone (λ = 1) and the fusion
  of Eq. 8 (λ = ``reasoning.fusion_lambda``); ``nodes`` = labelled nodes.

* ``merges``: of the pairs of explored true rooms joined by an explored opening, how many the
  mode merges, by door / open, and how many merged ones involve a room no wider than a doorway
  (:func:`bench.room_boundaries.pair_merges`; a room's width is that of the whole true room).

``identity``: how stable the agent's own persistent room ids are under each true room across
its graph updates (:class:`IdentityStability`).

Everything is reported per source and over all sources (``all``), under ``online[step][mode]``
with step names ``"25"``, ..., ``"end"``. With pose noise on (the default) the map drifts from
the true rooms placed by the true start pose: that costs both precision and recall, for every
mode alike. The episode loop is :func:`common.agents.harness.run_episode`'s. PNGs: the end map
of the first ``--online-pngs`` episodes, true rooms and every mode side by side (``--out``).
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict

import numpy as np
from tqdm import tqdm

from common.agents.harness import EpisodeHooks, EpisodeRun
from common.config import SegmentationConfig, SSAGConfig


def add_online_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--online", action="store_true",
                   help="score the segmentation along the agent's episodes (module doc)")
    p.add_argument("--episodes", type=int, default=12, help="online: episodes to replay")
    p.add_argument("--agent", default="ssag", help="online: the agent that drives")
    p.add_argument("--steps", default="25,50,100,200", help="online: steps to score at")
    p.add_argument("--min-start-distance", type=float, default=0.0,
                   help="online: only episodes starting at least this far (m)")
    p.add_argument("--online-pngs", type=int, default=6,
                   help="online: episodes whose end map is drawn (true rooms, every mode)")


class _Scorer:
    """Scores every mode on one map of one episode and accumulates per (step, mode, source)."""

    def __init__(self, cfg: SSAGConfig, modes: dict[str, SegmentationConfig]) -> None:
        from common.reasoning import load_reasoner
        from common.ssag.cooccurrence import load_cooccurrence

        self.cfg = cfg
        self.modes = tuple(modes)
        self.seg = dict(modes)
        self.cooc = load_cooccurrence().matrix
        self.model = load_reasoner(cfg.reasoning.checkpoint)
        self.lam = float(cfg.reasoning.fusion_lambda)
        # acc[step][mode][source] -> lists / counters
        self.acc: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(
            lambda: {"p": [], "r": [], "segments": 0, "rooms": 0, "nodes": 0,
                     "prior": 0, "gat": 0, "fusion": 0, "merges": []})))

    def truth(self, grid: np.ndarray, scene, frame) -> np.ndarray:
        """The true room labels on the cells the segmentation sees (module docstring)."""
        from common.reasoning.labels import true_room_labels
        from common.ssag.room_space import segmentation_free_space

        pc = self.cfg.perception
        free = segmentation_free_space(grid, float(pc.mapping.resolution), pc.pocket_max_area)
        return true_room_labels(scene, frame, free).labels

    def score(self, step: str, source: str, grid: np.ndarray, scene, frame,
              png: str | None = None) -> None:
        import torch

        from bench.room_boundaries import pair_merges
        from common.reasoning.labels import node_truth, true_room_labels
        from common.ssag.room_graph import build_room_graph
        from common.ssag.room_space import room_footprints, segmentation_free_space
        from common.ssag.segmentation import segment_rooms
        from common.ssag.segmentation_scoring import MIN_SCORED_CELLS, score_segmentation

        pc = self.cfg.perception
        res = float(pc.mapping.resolution)
        free = segmentation_free_space(grid, res, pc.pocket_max_area)
        gt = true_room_labels(scene, frame, free, MIN_SCORED_CELLS + 1)
        if not len(gt.room_ids):
            return
        panels = [("true rooms (explored)", gt.labels)]
        whole = true_room_labels(scene, frame, np.ones_like(free)).labels - 1  # -1: no room
        for m in self.modes:
            seg = self.seg[m]
            f = (segmentation_free_space(grid, res, pc.pocket_max_area, True)
                 if seg.furniture_is_free else free)
            rooms = segment_rooms(f, res, seg)
            panels.append((m, rooms))
            # every mode is scored on the same cells (F): a mode that also labels furniture
            # is neither paid nor charged for it
            s = score_segmentation(np.where(free, rooms, 0), gt.labels)
            a = self.acc[step][m][source]
            a["p"].append(s.precision)
            a["r"].append(s.recall)
            a["segments"] += s.n_segments
            a["rooms"] += s.n_gt_rooms
            a["merges"].append(pair_merges(whole, free, np.where(free, rooms, 0), res))
            foot = room_footprints(rooms, grid, res, pc.footprint_reach)
            graph = build_room_graph(grid, foot, self.cooc, pc.graph, res)
            if not graph.num_nodes:
                continue
            t = node_truth(graph, grid, scene, frame)
            ok = t.label >= 0
            if not ok.any():
                continue
            with torch.no_grad():
                out = self.model.forward_data(graph.to_pyg()).probs.double().numpy()
            fused = self.lam * out + (1.0 - self.lam) * graph.prior.astype(np.float64)
            a["nodes"] += int(ok.sum())
            for name, p in (("prior", graph.prior), ("gat", out), ("fusion", fused)):
                a[name] += int((np.argmax(p, axis=1)[ok] == t.label[ok]).sum())
        if png:
            _png(png, f"{source}/{scene.name} step {step}", grid, panels)

    def summary(self) -> dict:
        out: dict = {}
        for step, by_mode in self.acc.items():
            out[step] = {}
            for m, by_src in by_mode.items():
                total = {"p": [], "r": [], "segments": 0, "rooms": 0, "nodes": 0, "prior": 0,
                         "gat": 0, "fusion": 0, "merges": []}
                rows = {}
                for src, a in sorted(by_src.items()):
                    rows[src] = _row(a)
                    for k, v in a.items():
                        total[k] = total[k] + v
                rows["all"] = _row(total)
                out[step][m] = rows
        return out


def _row(a: dict) -> dict:
    from bench.room_boundaries import merge_shares

    n = a["nodes"]
    return {
        "precision": round(float(np.mean(a["p"])), 4) if a["p"] else None,
        "recall": round(float(np.mean(a["r"])), 4) if a["r"] else None,
        "segments_per_room": round(a["segments"] / a["rooms"], 3) if a["rooms"] else None,
        "maps": len(a["p"]),
        "segments": a["segments"],
        "true_rooms": a["rooms"],
        "type_accuracy": {k: (round(a[k] / n, 4) if n else None)
                          for k in ("prior", "gat", "fusion")},
        "nodes": n,
        "merges": merge_shares(a["merges"]) if a["merges"] else None,
    }


def _png(path: str, title: str, grid: np.ndarray, panels: list) -> None:
    """The panels cropped to the explored part of the map (bench rooms' picture style)."""
    from pathlib import Path

    from bench.room_panels import write_panel
    from common.mapping.channels import EXPLORED, OBSTACLE

    seen = np.nonzero(grid[EXPLORED] > 0.5)
    if not len(seen[0]):
        return
    r0, r1 = max(seen[0].min() - 5, 0), seen[0].max() + 6
    c0, c1 = max(seen[1].min() - 5, 0), seen[1].max() + 6
    obstacle = grid[OBSTACLE, r0:r1, c0:c1] > 0.5
    write_panel(Path(path), title, obstacle, [(n, lab[r0:r1, c0:c1]) for n, lab in panels])


class IdentityStability:
    """How often the agent's persistent room ids (:class:`~common.ssag.room_tracking.
    RoomTracker`) change under a true room between consecutive graph updates.

    At every update, each true room of more than 100 explored cells is under the tracked id
    that covers most of it; a *switch* is an update at which that id differs from the one at
    the room's previous update (both non-zero). ``switch_rate`` = switches / (room, update)
    pairs that have a previous update, per source."""

    def __init__(self) -> None:
        self.last: dict[int, int] = {}
        self.pairs: dict[str, int] = defaultdict(int)
        self.switches: dict[str, int] = defaultdict(int)

    def new_episode(self) -> None:
        self.last = {}

    def update(self, source: str, rooms: np.ndarray, gt_labels: np.ndarray) -> None:
        both = (rooms > 0) & (gt_labels > 0)
        if not both.any():
            return
        g, r = gt_labels[both].astype(np.int64), rooms[both].astype(np.int64)
        pair, count = np.unique(g * (int(r.max()) + 1) + r, return_counts=True)
        best: dict[int, tuple[int, int]] = {}
        for p, c in zip(pair.tolist(), count.tolist(), strict=True):
            gi, ri = divmod(p, int(r.max()) + 1)
            if c > best.get(gi, (0, -1))[1]:
                best[gi] = (ri, c)
        for gi, (ri, c) in best.items():
            if c <= 100:
                continue
            if gi in self.last:
                self.pairs[source] += 1
                self.switches[source] += int(self.last[gi] != ri)
            self.last[gi] = ri

    def summary(self) -> dict:
        out = {}
        for src in sorted(self.pairs) + ["all"]:
            n = sum(self.pairs.values()) if src == "all" else self.pairs[src]
            k = sum(self.switches.values()) if src == "all" else self.switches[src]
            out[src] = {"switch_rate": round(k / n, 4) if n else None, "pairs": n,
                        "switches": k}
        return out


class _OnlineScoring(EpisodeHooks):
    """``bench rooms --online``'s part of the episode loop: the agent's map scored at the
    chosen steps and at the end, room identities followed at every graph update."""

    def __init__(self, scorer: _Scorer, steps: set[int], png: str | None,
                 ids: IdentityStability | None) -> None:
        self.scorer, self.steps, self.png, self.ids = scorer, steps, png, ids
        self.done: set[int] = set()
        self.updates = -1

    def begin(self, run: EpisodeRun) -> None:
        from common.mapping.frames import map_from_world
        from common.world.sim.noise import Pose

        per = run.agent.perception
        self.frame = map_from_world(Pose(*run.info["pose"]), per.map.size, per.map.resolution)
        super().begin(run)
        if self.ids is not None:
            self.ids.new_episode()

    def act(self, run: EpisodeRun):
        action = super().act(run)
        per, source, scene = run.agent.perception, run.episode.source, run.env.scene
        k = per.steps
        if self.ids is not None and per.graph_updates != self.updates:
            self.updates = per.graph_updates
            self.ids.update(source, per.rooms, self.scorer.truth(per.map.grid, scene, self.frame))
        if k in self.steps and k not in self.done:
            self.done.add(k)
            self.scorer.score(str(k), source, per.map.grid, scene, self.frame)
        return action

    def end(self, run: EpisodeRun) -> None:
        per = run.agent.perception
        per.map.observe(run.obs)  # the last frame, as the next act would
        self.scorer.score("end", run.episode.source, per.map.grid, run.env.scene, self.frame,
                          self.png)


def _play(env, agent, episode, scorer: _Scorer, steps: set[int], png: str | None = None,
          ids: IdentityStability | None = None) -> dict:
    """One episode through the benchmark's episode loop, scoring the map at ``steps`` and the
    end."""
    run = EpisodeRun(env, agent, episode, keep_trajectory=False,
                     hooks=_OnlineScoring(scorer, steps, png, ids))
    while not run.step():
        pass
    return {k: float(v) for k, v in run.info["metrics"].items()}


def run_online(args: argparse.Namespace, cfg: SSAGConfig,
               modes: dict[str, SegmentationConfig]) -> dict:
    from common.agents.harness import benchmark_episodes
    from common.agents.registry import make_agent
    from common.cli import sources_from_args
    from common.world.catalog import SceneCatalog
    from common.world.sim.env import ObjectNavEnv

    try:
        steps = {int(s) for s in args.steps.split(",") if s.strip()}
    except ValueError:
        raise SystemExit(f"error: --steps must be comma-separated integers, got {args.steps!r}"
                         ) from None
    if args.episodes < 1 or any(s < 1 for s in steps):
        raise SystemExit("error: --episodes and every --steps value must be >= 1")
    cat = SceneCatalog(cfg.world, cfg.env.agent, sources=sources_from_args(args))
    episodes = benchmark_episodes(cat, cfg, args.split, args.episodes,
                                  min_start_distance=args.min_start_distance)
    scorer = _Scorer(cfg, modes)
    ids = IdentityStability()
    metrics = []
    for k, ep in enumerate(tqdm(episodes, desc="online episodes", unit="ep")):
        scene = cat.load(cat.find(ep.scene))
        env = ObjectNavEnv(cfg, scenes=[scene], episodes=[ep])
        agent = make_agent(args.agent, cfg, seed=ep.seed)
        png = (f"{args.out}/online_{k:03d}_{ep.source}.png"
               if not args.no_png and k < args.online_pngs else None)
        metrics.append(_play(env, agent, ep, scorer, steps, png, ids))
    spl = [m["spl"] for m in metrics]
    return {
        "agent": args.agent,
        "driving_mode": cfg.perception.segmentation.mode,
        "modes": list(modes),
        "split": args.split,
        "episodes": len(episodes),
        "episodes_per_source": {s: sum(e.source == s for e in episodes) for s in cat.sources},
        "steps": sorted(steps) + ["end"],
        "agent_sr": round(float(np.mean([m["success"] for m in metrics])), 4),
        "agent_spl": round(float(np.mean(spl)), 4) if spl and all(map(math.isfinite, spl))
        else None,
        "online": scorer.summary(),
        "identity": ids.summary(),
    }
