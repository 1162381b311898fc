"""The packaged warm-start policies (``data/``), the defaults of ``ssag-ppo`` and ``semexp``.

``semexp.pt`` and ``ssag-ppo-warmstart.pt`` are the output of ``python -m common.policy pretrain
--out common/policy/data`` (TRAIN split only; the command, data sizes and per-epoch figures are
in ``<name>.metrics.json`` beside each file). ``ssag-ppo.pt`` is that warm start fine-tuned by
PPO in the service (``deploy/local_all.py --init-from common/policy/data/ssag-ppo-warmstart.pt``,
35 min on 2 cores, TRAIN split; commands and figures in ``ssag-ppo.metrics.json``).
"""

from __future__ import annotations

from pathlib import Path

DEFAULT_POLICY_DIR = Path(__file__).resolve().parent / "data"

#: Agent name → packaged policy file.
DEFAULT_POLICIES = {"ssag-ppo": DEFAULT_POLICY_DIR / "ssag-ppo.pt",
                    "semexp": DEFAULT_POLICY_DIR / "semexp.pt"}
#: The supervised warm start ``ssag-ppo.pt`` was fine-tuned from (``--init-from`` it).
WARM_START = DEFAULT_POLICY_DIR / "ssag-ppo-warmstart.pt"

__all__ = ["DEFAULT_POLICIES", "DEFAULT_POLICY_DIR", "WARM_START", "default_policy"]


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
