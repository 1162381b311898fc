"""The learner: PPO on the actors' chunks, versioned weights, checkpoints
(``python -m services.learner``)."""

from services.learner.learner import LearnerCore, rollout_from_chunks

__all__ = ["LearnerCore", "rollout_from_chunks"]
