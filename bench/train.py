"""Training throughput of the actor/learner services (issue 5).

* ``env_steps_per_s_1`` / ``_2``: env steps per second summed over 1 and 2 actor processes
  (``spawn``, one torch thread each; ``--pin``: actor i pinned to core i), each running the real
  :class:`~services.actor.actor.ActorLoop` on train-split episodes and publishing its chunks
  over Zenoh (loopback) to this process; timed for ``--duration`` s after ``--warmup`` s
  (scene loading, numba compilation); ``scaling`` = ``_2 / _1`` (goal ≥ 1.8 on 2 cores);
* ``actor_cpu_share_N`` (CPU seconds / wall seconds per actor) and
  ``env_steps_per_cpu_s_N``: how much of a core each actor got, and its speed per CPU second;
* ``transport_share``: (chunk encode + ``put``) time / actor loop time (goal ≤ 2 %), with
  ``encode_ms_per_chunk`` (actor) and ``decode_ms_per_chunk`` (learner side, this process);
* ``bytes_per_transition``: encoded chunk bytes per global decision (uint8 maps, zlib level
  ``transport.zlib_level``; goal ≤ 100 KB);
* ``learner_samples_per_s``: decisions per second of one PPO update (``ppo.epochs`` epochs)
  on ``services.batch_chunks`` received chunks, median of ``--updates`` updates (an update
  that fails is counted in ``learner_failed_updates``, not timed);
  ``actor_decisions_per_s``: one actor's global decisions per second (phase 1);
  ``actors_per_learner``: how many such actors one learner keeps up with
  (samples/s ÷ decisions/s per actor; goal ≥ 20).

Each actor first puts a probe until this process has it (a query answers how many probes
arrived): in peer mode the publisher's matching status turns true before the subscription is
known, and the first chunk put then was lost.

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
import threading
import time
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=35.0, help="timed seconds per phase")
    p.add_argument("--warmup", type=float, default=12.0, help="untimed seconds per phase")
    p.add_argument("--updates", type=int, default=3, help="timed PPO updates")
    p.add_argument("--pin", action="store_true", help="pin actor i to core i")
    p.add_argument("--config", default=None)
    p.add_argument("--set", dest="overrides", action="append", default=[])


PROBE = b"bench-train probe"


def _actor_worker(config_json: str, actor_id: str, core: int, pin: bool, endpoint: str,
                  warmup: float, duration: float, result_path: str) -> None:
    """One actor process: ActorLoop + chunk publishing; writes its counters as JSON."""
    from common.compute_threads import limit_compute_threads
    from common.config import SSAGConfig
    from common.transport.keys import RunKeys
    from common.transport.session import open_session
    from services.actor.actor import ActorLoop, train_envs
    from services.learner.learner import LearnerCore

    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    limit_compute_threads(1)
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
    max_bytes, level = cfg.transport.max_message_bytes, cfg.transport.zlib_level
    keys = RunKeys(cfg.transport.run_id)
    with open_session(t_cfg) as s:
        pub = s.publisher(keys.traj(actor_id))
        pub.wait_matched(10)

        def probed() -> bool:
            replies, _ = s.get(f"{keys.prefix}/bench/probes/{actor_id}", timeout=1.0)
            return any(r.payload != b"0" for r in replies)

        if not pub.put_until(PROBE, probed, timeout=30.0):
            raise RuntimeError(f"{actor_id}: the bench sink never received a probe")
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < warmup:
            for c in loop.step():
                pub.put(c.encode(max_bytes, level))
        steps0, enc, tx, sent, chunks = loop.env_steps, 0.0, 0.0, 0, 0
        t1, cpu1 = time.perf_counter(), time.process_time()
        while time.perf_counter() - t1 < duration:
            for c in loop.step():
                ta = time.perf_counter()
                payload = c.encode(max_bytes, level)
                tb = time.perf_counter()
                pub.put(payload)
                tx += time.perf_counter() - ta
                enc += tb - ta
                sent += len(payload)
                chunks += 1
        elapsed, cpu = time.perf_counter() - t1, time.process_time() - cpu1
    Path(result_path).write_text(json.dumps({
        "env_steps": loop.env_steps - steps0, "elapsed_s": elapsed, "cpu_s": cpu,
        "transport_s": tx, "encode_s": enc,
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


class _Sink:
    """This process's end of the actors' chunks: every payload but the probes, and a
    queryable that tells an actor how many of its probes arrived."""

    def __init__(self, session, run_id: str) -> None:
        from common.transport.keys import RunKeys

        self.keys = RunKeys(run_id)
        self.lock = threading.Lock()
        self.payloads: list[bytes] = []
        self.probes: dict[str, int] = {}
        session.subscribe(self.keys.traj_all, self._on_chunk)
        session.queryable(f"{self.keys.prefix}/bench/probes/*", self._on_query)

    def _on_chunk(self, r) -> None:
        with self.lock:
            if r.payload == PROBE:
                actor = self.keys.actor_of_traj(r.key)
                self.probes[actor] = self.probes.get(actor, 0) + 1
            else:
                self.payloads.append(r.payload)

    def _on_query(self, key: str, _params: str):
        actor = key.rsplit("/", 1)[-1]
        with self.lock:
            n = self.probes.get(actor, 0)
        return [(key, str(n).encode(), "text/plain")]

    def take(self) -> list[bytes]:
        with self.lock:
            out, self.payloads = self.payloads, []
        return out


def _learner_rate(cfg, chunks: list, updates: int, tmp: Path) -> dict:
    """Median seconds of ``updates`` PPO updates on the first ``batch_chunks`` chunks (failed
    updates are counted, not timed)."""
    import torch

    from services.learner.learner import LearnerCore

    torch.set_num_threads(1)
    b = cfg.services.batch_chunks
    times, failed = [], 0
    for i in range(updates):
        core = LearnerCore(cfg, tmp / f"learner{i}")
        core.pending.extend(chunks[:b])  # acted with the same seeded v0 weights
        res = core.update()
        if res is None:
            failed += 1
        else:
            times.append(res.update_s)
    out: dict = {"learner_failed_updates": failed, "learner_device": cfg.services.learner_device}
    if times:
        samples = b * cfg.services.chunk_length
        out["learner_update_s"] = round(statistics.median(times), 3)
        out["learner_samples_per_s"] = round(samples / statistics.median(times), 2)
    else:
        out["learner_samples_per_s"] = None
    return out


def run(args: argparse.Namespace) -> dict:
    from common.config import load_config
    from common.transport.messages import TrajectoryChunk
    from common.transport.session import open_session
    from services.runtime import free_loopback_port

    cfg = load_config(args.config, [*args.overrides, "transport.run_id=bench-train"])
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    sink_cfg = cfg.transport.model_copy(update={"listen": (endpoint,)})
    out: dict = {"duration_s": args.duration, "chunk_length": cfg.services.chunk_length,
                 "envs_per_actor": cfg.services.envs_per_actor, "pinned": args.pin,
                 "zlib_level": cfg.transport.zlib_level, "cpu_count": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmpdir, open_session(sink_cfg) as session:
        tmp = Path(tmpdir)
        sink = _Sink(session, "bench-train")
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
        n_chunks = sum(r["chunks"] for r in rows)
        out["encode_ms_per_chunk"] = round(1e3 * sum(r["encode_s"] for r in rows)
                                           / max(n_chunks, 1), 3)
        dec = sum(r["decisions"] for r in rows)
        out["bytes_per_transition"] = round(sum(r["bytes"] for r in rows) / dec, 1) if dec \
            else None
        out["chunks_timed"] = n_chunks
        received = sink.take()
        t0 = time.perf_counter()
        chunks = [TrajectoryChunk.decode(p, cfg.transport.max_message_bytes) for p in received]
        out["decode_ms_per_chunk"] = round(1e3 * (time.perf_counter() - t0)
                                           / max(len(chunks), 1), 3)
        out["chunks_received"] = len(chunks)
        one = phases[1][0]
        out["actor_decisions_per_s"] = round(one["decisions"] / one["elapsed_s"], 3)
        if len(chunks) >= cfg.services.batch_chunks:
            out.update(_learner_rate(cfg, chunks, args.updates, tmp))
        else:
            out["learner_samples_per_s"] = None
        rate, per_actor = out["learner_samples_per_s"], out["actor_decisions_per_s"]
        out["actors_per_learner"] = round(rate / per_actor, 1) if rate and per_actor else None
    out["goals"] = {"scaling": ">= 1.8", "transport_share": "<= 0.02",
                    "bytes_per_transition": "<= 100000", "actors_per_learner": ">= 20"}
    return out
