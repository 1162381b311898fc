"""Waiting for a condition in tests of services that start asynchronously (Zenoh sessions,
processes): poll it with a bound instead of sleeping once and asserting."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable


def wait_until(cond: Callable[[], object], timeout: float, step: float = 0.02,
               procs: Iterable = ()) -> bool:
    """Whether ``cond()`` became true within ``timeout`` s, polled every ``step`` s; False at
    once if one of ``procs`` (``subprocess.Popen``) has exited with an error."""
    procs = tuple(procs)
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline or any(p.poll() not in (None, 0) for p in procs):
            return False
        time.sleep(step)
    return True
