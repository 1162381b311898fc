"""What ``bench nav`` writes: Markdown tables, the SPL/SR-against-distance PNG, run records and
the side-by-side comparison of two runs (``--compare``)."""

from __future__ import annotations

import json
import math
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from common.agents.harness import EpisodeResult
from common.agents.summary import METRICS, by_start_distance, paired_comparison

#: Schema of ``nav.json``.
NAV_SCHEMA = "ssag.bench_nav/1"


def _ci(a: Mapping[str, float], fmt: str = ".3f") -> str:
    return f"{a['mean']:{fmt}} [{a['ci_low']:{fmt}}, {a['ci_high']:{fmt}}]"


def agent_table(rows: Sequence[tuple[str, dict]], key_name: str) -> list[str]:
    lines = [f"| {key_name} | n | SR | SPL | DTS (m) |", "|---|---|---|---|---|"]
    for key, agg in rows:
        cells = [_ci(agg[m]) for m in METRICS]
        lines.append(f"| {key} | {int(agg['success']['n'])} | " + " | ".join(cells) + " |")
    return lines


def signed_interval(d: Mapping[str, float]) -> str:
    """``+0.012 [-0.018, +0.043]``: a paired difference with its 95 % interval."""
    return f"{d['diff']:+.3f} [{d['ci_low']:+.3f}, {d['ci_high']:+.3f}]"


def paired_lines(paired: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The paired table: per pair ΔSR, ΔSPL, ΔDTS with 95 % paired intervals, SPL ratio."""
    lines = ["| a − b | episodes | ΔSR | ΔSPL | ΔDTS (m) | SPL a / b |",
             "|---|---|---|---|---|---|"]
    for name, p in paired.items():
        s = p["spl"]
        ratio = (f"{s['ratio']:.2f}× [{s['ratio_ci_low']:.2f}, {s['ratio_ci_high']:.2f}]"
                 if math.isfinite(s["ratio"]) else "—")
        lines.append(f"| {name} | {p['episodes']} | {signed_interval(p['success'])} | "
                     f"{signed_interval(s)} | {signed_interval(p['dts'])} | {ratio} |")
    return lines


def distance_lines(by_distance: Mapping[str, Sequence[Mapping[str, Any]]]) -> list[str]:
    lines = ["| agent | start distance (m) | n | SR | SPL |", "|---|---|---|---|---|"]
    for agent, rows in by_distance.items():
        for r in rows:
            hi = "∞" if not math.isfinite(r["hi"]) else f"{r['hi']:g}"
            lines.append(f"| {agent} | {r['lo']:g}–{hi} | {r['n']} | {_ci(r['success'], '.2f')} "
                         f"| {_ci(r['spl'], '.3f')} |")
    return lines


def write_markdown(summary: dict, paired: dict, by_distance: dict, path: Path,
                   header: str) -> None:
    lines = [f"# Navigation benchmark\n\n{header}\n", "## Overall\n"]
    lines += agent_table([(a, s["overall"]) for a, s in summary.items()], "agent")
    lines.append("\nWrong stops (STOP outside the success region): " + ", ".join(
        f"{a} {s['wrong_stops']}/{s['episodes']}" for a, s in summary.items()))
    if paired:
        lines += ["\n## Paired differences (same episodes, 95 % paired bootstrap)\n"]
        lines += paired_lines(paired)
    lines += ["\n## Against start distance\n"]
    lines += distance_lines(by_distance)
    for agent, s in summary.items():
        lines += [f"\n## {agent}: per goal category\n"]
        lines += agent_table(list(s["per_goal"].items()), "goal")
        lines += [f"\n## {agent}: per source\n"]
        lines += agent_table(list(s["per_source"].items()), "source")
    path.write_text("\n".join(lines) + "\n")


def save_distance_png(by_distance: Mapping[str, Sequence[Mapping[str, Any]]], path: Path,
                      title: str) -> Path:
    """SR and SPL against start distance, one line per agent, 95 % intervals as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, (agent, rows) in enumerate(by_distance.items()):
        if not rows:
            continue
        top = max(r["lo"] for r in rows) + 2.0
        x = [0.5 * (r["lo"] + (r["hi"] if math.isfinite(r["hi"]) else top)) for r in rows]
        x = [v + 0.06 * (k - len(by_distance) / 2) for v in x]  # side by side, not on top
        for ax, m in zip(axes, ("success", "spl"), strict=True):
            mean = [r[m]["mean"] for r in rows]
            err = [[r[m]["mean"] - r[m]["ci_low"] for r in rows],
                   [r[m]["ci_high"] - r[m]["mean"] for r in rows]]
            ax.errorbar(x, mean, yerr=err, marker="o", capsize=3, label=agent)
    for ax, name in zip(axes, ("SR", "SPL"), strict=True):
        ax.set_xlabel("geodesic start distance to the success region (m)")
        ax.set_ylabel(name)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---- run records ---------------------------------------------------------------------------


def git_commit(cwd: Path | None = None) -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": bool or None}`` of the working tree."""
    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                                  timeout=10, check=True).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    sha = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": sha, "dirty": None if status is None else bool(status)}


