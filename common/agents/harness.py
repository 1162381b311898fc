"""The navigation harness: one episode loop for every agent, run in parallel processes.

* :class:`EpisodeRun` is the episode loop, a step at a time, of every caller: the benchmark
  (:func:`run_episode` plays one episode of an :class:`~common.agents.agent.Agent` in an
  :class:`~common.world.sim.env.ObjectNavEnv` and returns an :class:`EpisodeResult`: the env's
  metrics (success, SPL, DTS, path length, steps), the trajectory, timings), ``bench agent``
  (its ``timings``), the evaluator, the actor (K :class:`EpisodeStream` s stepped in turn)
  and the data collectors; what a caller adds are :class:`EpisodeHooks`;
* :func:`benchmark_episodes` picks a deterministic episode set of a split, interleaving the
  sources so that every source is represented in the first episodes;
* :func:`run_many` runs (agent, episode) jobs in ``spawn`` worker processes. Jobs and results
  cross the process boundary as JSON text (never pickled objects); each worker loads its
  scenes from the scene cache and builds agents by name (:mod:`common.agents.registry`).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Collection, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from typing import Any

from tqdm import tqdm

from common.agents.agent import Agent, Truth
from common.categories import NUM_GOAL_CLASSES
from common.config import SSAGConfig
from common.world.catalog import SceneCatalog
from common.world.sim.actions import Action
from common.world.sim.env import ObjectNavEnv
from common.world.task.episodes import Episode, generate_episodes


@dataclass
class EpisodeResult:
    """What one episode of one agent gave."""

    agent: str
    episode_id: str
    scene: str
    source: str
    goal: str
    start_distance: float
    metrics: dict[str, float]
    collisions: int
    stopped: bool
    wall_s: float
    trajectory: list[tuple[float, float]] = field(default_factory=list)
    agent_stats: dict[str, Any] = field(default_factory=dict)
    #: CPU seconds of this process for the episode: what it costs on a machine of its own
    #: (``wall_s`` also counts waiting for the cores when other work shares them).
    cpu_s: float = 0.0

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @staticmethod
    def from_json(text: str) -> EpisodeResult:
        d = json.loads(text)
        d["trajectory"] = [tuple(p) for p in d.get("trajectory", [])]
        return EpisodeResult(**d)


class EpisodeHooks:
    """What a caller adds to :class:`EpisodeRun`; the defaults drive an :class:`Agent` as the
    benchmark does. ``begin`` follows the env reset, ``act`` chooses each action, ``stepped``
    follows each env step (the run's ``obs``, ``info``, ``collided`` already updated) and
    ``end`` follows the last one. The actor's PPO recording, the data collectors' snapshots and
    ``bench rooms --online``'s scoring are hooks."""

    def begin(self, run: EpisodeRun) -> None:
        run.agent.reset(run.obs, run.truth())

    def act(self, run: EpisodeRun) -> Action:
        return run.agent.act(run.obs, run.truth(), run.collided)

    def stepped(self, run: EpisodeRun) -> None:
        pass

    def end(self, run: EpisodeRun) -> None:
        pass


#: The benchmark's hooks: the plain :class:`Agent` protocol, nothing added.
PLAIN = EpisodeHooks()


class EpisodeRun:
    """One episode played a step at a time: the episode loop of every caller (``run_episode``,
    ``bench agent``'s timers, the actor, the data collectors). The env is reset on
    construction: to ``episode`` (with ``seed``, default the episode's own) or, without one,
    to the env's next episode (``seed`` None: the env's generator goes on). :meth:`step` acts
    once and steps the env, tracking collisions, the actions and trajectory and the end (STOP
    or the step limit); :meth:`result` is the :class:`EpisodeResult`. ``hooks`` adds what a
    caller needs (:class:`EpisodeHooks`). With ``timings`` (a dict), the milliseconds of each
    act and each ``env.step`` are appended under ``"act"`` and ``"env"``."""

    def __init__(self, env: ObjectNavEnv, agent: Agent, episode: Episode | None = None,
                 keep_trajectory: bool = True,
                 timings: dict[str, list[float]] | None = None, *, seed: int | None = None,
                 hooks: EpisodeHooks = PLAIN) -> None:
        self.env, self.agent, self.hooks = env, agent, hooks
        self.keep_trajectory, self.timings = keep_trajectory, timings
        self._t0, self._c0 = time.perf_counter(), time.process_time()
        if episode is not None:
            self.obs, self.info = env.reset(seed=episode.seed if seed is None else seed,
                                            options={"episode": episode})
        else:
            self.obs, self.info = env.reset(seed=seed)
        assert env.scene is not None and env.goal_field is not None and env.episode is not None
        self.episode: Episode = env.episode
        self.collided, self.collisions, self.stopped, self.done = False, 0, False, False
        self.steps = 0
        self.actions: list[int] = []
        self.trajectory = [tuple(self.info["pose"][:2])]
        hooks.begin(self)

    def truth(self) -> Truth | None:
        """The privileged :class:`Truth` of this moment, for privileged agents only."""
        if not self.agent.privileged:
            return None
        return Truth(self.env.scene, self.env.goal_field, self.info["pose"])

    def step(self) -> bool:
        """One action and env step; ``True`` once the episode has ended."""
        if self.done:
            raise RuntimeError(f"episode {self.episode.episode_id} has ended; no more steps")
        t0 = time.perf_counter()
        action = self.hooks.act(self)
        t1 = time.perf_counter()
        self.obs, _, terminated, truncated, self.info = self.env.step(action)
        if self.timings is not None:
            self.timings.setdefault("act", []).append((t1 - t0) * 1e3)
            self.timings.setdefault("env", []).append((time.perf_counter() - t1) * 1e3)
        self.steps += 1
        self.collided = bool(self.info["collided"])
        self.collisions += int(self.collided)
        if self.keep_trajectory:
            self.actions.append(int(action))
            self.trajectory.append(tuple(self.info["pose"][:2]))
        self.hooks.stepped(self)
        if terminated or truncated:
            self.stopped = Action(int(action)) == Action.STOP
            self.done = True
            self.hooks.end(self)
        return self.done

    def result(self) -> EpisodeResult:
        if not self.done:
            raise RuntimeError(f"episode {self.episode.episode_id} is still running")
        e, agent = self.episode, self.agent
        stats = agent.stats() if hasattr(agent, "stats") else {}
        return EpisodeResult(agent.name, e.episode_id, e.scene, e.source, e.goal_name,
                             e.start_distance,
                             {k: float(v) for k, v in self.info["metrics"].items()},
                             self.collisions, self.stopped, time.perf_counter() - self._t0,
                             [(round(x, 3), round(y, 3)) for x, y in self.trajectory], stats,
                             time.process_time() - self._c0)


class EpisodeStream:
    """One env and its agent playing episode after episode, a step at a time: one of the K
    environments an actor steps in turn. The first episode is reset with ``seed``, later ones
    continue the env's generator (the env samples them). :meth:`step` starts an episode when
    none runs and returns its :class:`EpisodeResult` once it ends; :meth:`abandon` gives up
    the running one (after a failed step)."""

    def __init__(self, env: ObjectNavEnv, agent: Agent, seed: int | None = None,
                 hooks: EpisodeHooks = PLAIN, keep_trajectory: bool = False) -> None:
        self.env, self.agent, self.seed, self.hooks = env, agent, seed, hooks
        self.keep_trajectory = keep_trajectory
        self.run: EpisodeRun | None = None
        self.episodes = 0  # finished

    def step(self) -> EpisodeResult | None:
        """One step of the running episode (a new one first if none runs); its result if the
        step ended it."""
        if self.run is None:
            self.run = EpisodeRun(self.env, self.agent,
                                  seed=self.seed if self.episodes == 0 else None,
                                  hooks=self.hooks, keep_trajectory=self.keep_trajectory)
        if not self.run.step():
            return None
        result = self.run.result()
        self.run = None
        self.episodes += 1
        return result

    def abandon(self) -> None:
        """Drop the running episode; the next :meth:`step` starts another."""
        self.run = None


def run_episode(env: ObjectNavEnv, agent: Agent, episode: Episode,
                keep_trajectory: bool = True) -> EpisodeResult:
    """Play ``episode`` to its end (STOP or the step limit) with ``agent``."""
    run = EpisodeRun(env, agent, episode, keep_trajectory)
    while not run.step():
        pass
    return run.result()


def benchmark_episodes(catalog: SceneCatalog, config: SSAGConfig, split: str, count: int,
                       seed: int = 0, per_scene: int = 1,
                       min_start_distance: float = 0.0) -> list[Episode]:
    """``count`` episodes of ``split``: ``per_scene`` per scene, scenes taken round-robin over
    the sources (r2v, procthor, generated, r2v, ...) in catalog order, the goal category
    rotating from scene to scene; rejected scenes and scenes without a valid goal are
    skipped. ``min_start_distance`` > 0 keeps only episodes starting at least that far
    (geodesic, m) from the success region (scenes with none are skipped)."""
    from common.world.scene import SceneRejected

    by_source: dict[str, list] = {}
    for ref in catalog.refs(split):
        by_source.setdefault(ref.source, []).append(ref)
    order = []
    queues = [list(v) for v in by_source.values()]
    while any(queues):
        for q in queues:
            if q:
                order.append(q.pop(0))
    episodes: list[Episode] = []
    for i, ref in enumerate(order):
        if len(episodes) >= count:
            break
        try:
            scene = catalog.load(ref)
        except SceneRejected:
            continue
        # episode k of a scene has goal k mod (its goal count): start scene i at k = i mod 6
        # so that successive scenes ask for different categories
        k0 = i % NUM_GOAL_CLASSES
        if min_start_distance <= 0:
            eps = generate_episodes(scene, ref.split, k0 + per_scene, seed, config.env.agent,
                                    config.env.task, config.world.cache_dir / "geodesic")
            episodes += eps[k0:]
            continue
        # long episodes only: draw candidates, keep the first per_scene far enough
        eps = generate_episodes(scene, ref.split, k0 + config.agents.long_episode_candidates,
                                seed, config.env.agent,
                                config.env.task, config.world.cache_dir / "geodesic")
        episodes += [e for e in eps[k0:] if e.start_distance >= min_start_distance][:per_scene]
    return episodes[:count]


# ---- parallel runs -----------------------------------------------------------------------


def _episode_to_dict(e: Episode) -> dict[str, Any]:
    return asdict(e)


#: Per worker process: the last catalog and scenes it built (jobs of one run share them).
_WORKER_CACHE: dict[str, Any] = {}


def _worker_scene(cfg: SSAGConfig, sources: list[str], name: str):
    """The scene ``name`` from the process's catalog for (config, sources), kept between jobs
    (a benchmark run sends thousands of jobs with one config)."""
    key = json.dumps([cfg.world.model_dump(mode="json"), cfg.env.agent.model_dump(mode="json"),
                      sources], sort_keys=True)
    if _WORKER_CACHE.get("key") != key:
        _WORKER_CACHE.clear()
        _WORKER_CACHE.update(key=key, scenes={}, catalog=SceneCatalog(
            cfg.world, cfg.env.agent, sources=tuple(sources)))
    scenes = _WORKER_CACHE["scenes"]
    if name not in scenes:
        if len(scenes) >= cfg.agents.worker_scene_cache:
            scenes.pop(next(iter(scenes)))
        cat = _WORKER_CACHE["catalog"]
        scenes[name] = cat.load(cat.find(name))
    return scenes[name]


def _worker(job_json: str) -> str:
    """One job in a worker process: JSON in (config, catalog folders, agent, episode), JSON
    result out."""
    from common.agents.registry import make_agent
    from common.config import SSAGConfig as _Cfg

    job = json.loads(job_json)
    cfg = _Cfg.model_validate(job["config"])
    ep = Episode(**{**job["episode"], "start": tuple(job["episode"]["start"])})
    scene = _worker_scene(cfg, job["sources"], ep.scene)
    env = ObjectNavEnv(cfg, scenes=[scene], episodes=[ep])
    agent = make_agent(job["agent"], cfg, seed=ep.seed)
    result = run_episode(env, agent, ep, keep_trajectory=job["trajectory"])
    if job.get("png") and hasattr(agent, "perception"):
        save_agent_map_png(agent, job["png"], f"{job['agent']} on {ep.source}/{ep.scene}: find "
                           f"{ep.goal_name} (success {result.metrics['success']:.0f})")
    return result.to_json()


def save_agent_map_png(agent, path: str, title: str) -> None:
    """The agent's final semantic map, rooms and room graph, nodes labelled with the room-type
    distribution the agent used (``agent.final_graph()``: GAT fusion for ``ssag``, true types
    for ``oracle-rooms``, the explored true rooms for ``oracle-graph``; the prior for agents
    without a room-type source)."""
    from common.ssag.draw import save_perception_png

    labels, graph, probs = agent.final_graph()
    save_perception_png(agent.perception.map.grid, labels, graph, path, title=title,
                        room_probs=probs)


def run_many(agent_names: Sequence[str], config: SSAGConfig, episodes: Sequence[Episode],
             sources: Sequence[str], workers: int = 1, progress: bool = True,
             trajectories: bool = True, png_dir: str | None = None,
             pngs_per_agent: int = 0, skip: Collection[tuple[str, str]] = (),
             on_result: Callable[[EpisodeResult], None] | None = None
             ) -> dict[str, list[EpisodeResult]]:
    """Every agent on every episode except the ``(agent, episode_id)`` pairs in ``skip``;
    ``workers`` spawn processes (1: in this process). ``on_result`` sees each result as it
    arrives (e.g. to append it to a file a resumed run reads back). With ``png_dir``, the
    first ``pngs_per_agent`` episodes of each agent also write the agent's final map / rooms /
    graph PNG there. The progress bar shows the running SR / SPL of every agent."""
    cfg_dict = config.model_dump(mode="json")
    skip = set(skip)

    def png(a: str, k: int, e: Episode) -> str | None:
        if png_dir is None or k >= pngs_per_agent:
            return None
        return f"{png_dir}/{a}_{e.episode_id.replace(':', '_')}_map.png"

    # episode-major order: every agent's running figures cover the same episodes as they grow
    jobs = [json.dumps({"config": cfg_dict, "sources": list(sources), "agent": a,
                        "episode": _episode_to_dict(e), "trajectory": trajectories,
                        "png": png(a, k, e)})
            for k, e in enumerate(episodes) for a in agent_names
            if (a, e.episode_id) not in skip]
    results: dict[str, list[EpisodeResult]] = {a: [] for a in agent_names}
    bar = tqdm(total=len(jobs), desc="episodes", unit="ep", disable=not progress)

    def take(r: EpisodeResult) -> None:
        results[r.agent].append(r)
        if on_result is not None:
            on_result(r)
        bar.update(1)
        bar.set_postfix_str(" ".join(
            f"{a} {_mean(rs, 'success'):.2f}/{_mean(rs, 'spl'):.2f}"
            for a, rs in results.items() if rs))

    if workers <= 1:
        for j in jobs:
            try:
                text = _worker(j)
            except Exception as e:
                raise _job_failed(j, e) from e
            take(EpisodeResult.from_json(text))
    else:
        threads = max(1, (os.cpu_count() or 1) // workers)
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                 initializer=_init_worker, initargs=(threads,)) as ex:
            futures = {ex.submit(_worker, j): j for j in jobs}
            for f in as_completed(futures):
                try:
                    text = f.result()
                except Exception as e:
                    # a crash is a bug to fix, not an episode to drop: stop at once (pending
                    # jobs cancelled, finished ones already handed to on_result) and name it
                    ex.shutdown(wait=False, cancel_futures=True)
                    raise _job_failed(futures[f], e) from e
                take(EpisodeResult.from_json(text))
    bar.close()
    order = {e.episode_id: i for i, e in enumerate(episodes)}
    for a in results:
        results[a].sort(key=lambda r: order[r.episode_id])
    return results


def _job_failed(job_json: str, e: Exception) -> RuntimeError:
    job = json.loads(job_json)
    return RuntimeError(f"agent {job['agent']} on episode {job['episode']['episode_id']} "
                        f"failed: {type(e).__name__}: {e}")


def _init_worker(threads: int) -> None:
    """Each worker process gets its share of the cores for torch (the GAT, the policy) and
    OpenCV (planner, segmentation): their defaults, one thread per core in every process,
    oversubscribe them."""
    from common.compute_threads import limit_compute_threads

    limit_compute_threads(threads)


def _mean(rs: Sequence[EpisodeResult], metric: str) -> float:
    return sum(r.metrics[metric] for r in rs) / len(rs)
