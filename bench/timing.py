"""Timing helpers shared by the benchmarks: one-core pinning and robust summaries."""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable

from common.compute_threads import limit_compute_threads


def pin_one_core() -> int | None:
    """Pin this process (and numba/torch/OpenCV/BLAS) to one core; returns the core or None."""
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    limit_compute_threads(1)
    if hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        core = cores[-1]
        os.sched_setaffinity(0, {core})
        return core
    return None


def time_calls(fn: Callable[[], object], n: int) -> list[float]:
    """Wall time in seconds of ``n`` consecutive calls of ``fn``."""
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def summary_ms(samples_s: list[float]) -> dict[str, float]:
    """Median, p10 and p90 of samples (seconds) in milliseconds."""
    xs = sorted(samples_s)
    q = statistics.quantiles(xs, n=10) if len(xs) >= 10 else [xs[0]] * 9
    return {"median_ms": round(1e3 * statistics.median(xs), 4),
            "p10_ms": round(1e3 * q[0], 4), "p90_ms": round(1e3 * q[-1], 4)}


def median_of_runs(values: list[float]) -> dict[str, float]:
    """Median, min and max over repeated runs of a whole benchmark block."""
    return {"median": round(statistics.median(values), 3), "min": round(min(values), 3),
            "max": round(max(values), 3), "runs": len(values)}
