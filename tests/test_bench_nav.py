"""``bench nav`` end to end on a few shipped val_std episodes: paired table, resume, refusal of
other settings, and the run-to-run comparison."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.__main__ import main as bench_main
from tests.scenes import needs_data

VAL_STD = Path(__file__).resolve().parents[1] / "bench" / "episodes" / "val_std.json"
#: the same set in world version 1 (before the placement kept walkways), played with WORLD1
VAL_STD_WORLD1 = VAL_STD.parent / "world1" / "val_std.json"
WORLD1 = "world.placement.walkway_radius=null"
AGENTS = "random-actions,oracle-path"


def _nav(capsys, *args: str) -> dict:
    assert bench_main(["nav", "--json", "--workers", "1", "--pngs", "0", *args]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@needs_data
def test_run_resume_and_compare(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    common = ["--agents", AGENTS, "--episodes-file", str(VAL_STD), "--episodes", "3",
              "--baseline", "random-actions", "--out", str(out)]
    first = _nav(capsys, *common)
    assert first["episodes"] == 3 and first["resumed"] == 0
    pair = first["paired"]["oracle-path - random-actions"]
    assert pair["episodes"] == 3
    # the oracle succeeds; uniformly random actions STOP within a few steps and fail
    assert first["agents"]["oracle-path"]["success"] == 1.0
    assert pair["d_success"][0] == pytest.approx(1.0 - first["agents"]["random-actions"]
                                                 ["success"])
    nav = json.loads((out / "nav.json").read_text())
    assert nav["schema"] == "ssag.bench_nav/1" and nav["run"]["git"]["commit"]
    assert nav["run"]["episodes"]["protocol"] == "semexp"
    assert (out / "spl_by_distance.png").stat().st_size > 0

    # an interrupted run: two results kept, the third cut mid-line
    lines = (out / "progress.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 6
    (out / "progress.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:40])
    again = _nav(capsys, *common, "--resume")
    assert again["resumed"] == 2
    assert again["agents"] == first["agents"]  # the same episodes, the same results

    with pytest.raises(SystemExit, match="other settings.*config.env.noise.preset"):
        _nav(capsys, *common, "--resume", "--set", "env.noise.preset=off")

    cmp = _nav(capsys, "--compare", str(out / "nav.json"), str(out / "nav.json"),
               "--out", str(tmp_path / "cmp"))
    for agent in AGENTS.split(","):
        assert cmp["per_agent"][agent]["episodes"] == 3
        assert cmp["per_agent"][agent]["d_spl"] == [0.0, 0.0, 0.0]
    assert cmp["config_differences"] == []

    # agents are not settings: a resumed run may report on fewer (or add more)
    only = _nav(capsys, "--agents", "oracle-path", *common[2:6], "--out", str(out), "--resume")
    assert list(only["agents"]) == ["oracle-path"] and only["resumed"] == 3
    # ... and on fewer episodes of the same file: the first 2, nothing replayed
    fewer = _nav(capsys, "--agents", "oracle-path", "--episodes-file", str(VAL_STD),
                 "--episodes", "2", "--out", str(out), "--resume")
    assert fewer["resumed"] == 2 and fewer["agents"]["oracle-path"]["episodes"] == 2


def test_compare_refuses_files_that_are_not_nav_runs(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "x.json"
    bad.write_text(json.dumps({"schema": "other"}))
    with pytest.raises(SystemExit, match=r"x.json: field 'schema' is 'other'"):
        _nav(capsys, "--compare", str(bad), str(bad))


@needs_data
def test_an_episode_file_of_another_schema_is_refused_naming_it(tmp_path: Path,
                                                                capsys) -> None:
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"schema": "ssag.episodes/1", "episodes": []}))
    with pytest.raises(SystemExit, match=r"old.json: field 'schema'"):
        _nav(capsys, "--episodes-file", str(old), "--agents", "random-actions")


@needs_data
def test_a_new_run_moves_the_old_results_aside(tmp_path: Path, capsys) -> None:
    args = ["--agents", "random-actions", "--episodes-file", str(VAL_STD), "--episodes", "1",
            "--out", str(tmp_path)]
    _nav(capsys, *args)
    first = (tmp_path / "progress.jsonl").read_text()
    _nav(capsys, *args)  # no --resume: a new run
    kept = list(tmp_path.glob("progress.*.jsonl"))
    assert len(kept) == 1 and kept[0].read_text() == first
    assert (tmp_path / "progress.jsonl").exists()


@needs_data
def test_skip_plays_the_slice_after_the_first_k(tmp_path: Path, capsys) -> None:
    from common.world.task.episodes import load_episode_file

    third = load_episode_file(VAL_STD)[0][2]
    out = tmp_path / "skip"
    res = _nav(capsys, "--agents", "oracle-path", "--episodes-file", str(VAL_STD), "--skip", "2",
               "--episodes", "1", "--out", str(out))
    assert res["episodes"] == 1
    played = json.loads((out / "nav.json").read_text())["episodes"]["oracle-path"]
    assert [r["scene"] for r in played] == [third.scene]  # the first three are other scenes
    with pytest.raises(SystemExit, match="--skip must be >= 0"):
        _nav(capsys, "--agents", "oracle-path", "--episodes-file", str(VAL_STD), "--skip", "-1")
    with pytest.raises(SystemExit, match=r"--skip 300 leaves no episodes of .*val_std.json"):
        _nav(capsys, "--agents", "oracle-path", "--episodes-file", str(VAL_STD), "--skip", "300")
