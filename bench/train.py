"""Training throughput of the actor/learner services (issue 5).

* ``env_steps_per_s_1`` / ``_2``: env steps per second summed over 1 and 2 actor processes
  (``spawn``, one torch thread each; ``--pin``: actor i pinned to core i), each running the real
  :class:`~services.actor.actor.ActorLoop` on train-split episodes and publishing its chunks
  over Zenoh (loopback) to this process; timed for ``--duration`` s after ``--warmup`` s
  (scene loading, numba compilation); ``scaling`` = ``_2 / _1`` (goal ≥ 1.8 on 2 cores);
* ``actor_cpu_share_N`` (CPU seconds / wall seconds per actor) and
  ``env_steps_per_cpu_s_N``: how much of a core each actor got, and its speed per CPU second;
* ``transport_share``: (chunk encode + ``put``) time / actor loop time (goal ≤ 2 %);
* ``bytes_per_transition``: encoded chunk bytes per global decision (uint8 maps);
* ``learner_samples_per_s``: decisions per second of one PPO update (``ppo.epochs`` epochs)
  on ``services.batch_chunks`` received chunks, median of ``--updates`` updates.

The actors act with the learner's seeded initial weights and all play the same seeded
train-split episodes (equal work per step in both phases; no learner runs during the actor
phases, so the actors have the cores to themselves). On a machine shared with other work the
figures are noisy: the ``load_average`` before each phase is part of the result.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import tempfile
import time
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=35.0, help="timed seconds per phase")
    p.add_argument("--warmup", type=float, default=12.0, help="untimed seconds per phase")
    p.add_argument("--updates", type=int, default=3, help="timed PPO updates")
    p.add_argument("--pin", action="store_true", help="pin actor i to core i")
    p.add_argument("--config", default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[])


def _actor_worker(config_json: str, actor_id: str, core: int, pin: bool, endpoint: str,
                  warmup: float, duration: float, result_path: str) -> None:
    """One actor process: ActorLoop + chunk publishing; writes its counters as JSON."""
    import torch

    from common.config import SSAGConfig
    from common.transport.keys import RunKeys
    from common.transport.session import open_session
    from services.actor.actor import ActorLoop, train_envs
    from services.learner.learner import LearnerCore

    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    torch.set_num_threads(1)
    if pin and hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cores[core % len(cores)]})
    cfg = SSAGConfig.model_validate_json(config_json)
    with tempfile.TemporaryDirectory() as tmp:
        weights = LearnerCore(cfg, Path(tmp)).weights()
    seed = cfg.seed  # every actor plays the same episodes: equal work per step in each phase
    loop = ActorLoop(cfg, actor_id, train_envs(cfg, cfg.services.envs_per_actor, seed), seed)
    loop.offer_weights(weights)
    t_cfg = cfg.transport.model_copy(update={"connect": (endpoint,)})
    max_bytes = cfg.transport.max_message_bytes
    with open_session(t_cfg) as s:
        pub = s.publisher(RunKeys(cfg.transport.run_id).traj(actor_id))
        pub.wait_matched(10)
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < warmup:
            for c in loop.step():
                pub.put(c.encode(max_bytes))
        steps0, tx, sent, chunks = loop.env_steps, 0.0, 0, 0
        t1, cpu1 = time.perf_counter(), time.process_time()
        while time.perf_counter() - t1 < duration:
            for c in loop.step():
                ta = time.perf_counter()
                payload = c.encode(max_bytes)
                pub.put(payload)
                tx += time.perf_counter() - ta
                sent += len(payload)
                chunks += 1
        elapsed, cpu = time.perf_counter() - t1, time.process_time() - cpu1
    Path(result_path).write_text(json.dumps({
        "env_steps": loop.env_steps - steps0, "elapsed_s": elapsed, "cpu_s": cpu,
        "transport_s": tx,
        "bytes": sent, "chunks": chunks, "decisions": chunks * cfg.services.chunk_length}))


def _phase(cfg, actors: int, pin: bool, warmup: float, duration: float, endpoint: str,
           tmp: Path) -> list[dict]:
    ctx = mp.get_context("spawn")
    paths = [tmp / f"actor{actors}_{i}.json" for i in range(actors)]
    procs = [ctx.Process(target=_actor_worker, args=(cfg.model_dump_json(), f"b{i}", i, pin,
                                                     endpoint, warmup, duration, str(paths[i])))
             for i in range(actors)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(warmup + duration + 300)
        if p.is_alive():
            p.kill()
            raise RuntimeError("a bench actor did not finish")
    return [json.loads(p.read_text()) for p in paths]


def run(args: argparse.Namespace) -> dict:
    from common.config import load_config
    from common.transport.keys import RunKeys
    from common.transport.messages import TrajectoryChunk
    from common.transport.session import open_session
    from services.learner.learner import LearnerCore
    from services.runtime import free_loopback_port

    cfg = load_config(args.config, [*args.overrides, "transport.run_id=bench-train"])
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    sink_cfg = cfg.transport.model_copy(update={"listen": (endpoint,)})
    out: dict = {"duration_s": args.duration, "chunk_length": cfg.services.chunk_length,
                 "envs_per_actor": cfg.services.envs_per_actor, "pinned": args.pin,
                 "cpu_count": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmpdir, open_session(sink_cfg) as sink:
        tmp = Path(tmpdir)
        inbox = sink.inbox(RunKeys("bench-train").traj_all)
        phases = {}
        for n in (1, 2):
            out[f"load_average_before_{n}"] = round(os.getloadavg()[0], 2)
            phases[n] = _phase(cfg, n, args.pin, args.warmup, args.duration, endpoint, tmp)
            out[f"env_steps_per_s_{n}"] = round(sum(r["env_steps"] / r["elapsed_s"]
                                                    for r in phases[n]), 2)
            # CPU the actors got (1.0 = a whole core each) and steps per CPU second: what
            # separates scaling from contention with other work on the machine
            out[f"actor_cpu_share_{n}"] = [round(r["cpu_s"] / r["elapsed_s"], 3)
                                           for r in phases[n]]
            out[f"env_steps_per_cpu_s_{n}"] = [round(r["env_steps"] / r["cpu_s"], 2)
                                               for r in phases[n]]
        out["scaling"] = round(out["env_steps_per_s_2"] / max(out["env_steps_per_s_1"], 1e-9), 3)
        rows = phases[1] + phases[2]
        out["transport_share"] = round(sum(r["transport_s"] for r in rows)
                                       / sum(r["elapsed_s"] for r in rows), 5)
        dec = sum(r["decisions"] for r in rows)
        out["bytes_per_transition"] = round(sum(r["bytes"] for r in rows) / dec, 1) if dec \
            else None
        out["chunks_timed"] = sum(r["chunks"] for r in rows)
        received = inbox.drain()
        chunks = [TrajectoryChunk.decode(r.payload, cfg.transport.max_message_bytes)
                  for r in received]
        out["chunks_received"] = len(chunks)
        b = cfg.services.batch_chunks
        if len(chunks) >= b:
            import torch

            torch.set_num_threads(1)
            times = []
            for _ in range(args.updates):
                core = LearnerCore(cfg, tmp / "learner")
                core.pending.extend(chunks[:b])  # acted with the same seeded v0 weights
                times.append(core.update().update_s)
            samples = b * cfg.services.chunk_length
            out["learner_update_s"] = round(statistics.median(times), 3)
            out["learner_samples_per_s"] = round(samples / statistics.median(times), 2)
        else:
            out["learner_samples_per_s"] = None
    out["goals"] = {"scaling": ">= 1.8", "transport_share": "<= 0.02"}
    return out
