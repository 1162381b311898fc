"""Policy and learning of §3.3-3.4 and §4.2, as pure modules (no transport, no services).

* :mod:`~common.policy.observation`: s_t from the perception state, batched collation;
* :mod:`~common.policy.network`: the dual-stream (CNN + GAT) recurrent actor-critic;
* :mod:`~common.policy.actions`: the action distribution π_θ refined by the PoE (Eq. 11);
* :mod:`~common.policy.reward`: Eq. (9-10), summed per global decision;
* :mod:`~common.policy.rollout`: the rollout buffer and GAE;
* :mod:`~common.policy.ppo`: the PPO update with the room-type auxiliary loss, checkpoints;
* :mod:`~common.policy.labels`, :mod:`~common.policy.pretrain_data`,
  :mod:`~common.policy.pretrain`: the supervised warm start of π_θ from privileged labels on
  TRAIN scenes (``python -m common.policy pretrain``); :mod:`~common.policy.defaults`: the
  packaged warm starts (``data/``), the defaults of ``ssag-ppo`` and ``semexp``.
"""
