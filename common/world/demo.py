"""The world demo: one ObjectNav episode of a random agent, written as PNGs with its metrics.

The random agent moves forward with probability 0.6 and turns otherwise; it never calls STOP,
so its success is 0 by construction (our metrics require STOP) — the demo shows the world,
its sensors and the metrics, not navigation skill.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from common.config import SSAGConfig
from common.world.catalog import SceneCatalog
from common.world.draw import save_frames_png, save_scene_png
from common.world.sim.actions import Action
from common.world.sim.env import ObjectNavEnv


def random_action(rng: np.random.Generator) -> Action:
    """FORWARD with probability 0.6, LEFT or RIGHT with 0.2 each."""
    u = rng.random()
    return Action.FORWARD if u < 0.6 else (Action.LEFT if u < 0.8 else Action.RIGHT)


def run_random_agent_demo(cfg: SSAGConfig, catalog: SceneCatalog, out: Path, *, seed: int = 0,
                          split: str = "val", frames_every: int = 25) -> dict:
    """Play one episode, write frames every ``frames_every`` steps and a top-down trajectory."""
    out.mkdir(parents=True, exist_ok=True)
    env = ObjectNavEnv(cfg, catalog=catalog, split=split)
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    assert env.scene is not None and env.episode is not None and env.goal_field is not None
    trajectory = [info["pose"][:2]]
    collisions = 0
    t0 = time.perf_counter()
    steps = 0
    with tqdm(total=cfg.env.task.max_steps, desc="random agent", unit="step") as bar:
        while True:
            if steps % frames_every == 0:
                save_frames_png(obs["rgb"], obs["depth"], obs["semantic"],
                                out / f"frame_{steps:03d}.png",
                                title=f"step {steps}: find {info['goal_name']}", none_value=-1)
            obs, reward, terminated, truncated, info = env.step(random_action(rng))
            steps += 1
            bar.update(1)
            trajectory.append(info["pose"][:2])
            collisions += int(info["collided"])
            if terminated or truncated:
                break
    elapsed = time.perf_counter() - t0
    save_scene_png(env.scene, out / "trajectory.png", trajectory=trajectory,
                   start=env.episode.start, success_region=env.goal_field.success_region,
                   title=f"{env.scene.name}: random agent looking for {info['goal_name']}")
    return {
        "scene": env.scene.name,
        "source": env.scene.source,
        "goal": info["goal_name"],
        "start_distance_m": round(env.episode.start_distance, 3),
        "steps": steps,
        "collisions": collisions,
        "steps_per_s": round(steps / elapsed, 1),
        "metrics": {k: round(v, 4) for k, v in info["metrics"].items()},
        "out": str(out),
    }
