"""World benchmark: rendering and environment speed on one core, and scenes loaded per source.

* ``render_fps``: 640×480 RGB + depth + semantic frames per second (1 / median frame time)
  at random navigable poses of val scenes of every source, after warm-up;
* ``render_fps_no_rgb``: the same without RGB shading (depth + semantic only);
* ``step_fps``: ``env.step`` with the default actuation/pose noise and the simulated detector;
* ``reset_ms``: median ``env.reset`` with warm caches (and the first, cold one);
* ``scenes_loaded`` / ``scenes_rejected``: per source for ``--split`` (``all`` by default), via
  the scene cache (the first run builds it, which takes minutes for 1,000 plans).

Each timing block runs ``--repeats`` times; the figures are medians over the runs (min/max
beside them).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from bench.timing import median_of_runs, pin_one_core, summary_ms, time_calls
from common.cli import add_scene_args, config_from_args, sources_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_args(p, default_split="all")
    p.add_argument("--frames", type=int, default=300, help="renders per timing run")
    p.add_argument("--steps", type=int, default=300, help="env steps per timing run")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--scenes-per-source", type=int, default=2)
    p.add_argument("--skip-stats", action="store_true", help="do not count scenes per source")
    p.add_argument("--workers", type=int, default=None, help="processes building the cache")


def _bench_scenes(cat, per_source: int):
    scenes = []
    for src in cat.sources:
        refs = [r for r in cat.refs("val") if r.source == src][: per_source * 3]
        got, _ = cat.load_many(refs, workers=1, progress=False)
        scenes += got[:per_source]
    if not scenes:
        raise SystemExit("error: no val scenes could be loaded for the benchmark")
    return scenes


def _random_poses(scene, agent, n: int, rng: np.random.Generator) -> list[tuple]:
    nav = scene.navigable_map(agent.radius, agent.height)
    cells = np.argwhere(nav)
    pick = cells[rng.integers(len(cells), size=n)]
    return [((c + 0.5) * scene.resolution, (r + 0.5) * scene.resolution,
             float(rng.uniform(-math.pi, math.pi))) for r, c in pick]


def run(args: argparse.Namespace) -> dict:
    from common.world.catalog import SceneCatalog
    from common.world.sim.env import ObjectNavEnv
    from common.world.sim.render import Renderer

    cfg = config_from_args(args)
    cat = SceneCatalog(cfg.world, cfg.env.agent, sources=sources_from_args(args))
    stats = None
    if not args.skip_stats:  # before pinning: building the cache uses every core
        stats = cat.stats(args.split, workers=args.workers, progress=not args.json)
    core = pin_one_core()
    scenes = _bench_scenes(cat, args.scenes_per_source)
    rng = np.random.default_rng(0)
    sensor = cfg.env.sensor

    renderers = [Renderer(s, sensor) for s in scenes]
    poses = [_random_poses(s, cfg.env.agent, args.frames, rng) for s in scenes]
    for r, ps in zip(renderers, poses, strict=True):  # warm-up (numba compile)
        for x, y, yaw in ps[:5]:
            r.render(x, y, yaw)

    def render_run(rgb: bool) -> tuple[float, dict]:
        samples = []
        for r, ps in zip(renderers, poses, strict=True):
            per = args.frames // len(renderers)
            it = iter(ps[:per])
            samples += time_calls(lambda r=r, it=it: r.render(*next(it), rgb=rgb), per)
        return 1.0 / statistics.median(samples), summary_ms(samples)

    fps_runs, fps_nrgb_runs, frame_ms = [], [], {}
    for _ in range(args.repeats):
        fps, frame_ms = render_run(True)
        fps_runs.append(fps)
        fps_nrgb_runs.append(render_run(False)[0])

    env = ObjectNavEnv(cfg, scenes=scenes, split="val")
    t0 = time.perf_counter()
    env.reset(seed=0)
    reset_cold_ms = 1e3 * (time.perf_counter() - t0)
    for k in range(len(scenes) * 3):  # warm every scene's goal fields and renderer
        env.reset(seed=k + 1)
    step_runs, reset_runs = [], []
    for rep in range(args.repeats):
        resets = time_calls(lambda rep=rep: env.reset(seed=1 + rep % (len(scenes) * 3)), 5)
        reset_runs.append(1e3 * statistics.median(resets))
        samples = []
        arng = np.random.default_rng(rep)
        env.reset(seed=rep)
        for _ in range(args.steps):
            a = int(arng.choice([1, 1, 1, 2, 3]))
            t = time.perf_counter()
            _, _, term, trunc, _ = env.step(a)
            samples.append(time.perf_counter() - t)
            if term or trunc:
                env.reset()
        step_runs.append(1.0 / statistics.median(samples))

    result = {
        "core": core,
        "resolution": f"{sensor.width}x{sensor.height}",
        "bench_scenes": [f"{s.source}/{s.name}" for s in scenes],
        "render_fps": round(statistics.median(fps_runs), 1),
        "render_fps_runs": median_of_runs(fps_runs),
        "render_frame_ms": frame_ms,
        "render_fps_no_rgb": round(statistics.median(fps_nrgb_runs), 1),
        "step_fps": round(statistics.median(step_runs), 1),
        "step_fps_runs": median_of_runs(step_runs),
        "reset_ms": round(statistics.median(reset_runs), 2),
        "reset_cold_ms": round(reset_cold_ms, 1),
    }
    if stats is not None:
        result["scenes_loaded"] = {k: v["loaded"] for k, v in stats.items()}
        result["scenes_rejected"] = {k: v["rejected"] for k, v in stats.items()}
    return result
