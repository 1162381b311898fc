"""``python deploy/local_all.py``: the whole training system on one machine.

Starts the learner, N actors (default: CPU cores − 1, at least 1) and the evaluator
(unless ``--no-evaluator``), each as a ``spawn`` process (never fork: Zenoh sessions do not
survive it), or all in this process with ``--in-process`` (threads, each service with its own
Zenoh session; what the tests use). The learner listens on a loopback port; every other
service connects to it (peers, no multicast scouting).

Shows progress (env steps/s received by the learner, updates, policy version, rejects,
latest SR/SPL when the evaluator publishes ``ssag/<run>/metrics/latest``); Ctrl-C stops
everything cleanly (the learner writes a last checkpoint). The run folder
``<services.runs_dir>/<run_id>/`` gets the checkpoints, ``learner.jsonl``, the actors'
episode logs, ``summary.json`` and ``learning_curve.png``. Every message is signed with the
run's secret (``<run>/secret``, mode 600, made on the first start; :func:`with_run_secret`).

With no options it runs a short demo (:data:`DEMO_OVERRIDES`, 3 minutes): small PPO batches
so that updates, weights and checkpoints are visible within the first minute on 2 cores.
``--set`` / ``--config`` values override the demo's; ``--no-demo`` starts from the plain
defaults.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing as mp
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.config import SSAGConfig, load_config  # noqa: E402
from common.transport.codec import MessageError  # noqa: E402
from common.transport.keys import RunKeys  # noqa: E402
from common.transport.messages import CheckpointNotice, parse_metrics  # noqa: E402
from deploy.report import learning_curve, sr_spl  # noqa: E402
from services.runtime import (  # noqa: E402
    free_loopback_port,
    install_stop_handlers,
    read_jsonl,
    run_dir,
    write_json_atomic,
)

log = logging.getLogger("local_all")

#: The embedded demo (ours): 4-decision chunks, 2 chunks per PPO update, a checkpoint every
#: 5 updates, episodes of at most 300 steps.
DEMO_OVERRIDES: tuple[str, ...] = (
    "services.chunk_length=4", "services.batch_chunks=2", "ppo.num_minibatches=1",
    "services.checkpoint_every=5", "env.task.max_steps=300",
)
DEMO_DURATION_S = 180.0


class InProcessEvaluator:
    """The evaluator (``services.evaluator.evaluator.Evaluator``) on its own session, run
    until ``stop`` (``--in-process``)."""

    def __init__(self, config: SSAGConfig, episodes: int) -> None:
        self.config = config
        self.episodes = episodes

    def run(self, stop: threading.Event) -> None:
        from common.transport.session import open_session
        from services.evaluator.evaluator import Evaluator

        with open_session(self.config.transport) as s, \
                Evaluator(self.config, s, run_dir(self.config), episodes=self.episodes) as ev:
            ev.run_forever(stop)


def with_run_secret(config: SSAGConfig, rdir: Path) -> SSAGConfig:
    """``config`` signing every message with the run's secret: ``<run>/secret`` (made once,
    mode 600) unless a secret file is configured already (``$SSAG_RUN_SECRET`` wins over
    both, common/transport/auth.py)."""
    from common.transport.auth import write_secret

    t = config.transport
    if t.secret_file is not None:
        return config
    path = write_secret(rdir / "secret")
    return config.model_copy(update={"transport": t.model_copy(update={"secret_file": path})})


def role_configs(config: SSAGConfig, endpoint: str) -> dict[str, SSAGConfig]:
    """The learner listens on ``endpoint``; actors and the evaluator connect to it."""
    t = config.transport
    learner = t.model_copy(update={"listen": (endpoint,), "connect": ()})
    other = t.model_copy(update={"listen": ("tcp/127.0.0.1:0",), "connect": (endpoint,)})
    return {"learner": config.model_copy(update={"transport": learner}),
            "other": config.model_copy(update={"transport": other})}


@dataclass
class Progress:
    """What the monitor saw: learner status, evaluator metrics, checkpoint notices."""

    status: dict[str, Any] = field(default_factory=dict)
    metrics: list[dict[str, Any]] = field(default_factory=list)
    notices: list[CheckpointNotice] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)


def _monitor(config: SSAGConfig, progress: Progress, stop: threading.Event,
             ready: threading.Event) -> None:
    """A session that watches checkpoint notices and the evaluator's metrics."""
    from common.transport.session import open_session

    keys = RunKeys(config.transport.run_id)
    max_bytes = config.transport.max_message_bytes

    with open_session(config.transport) as s:
        notices = s.inbox(keys.checkpoint)
        metrics = s.inbox(keys.metrics_latest)
        # ready once the learner answers a liveliness query: the link to it is up, and the
        # subscriptions declared above, sent on the same link before the query, are known there
        while not stop.is_set() and not s.alive(keys.alive_role("learner"), timeout=1.0):
            stop.wait(0.1)
        ready.set()
        while not stop.is_set():
            for it in notices.drain():
                if it.auth is not None:
                    log.warning("checkpoint notice dropped: %s", it.auth)
                    continue
                try:
                    n = CheckpointNotice.decode(it.payload, max_bytes)
                except MessageError as e:
                    log.warning("bad checkpoint notice: %s", e)
                    continue
                with progress.lock:
                    progress.notices.append(n)
            for it in metrics.drain():
                if it.auth is not None:
                    continue
                try:
                    m = parse_metrics(it.payload, max_bytes)
                except MessageError:
                    continue
                with progress.lock:
                    progress.metrics.append(m)
            stop.wait(0.2)


