"""Flat memory: the resident set of a long ``deploy/local_all.py`` run with one actor (issue 12).

Starts ``python deploy/local_all.py --actors 1 --duration S --no-demo --run-id RUN`` (plus any
``--set``), finds its learner, actor and evaluator processes (its ``spawn`` children in start
order: learner, actors, evaluator; multiprocessing's resource tracker skipped) and reads each
one's ``VmRSS`` from ``/proc/PID/status`` every ``--interval`` s (60: once a minute). It prints
one table row per sample and, at the end, whether each role's RSS stayed within
``--tolerance`` (10 %) of its value at minute ``--reference-minute`` (5), the issue's check
for the learner and the actor; the evaluator gets the same figures, outside the goal.

``flat_<role>``: every sample from the reference minute on lies within the tolerance of the
reference value; ``max_drift_<role>``: the largest relative difference (signed) seen;
``slope_mib_per_min_<role>``: the least-squares trend over those samples (a leak shows as a
steady slope, one high sample as a drift without one).
The run's own folder is ``runs/<RUN>/`` (``services.runs_dir``); it is left there.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROLES_JUDGED = ("learner", "actor")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--minutes", type=float, default=30.0, help="length of the run")
    p.add_argument("--interval", type=float, default=60.0, help="s between samples")
    p.add_argument("--reference-minute", type=float, default=5.0)
    p.add_argument("--tolerance", type=float, default=0.10, help="allowed relative drift")
    p.add_argument("--run-id", default=None, help="default: memory-<unix time>")
    p.add_argument("--no-evaluator", action="store_true")
    p.add_argument("--set", dest="overrides", action="append", default=[])


def rss_kib(pid: int) -> int | None:
    """``VmRSS`` of ``pid`` in KiB from ``/proc/PID/status``; None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def _children(parent: int) -> list[int]:
    """The ``spawn`` children of ``parent`` in start order (the resource tracker left out)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
        if int(fields[1]) != parent or "spawn_main" not in cmd or "resource_tracker" in cmd:
            continue
        found.append((int(fields[19]), int(entry.name)))  # starttime (field 22), pid
    return [pid for _, pid in sorted(found)]


def _roles(pids: list[int], evaluator: bool) -> dict[str, int]:
    names = ["learner", "actor", "evaluator"] if evaluator else ["learner", "actor"]
    return dict(zip(names, pids, strict=False))


def judge(samples: list[dict], reference_minute: float, tolerance: float,
          roles: tuple[str, ...]) -> dict:
    """Per role: its RSS at the first sample at or after ``reference_minute``, the largest
    signed relative drift from it over the later samples and whether all lie within
    ``tolerance`` (None when the run was too short to have a reference sample)."""
    out: dict = {}
    for role in roles:
        series = [(s["minute"], s[role]) for s in samples if s.get(role) is not None]
        later = [(m, v) for m, v in series if m >= reference_minute - 1e-6]
        if not later:
            out[f"flat_{role}"] = None
            continue
        ref = later[0][1]
        drifts = [(v - ref) / ref for _, v in later]
        worst = max(drifts, key=abs)
        out[f"reference_rss_mib_{role}"] = round(ref / 1024, 1)
        out[f"max_drift_{role}"] = round(worst, 4)
        out[f"flat_{role}"] = bool(abs(worst) <= tolerance)
        out[f"slope_mib_per_min_{role}"] = _slope(later)
    return out


def _slope(series: list[tuple[float, float]]) -> float | None:
    """Least-squares MiB per minute of ``(minute, KiB)`` samples: a leak grows steadily, while
    an allocator's ups and downs (a PPO update's tensors) average out."""
    if len(series) < 2:
        return None
    n = len(series)
    mx = sum(m for m, _ in series) / n
    my = sum(v for _, v in series) / n
    sxx = sum((m - mx) ** 2 for m, _ in series)
    sxy = sum((m - mx) * (v - my) for m, v in series)
    return round(sxy / sxx / 1024, 3) if sxx else None


def run(args: argparse.Namespace) -> dict:
    run_id = args.run_id or f"memory-{int(time.time())}"
    duration = args.minutes * 60.0
    root = Path(__file__).resolve().parents[1]
    cmd = [sys.executable, str(root / "deploy" / "local_all.py"), "--actors", "1",
           "--duration", str(duration), "--no-demo", "--run-id", run_id]
    if args.no_evaluator:
        cmd.append("--no-evaluator")
    for o in args.overrides:
        cmd += ["--set", o]
    evaluator = not args.no_evaluator
    log = Path(f"/tmp/{run_id}.log")
    with log.open("wb") as out:
        proc = subprocess.Popen(cmd, cwd=root, stdout=out, stderr=subprocess.STDOUT)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # → KeyboardInterrupt
    samples: list[dict] = []
    print(f"{'minute':>6} {'learner MiB':>12} {'actor MiB':>10} {'evaluator MiB':>14}",
          flush=True)
    t0 = time.monotonic()
    roles: dict[str, int] = {}
    try:
        next_at = 0.0
        while proc.poll() is None:
            now = time.monotonic() - t0
            if len(roles) < (3 if evaluator else 2):
                roles = _roles(_children(proc.pid), evaluator)
            if now >= next_at and now > 0:
                row = {"minute": round(now / 60.0, 2)}
                row.update({r: rss_kib(pid) for r, pid in roles.items()})
                samples.append(row)
                cells = [f"{row.get(r) / 1024:.1f}" if row.get(r) else "-"
                         for r in ("learner", "actor", "evaluator")]
                print(f"{row['minute']:>6} {cells[0]:>12} {cells[1]:>10} {cells[2]:>14}",
                      flush=True)
                next_at += args.interval
            time.sleep(min(1.0, max(0.05, next_at - now)))
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: stop the run cleanly (it handles SIGTERM;
        proc.terminate()        # SIGINT is ignored by a run started in the background)
    finally:
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
    result = {"run_id": run_id, "minutes": args.minutes, "interval_s": args.interval,
              "exit_code": proc.returncode, "pids": roles, "log": str(log),
              "samples": samples, "reference_minute": args.reference_minute,
              "tolerance": args.tolerance}
    result.update(judge(samples, args.reference_minute, args.tolerance, ROLES_JUDGED))
    if evaluator:
        result.update({k: v for k, v in judge(samples, args.reference_minute, args.tolerance,
                                              ("evaluator",)).items()})
    result["cpu_count"] = os.cpu_count()
    return result
