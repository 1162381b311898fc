"""``bench table2``: the stages each ablation gets, resumption, and the paired table."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pytest

from bench import table2
from bench.nav_report import NAV_SCHEMA
from common.agents.harness import EpisodeResult


def _args(tmp_path: Path, *argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    table2.add_arguments(p)
    return p.parse_args(["--out", str(tmp_path), *argv])


def _sets(stage: table2.Stage) -> list[str]:
    a = list(stage.argv)
    return [a[i + 1] for i, x in enumerate(a) if x == "--set"]


def _by_name(stages) -> dict[str, table2.Stage]:
    return {s.name: s for s in stages}


def test_each_variant_switches_off_its_part_and_nothing_else(tmp_path: Path) -> None:
    st = _by_name(table2.plan(_args(tmp_path, "--finetune-seconds", "60")))
    edges = str(tmp_path / "reasoner-edges" / "model.pt")
    no_edges = str(tmp_path / "reasoner-no-edges" / "model.pt")
    assert _sets(st["reasoner-edges"]) == ["reasoning.use_edge_features=true"]
    assert _sets(st["reasoner-no-edges"]) == ["reasoning.use_edge_features=false"]
    assert _sets(st["full/warm"]) == [f"reasoning.checkpoint={edges}"]
    # w/o GAT: no graph stream and no reasoner at all (the PoE falls back to the prior)
    assert _sets(st["no-gat/warm"]) == ["policy.use_graph_stream=false"]
    assert _sets(st["no-poe/warm"]) == ["policy.use_poe=false", f"reasoning.checkpoint={edges}"]
    assert _sets(st["no-edge/warm"]) == ["reasoning.use_edge_features=false",
                                         f"reasoning.checkpoint={no_edges}"]
    assert _sets(st["semexp/warm"]) == ["policy.use_graph_stream=false", "policy.use_poe=false"]
    # the room reward only acts in RL: its warm start is full's, its fine-tune is its own
    assert "no-room-reward/warm" not in st
    ft = st["no-room-reward/finetune"].argv
    assert ft[ft.index("--init-from") + 1] == str(tmp_path / "full" / "warm" / "ssag-ppo.pt")
    assert "reward.use_room_reward=false" in _sets(st["no-room-reward/finetune"])
    assert "reward.use_room_reward=false" not in _sets(st["full/finetune"])
    # every agent is played with the policy its own fine-tune made, on the same episodes
    for v in table2.VARIANTS:
        nav = st[f"{v.name}/nav"]
        assert f"policy.checkpoint={tmp_path / v.name / 'policy.pt'}" in _sets(nav)
        assert nav.argv[nav.argv.index("--episodes") + 1] == "100"
    assert ft[ft.index("--duration") + 1] == "60.0" and "--max-updates" not in ft
    by_updates = _by_name(table2.plan(_args(tmp_path, "--finetune-updates", "7")))
    ft = by_updates["no-poe/finetune"].argv
    assert ft[ft.index("--max-updates") + 1] == "7" and "--duration" not in ft
    # the uniform-π ssag baseline reasons with the same GAT as the full agent
    assert _sets(st["baselines/nav"]) == [f"reasoning.checkpoint={edges}"]
    # stage order: reasoners before warm starts before fine-tunes before nav
    names = [s.name for s in table2.plan(_args(tmp_path))]
    assert names.index("reasoner-no-edges") < names.index("no-edge/warm") \
        < names.index("no-edge/finetune") < names.index("no-edge/nav")


def test_without_rl_the_warm_start_is_the_policy_and_room_reward_is_dropped(
        tmp_path: Path) -> None:
    st = _by_name(table2.plan(_args(tmp_path, "--finetune-seconds", "0",
                                    "--packaged-reasoner")))
    assert not any(n.startswith("no-room-reward") for n in st)
    assert st["full/finetune"].argv == ()
    assert st["full/finetune"].after == ("copy", str(tmp_path / "full" / "warm" / "ssag-ppo.pt"))
    # the packaged reasoner: only the edge-less one is trained
    assert "reasoner-edges" not in st and "reasoner-no-edges" in st
    assert _sets(st["full/warm"]) == []
    assert _sets(st["baselines/nav"]) == []


def test_variants_are_checked(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="unknown.*no-such"):
        _args(tmp_path, "--variants", "full,no-such")
    with pytest.raises(SystemExit, match="--pretrain-episodes"):
        table2.run(_args(tmp_path, "--pretrain-episodes", "0"))
    with pytest.raises(SystemExit, match="--finetune-updates"):
        table2.run(_args(tmp_path, "--finetune-updates", "0"))


def _writer(path: Path, marker: Path) -> tuple[str, ...]:
    code = (f"import pathlib; pathlib.Path({str(marker)!r}).open('a').write('x'); "
            f"pathlib.Path({str(path)!r}).write_text('done')")
    return (sys.executable, "-c", code)


def test_stages_run_once_and_a_failed_stage_stops_the_table(tmp_path: Path) -> None:
    marker = tmp_path / "calls"
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    stages = [table2.Stage("a", _writer(a, marker), a), table2.Stage("b", _writer(b, marker), b)]
    table2.run_stages(stages, dry_run=False)
    table2.run_stages(stages, dry_run=False)  # resumed: nothing is redone
    assert marker.read_text() == "xx"
    bad = table2.Stage("bad", (sys.executable, "-c", "raise SystemExit(3)"), tmp_path / "c")
    with pytest.raises(SystemExit, match="stage bad failed \\(exit 3\\)"):
        table2.run_stages([bad], dry_run=False)
    silent = table2.Stage("silent", (sys.executable, "-c", "pass"), tmp_path / "d")
    with pytest.raises(SystemExit, match="without writing"):
        table2.run_stages([silent], dry_run=False)


def test_the_fine_tune_ships_the_newest_checkpoint_and_an_interrupted_run_is_kept(
        tmp_path: Path) -> None:
    run = tmp_path / "runs" / "table2-full"
    (run / "checkpoints").mkdir(parents=True)
    for v, body in ((2, b"two"), (10, b"ten"), (9, b"nine")):
        (run / "checkpoints" / f"policy_v{v:06d}.pt").write_bytes(body)
    done = tmp_path / "full" / "policy.pt"
    table2._finish(table2.Stage("full/finetune", (), done, after=("newest", str(run))))
    assert done.read_bytes() == b"ten"
    table2._set_aside(run)
    assert not run.exists()
    kept = list((tmp_path / "runs").glob("table2-full.interrupted-*"))
    assert len(kept) == 1 and (kept[0] / "checkpoints" / "policy_v000010.pt").exists()


def _result(agent: str, k: int, spl: float, success: float) -> dict:
    r = EpisodeResult(agent=agent, episode_id=f"e{k}", scene="s", source="r2v", goal="bed",
                      start_distance=3.0, metrics={"success": success, "spl": spl,
                                                   "dts": 1.0 - success},
                      collisions=0, stopped=True, wall_s=1.0)
    return json.loads(r.to_json())


def _nav_json(path: Path, per_agent: dict[str, list[tuple[float, float]]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"schema": NAV_SCHEMA, "run": {}, "episodes": {
        a: [_result(a, k, spl, sr) for k, (spl, sr) in enumerate(rows)]
        for a, rows in per_agent.items()}}))


def test_table_pairs_every_row_with_the_full_agent(tmp_path: Path) -> None:
    _nav_json(tmp_path / "full" / "nav" / "nav.json",
              {"ssag-ppo": [(0.5, 1), (0.4, 1), (0.3, 1)]})
    _nav_json(tmp_path / "no-poe" / "nav" / "nav.json",
              {"ssag-ppo": [(0.4, 1), (0.4, 1), (0.1, 0)]})
    _nav_json(tmp_path / "baselines" / "nav" / "nav.json",
              {"ssag": [(0.2, 1), (0.2, 1), (0.2, 1)], "frontier": [(0.1, 1), (0.1, 0),
                                                                     (0.1, 0)]})
    tab = table2.table(tmp_path, ["full", "no-poe"])
    assert tab["reference"] == "SSAG (full)"
    d = tab["paired"]["w/o PoE - SSAG (full)"]
    assert d["episodes"] == 3
    assert d["spl"]["diff"] == pytest.approx(-0.1)
    assert d["success"]["diff"] == pytest.approx(-1 / 3)
    assert tab["paired"]["ssag (uniform π) - SSAG (full)"]["spl"]["diff"] == pytest.approx(-0.2)
    md = tmp_path / "table2.md"
    table2.write_markdown(tab, md, "python -m bench table2")
    text = md.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| w/o PoE |"))
    assert "| 3 | 0.667 | 0.300 | -0.100 [" in row
    assert "0.75×" in row  # 0.3 / 0.4


def test_a_nav_stage_is_done_only_with_all_its_episodes(tmp_path: Path) -> None:
    nav = tmp_path / "full" / "nav" / "nav.json"
    stage = table2.Stage("full/nav", ("true",), nav, episodes=3)
    assert not table2.is_done(stage)
    _nav_json(nav, {"ssag-ppo": [(0.5, 1), (0.4, 1)]})
    assert not table2.is_done(stage)  # a larger --episodes resumes the run
    _nav_json(nav, {"ssag-ppo": [(0.5, 1), (0.4, 1), (0.3, 1)]})
    assert table2.is_done(stage)
    st = _by_name(table2.plan(_args(tmp_path, "--episodes", "3")))
    assert "--resume" in st["full/nav"].argv and st["full/nav"].episodes == 3
