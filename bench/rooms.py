"""Room segmentation benchmark (§3.2.1): speed per update and quality against ground truth.

* ``segment_ms[mode]``: :func:`common.ssag.segmentation.segment_rooms` per update on 480×480
  maps (the SemExp full map, 24 m at 5 cm), one core pinned, after warm-up (numba compiled).
  The timing maps are the fully explored free space of one sampled scene per source placed in
  the centre of a 480×480 grid, plus the ipa maps cropped to their 480×480 window holding most
  free space; ``median_ms`` is the median over all calls on all these maps, and each timing
  block runs ``--repeats`` times (``segment_ms_runs``: median/min/max of the per-run medians).
* ``graph_ms``: :func:`common.ssag.room_graph.build_room_graph` on the same scene maps with the
  adaptive labels and a semantic map whose obstacle / explored / semantic channels are the
  scene's obstacles, floor and object footprints (P_sem = 1). The co-occurrence matrix is the
  packaged ``common/ssag/data/cooccurrence.json`` when it exists, otherwise one estimated here
  from a few TRAINING-split scenes (``cooccurrence_source`` says which).
  ``segment_plus_graph_ms`` = the adaptive median + the graph median (goal ≤ 5 ms).
* ``scenes[source][mode]``: precision / recall on fully explored world scenes of ``--split``
  (default val): free space F = cells the agent's body may overlap (``~scene.obstacle_map``,
  i.e. walls, outdoors and blocking furniture removed), ground truth = ``scene.room_map`` on
  F (cells under furniture are in no room for either side).
  ``--scenes-per-source`` scenes per source, evenly spaced over the split's sorted list
  (deterministic).
* ``boundaries[source]``: the geometric ceiling, the share of the boundary length between true
  rooms of the sampled scenes that is wall, door (opening <= 1.2 m) or open
  (:mod:`bench.room_boundaries`).
* ``merges[source][mode]``: of the pairs of true rooms joined by a door opening / an open
  line, how many the mode merges (one segment holds most of both), and how many of the merged
  ones involve a room no wider than a doorway (``merged_narrow``: closets, toilet rooms,
  corridors; :func:`bench.room_boundaries.pair_merges`); ``rooms`` / ``narrow_rooms``: the true
  rooms and how many of them are that narrow.
* ``ipa[plain|furniture][mode]``: the maps of ``--ipa-dir`` (``NAME.png`` and
  ``NAME_furnitures.png`` against ``NAME_gt_segmentation.png``), per map and their mean.

Scores (:mod:`common.ssag.segmentation_scoring`, Bormann et al. 2016): ``precision`` = mean
over PREDICTED rooms of (largest overlap with one ground-truth room / predicted room area);
``recall`` = mean over GROUND-TRUTH rooms of (largest overlap with one predicted room / room
area); segments and rooms of ≤ 100 cells are ignored. Per source / variant, ``precision`` and
``recall`` are the means of these per-map values over the maps (each map counts once);
``*_pooled`` are the pixel-pooled (area-weighted) variants averaged the same way.

PNGs (``--out``, default ``out/bench_rooms``): per ipa map and per source (its first sampled
scene) one image with the ground truth and every mode side by side.
Timings on a shared machine are noisy; compare runs on the same machine.

``--online`` scores the segmentation along the agent's own episodes instead
(:mod:`bench.rooms_online`).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

from bench.room_boundaries import boundary_lengths, boundary_shares, merge_shares, pair_merges
from bench.room_panels import write_panel
from bench.rooms_online import add_online_arguments, run_online
from bench.timing import median_of_runs, pin_one_core, summary_ms, time_calls
from common.cli import add_scene_args, config_from_args, sources_from_args
from common.config import SegmentationConfig, SSAGConfig
from common.ssag.ipa_maps import default_ipa_dir, list_ipa_maps, load_ipa_map
from common.ssag.segmentation import segment_rooms
from common.ssag.segmentation_scoring import score_segmentation

MAP_SIZE = 480  #: cells per side of the online map (SemExp's 24 m at 5 cm)
MODES = ("paper", "iterative", "adaptive")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_args(p, default_split="val")
    p.add_argument("--ipa-dir", default=None,
                   help="folder of ipa-format maps (default ../shared/data/ipa_room_maps)")
    p.add_argument("--scenes-per-source", type=int, default=30)
    p.add_argument("--modes", default=",".join(MODES),
                   help="comma-separated modes, or variants MODE@field=value[@...]")
    p.add_argument("--calls", type=int, default=20, help="timed calls per map per run")
    p.add_argument("--repeats", type=int, default=3, help="timing runs")
    p.add_argument("--cooc-scenes", type=int, default=3,
                   help="train scenes per source for the co-occurrence estimate (if no file)")
    p.add_argument("--out", default="out/bench_rooms", help="folder for the PNGs")
    p.add_argument("--no-png", action="store_true")
    add_online_arguments(p)


def mode_config(base: SegmentationConfig, spec: str) -> SegmentationConfig:
    """``MODE`` or ``MODE@field=value@field=value`` (a variant of a mode, e.g.
    ``paper@door_width=1.2``) on top of ``base``; a bad mode, field or value exits naming it."""
    mode, *pairs = spec.split("@")
    if mode not in MODES:
        raise SystemExit(f"error: unknown mode {mode!r} in {spec!r}; choose from {list(MODES)}")
    data = {**base.model_dump(), "mode": mode}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq or key not in data:
            raise SystemExit(f"error: {spec!r}: {pair!r} is not FIELD=VALUE of "
                             f"perception.segmentation")
        data[key] = value
    try:
        return SegmentationConfig.model_validate(data)
    except ValueError as e:
        raise SystemExit(f"error: {spec!r}: {e}") from None


# ---- inputs --------------------------------------------------------------------------------


def _sample(refs: list, n: int) -> list:
    if n <= 0 or not refs:
        return []
    if n >= len(refs):
        return list(refs)
    idx = np.unique(np.linspace(0, len(refs) - 1, n).round().astype(int))
    return [refs[i] for i in idx]


def _scene_free_gt(scene, agent_height: float) -> tuple[np.ndarray, np.ndarray]:
    free = ~scene.obstacle_map(agent_height)
    gt = scene.room_map.astype(np.int32) + 1  # -1 (no room) -> 0
    gt[(gt < 0) | ~free] = 0  # rooms as far as they are free: segmentation labels free cells
    return free, gt


def _place(arr: np.ndarray, size: int = MAP_SIZE) -> np.ndarray:
    """``arr`` centred in a ``size``×``size`` zero grid (cropped centrally if larger)."""
    out = np.zeros((size, size), dtype=arr.dtype)
    h, w = arr.shape
    sr, sc = max((h - size) // 2, 0), max((w - size) // 2, 0)
    crop = arr[sr:sr + size, sc:sc + size]
    r0, c0 = (size - crop.shape[0]) // 2, (size - crop.shape[1]) // 2
    out[r0:r0 + crop.shape[0], c0:c0 + crop.shape[1]] = crop
    return out


def _densest_window(free: np.ndarray, size: int = MAP_SIZE) -> np.ndarray:
    """The ``size``×``size`` window of ``free`` (stride 40) holding the most free cells."""
    h, w = free.shape
    if h <= size and w <= size:
        return _place(free, size)
    best, arg = -1, (0, 0)
    for r in range(0, max(h - size, 0) + 1, 40):
        for c in range(0, max(w - size, 0) + 1, 40):
            n = int(free[r:r + size, c:c + size].sum())
            if n > best:
                best, arg = n, (r, c)
    return _place(free[arg[0]:arg[0] + size, arg[1]:arg[1] + size], size)


def _semantic_map(scene, agent_height: float) -> np.ndarray:
    from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE, semantic_channel
    from common.world.scene import object_footprint

    h, w = scene.shape
    sem = np.zeros((NUM_CHANNELS, h, w), dtype=np.float32)
    sem[OBSTACLE] = scene.obstacle_map(agent_height)
    sem[EXPLORED] = scene.floor
    for o in scene.objects:
        if o.category >= 0:
            sem[semantic_channel(o.category)][object_footprint(o, scene.shape,
                                                               scene.resolution)] = 1.0
    return np.stack([_place(c) for c in sem])


def _cooccurrence(cat, per_source: int) -> tuple[np.ndarray, str]:
    from common.ssag.cooccurrence import (
        DEFAULT_PATH,
        CooccurrenceError,
        estimate_cooccurrence,
        load_cooccurrence,
    )

    if DEFAULT_PATH.exists():
        try:
            return load_cooccurrence().matrix, f"file {DEFAULT_PATH.name}"
        except CooccurrenceError:
            pass
    refs = []
    for s in cat.sources:
        refs += _sample([r for r in cat.refs("train") if r.source == s], per_source)
    scenes, _ = cat.load_many(refs, workers=1, progress=False)
    cooc = estimate_cooccurrence(scenes, split="train")
    return cooc.matrix, f"estimated from {len(scenes)} train scenes"


# ---- scoring -------------------------------------------------------------------------------


def _mean_scores(scores: list) -> dict:
    if not scores:
        return {"maps": 0}
    return {
        "precision": round(float(np.mean([s.precision for s in scores])), 4),
        "recall": round(float(np.mean([s.recall for s in scores])), 4),
        "precision_pooled": round(float(np.mean([s.precision_pooled for s in scores])), 4),
        "recall_pooled": round(float(np.mean([s.recall_pooled for s in scores])), 4),
        "maps": len(scores),
        "segments": int(sum(s.n_segments for s in scores)),
        "gt_rooms": int(sum(s.n_gt_rooms for s in scores)),
    }


def _score_one(free: np.ndarray, gt: np.ndarray, res: float, cfg: SegmentationConfig):
    labels = segment_rooms(free, res, cfg)
    return score_segmentation(labels, gt), labels


# ---- run -----------------------------------------------------------------------------------


def _score_scenes(cat, args: argparse.Namespace, modes: tuple[str, ...],
                  configs: dict[str, SegmentationConfig], height: float
                  ) -> tuple[dict[str, dict], dict[str, dict], dict[str, dict], dict[str, tuple]]:
    """(a) World scenes by source: mean scores per mode, rejections, room boundary shares,
    merged room pairs per mode, and each source's first scored scene ``(scene, free, gt,
    labels per mode)``."""
    scene_scores: dict[str, dict] = {}
    boundaries: dict[str, dict] = {}
    merges: dict[str, dict] = {}
    first_scene: dict[str, tuple] = {}
    for src in cat.sources:
        refs = _sample([r for r in cat.refs(args.split) if r.source == src],
                       args.scenes_per_source)
        scenes, rejected = cat.load_many(refs, workers=1, progress=False)
        per_mode: dict[str, list] = {m: [] for m in modes}
        merged: dict[str, list] = {m: [] for m in modes}
        bounds = []
        for scene in scenes:
            bounds.append(boundary_lengths(scene.room_map, scene.walls, scene.resolution))
            free, gt = _scene_free_gt(scene, height)
            if not (gt > 0).any():
                continue
            labs = {}
            for m in modes:
                s, labs[m] = _score_one(free, gt, scene.resolution, configs[m])
                per_mode[m].append(s)
                merged[m].append(pair_merges(scene.room_map, free, labs[m], scene.resolution))
            if src not in first_scene:
                first_scene[src] = (scene, free, gt, labs)
        scene_scores[src] = {m: _mean_scores(v) for m, v in per_mode.items()}
        scene_scores[src]["rejected"] = len(rejected)
        boundaries[src] = boundary_shares(bounds)
        merges[src] = {m: merge_shares(v) for m, v in merged.items()}
    return scene_scores, boundaries, merges, first_scene


def _score_ipa(ipa_dir: Path, names: list[str], modes: tuple[str, ...],
               configs: dict[str, SegmentationConfig], out: Path, png: bool
               ) -> tuple[dict[str, dict], dict]:
    """(b) The ipa maps, plain and with furniture: mean and per-map scores per mode (and their
    PNG panels), and the maps read, by ``(name, furniture)``."""
    ipa: dict[str, dict] = {}
    ipa_maps = {}
    for variant, furniture in (("plain", False), ("furniture", True)):
        per_mode: dict[str, list] = {m: [] for m in modes}
        per_map: dict[str, dict] = {}
        for name in names:
            mp = load_ipa_map(ipa_dir, name, furniture)
            ipa_maps[(name, furniture)] = mp
            labs = {}
            per_map[name] = {}
            for m in modes:
                s, labs[m] = _score_one(mp.free, mp.gt_rooms, mp.resolution, configs[m])
                per_mode[m].append(s)
                per_map[name][m] = {"precision": round(s.precision, 4),
                                    "recall": round(s.recall, 4),
                                    "segments": s.n_segments, "gt_rooms": s.n_gt_rooms}
            if png:
                write_panel(out / f"ipa_{name}{'_furnitures' if furniture else ''}.png",
                            f"{name} {variant}", mp.obstacle,
                            [("ground truth", mp.gt_rooms)] + [(m, labs[m]) for m in modes])
        ipa[variant] = {m: _mean_scores(v) for m, v in per_mode.items()}
        ipa[variant]["per_map"] = per_map
    return ipa, ipa_maps


def _time_segmentation(timing_maps: list[tuple[str, np.ndarray]], modes: tuple[str, ...],
                       configs: dict[str, SegmentationConfig], args: argparse.Namespace
                       ) -> tuple[dict[str, dict], dict[str, dict]]:
    """ms per ``segment_rooms`` call per mode on the 480×480 timing maps (after a warm-up):
    the summary of all calls and the median of the per-run medians."""
    seg_ms: dict[str, dict] = {}
    seg_runs: dict[str, dict] = {}
    for m in modes:
        for _, f in timing_maps:  # warm-up: numba compile, caches
            segment_rooms(f, 0.05, configs[m])
        medians, samples = [], []
        for _ in range(args.repeats):
            run_samples = []
            for _, f in timing_maps:
                run_samples += time_calls(lambda f=f, c=configs[m]: segment_rooms(f, 0.05, c),
                                          args.calls)
            medians.append(1e3 * statistics.median(run_samples))
            samples += run_samples
        seg_ms[m] = summary_ms(samples)
        seg_runs[m] = median_of_runs(medians)
    return seg_ms, seg_runs


def _time_graph(cat, cfg: SSAGConfig, args: argparse.Namespace, first_scene: dict[str, tuple],
                configs: dict[str, SegmentationConfig], modes: tuple[str, ...], height: float,
                seg_ms: dict[str, dict]) -> dict:
    """ms per ``build_room_graph`` call on each source's first scene, segmented by the
    adaptive mode (else the last), and segmentation + graph together."""
    from common.ssag.room_graph import build_room_graph

    cooc, cooc_source = _cooccurrence(cat, args.cooc_scenes)
    graph_mode = "adaptive" if "adaptive" in configs else modes[-1]
    jobs = []
    for _, (scene, free, _gt, _labs) in first_scene.items():
        labels = segment_rooms(_place(free), scene.resolution, configs[graph_mode])
        jobs.append((_semantic_map(scene, height), labels, scene.resolution))
    gcfg = cfg.perception.graph
    for sem, lab, res in jobs:
        build_room_graph(sem, lab, cooc, gcfg, res)
    g_samples, g_medians = [], []
    for _ in range(args.repeats):
        rs = []
        for sem, lab, res in jobs:
            rs += time_calls(lambda s=sem, la=lab, r=res: build_room_graph(s, la, cooc, gcfg,
                                                                            r), args.calls)
        g_medians.append(1e3 * statistics.median(rs))
        g_samples += rs
    out: dict = {"graph_ms": summary_ms(g_samples), "graph_ms_runs": median_of_runs(g_medians),
                 "graph_labels_mode": graph_mode, "cooccurrence_source": cooc_source}
    out["segment_plus_graph_ms"] = round(
        seg_ms[graph_mode]["median_ms"] + out["graph_ms"]["median_ms"], 3)
    return out


def run(args: argparse.Namespace) -> dict:
    from common.world.catalog import SceneCatalog

    modes = tuple(m.strip() for m in args.modes.split(",") if m.strip())
    if not modes:
        raise SystemExit(f"error: --modes is empty; choose from {list(MODES)}")
    cfg = config_from_args(args)
    configs = {m: mode_config(cfg.perception.segmentation, m) for m in modes}
    if args.online:
        return run_online(args, cfg, configs)
    height = cfg.env.agent.height
    cat = SceneCatalog(cfg.world, cfg.env.agent, sources=sources_from_args(args))
    ipa_dir = Path(args.ipa_dir) if args.ipa_dir else default_ipa_dir()
    out = Path(args.out)
    core = pin_one_core()

    scene_scores, boundaries, merges, first_scene = _score_scenes(cat, args, modes, configs, height)
    names = list_ipa_maps(ipa_dir)
    ipa, ipa_maps = _score_ipa(ipa_dir, names, modes, configs, out, not args.no_png)
    if not args.no_png:
        for src, (scene, free, gt, labs) in first_scene.items():
            write_panel(out / f"scene_{src}.png", f"{src}/{scene.name}", ~free,
                        [("ground truth", gt)] + [(m, labs[m]) for m in modes])

    # timing on 480×480 maps
    timing_maps = [(f"{src}/{fs[0].name}", _place(fs[1])) for src, fs in first_scene.items()]
    timing_maps += [(f"ipa/{n}", _densest_window(ipa_maps[(n, False)].free)) for n in names]
    if not timing_maps:
        raise SystemExit("error: no scene or ipa map to time the segmentation on")
    seg_ms, seg_runs = _time_segmentation(timing_maps, modes, configs, args)
    result: dict = {
        "core": core,
        "map_size": f"{MAP_SIZE}x{MAP_SIZE}",
        "timing_maps": [n for n, _ in timing_maps],
        "segment_ms": seg_ms,
        "segment_ms_runs": seg_runs,
    }
    if first_scene:
        result.update(_time_graph(cat, cfg, args, first_scene, configs, modes, height, seg_ms))
    result["score_average"] = ("precision: mean over predicted rooms, recall: mean over "
                               "ground-truth rooms (Bormann et al.), then mean over maps")
    result["split"] = args.split
    result["scenes"] = scene_scores
    result["boundaries"] = boundaries
    result["merges"] = merges
    result["ipa_dir"] = str(ipa_dir)
    result["ipa"] = ipa
    if not args.no_png:
        result["png_dir"] = str(out)
    return result
