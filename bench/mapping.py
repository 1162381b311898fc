"""Semantic map benchmark: one :meth:`SemanticMap.update` (paper §3.1) on one core.

* ``map_update_ms``: a 640×480 frame (depth, labels, confidence) projected into the 480×480 map
  at 5 cm (``frame_downscale`` 1) — the issue asks ≤ 5 ms, goal ≤ 2 ms;
* ``map_update_ms_160x120``: the same at ``frame_downscale`` 4 (SemExp's 160×120);
* ``points_per_frame`` / ``points_per_frame_160x120``: median points written per update.

Frames come from a random walk (60 % FORWARD, 20 % LEFT, 20 % RIGHT; a blocked step turns)
through a furnished procedural house (``--house-seed``), rendered with
:class:`common.world.sim.render.Renderer` (depth + instance ids; labels = true class, confidence 1,
so every object pixel also writes its semantic channel: the slowest case). Each update gets the
exact odometry of its step. Only the ``update`` call is timed (input checks, dead reckoning,
projection, location stamp); the first ``--warmup`` updates (numba compilation) are not
counted. The process is pinned to one core (:func:`bench.timing.pin_one_core`); each figure is
the median over ``--repeats`` runs of the median over ``--updates`` updates (min / max beside).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from bench.timing import median_of_runs, pin_one_core, summary_ms


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--updates", type=int, default=200, help="timed updates per run")
    p.add_argument("--warmup", type=int, default=20, help="untimed updates before each run")
    p.add_argument("--repeats", type=int, default=5, help="runs per figure")
    p.add_argument("--house-seed", type=int, default=3, help="procedural house to walk in")


def update_timing(scene, mapping, sensor, agent, n_updates: int, warmup: int,
                  seed: int) -> dict[str, float]:
    """Wall time of :meth:`SemanticMap.update` over a rendered random walk (module docstring):
    median / p10 / p90 in ms and the median number of points written per update."""
    from common.categories import OTHER_OBJECT
    from common.mapping.semantic_map import SemanticMap
    from common.world.sim.noise import Motion, Pose, compose, relative_motion
    from common.world.sim.render import Renderer

    rng = np.random.default_rng(seed)
    renderer = Renderer(scene, sensor)
    nav = scene.navigable_map(agent.radius, agent.height)
    cells = np.argwhere(nav)
    if len(cells) == 0:
        raise SystemExit(f"error: scene {scene.name} has no navigable cell to walk on")
    res = scene.resolution
    r, c = cells[rng.integers(len(cells))]
    pose = Pose((c + 0.5) * res, (r + 0.5) * res, float(rng.uniform(-math.pi, math.pi)))
    lut = np.full(max((o.id for o in scene.objects), default=0) + 1, -1, dtype=np.int16)
    for o in scene.objects:
        lut[o.id] = o.category if o.category != OTHER_OBJECT else -1
    depth = np.zeros((sensor.height, sensor.width), dtype=np.float32)
    ids = np.zeros((sensor.height, sensor.width), dtype=np.int32)
    labels = np.empty((sensor.height, sensor.width), dtype=np.int16)
    conf = np.ones((sensor.height, sensor.width), dtype=np.float32)
    smap = SemanticMap(mapping, sensor)
    turn = math.radians(agent.turn_deg)

    def free(p: Pose) -> bool:
        rr, cc = int(p.y // res), int(p.x // res)
        return 0 <= rr < nav.shape[0] and 0 <= cc < nav.shape[1] and bool(nav[rr, cc])

    renderer.render_into(pose.x, pose.y, pose.yaw, depth, ids)
    np.take(lut, ids, out=labels)
    smap.update_first(depth, labels, conf)
    samples: list[float] = []
    points: list[int] = []
    for k in range(warmup + n_updates):
        a = rng.random()
        new = compose(pose, Motion(agent.forward_step, 0.0, 0.0)) if a < 0.6 else None
        if new is None or not free(new):
            new = compose(pose, Motion(0.0, 0.0, turn if a < 0.8 else -turn))
        odo = relative_motion(pose, new).as_array()
        pose = new
        renderer.render_into(pose.x, pose.y, pose.yaw, depth, ids)
        np.take(lut, ids, out=labels)
        t0 = time.perf_counter()
        smap.update(depth, labels, conf, odo)
        dt = time.perf_counter() - t0
        if k >= warmup:
            samples.append(dt)
            points.append(smap.stats.projected)
    return {**summary_ms(samples), "points": float(statistics.median(points))}


def run(args: argparse.Namespace) -> dict:
    from common.config import AgentConfig, MappingConfig, SensorConfig, WorldConfig
    from common.world.sources.generator import generate_furnished_house

    if args.updates < 1 or args.repeats < 1 or args.warmup < 0:
        raise SystemExit("error: --updates and --repeats must be >= 1, --warmup >= 0")
    core = pin_one_core()
    agent, sensor = AgentConfig(), SensorConfig()
    scene = generate_furnished_house(args.house_seed, WorldConfig(), agent)
    out: dict = {"core": core, "scene": scene.name, "sensor": f"{sensor.width}x{sensor.height}",
                 "map": f"{MappingConfig().map_size_cells}^2 @ {MappingConfig().resolution} m"}
    for downscale, suffix in ((1, ""), (4, "_160x120")):
        mapping = MappingConfig(frame_downscale=downscale)
        runs = [update_timing(scene, mapping, sensor, agent, args.updates, args.warmup, seed=k)
                for k in range(args.repeats)]
        medians = [r["median_ms"] for r in runs]
        out[f"map_update_ms{suffix}"] = round(statistics.median(medians), 4)
        out[f"map_update_ms{suffix}_runs"] = median_of_runs(medians)
        out[f"map_update_p90_ms{suffix}"] = round(statistics.median(r["p90_ms"] for r in runs), 4)
        out[f"points_per_frame{suffix}"] = statistics.median(r["points"] for r in runs)
    return out
