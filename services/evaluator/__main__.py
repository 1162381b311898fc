"""``python -m services.evaluator``: the evaluator service, and ``query`` to ask it.

Service::

    python -m services.evaluator [--episodes N] [--split val] [--run-dir runs/<run id>]
                                 [--connect tcp/HOST:PORT ...] [--config F] [--set K=V ...]

benchmarks every checkpoint announced on ``ssag/<run>/checkpoint`` on ``N`` held-out episodes
(``val``; ``--split test`` only for a final report), stores the results under
``<run-dir>/eval/`` and answers ``get`` on ``ssag/<run>/metrics/**``. Ctrl-C stops it cleanly.

Query (any Zenoh client can ask the same keys; the replies are JSON text)::

    python -m services.evaluator query latest|v/<N>|category/<cat>|all [--timeout S]
                                       [--connect tcp/HOST:PORT ...]

prints the JSON reply (``all``: one object of every key); exits 1 with an error naming the key
if nothing answers within the timeout or the evaluator answers with an error.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TextIO

from common.cli import (
    add_config_args,
    add_scene_args,
    add_threads_arg,
    config_from_args,
    sources_from_args,
)
from common.config import SSAGConfig
from common.transport.codec import MessageError
from common.transport.keys import KeyExprError, RunKeys
from common.transport.messages import parse_metrics

log = logging.getLogger("services.evaluator")


def _transport_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable; "
                        "adds to transport.connect)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh listen endpoint (repeatable; replaces transport.listen)")
    p.add_argument("--run", default=None, help="run id (default: transport.run_id)")


def _config(args: argparse.Namespace) -> SSAGConfig:
    cfg = config_from_args(args)
    t = cfg.transport
    update = {}
    if args.connect:
        update["connect"] = (*t.connect, *args.connect)
    if args.listen:
        update["listen"] = tuple(args.listen)
    if args.run:
        update["run_id"] = args.run
    if not update:
        return cfg
    from common.config import ConfigError, load_config

    try:  # re-validate so that a bad endpoint or run id fails naming the field
        return load_config(base={**cfg.model_dump(mode="json"),
                                 "transport": {**t.model_dump(mode="json"), **update}})
    except ConfigError as e:
        sys.exit(f"error: {e}")


# ---- service ----------------------------------------------------------------------------


def serve(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m services.evaluator",
                                description="SSAG evaluator service (issue 5).")
    add_scene_args(p, default_split="val")
    _transport_args(p)
    p.add_argument("--episodes", type=int, default=40, help="held-out episodes per checkpoint")
    p.add_argument("--min-start-distance", type=float, default=3.0,
                   help="m; the episodes start at least this far from the goal")
    p.add_argument("--baseline", default="ssag",
                   help="agent played once on the same episodes; every version is reported "
                        "paired against it ('none': no baseline)")
    p.add_argument("--seed", type=int, default=0, help="episode-set seed")
    p.add_argument("--run-dir", default=None,
                   help="run folder (default: <services.runs_dir>/<run id>, i.e. runs/<run id>)")
    p.add_argument("--id", default=None, help="evaluator id (liveliness token)")
    p.add_argument("--checkpoint-root", default=None,
                   help="folder of the learner's policy_vNNNNNN.pt files, read when the "
                        "learner does not serve a version over Zenoh (default: "
                        "<run-dir>/checkpoints)")
    add_threads_arg(p)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.split == "all":
        sys.exit("error: --split all would include the test split; choose train, val or test")
    if args.episodes < 1:
        sys.exit(f"error: --episodes must be >= 1, got {args.episodes}")
    cfg = _config(args)
    run_dir = Path(args.run_dir) if args.run_dir else \
        Path(cfg.services.runs_dir) / cfg.transport.run_id

    from common.compute_threads import limit_compute_threads
    from common.transport.session import TransportError, open_session
    from services.evaluator.evaluator import Evaluator

    limit_compute_threads(args.threads)
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        with open_session(cfg.transport) as session:
            with Evaluator(cfg, session, run_dir, episodes=args.episodes, split=args.split,
                           min_start_distance=args.min_start_distance,
                           baseline=None if args.baseline == "none" else args.baseline,
                           seed=args.seed, sources=sources_from_args(args),
                           evaluator_id=args.id, checkpoint_root=args.checkpoint_root) as ev:
                if cfg.transport.adminspace:
                    log.info("listening on %s; run %s; store %s", session.locators(),
                             cfg.transport.run_id, ev.store.root)
                ev.run_forever(stop)
                log.info("stopped; counters %s", ev.stats())
    except (TransportError, KeyExprError, ValueError) as e:
        sys.exit(f"error: {e}")
    return 0


# ---- query ------------------------------------------------------------------------------


def selector(keys: RunKeys, what: str) -> str:
    """The key expression of ``latest``, ``v/<N>``, ``category/<cat>`` or ``all``."""
    if what == "all":
        return keys.metrics_all
    if what == "latest":
        return keys.metrics_latest
    if what.startswith("v/") and what[2:].isdigit() and what[2:].isascii():
        return keys.metrics_version(int(what[2:]))
    if what.startswith("category/") and len(what) > len("category/"):
        return keys.metrics_category(what[len("category/"):])
    raise KeyExprError(f"cannot ask for {what!r}: use latest, v/<N>, category/<cat> or all")


def query(cfg: SSAGConfig, what: str, timeout: float, out: TextIO | None = None) -> int:
    """Ask the evaluator for ``what`` and print the JSON reply; 0 on success, 1 (with an error
    on stderr) if nothing answered within ``timeout`` s or the reply is an error."""
    from common.transport.session import open_session

    keys = RunKeys(cfg.transport.run_id)
    sel = selector(keys, what)
    deadline = time.monotonic() + timeout
    replies, errors = [], []
    with open_session(cfg.transport) as session:
        # A get sent before the connection (and the evaluator's queryable declaration) is
        # known returns at once with nothing: ask again until something answers or time is up.
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            replies, errors = session.get(sel, timeout=left)
            if replies or errors:
                break
            time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
    forged = [r for r in replies if r.auth is not None]
    replies = [r for r in replies if r.auth is None]
    if forged:
        print(f"warning: {len(forged)} repl(ies) to {sel} dropped: "
              + ", ".join(sorted({r.auth for r in forged})), file=sys.stderr)
    if errors and not replies:
        print(f"error: {sel}: " + "; ".join(errors), file=sys.stderr)
        return 1
    if not replies:
        print(f"error: nothing answered {sel} within {timeout:g} s (is the evaluator of run "
              f"{cfg.transport.run_id!r} running, and reachable through connect endpoints "
              f"{list(cfg.transport.connect)}?)", file=sys.stderr)
        return 1
    limit = cfg.transport.max_message_bytes
    try:
        parsed = [(r.key, parse_metrics(r.payload, limit)) for r in replies]
    except MessageError as e:
        print(f"error: {sel}: the reply is not metrics JSON ({e})", file=sys.stderr)
        return 1
    if what == "all":
        obj: dict = dict(sorted(parsed))
    else:  # several evaluators may answer: the highest version wins
        obj = max((m for _, m in parsed), key=lambda m: m.get("version") or -1)
    print(json.dumps(obj, indent=2, sort_keys=True, ensure_ascii=False),
          file=out if out is not None else sys.stdout)  # resolved now: stdout may change
    return 0


def query_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m services.evaluator query",
                                description="Print the evaluator's metrics (JSON).")
    p.add_argument("what", help="latest | v/<N> | category/<cat> | all")
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for a reply")
    add_config_args(p)
    _transport_args(p)
    args = p.parse_args(argv)
    if not args.timeout > 0:
        sys.exit(f"error: --timeout must be > 0, got {args.timeout}")
    cfg = _config(args)
    from common.transport.session import TransportError

    try:
        return query(cfg, args.what, args.timeout)
    except (KeyExprError, TransportError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "query":
        return query_main(argv[1:])
    return serve(argv)


if __name__ == "__main__":
    sys.exit(main())