def _start_monitor(config: SSAGConfig, progress: Progress, stop: threading.Event,
                   ready: threading.Event) -> threading.Thread:
    mon = threading.Thread(target=_monitor, args=(config, progress, stop, ready), daemon=True,
                           name="monitor")
    mon.start()
    return mon


def _postfix(progress: Progress, t0: float) -> tuple[int, str]:
    st = progress.status
    steps = int(st.get("env_steps_received", 0))
    rate = steps / max(time.monotonic() - t0, 1e-6)
    rejects = sum(v for k, v in st.items() if k.startswith("reject_"))
    text = (f"steps/s {rate:.1f} | v{st.get('version', 0)} updates {st.get('updates', 0)} "
            f"| chunks {st.get('chunks', 0)} rejects {rejects}")
    with progress.lock:
        last = progress.metrics[-1] if progress.metrics else None
    if last is not None:
        sr, spl = sr_spl(last)
        text += " | SR " + ("-" if sr is None else f"{sr:.3f}") + \
            " SPL " + ("-" if spl is None else f"{spl:.3f}")
    return steps, text


@dataclass
class RunResult:
    run_dir: Path
    status: dict[str, Any]
    notices: list[CheckpointNotice]
    metrics: list[dict[str, Any]]
    actor_stats: list[Any] = field(default_factory=list)
    services: list[Any] = field(default_factory=list)  #: in-process: learner first
    exit_codes: dict[str, int | None] = field(default_factory=dict)  #: processes


@dataclass
class _Started:
    """The running services of :func:`run_local`: what to stop, whether the learner lives,
    the monitor thread, and (in process) the service objects, the learner first."""

    handles: list[Any]
    learner_alive: Callable[[], bool]
    monitor: threading.Thread
    objects: list[Any] = field(default_factory=list)


def _start_in_process(config: SSAGConfig, cfgs: dict[str, SSAGConfig], actors: int,
                      resume: bool, max_updates: int | None, evaluator: bool,
                      eval_episodes: int, env_factory, stop: threading.Event,
                      progress: Progress, mstop: threading.Event,
                      monitor_ready: threading.Event) -> _Started:
    """The learner, the monitor, the actors and the evaluator as threads of this process,
    in that order (the learner up before the monitor, the monitor before the rest)."""
    from services.actor.service import ActorService
    from services.learner.service import LearnerService

    learner = LearnerService(cfgs["learner"], resume=resume, max_updates=max_updates)
    lt = threading.Thread(target=learner.run, args=(stop,), name="learner", daemon=True)
    lt.start()
    if not learner.ready.wait(60):
        stop.set()
        raise RuntimeError("the learner did not come up within 60 s")
    mon = _start_monitor(cfgs["other"], progress, mstop, monitor_ready)
    stride = config.services.actor_seed_stride
    services: list[Any] = [ActorService(cfgs["other"], f"a{i}", env_factory=env_factory,
                                        seed=config.seed + stride * i)
                           for i in range(actors)]
    if evaluator:
        services.append(InProcessEvaluator(cfgs["other"], eval_episodes))
    if not monitor_ready.wait(60):
        stop.set()
        mstop.set()
        raise RuntimeError("the monitor could not reach the learner within 60 s")
    handles: list[Any] = [lt]
    for s in services:
        th = threading.Thread(target=s.run, args=(stop,), daemon=True, name=type(s).__name__)
        th.start()
        handles.append(th)
    return _Started(handles, lt.is_alive, mon, [learner, *services])


