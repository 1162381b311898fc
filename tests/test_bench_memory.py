"""``bench memory``: the RSS reader and the flatness verdict against hand-made samples."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys

from bench.memory import _children, judge, rss_kib


def test_rss_is_read_from_proc_and_grows_with_a_held_allocation():
    before = rss_kib(os.getpid())
    block = bytearray(64 * 2**20)  # 64 MiB, touched
    block[::4096] = b"\1" * len(block[::4096])
    after = rss_kib(os.getpid())
    assert before is not None and after is not None and after - before >= 60 * 1024
    assert rss_kib(2**22 + 12345) is None  # no such process


def test_flat_within_tolerance_of_the_reference_minute_and_drift_is_signed():
    samples = [{"minute": m, "learner": v, "actor": a} for m, v, a in [
        (1, 500, 100), (5, 1000, 200), (10, 1080, 210), (20, 1099, 190), (30, 1050, 230)]]
    got = judge(samples, 5.0, 0.10, ("learner", "actor"))
    assert got["flat_learner"] is True and got["max_drift_learner"] == 0.099
    assert got["flat_actor"] is False and got["max_drift_actor"] == 0.15  # 230 vs 200
    assert judge(samples[:1], 5.0, 0.10, ("learner",)) == {"flat_learner": None}
    line = [{"minute": m, "actor": 1024 * (100 + 2 * m)} for m in range(5, 31)]  # 2 MiB/min
    assert judge(line, 5.0, 0.10, ("actor",))["slope_mib_per_min_actor"] == 2.0


def test_spawn_children_are_found_in_start_order():
    code = ("import multiprocessing as mp, time\n"
            "if __name__ == '__main__':\n"
            "    ctx = mp.get_context('spawn')\n"
            "    ps = [ctx.Process(target=time.sleep, args=(20,)) for _ in range(2)]\n"
            "    for p in ps: p.start(); time.sleep(0.3)\n"
            "    print(' '.join(str(p.pid) for p in ps), flush=True)\n"
            "    time.sleep(20)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    pids: list[int] = []
    try:
        pids = [int(x) for x in proc.stdout.readline().split()]
        assert _children(proc.pid) == pids
    finally:
        for pid in pids:  # the children would outlive a killed parent
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        proc.kill()
        proc.wait()
