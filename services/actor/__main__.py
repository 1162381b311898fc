"""``python -m services.actor --actor-id a0 [--envs K] [--config F] [--set k=v ...]``.

Runs one actor until SIGINT/SIGTERM (or ``--duration`` seconds); the Zenoh session is
always closed. Multi-machine: ``--config deploy/actor.toml`` (client mode, router endpoints).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading

from common.cli import add_config_args, add_threads_arg, config_from_args
from services.runtime import install_stop_handlers


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m services.actor", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--actor-id", required=True, help="unique id, one key chunk (a0, ...)")
    parser.add_argument("--envs", type=int, default=None,
                        help="environments in this actor (services.envs_per_actor)")
    parser.add_argument("--seed", type=int, default=None, help="env/agent seed (config seed)")
    parser.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    add_threads_arg(parser)
    add_config_args(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s actor %(message)s")
    from common.compute_threads import limit_compute_threads
    from common.config import ConfigError

    if args.envs is not None:
        args.overrides.append(f"services.envs_per_actor={args.envs}")
    try:
        config = config_from_args(args)
        from services.actor.service import ActorService

        service = ActorService(config, args.actor_id, seed=args.seed)
    except (ConfigError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    limit_compute_threads(args.threads)
    stop = threading.Event()
    install_stop_handlers(stop)
    if args.duration is not None:
        timer = threading.Timer(args.duration, stop.set)
        timer.daemon = True
        timer.start()
    stats = service.run(stop)
    print(json.dumps({"actor": args.actor_id, **stats.__dict__}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
