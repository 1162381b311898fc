"""Model files as one ``torch.save`` dict with a ``format`` tag: written atomically, read with
``weights_only=True`` (no pickle of code), every failure an error that names the file.

Used by the reasoner checkpoints (:mod:`common.reasoning.checkpoint`) and the goal-distance
network files (:mod:`common.potential.checkpoint`).
"""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import torch

__all__ = ["read_format_file", "write_atomically"]


def write_atomically(path: str | os.PathLike[str], blob: dict[str, Any]) -> None:
    """``torch.save(blob)`` to a temporary file beside ``path``, then rename it over ``path``:
    a reader never sees half a file, and an interrupted write leaves the old one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".pt.tmp")
    os.close(fd)
    try:
        torch.save(blob, tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def read_format_file(path: Path, label: str, fmt: str, kind: str,
                     fields: dict[str, type], error: type[Exception]) -> dict[str, Any]:
    """The dict of ``path`` (``torch.load(weights_only=True)``) whose ``format`` is ``fmt``
    and whose ``fields`` have their types; otherwise ``error`` naming ``label`` and the file
    (``kind``: what such a file is called in the message)."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, OSError, EOFError, ValueError, zipfile.BadZipFile,
            pickle.UnpicklingError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise error(f"{label} {path} cannot be read as a torch file (weights_only=True): "
                    f"{first}") from None
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise error(f"{label} {path} is not a {kind}: format {got!r}, expected {fmt!r}")
    for key, t in fields.items():
        if not isinstance(blob.get(key), t):
            raise error(f"{label} {path}: field {key!r} missing or not a {t.__name__}")
    return blob
