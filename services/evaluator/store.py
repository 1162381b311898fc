"""Crash-safe store of the evaluator's results: ``<run_dir>/eval/v<N>.json`` plus ``index.json``.

* one JSON file per evaluated policy version (the truth); ``index.json`` lists the versions,
  the newest one and the evaluator's counters, for people and other tools;
* every file is written by :func:`atomic_write_bytes` (temp file in the same folder, flush,
  ``fsync``, ``os.replace``, ``fsync`` of the folder): a crash at any moment leaves either the
  old file or the new one, never a torn one; a stray temp file of a crashed write is ignored
  and removed on the next load;
* :meth:`EvalStore.load` (called by the constructor) rebuilds the state from the ``v<N>.json``
  files alone, so a missing or stale index costs nothing. A version file that does not parse
  (written by something else) is reported in :attr:`EvalStore.unreadable` and skipped.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from services.runtime import fsync_dir

log = logging.getLogger(__name__)

VERSION_FILE = re.compile(r"^v(\d+)\.json$")
INDEX_FILE = "index.json"
TEMP_SUFFIX = ".tmp"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers (and a crash) see the old or the new content.

    The temp file lives in the same folder (``os.replace`` is atomic only within one file
    system) and is removed if anything fails before the rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_dir(path.parent)


def atomic_write_json(path: Path, obj: Any) -> None:
    """:func:`atomic_write_bytes` of ``obj`` as UTF-8 JSON text (NaN refused: JSON has none)."""
    text = json.dumps(obj, sort_keys=True, indent=1, allow_nan=False, ensure_ascii=False)
    atomic_write_bytes(path, (text + "\n").encode("utf-8"))


class EvalStore:
    """Evaluation records by policy version under ``root`` (``<run_dir>/eval``).

    A record is a JSON object with an int ``version`` field (the evaluator's metrics dict)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        self._records: dict[int, dict[str, Any]] = {}
        self.unreadable: list[str] = []
        self.load()

    # --- reading ------------------------------------------------------------------------------
    def load(self) -> None:
        """(Re)read every ``v<N>.json``; remove temp files left by a crashed write."""
        self._records.clear()
        self.unreadable = []
        if not self.root.is_dir():
            return
        for p in sorted(self.root.iterdir()):
            if p.name.endswith(TEMP_SUFFIX) and p.name.startswith("."):
                with contextlib.suppress(OSError):
                    p.unlink()
                log.info("removed %s (temp file of an interrupted write)", p)
                continue
            m = VERSION_FILE.match(p.name)
            if not m:
                continue
            try:
                rec = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError) as e:
                self.unreadable.append(p.name)
                log.warning("skipping unreadable evaluation record %s: %s", p, e)
                continue
            if not isinstance(rec, dict) or rec.get("version") != int(m.group(1)):
                self.unreadable.append(p.name)
                log.warning("skipping %s: not a record of version %s", p, m.group(1))
                continue
            self._records[int(m.group(1))] = rec

    def versions(self) -> list[int]:
        """Evaluated versions, ascending."""
        return sorted(self._records)

    def has(self, version: int, incarnation: int | None = None) -> bool:
        """Whether ``version`` is stored (of learner ``incarnation``, when given)."""
        rec = self._records.get(version)
        return rec is not None and (incarnation is None
                                    or rec.get("incarnation", 0) == incarnation)

    def get(self, version: int) -> dict[str, Any] | None:
        return self._records.get(version)

    def latest(self) -> dict[str, Any] | None:
        """The record of the highest evaluated version (None before the first)."""
        return self._records[max(self._records)] if self._records else None

    def path_of(self, version: int) -> Path:
        return self.root / f"v{version}.json"

    # --- writing ------------------------------------------------------------------------------
    def put(self, record: Mapping[str, Any], counters: Mapping[str, int] | None = None) -> Path:
        """Store ``record`` (its ``version`` names the file), then rewrite the index."""
        version = record.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 0:
            raise ValueError(f"an evaluation record needs an int version >= 0, got {version!r}")
        rec = dict(record)
        path = self.path_of(version)
        old = self._records.get(version)
        if old is not None and old.get("incarnation", 0) != rec.get("incarnation", 0):
            # the same number from another learner incarnation (a restart that lost versions):
            # the old record is kept beside, under a name load() does not read
            aside = self.root / f"v{version}.i{old.get('incarnation', 0)}.json"
            os.replace(path, aside)
            log.info("v%d of incarnation %s kept as %s", version, old.get("incarnation"), aside)
        atomic_write_json(path, rec)
        self._records[version] = rec
        self.write_index(counters)
        return path

    def write_index(self, counters: Mapping[str, int] | None = None) -> None:
        """``index.json``: versions, the newest one with its headline metrics, counters."""
        latest = self.latest()
        index = {
            "versions": self.versions(),
            "latest": None if latest is None else latest["version"],
            "headline": {str(v): {k: r.get(k) for k in ("SR", "SPL", "DTS", "episodes")}
                         for v, r in sorted(self._records.items())},
            "counters": dict(counters or {}),
        }
        atomic_write_json(self.root / INDEX_FILE, index)
