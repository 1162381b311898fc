"""``bench nav --arms``: arms of runs averaged per episode, against hand-computed means, on the
episodes every member shares; malformed specs and missing agents refused by name."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from bench.__main__ import main as bench_main
from bench.nav_arms import compare_arms, parse_arm
from bench.nav_report import NAV_SCHEMA
from common.agents.harness import EpisodeResult


def _result(agent: str, k: int, spl: float, success: float) -> EpisodeResult:
    return EpisodeResult(agent=agent, episode_id=f"e{k}", scene=f"s{k}", source="r2v",
                         goal="chair", start_distance=2.0 + k, collisions=0, stopped=True,
                         wall_s=1.0, metrics={"success": success, "spl": spl,
                                              "dts": 1.0 - success, "steps": 50.0})


def _nav_json(path: Path, agents: dict[str, list[tuple[float, float]]]) -> str:
    """A nav.json with, per agent, (spl, success) of episodes e0, e1, ..."""
    episodes = {a: [asdict(_result(a, k, spl, sr)) for k, (spl, sr) in enumerate(rows)]
                for a, rows in agents.items()}
    path.write_text(json.dumps({"schema": NAV_SCHEMA, "run": {}, "episodes": episodes}))
    return str(path)


def test_arms_average_their_members_per_episode(tmp_path: Path) -> None:
    a1 = _nav_json(tmp_path / "a1.json", {"x": [(0.2, 1), (0.4, 1), (0.0, 0)]})
    a2 = _nav_json(tmp_path / "a2.json", {"x": [(0.4, 1), (0.0, 0), (0.2, 1)]})
    # b plays only e0 and e1 (a 2-episode run): the arms meet on those two
    b = _nav_json(tmp_path / "b.json", {"y": [(0.5, 1), (0.5, 1)], "x": [(0.0, 0), (0.0, 0)]})
    cmp = compare_arms([parse_arm(f"A={a1}:x,{a2}:x"), parse_arm(f"B={b}:y")])
    assert cmp["episodes"] == 2
    # A per episode: e0 (0.2 + 0.4) / 2 = 0.3, e1 (0.4 + 0.0) / 2 = 0.2; B 0.5 and 0.5
    assert cmp["arms"]["A"]["spl"] == pytest.approx(0.25)
    assert cmp["arms"]["A"]["success"] == pytest.approx(0.75)
    d = cmp["paired"]["B − A"]
    assert d["episodes"] == 2
    assert d["spl"]["diff"] == pytest.approx(0.25)
    assert d["spl"]["ratio"] == pytest.approx(2.0)
    assert d["success"]["diff"] == pytest.approx(0.25)
    # the bootstrap interval lies between the smallest and largest per-episode difference
    assert 0.2 - 1e-9 <= d["spl"]["ci_low"] <= d["spl"]["ci_high"] <= 0.3 + 1e-9


def test_the_command_writes_the_table(tmp_path: Path, capsys) -> None:
    a = _nav_json(tmp_path / "a.json", {"x": [(0.2, 1), (0.4, 1)]})
    b = _nav_json(tmp_path / "b.json", {"x": [(0.3, 1), (0.4, 1)]})
    assert bench_main(["nav", "--json", "--arms", f"old={a}:x", f"new={b}:x",
                       "--out", str(tmp_path / "out")]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["paired"]["new − old"]["d_spl"][0] == pytest.approx(0.05)
    assert "| new − old | 2 |" in (tmp_path / "out" / "arms.md").read_text()


@pytest.mark.parametrize("spec,message", [
    ("nameless", "expected NAME=RUN/nav.json:AGENT"),
    ("A=", "expected NAME=RUN/nav.json:AGENT"),
    ("A=run/nav.json", "member 'run/nav.json' is not PATH:AGENT"),
    ("A=run/nav.json:x,:y", "member ':y' is not PATH:AGENT"),
])
def test_a_malformed_arm_is_refused_naming_it(spec: str, message: str) -> None:
    with pytest.raises(SystemExit, match=message):
        parse_arm(spec)


def test_missing_agents_one_arm_and_twin_names_are_refused(tmp_path: Path) -> None:
    a = _nav_json(tmp_path / "a.json", {"x": [(0.2, 1)]})
    with pytest.raises(SystemExit, match=r"a.json has no agent 'z' \(it has \['x'\]\)"):
        compare_arms([parse_arm(f"A={a}:x"), parse_arm(f"B={a}:z")])
    with pytest.raises(SystemExit, match="at least two arms"):
        compare_arms([parse_arm(f"A={a}:x")])
    with pytest.raises(SystemExit, match="names must differ"):
        compare_arms([parse_arm(f"A={a}:x"), parse_arm(f"A={a}:x")])
    other = _nav_json(tmp_path / "o.json", {"x": []})
    with pytest.raises(SystemExit, match="share no episode"):
        compare_arms([parse_arm(f"A={a}:x"), parse_arm(f"B={other}:x")])
