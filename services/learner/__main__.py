"""``python -m services.learner [--resume] [--max-updates N] [--config F] [--set k=v ...]``.

Runs the learner until SIGINT/SIGTERM (or N updates); writes ``<runs_dir>/<run_id>/``
(checkpoints, learner.jsonl, learner_status.json, config.json). ``--resume`` continues from
the newest intact checkpoint of the run (version, updates, env steps and reject counts go on;
an unreadable newer one is moved to checkpoints/corrupt/, saying so) as a new incarnation, and
fails (exit 2) when there is none; without ``--resume`` a run folder holding checkpoints is
refused (exit 2), nothing in it changed.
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
    parser = argparse.ArgumentParser(prog="python -m services.learner", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--resume", action="store_true", help="continue the newest checkpoint")
    parser.add_argument("--max-updates", type=int, default=None, help="stop after N updates")
    add_threads_arg(parser)
    parser.add_argument("--init-from", default=None, help="start from this policy file "
                        "(ppo.init_from), e.g. common/policy/data/ssag-ppo-warmstart.pt")
    add_config_args(parser)
    args = parser.parse_args(argv)
    if args.init_from:
        args.overrides.append(f"ppo.init_from={args.init_from}")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s learner %(message)s")
    from common.compute_threads import limit_compute_threads
    from common.config import ConfigError

    try:
        config = config_from_args(args)
        from services.learner.service import LearnerService

        service = LearnerService(config, resume=args.resume, max_updates=args.max_updates)
    except (ConfigError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    limit_compute_threads(args.threads)
    stop = threading.Event()
    install_stop_handlers(stop)
    core = service.run(stop)
    print(json.dumps(core.counters()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
