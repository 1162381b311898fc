"""Command-line options shared by every command that reads scenes or a configuration.

``--config FILE`` (JSON or TOML), ``--set dotted.key=value`` (repeatable), and for scenes
``--r2v-dir DIR``, ``--procthor-dir DIR`` (defaults: the folders under ``../shared/data/``) and
``--split train|val|test|all`` (``all``: every scene of the given folders).
"""

from __future__ import annotations

import argparse
import sys

from common.config import ConfigError, SSAGConfig, load_config
from common.world.splits import SPLIT_CHOICES


def add_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None, help="JSON or TOML config file")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a config field, e.g. "
                        "env.noise.preset=off (repeatable)")


def add_threads_arg(parser: argparse.ArgumentParser) -> None:
    """``--threads N`` (N ≥ 1, default 1): the torch and OpenCV threads of one service process
    (:func:`common.compute_threads.limit_compute_threads`); 0 or less is refused by name."""
    parser.add_argument("--threads", type=_positive_int, default=1,
                        help="torch and OpenCV threads (default 1)")


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return n


def add_scene_args(parser: argparse.ArgumentParser, default_split: str = "val") -> None:
    add_config_args(parser)
    parser.add_argument("--r2v-dir", default=None, help="folder of R2V plan .txt files")
    parser.add_argument("--procthor-dir", default=None, help="folder of ProcTHOR house_*.json")
    parser.add_argument("--split", default=default_split, choices=SPLIT_CHOICES)
    parser.add_argument("--sources", default="r2v,procthor,generated",
                        help="comma-separated scene sources")


def config_from_args(args: argparse.Namespace) -> SSAGConfig:
    """The configuration the options name; a bad value exits with the field's name."""
    overrides = list(getattr(args, "overrides", []) or [])
    if getattr(args, "r2v_dir", None):
        overrides.append(f"world.r2v_dir={args.r2v_dir}")
    if getattr(args, "procthor_dir", None):
        overrides.append(f"world.procthor_dir={args.procthor_dir}")
    try:
        return load_config(getattr(args, "config", None), overrides)
    except ConfigError as e:
        sys.exit(f"error: {e}")


def sources_from_args(args: argparse.Namespace) -> tuple[str, ...]:
    from common.world.catalog import SOURCES

    srcs = tuple(s.strip() for s in args.sources.split(",") if s.strip())
    bad = [s for s in srcs if s not in SOURCES]
    if bad:
        sys.exit(f"error: unknown scene source(s) {bad}; expected some of {list(SOURCES)}")
    return srcs


def catalog_from_args(args: argparse.Namespace):
    """``(config, SceneCatalog)`` for the options of :func:`add_scene_args`."""
    from common.world.catalog import SceneCatalog

    cfg = config_from_args(args)
    return cfg, SceneCatalog(cfg.world, cfg.env.agent, sources=sources_from_args(args))


def load_scene_or_exit(catalog, name: str):
    """``(ref, scene)`` of the scene called ``name``; an unknown or rejected scene exits with a
    message naming it."""
    from common.world.scene import SceneRejected

    try:
        ref = catalog.find(name)
        return ref, catalog.load(ref)
    except KeyError as e:
        sys.exit(f"error: {e.args[0]}")
    except SceneRejected as e:
        sys.exit(f"error: scene {name} was rejected: {e}")