def _start_processes(config: SSAGConfig, cfgs: dict[str, SSAGConfig], rdir: Path, actors: int,
                     resume: bool, max_updates: int | None, evaluator: bool,
                     eval_episodes: int, stop: threading.Event, progress: Progress,
                     mstop: threading.Event, monitor_ready: threading.Event) -> _Started:
    """The learner, actors and evaluator as spawned processes (their configs written to
    ``<run>/deploy/``) and the monitor as a thread of this one."""
    from services.runtime import run_module_main

    files = {}
    for role, c in cfgs.items():
        files[role] = rdir / "deploy" / f"{role}.json"
        write_json_atomic(files[role], c.model_dump(mode="json"))
    ctx = mp.get_context("spawn")
    largs = ["--config", str(files["learner"])] + (["--resume"] if resume else [])
    if max_updates is not None:
        largs += ["--max-updates", str(max_updates)]
    procs = [ctx.Process(target=run_module_main, args=("services.learner.__main__", largs),
                         name="learner")]
    for i in range(actors):
        procs.append(ctx.Process(target=run_module_main, name=f"actor-a{i}", args=(
            "services.actor.__main__", ["--actor-id", f"a{i}", "--config", str(files["other"]),
            "--seed", str(config.seed + config.services.actor_seed_stride * i)])))
    if evaluator:
        procs.append(ctx.Process(target=run_module_main, name="evaluator", args=(
            "services.evaluator.__main__",
            ["--config", str(files["other"]), "--episodes", str(eval_episodes)])))
    # the learner first, then the monitor (so it sees the first checkpoint notice), then
    # the rest; a learner that dies on start up ends the run instead of a wait
    procs[0].start()
    mon = _start_monitor(cfgs["other"], progress, mstop, monitor_ready)
    while (not monitor_ready.wait(0.5) and procs[0].is_alive() and mon.is_alive()
           and not stop.is_set()):
        pass
    for p in procs[1:]:
        p.start()
    return _Started(list(procs), procs[0].is_alive, mon)


def run_local(config: SSAGConfig, actors: int, *, in_process: bool, resume: bool = False,
              max_updates: int | None = None, duration: float | None = None,
              evaluator: bool = True, eval_episodes: int = 6, env_factory=None,
              progress_bar: bool = True, stop: threading.Event | None = None) -> RunResult:
    """Run the system until ``max_updates`` learner updates, ``duration`` seconds or ``stop``
    (module docstring); ``env_factory`` (in-process only) replaces the train-split envs."""
    from tqdm import tqdm

    stop = stop or threading.Event()
    rdir = run_dir(config)
    config = with_run_secret(config, rdir)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    cfgs = role_configs(config, endpoint)
    progress = Progress()
    monitor_ready = threading.Event()
    t0 = time.monotonic()
    mstop = threading.Event()
    if in_process:
        started = _start_in_process(config, cfgs, actors, resume, max_updates, evaluator,
                                    eval_episodes, env_factory, stop, progress, mstop,
                                    monitor_ready)
    else:
        started = _start_processes(config, cfgs, rdir, actors, resume, max_updates, evaluator,
                                   eval_episodes, stop, progress, mstop, monitor_ready)

    status_path = rdir / "learner_status.json"
    bar = tqdm(desc="training", unit="step", disable=not progress_bar, total=None)
    try:
        while not stop.is_set():
            if duration is not None and time.monotonic() - t0 >= duration:
                break
            if not started.learner_alive():
                break
            _read_status(status_path, progress)
            steps, text = _postfix(progress, t0)
            bar.n = steps
            bar.set_postfix_str(text, refresh=True)
            stop.wait(0.5)
    finally:
        stop.set()
        _shutdown(started.handles, in_process)
        _read_status(status_path, progress)
        time.sleep(0.5)  # let the last notice reach the monitor
        mstop.set()
        started.monitor.join(10)
        bar.close()
    objs = started.objects
    stats = [s.stats for s in objs[1:] if hasattr(s, "stats")]
    codes = {} if in_process else {p.name: p.exitcode for p in started.handles}
    result = RunResult(rdir, dict(progress.status), list(progress.notices),
                       list(progress.metrics), stats, objs, codes)
    _write_outputs(result, config)
    return result


def _read_status(path: Path, progress: Progress) -> None:
    import json

    try:
        progress.status = json.loads(path.read_text())
    except (OSError, ValueError):
        pass


def _shutdown(handles: list[Any], in_process: bool) -> None:
    """Threads see ``stop``; processes get SIGTERM (their handlers stop them cleanly), then
    SIGKILL after 60 s."""
    if in_process:
        for th in handles:
            th.join(60)
        return
    for p in reversed(handles):  # actors first, the learner last (final checkpoint)
        if p.is_alive():
            p.terminate()
    for p in handles:
        p.join(60)
        if p.is_alive():
            log.warning("%s did not stop; killing it", p.name)
            p.kill()
            p.join(5)


