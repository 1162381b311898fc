"""The packaged warm-start policies (``data/``), the defaults of ``ssag-ppo`` and ``semexp``.

Both are the output of ``python -m common.policy pretrain --out common/policy/data`` (TRAIN
split only; the command, data sizes and per-epoch figures are in ``<name>.metrics.json``
beside each file).
"""

from __future__ import annotations

from pathlib import Path

DEFAULT_POLICY_DIR = Path(__file__).resolve().parent / "data"

#: Agent name → packaged policy file.
DEFAULT_POLICIES = {"ssag-ppo": DEFAULT_POLICY_DIR / "ssag-ppo.pt",
                    "semexp": DEFAULT_POLICY_DIR / "semexp.pt"}

__all__ = ["DEFAULT_POLICIES", "DEFAULT_POLICY_DIR", "default_policy"]


def default_policy(agent: str) -> Path:
    """The packaged policy file of ``agent``; a clear error when it is not there."""
    try:
        path = DEFAULT_POLICIES[agent]
    except KeyError:
        raise ValueError(f"no packaged policy for agent {agent!r}; known: "
                         f"{sorted(DEFAULT_POLICIES)}") from None
    if not path.is_file():
        raise ValueError(f"no packaged policy at {path}; make it with `python -m common.policy "
                         "pretrain --out common/policy/data` or pass policy.checkpoint")
    return path
