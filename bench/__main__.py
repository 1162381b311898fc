"""``python -m bench NAME [--json] [options]``: run a benchmark (see ``--help`` per name)."""

from __future__ import annotations

import argparse
import importlib
import json
import sys

#: benchmark name → module implementing ``add_arguments(parser)`` and ``run(args) -> dict``.
BENCHMARKS: dict[str, str] = {
    "world": "bench.world",
    "rooms": "bench.rooms",
    "mapping": "bench.mapping",
    "nav": "bench.nav",
    "agent": "bench.agent",
    "train": "bench.train",
    "phases": "bench.phases",
    "frontiers": "bench.frontiers",
    "clearance": "bench.clearance",
    "memory": "bench.memory",
    "table2": "bench.table2",
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in BENCHMARKS:
        names = ", ".join(sorted(BENCHMARKS))
        if argv and argv[0] not in ("-h", "--help"):
            print(f"error: unknown benchmark {argv[0]!r}; choose one of: {names}",
                  file=sys.stderr)
            return 2
        print(f"usage: python -m bench NAME [--json] [options]\nbenchmarks: {names}")
        return 0
    name = argv.pop(0)
    module = importlib.import_module(BENCHMARKS[name])
    parser = argparse.ArgumentParser(prog=f"python -m bench {name}", description=module.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="end with one JSON object line")
    module.add_arguments(parser)
    args = parser.parse_args(argv)
    result = module.run(args)
    result = {"benchmark": name, **result}
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
