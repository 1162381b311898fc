"""The evaluator service (issue 5): benchmarks every checkpoint the learner announces and
answers metric queries on ``ssag/<run>/metrics/**`` (:mod:`services.evaluator.evaluator`);
results are stored crash-safely under ``<run_dir>/eval`` (:mod:`services.evaluator.store`).
Run it with ``python -m services.evaluator``; ask it with ``python -m services.evaluator query
latest``."""

from __future__ import annotations

from services.evaluator.evaluator import COUNTERS, Evaluator, Outcome
from services.evaluator.queries import key_matches
from services.evaluator.store import EvalStore, atomic_write_bytes, atomic_write_json

__all__ = ["COUNTERS", "EvalStore", "Evaluator", "Outcome", "atomic_write_bytes",
           "atomic_write_json", "key_matches"]
