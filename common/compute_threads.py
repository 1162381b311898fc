"""How many threads one process's compute libraries may use.

Here few cores are shared by many processes: actors, the learner, the evaluator, benchmark
and collection workers. Each library's default pool of one thread per core oversubscribes
them. Torch's intra-op pool was already limited. OpenCV keeps its own pool, used by the
planner's and segmentation's `dilate`, `connectedComponents` and `distanceTransform`, and it
was not limited.

Measured with one training actor (`ActorLoop`, 2 envs) on the 2-core machine, OpenCV at its
default 2 threads against 1 (issue 12):
- 13.8–14.5 ms CPU per env step against 10.3–11.3 (three interleaved pairs), at the same
  wall time within the noise (11.1–11.4 against 10.3–11.3 ms): a quarter of a core spent on
  thread hand-offs;
- 3,000 steps (18 episodes) hash to the same chunks either way.
"""

from __future__ import annotations

__all__ = ["limit_compute_threads"]


def limit_compute_threads(n: int) -> None:
    """Let torch's intra-op pool and OpenCV's pool use at most ``n`` (≥ 1) threads each."""
    import cv2
    import torch

    n = max(1, int(n))
    torch.set_num_threads(n)
    cv2.setNumThreads(n)