def _write_outputs(result: RunResult, config: SSAGConfig) -> None:
    import json

    from common.transport.accounting import balance

    rdir = result.run_dir
    episodes = [e for p in sorted((rdir / "actors").glob("*.jsonl")) for e in read_jsonl(p)]
    sent = {}
    for p in sorted((rdir / "actors").glob("*.status.json")):
        try:
            st = json.loads(p.read_text())
            sent[st["stream"]] = int(st["chunks"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            log.warning("actor status %s unreadable: %s", p, e)
    updates = read_jsonl(rdir / "learner.jsonl")
    summary = {
        "run_id": config.transport.run_id, "learner": result.status,
        "checkpoints": [{"version": n.version, "path": n.path, "sha256": n.content_hash}
                        for n in result.notices],
        "evaluator_latest": result.metrics[-1] if result.metrics else None,
        "training_episodes": len(episodes),
        "training_success_rate": (sum(e["success"] for e in episodes) / len(episodes)
                                  if episodes else None),
        "actors": [s.__dict__ for s in result.actor_stats],
        # sent = used + dropped + missing + pending + not_received, per actor stream
        "accounting": {**balance(result.status.get("streams", {}), sent),
                       "unattributed": result.status.get("unattributed", 0)},
    }
    write_json_atomic(rdir / "summary.json", summary)
    write_json_atomic(rdir / "evaluator_metrics.json", {"history": result.metrics})
    learning_curve(updates, episodes, result.metrics, rdir / "learning_curve.png")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python deploy/local_all.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--actors", type=int, default=max(1, (os.cpu_count() or 2) - 1))
    parser.add_argument("--envs", type=int, default=None, help="environments per actor")
    parser.add_argument("--in-process", action="store_true", help="threads, one process")
    parser.add_argument("--resume", action="store_true", help="continue the run's checkpoint")
    parser.add_argument("--max-updates", type=int, default=None, help="stop after N updates")
    parser.add_argument("--duration", type=float, default=None,
                        help=f"stop after S seconds (demo: {DEMO_DURATION_S:.0f})")
    parser.add_argument("--run-id", default=None, help="run folder / key namespace")
    parser.add_argument("--no-evaluator", action="store_true")
    parser.add_argument("--eval-episodes", type=int, default=3,
                        help="held-out episodes the evaluator plays per checkpoint")
    parser.add_argument("--no-demo", action="store_true", help="plain defaults, no time limit")
    parser.add_argument("--config", type=Path, default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--init-from", default=None, help="start the learner from this policy "
                        "file (ppo.init_from), e.g. common/policy/data/ssag-ppo-warmstart.pt")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(message)s")
    over = [] if args.no_demo else list(DEMO_OVERRIDES)
    run_id = args.run_id or time.strftime("local-%Y%m%d-%H%M%S")
    over.append(f"transport.run_id={run_id}")
    if args.envs is not None:
        over.append(f"services.envs_per_actor={args.envs}")
    if args.init_from:
        over.append(f"ppo.init_from={args.init_from}")
    config = load_config(args.config, over + list(args.overrides))
    if config.ppo.init_from:  # wrong shapes or a bad file fail here, before any actor starts
        from common.policy.network import PolicyNetwork
        from common.policy.ppo import load_policy

        try:
            load_policy(config.ppo.init_from, PolicyNetwork(config.policy, config.reasoning,
                                                            config.goals.goal_grid_size),
                        expert_pooling=config.policy.expert_pooling)
        except ValueError as e:
            print(f"error: --init-from: {e}", file=sys.stderr)
            return 2
    duration = args.duration
    if duration is None and not args.no_demo and args.max_updates is None:
        duration = DEMO_DURATION_S
    stop = threading.Event()
    install_stop_handlers(stop)
    print(f"run {run_id}: learner + {args.actors} actor(s)"
          f"{'' if args.no_evaluator else ' + evaluator'}"
          f"{' in one process' if args.in_process else ''}; Ctrl-C stops")
    res = run_local(config, args.actors, in_process=args.in_process, resume=args.resume,
                    max_updates=args.max_updates, duration=duration,
                    evaluator=not args.no_evaluator, eval_episodes=args.eval_episodes,
                    stop=stop)
    st = res.status
    print(f"done: version {st.get('version')}, {st.get('updates')} updates, "
          f"{st.get('env_steps')} env steps, {len(res.notices)} checkpoint notice(s); "
          f"outputs in {res.run_dir}/ (summary.json, learning_curve.png)")
    failed = {k: v for k, v in res.exit_codes.items() if v not in (0, None)}
    if failed:
        print(f"error: service process(es) failed: {failed}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
