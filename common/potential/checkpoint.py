"""Goal-distance network files: weights, the :class:`~common.config.PotentialConfig` and grid
they were built with, and training metrics, in one ``torch.save`` file that loads with
``weights_only=True``.

Layout: ``{"format": FORMAT, "state_dict": {name: tensor}, "config": JSON str, "map_size": int,
"grid": int, "metrics": JSON str}``. :func:`load_potential` raises :class:`PotentialFileError`
naming the file and what is wrong. The packaged network is ``data/potential_default.pt``
(``python -m common.potential train --out common/potential/data``; figures in its
``.metrics.json``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from common.config import PotentialConfig
from common.potential.model import GoalDistanceNet
from common.torch_files import read_format_file, write_atomically

FORMAT = "ssag.potential/1"
DEFAULT_POTENTIAL = Path(__file__).resolve().parent / "data" / "potential_default.pt"

__all__ = ["DEFAULT_POTENTIAL", "FORMAT", "PotentialFileError", "load_potential",
           "save_potential"]


class PotentialFileError(ValueError):
    """A goal-distance network file that cannot be used; the message names it."""


def save_potential(path: str | os.PathLike[str], net: GoalDistanceNet,
                   metrics: dict[str, Any] | None = None) -> None:
    """Write ``net`` and ``metrics`` atomically to ``path`` (and ``metrics`` as JSON beside
    it, ``<stem>.metrics.json``)."""
    path = Path(path)
    blob = {"format": FORMAT,
            "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
            "config": net.config.model_dump_json(exclude={"training", "checkpoint"}),
            "map_size": net.map_size, "grid": net.grid,
            "metrics": json.dumps(metrics or {})}
    write_atomically(path, blob)
    path.with_suffix(".metrics.json").write_text(json.dumps(metrics or {}, indent=1))


def load_potential(path: str | os.PathLike[str] | None = None,
                   grid: int | None = None) -> GoalDistanceNet:
    """The network of ``path`` (None: the packaged one) in eval mode, with its own settings;
    ``grid`` (the goal grid G the agent uses) must match the file's when given."""
    path = Path(path) if path is not None else DEFAULT_POTENTIAL
    if not path.is_file():
        raise PotentialFileError(f"potential.checkpoint {path} does not exist; make one with "
                                 "`python -m common.potential train --out DIR`")
    blob = read_format_file(path, "potential.checkpoint", FORMAT, "goal-distance network file",
                            {"state_dict": dict, "config": str, "metrics": str,
                             "map_size": int, "grid": int}, PotentialFileError)
    if grid is not None and blob["grid"] != grid:
        raise PotentialFileError(f"potential.checkpoint {path}: made for a {blob['grid']}×"
                                 f"{blob['grid']} goal grid, the agent uses {grid}×{grid}")
    try:
        config = PotentialConfig.model_validate_json(blob["config"])
        net = GoalDistanceNet(config, blob["map_size"], blob["grid"])
        net.load_state_dict(blob["state_dict"], strict=True)
    except (ValidationError, ValueError, RuntimeError) as e:
        raise PotentialFileError(f"potential.checkpoint {path}: does not fit its model: "
                                 f"{str(e).splitlines()[0]}") from None
    net.metrics = json.loads(blob["metrics"])
    return net.eval()
