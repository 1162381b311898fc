"""The actor: K training environments with the recording SSAG PPO agent, publishing
trajectory chunks and applying the learner's weights (``python -m services.actor``)."""

from services.actor.actor import ActorLoop, TrainingAgent, chunk_from_decisions, train_envs

__all__ = ["ActorLoop", "TrainingAgent", "chunk_from_decisions", "train_envs"]
