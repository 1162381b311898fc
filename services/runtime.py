"""Glue shared by the service shells (``python -m services.actor`` / ``services.learner``):
command-line config loading, stop signals, the run folder and small file helpers.

Nothing here imports Zenoh; the shells open their sessions with
:func:`common.transport.session.open_session` themselves.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from common.cli import add_config_args, config_from_args
from common.config import SSAGConfig

log = logging.getLogger(__name__)

__all__ = ["LEARNER_ID", "RateMeter", "add_config_args", "append_jsonl", "config_from_args",
           "free_loopback_port", "install_stop_handlers", "read_jsonl", "run_dir",
           "run_module_main", "write_json_atomic",
           "write_text_durable", "fsync_dir"]

LEARNER_ID = "main"


def install_stop_handlers(stop: threading.Event) -> None:
    """SIGINT and SIGTERM set ``stop`` (the service loop then closes its session cleanly);
    a second SIGINT raises ``KeyboardInterrupt`` as usual. Main thread only."""

    def handler(signum: int, _frame: object) -> None:
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        log.info("signal %s: stopping", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def run_dir(config: SSAGConfig) -> Path:
    """``<services.runs_dir>/<transport.run_id>/`` (created)."""
    p = Path(config.services.runs_dir) / config.transport.run_id
    p.mkdir(parents=True, exist_ok=True)
    return p


def fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (POSIX); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_text_durable(path: Path, text: str) -> None:
    """Write ``text`` through a temp file, fsync, rename and fsync of the folder: after a
    crash the file holds the old text or the new, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    fsync_dir(path.parent)


def write_json_atomic(path: Path, obj: Mapping[str, Any]) -> None:
    """Write ``obj`` as JSON durably (:func:`write_text_durable`: readers and crashes never
    see half a file)."""
    write_text_durable(path, json.dumps(obj, indent=1, sort_keys=True, allow_nan=False,
                                        default=str))


def append_jsonl(path: Path, obj: Mapping[str, Any]) -> None:
    """Append one JSON line (non-finite floats become ``null``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        f.write(json.dumps(_finite(obj), sort_keys=True, allow_nan=False) + "\n")


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """Every complete JSON line of ``path`` ([] when missing; a torn last line is skipped)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def _finite(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and (obj != obj or obj in (float("inf"), float("-inf"))):
        return None
    return obj


class RateMeter:
    """Events per second over the whole run and since the last :meth:`window` call."""

    def __init__(self) -> None:
        self.t0 = self._last_t = time.monotonic()
        self.total = 0
        self._last_n = 0

    def add(self, n: int) -> None:
        self.total += n

    @property
    def overall(self) -> float:
        dt = time.monotonic() - self.t0
        return self.total / dt if dt > 0 else 0.0

    def window(self) -> float:
        now = time.monotonic()
        dt, dn = now - self._last_t, self.total - self._last_n
        self._last_t, self._last_n = now, self.total
        return dn / dt if dt > 0 else 0.0


def run_module_main(module: str, argv: list[str]) -> None:
    """Import ``module`` and exit with ``main(argv)`` (a spawn-process target)."""
    import importlib
    import sys

    sys.exit(importlib.import_module(module).main(argv))


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 free right now (the OS picks it)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