def load_nav_json(path: str | Path) -> dict[str, Any]:
    """A ``nav.json`` written by ``bench nav``; refused with a message naming the file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise SystemExit(f"error: cannot read {path}: {e}") from None
    except json.JSONDecodeError as e:
        raise SystemExit(f"error: {path} is not JSON (line {e.lineno}: {e.msg})") from None
    if not isinstance(data, dict) or data.get("schema") != NAV_SCHEMA:
        got = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise SystemExit(f"error: {path}: field 'schema' is {got!r}, expected {NAV_SCHEMA!r} "
                         "(a nav.json of this bench nav)")
    for key in ("run", "episodes"):
        if not isinstance(data.get(key), dict):
            raise SystemExit(f"error: {path}: field {key!r} must be an object")
    return data


def nav_results(path: str | Path) -> dict[str, list[EpisodeResult]]:
    """Per agent, the episode results of the ``nav.json`` at ``path`` (refused naming it)."""
    return _results(load_nav_json(path), Path(path))


def _results(data: dict, path: Path) -> dict[str, list[EpisodeResult]]:
    out = {}
    for agent, rows in data["episodes"].items():
        try:
            out[agent] = [EpisodeResult.from_json(json.dumps(r)) for r in rows]
        except (TypeError, KeyError) as e:
            raise SystemExit(f"error: {path}: field 'episodes.{agent}': {e}") from None
    return out


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def config_differences(a: dict, b: dict) -> list[str]:
    """Dotted keys whose values differ between two config dumps."""
    fa, fb = _flat(a), _flat(b)
    return sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k))


def episode_key(r: EpisodeResult) -> tuple:
    """What makes two runs' results one episode: id, scene, goal, start distance (4 places)."""
    return (r.episode_id, r.scene, r.goal, round(r.start_distance, 4))


def compare_runs(path_a: str | Path, path_b: str | Path) -> dict[str, Any]:
    """Run B against run A: per agent present in both, on their common episodes (same id,
    scene, goal and start distance), paired differences B − A; plus what differs between the
    runs (commit, config keys)."""
    a, b = load_nav_json(path_a), load_nav_json(path_b)
    ra, rb = _results(a, Path(path_a)), _results(b, Path(path_b))
    agents = [x for x in ra if x in rb]
    if not agents:
        raise SystemExit(f"error: {path_a} and {path_b} share no agent "
                         f"({sorted(ra)} vs {sorted(rb)})")
    per_agent = {}
    for agent in agents:
        keys_a = {episode_key(r): r for r in ra[agent]}
        common_b = [r for r in rb[agent] if episode_key(r) in keys_a]
        common_a = [keys_a[episode_key(r)] for r in common_b]
        per_agent[agent] = paired_comparison(common_b, common_a)
    run_a, run_b = a["run"], b["run"]
    return {"a": str(path_a), "b": str(path_b),
            "commits": [run_a.get("git", {}).get("commit"), run_b.get("git", {}).get("commit")],
            "config_differences": config_differences(run_a.get("config", {}),
                                                     run_b.get("config", {})),
            "per_agent": per_agent}


def write_compare_markdown(cmp: dict[str, Any], path: Path) -> None:
    lines = ["# Two bench nav runs, paired on their common episodes\n",
             f"A: `{cmp['a']}` (commit {cmp['commits'][0]})  ",
             f"B: `{cmp['b']}` (commit {cmp['commits'][1]})\n",
             "Config keys that differ: " + (", ".join(f"`{k}`" for k in
                                                      cmp["config_differences"]) or "none"),
             ""]
    lines += paired_lines({f"{agent}: B − A": p for agent, p in cmp["per_agent"].items()})
    path.write_text("\n".join(lines) + "\n")


def distance_table(results: Mapping[str, Sequence[EpisodeResult]]) -> dict[str, list]:
    return {a: by_start_distance(rs) for a, rs in results.items()}
