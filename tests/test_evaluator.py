"""Evaluator service (issue 5): crash-safe store, notice checks, and a loopback Zenoh run
checkpoint notice → evaluation → published / queried JSON metrics."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from common.agents.harness import benchmark_episodes, run_episode
from common.categories import GOAL_CLASSES
from common.config import load_config
from common.policy.network import PolicyNetwork
from common.policy.ppo import save_policy
from common.transport.keys import RunKeys, category_chunk
from common.transport.messages import CheckpointNotice, parse_metrics
from services.evaluator import store as store_mod
from services.evaluator.evaluator import Evaluator
from services.evaluator.queries import key_matches
from services.evaluator.store import EvalStore, atomic_write_json
from tests.polling import wait_until

LIMIT = 1 << 24
RUN = "t-eval"
SMALL = ["env.noise.preset=off", "env.detector.preset=off", "env.task.max_steps=12",
         "policy.map_input_size=16", "policy.local_crop=16", "policy.cnn_channels=[8,8]",
         "policy.hidden_size=32", "policy.cnn_features=32", "policy.goal_embedding=4",
         "policy.pose_embedding=4", "reasoning.hidden_size=16", "reasoning.heads=2",
         f"transport.run_id={RUN}", "transport.query_timeout_s=10"]
SOURCES = ("generated",)


def _wait(cond, timeout: float) -> bool:
    return wait_until(cond, timeout, step=0.01)


def _answered(client, key: str, timeout: float = 10.0) -> tuple[list, list[str]]:
    """``client.get(key)`` once something answers (a reply or an error), asking for up to
    ``timeout`` s: a queryable declared a moment ago takes a while to reach another session."""
    deadline = time.monotonic() + timeout
    while True:
        replies, errors = client.get(key, timeout=1.0)
        if replies or errors or time.monotonic() > deadline:
            return replies, errors
        time.sleep(0.05)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ---- store ------------------------------------------------------------------------------


def test_store_round_trip_and_index(tmp_path):
    s = EvalStore(tmp_path / "eval")
    assert s.versions() == [] and s.latest() is None
    r1 = {"version": 1, "SR": 0.5, "SPL": 0.25, "DTS": 1.5, "episodes": 2, "per_goal": {}}
    r3 = {"version": 3, "SR": 1.0, "SPL": 0.75, "DTS": 0.0, "episodes": 2, "per_goal": {}}
    s.put(r3, {"evaluated": 1})
    s.put(r1, {"evaluated": 2})
    back = EvalStore(tmp_path / "eval")  # a restarted evaluator
    assert back.versions() == [1, 3] and back.get(1) == r1 and back.latest() == r3
    index = json.loads((tmp_path / "eval" / "index.json").read_text())
    assert index["versions"] == [1, 3] and index["latest"] == 3
    assert index["headline"]["1"] == {"SR": 0.5, "SPL": 0.25, "DTS": 1.5, "episodes": 2}
    assert index["counters"] == {"evaluated": 2}
    with pytest.raises(ValueError, match="version"):
        s.put({"version": -1})
    with pytest.raises(ValueError):  # JSON has no NaN: refused, nothing written
        s.put({"version": 4, "SR": float("nan")})
    assert not (tmp_path / "eval" / "v4.json").exists()


def test_store_skips_unreadable_and_mismatched_files(tmp_path):
    root = tmp_path / "eval"
    EvalStore(root).put({"version": 2, "SR": 0.0})
    (root / "v5.json").write_text('{"version": 5, "SR": ')  # torn by another writer
    (root / "v6.json").write_text('{"version": 7}')  # file name and content disagree
    (root / "notes.json").write_text("{}")  # not a record: ignored
    s = EvalStore(root)
    assert s.versions() == [2] and sorted(s.unreadable) == ["v5.json", "v6.json"]


def test_failed_rename_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "eval" / "v1.json"
    atomic_write_json(path, {"version": 1, "SR": 0.5})

    def failing_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(store_mod.os, "replace", failing_replace)
    with pytest.raises(OSError, match="No space"):
        atomic_write_json(path, {"version": 1, "SR": 1.0})
    assert json.loads(path.read_text()) == {"version": 1, "SR": 0.5}
    assert sorted(p.name for p in path.parent.iterdir()) == ["v1.json"]


def test_crash_between_temp_write_and_rename_keeps_the_old_record(tmp_path):
    """A process that dies (os._exit) after writing + fsyncing the temp file and before the
    rename: the old record survives, the next load ignores and removes the temp file."""
    root = tmp_path / "eval"
    EvalStore(root).put({"version": 1, "SR": 0.5})
    code = (
        "import os, sys\n"
        "from services.evaluator import store\n"
        "def crash(src, dst):\n"
        "    assert os.path.getsize(src) > 0\n"
        "    os._exit(9)\n"
        "store.os.replace = crash\n"
        "store.EvalStore(sys.argv[1]).put({'version': 1, 'SR': 1.0})\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.run([sys.executable, "-c", code, str(root)], env=env, timeout=60,
                          capture_output=True, text=True)
    assert proc.returncode == 9, proc.stderr
    temps = [p for p in root.iterdir() if p.name.endswith(".tmp")]
    assert len(temps) == 1 and json.loads(temps[0].read_text())["SR"] == 1.0
    s = EvalStore(root)
    assert s.get(1) == {"version": 1, "SR": 0.5}
    assert not [p for p in root.iterdir() if p.name.endswith(".tmp")]


def test_key_matches_zenoh_wildcards():
    k = "ssag/r/metrics/v/12"
    assert key_matches("ssag/r/metrics/**", k) and key_matches("ssag/**", k)
    assert key_matches("ssag/*/metrics/v/*", k) and key_matches("ssag/r/metrics/v/1$*", k)
    assert key_matches("**", k) and key_matches("ssag/r/**/12", k)
    assert not key_matches("ssag/r/metrics/*", k)
    assert not key_matches("ssag/r/metrics/v/2$*", k)
    assert not key_matches("ssag/other/**", k)
    assert key_matches("ssag/r/metrics/latest", "ssag/r/metrics/latest")


# ---- the service ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from common.transport.session import open_session

    cfg = load_config(overrides=SMALL)
    root = tmp_path_factory.mktemp("evaluator")
    torch.manual_seed(11)
    net = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
    ckpt = root / "ckpt" / "policy_v1.pt"
    save_policy(ckpt, net, counters={"updates": 1, "env_steps": 240})
    with open_session(cfg.transport) as ev_session:
        client_cfg = cfg.transport.model_copy(update={"connect": tuple(ev_session.locators())})
        with open_session(client_cfg) as client:
            assert _wait(lambda: ev_session.zid in client.peers(), 10)
            yield {"cfg": cfg, "root": root, "ckpt": ckpt, "ev_session": ev_session,
                   "client": client, "client_cfg": client_cfg, "net": net}


def _evaluator(setup, run_dir: Path, **kw) -> Evaluator:
    kw.setdefault("episodes", 2)
    kw.setdefault("baseline", None)  # the baseline is checked where it is the subject
    kw.setdefault("fetch_timeout_s", 5.0)
    return Evaluator(setup["cfg"], setup["ev_session"], run_dir, sources=SOURCES, **kw)


def _serve(setup, files: dict[int, Path]):
    """The client plays the learner: its queryable ``ckpt/<N>`` serves the bytes of
    ``files[N]``; returns once the evaluator's session gets answers (a handle to close)."""
    keys = RunKeys(RUN)

    def answer(key: str, params: str):
        v = keys.version_of_checkpoint_file(key)
        if v not in files:
            raise LookupError(f"no checkpoint v{v}")
        return [(key, files[v].read_bytes(), "application/octet-stream")]

    handle = setup["client"].queryable(keys.checkpoint_files, answer)
    replies, _ = _answered(setup["ev_session"], keys.checkpoint_file(min(files)))
    assert replies, "the served checkpoints never reached the evaluator's session"
    return handle


def _notice(version: int, path: Path, digest: str | None = None) -> bytes:
    return CheckpointNotice(version, str(path), digest or _sha(path),
                            {"updates": version}).encode(LIMIT)


@pytest.mark.timeout(60)
def test_bad_notices_and_checkpoints_are_rejected_and_counted(setup, tmp_path):
    cfg, client = setup["cfg"], setup["client"]
    keys = RunKeys(RUN)
    good = setup["ckpt"]
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x80\x02not a torch file" * 10)
    other_arch = tmp_path / "wider.pt"
    wide = load_config(overrides=[*SMALL, "policy.hidden_size=48"])
    save_policy(other_arch, PolicyNetwork(wide.policy, wide.reasoning,
                                          wide.goals.goal_grid_size))
    served = _serve(setup, {2: good, 3: corrupt, 4: other_arch})
    with _evaluator(setup, tmp_path / "run") as ev:
        t0 = time.monotonic()
        outs = [
            ev.handle_notice(b"\x93not a notice"),
            ev.handle_notice(_notice(1, tmp_path / "missing.pt", "0" * 64)),
            ev.handle_notice(_notice(2, good, "ab" * 32)),
            ev.handle_notice(_notice(3, corrupt)),
            ev.handle_notice(_notice(4, other_arch)),
            # issue 11: a notice named a FIFO / /dev/zero and the evaluator opened it; paths
            # in notices are never opened (here the good file: still not read, v6 unserved)
            ev.handle_notice(CheckpointNotice(6, "/dev/zero", _sha(good)).encode(LIMIT)),
            ev.handle_notice(CheckpointNotice(7, str(good), _sha(good)).encode(LIMIT)),
        ]
        assert time.monotonic() - t0 < 30
        served.close()
        assert [o.status for o in outs] == ["rejected"] * 7
        assert [o.reason for o in outs] == [
            "rejected_malformed", "rejected_missing_file", "rejected_hash_mismatch",
            "rejected_unloadable", "rejected_unloadable", "rejected_missing_file",
            "rejected_missing_file"]
        assert "SHA-256" in outs[2].detail and "fit" in outs[4].detail
        st = ev.stats()
        assert st["notices_received"] == 7 and st["evaluated"] == 0
        assert (st["rejected_malformed"], st["rejected_missing_file"],
                st["rejected_hash_mismatch"], st["rejected_unloadable"]) == (1, 3, 1, 2)
        assert ev.store.versions() == []
        # with a run secret, the session flags unsigned / badly signed notices: never read
        for auth in ("unsigned", "bad_signature"):
            out = ev.handle_notice(_notice(5, good), auth=auth)
            assert (out.status, out.reason) == ("rejected", f"rejected_{auth}")
        assert ev.stats()["rejected_unsigned"] == ev.stats()["rejected_bad_signature"] == 1
        assert ev.store.versions() == []
        index = json.loads((tmp_path / "run" / "eval" / "index.json").read_text())
        assert index["counters"]["rejected_unloadable"] == 2 and index["versions"] == []
        replies, errors = _answered(client, keys.metrics_latest)
        assert replies == [] and len(errors) == 1 and "no checkpoint" in errors[0]
        replies, errors = client.get(keys.metrics_all)  # wildcard: nothing yet, no error
        assert replies == [] and errors == []
        replies, errors = client.get(f"{keys.prefix}/metrics/bogus")
        assert replies == [] and "not a concrete metrics key" in errors[0]
    with pytest.raises(ValueError, match="split"):
        _evaluator(setup, tmp_path / "r2", split="all")
    assert cfg.transport.run_id == RUN


@pytest.mark.timeout(120)
def test_checkpoint_to_metrics_over_zenoh(setup, tmp_path, capsys):
    from services.evaluator.__main__ import query

    cfg, client, ckpt = setup["cfg"], setup["client"], setup["ckpt"]
    keys = RunKeys(RUN)
    run_dir = tmp_path / "run"
    published = client.inbox(keys.metrics_all)
    served = _serve(setup, dict.fromkeys(range(1, 5), ckpt))
    with _evaluator(setup, run_dir, evaluator_id="ev0", baseline="frontier") as ev:
        # the token needs a moment to reach the other session: poll for up to 10 s
        deadline, alive = time.monotonic() + 10, []
        while time.monotonic() < deadline and not alive:
            alive = client.alive(keys.alive_role("evaluator"), timeout=1.0)
        assert alive == [keys.alive("evaluator", "ev0")]
        assert all(e.split == "val" for e in ev.episodes) and len(ev.episodes) == 2
        pub = client.publisher(keys.checkpoint)
        assert pub.wait_matched(10)
        # garbage probes until one arrives (a put right after matching may be lost); they
        # arrive before the notice and are counted as malformed by the same poll
        assert pub.put_until(b"\x93probe", lambda: len(ev._inbox._items) > 0, 20)
        pub.put(_notice(1, ckpt))
        deadline, out = time.monotonic() + 30, None
        while (out is None or out.status != "evaluated") and time.monotonic() < deadline:
            out = ev.poll(timeout=5)  # a poll may see only probes
        assert out is not None and out.status == "evaluated" and out.version == 1

        # the published metrics: v/1, latest and one per category of the episode set
        got = {}
        assert _wait(lambda: got.update({r.key: r for r in published.drain()}) or
                     {keys.metrics_version(1), keys.metrics_latest} <= set(got), 10)
        assert got[keys.metrics_latest].encoding == "application/json"

        # get latest: JSON text with SR/SPL/DTS and the version
        replies, errors = client.get(keys.metrics_latest)
        assert errors == [] and len(replies) == 1
        assert replies[0].encoding == "application/json"
        latest = json.loads(replies[0].payload.decode("utf-8"))
        assert latest["version"] == 1 and latest["split"] == "val" and latest["episodes"] == 2
        assert latest["training"]["env_steps"] == 240 and latest["training"]["updates"] == 1
        assert latest["checkpoint"]["sha256"] == _sha(ckpt)
        assert latest["evaluator_counters"]["evaluated"] == 1
        # and in the run's TensorBoard file at the checkpoint's env steps, with the paired SPL
        from common.eventfile import read_scalars

        (events,) = (run_dir / "tb").glob("events.out.tfevents.*")
        scalars = {tag: (step, v) for step, tag, v in read_scalars(events)}
        assert scalars["eval/SPL"] == (240, pytest.approx(latest["SPL"], abs=1e-6))
        d = latest["paired_vs_baseline"]["SPL"]["diff"]
        assert scalars["eval/dSPL_vs_frontier"] == (240, pytest.approx(d, abs=1e-6))

        # the numbers are those of the same greedy agent run directly on the same episodes
        from common.agents.policy_agent import PolicyAgent
        from common.ssag.cooccurrence import load_cooccurrence
        from common.world.catalog import SceneCatalog
        from common.world.sim.env import ObjectNavEnv

        cat = SceneCatalog(cfg.world, cfg.env.agent, sources=SOURCES)
        eps = benchmark_episodes(cat, cfg, "val", 2, seed=0, min_start_distance=3.0)
        assert all(e.start_distance >= 3.0 for e in eps)
        direct = []
        for ep in eps:
            env = ObjectNavEnv(cfg, scenes=[cat.load(cat.find(ep.scene))], episodes=[ep])
            agent = PolicyAgent(cfg, load_cooccurrence(), setup["net"], seed=ep.seed,
                                sample=False)
            direct.append(run_episode(env, agent, ep, keep_trajectory=False))
        per_ep = latest["per_episode"]
        assert [p["episode_id"] for p in per_ep] == [e.episode_id for e in eps]
        for p, r in zip(per_ep, direct, strict=True):
            for m in ("success", "spl", "dts", "steps", "path_length"):
                assert p[m] == pytest.approx(r.metrics[m])
        sr = sum(r.metrics["success"] for r in direct) / 2
        assert latest["SR"] == pytest.approx(sr)

        # paired against the baseline agent, played once on the same episodes and stored
        from common.agents.registry import make_agent

        base = []
        for ep in eps:
            env = ObjectNavEnv(cfg, scenes=[cat.load(cat.find(ep.scene))], episodes=[ep])
            base.append(run_episode(env, make_agent("frontier", cfg, seed=ep.seed), ep))
        paired = latest["paired_vs_baseline"]
        assert paired["agent"] == "frontier" and paired["episodes"] == 2
        spl = [r.metrics["spl"] for r in direct]
        base_spl = [r.metrics["spl"] for r in base]
        assert paired["SPL"]["diff"] == pytest.approx((sum(spl) - sum(base_spl)) / 2)
        assert paired["SPL"]["baseline"] == pytest.approx(sum(base_spl) / 2)
        lo, hi = paired["SPL"]["ci95"]
        assert lo <= paired["SPL"]["diff"] <= hi
        assert (run_dir / "eval" / "baseline_frontier.json").exists()
        assert latest["SPL"] == pytest.approx(sum(r.metrics["spl"] for r in direct) / 2)
        assert latest["DTS"] == pytest.approx(sum(r.metrics["dts"] for r in direct) / 2)
        assert latest["ci95"]["SR"][0] <= latest["SR"] <= latest["ci95"]["SR"][1]

        # by version and per category
        replies, _ = client.get(keys.metrics_version(1))
        v1 = parse_metrics(replies[0].payload, LIMIT)
        assert v1["version"] == 1 and v1["SR"] == latest["SR"]
        goal = direct[0].goal
        replies, errors = client.get(keys.metrics_category(goal))
        assert errors == [] and len(replies) == 1
        c = parse_metrics(replies[0].payload, LIMIT)
        mine = [r for r in direct if r.goal == goal]
        assert c["category"] == goal and c["version"] == 1 and c["episodes"] == len(mine)
        assert c["SR"] == pytest.approx(sum(r.metrics["success"] for r in mine) / len(mine))
        absent = next(g for g in GOAL_CLASSES if g not in {r.goal for r in direct})
        _, errors = client.get(keys.metrics_category(absent))
        assert errors and "no evaluated version" in errors[0]
        _, errors = client.get(keys.metrics_version(9))
        assert errors and "not been evaluated" in errors[0]

        # wildcard: every concrete key
        replies, errors = client.get(keys.metrics_all)
        want = {keys.metrics_latest, keys.metrics_version(1),
                *(keys.metrics_category(r.goal) for r in direct)}
        assert errors == [] and {r.key for r in replies} == want
        replies, _ = client.get(f"{keys.prefix}/metrics/v/*")
        assert {r.key for r in replies} == {keys.metrics_version(1)}

        # newer notices arriving during an evaluation: only the newest is evaluated
        for v in (2, 3, 4):
            pub.put(_notice(v, ckpt))
        pub.put(_notice(1, ckpt))  # already evaluated
        assert _wait(lambda: len(ev._inbox._items) == 4, 10)
        out = ev.poll(timeout=5)
        assert out is not None and ev.store.versions() == [1, 4]
        st = ev.stats()
        assert st["superseded"] == 2 and st["already_evaluated"] == 1 and st["evaluated"] == 2

        # the query command prints the JSON reply
        capsys.readouterr()
        assert query(cfg.model_copy(update={"transport": setup["client_cfg"]}), "latest",
                     10.0) == 0
        printed = json.loads(capsys.readouterr().out)
        assert printed["version"] == 4 and "SR" in printed
        assert query(cfg.model_copy(update={"transport": setup["client_cfg"]}),
                     f"category/{category_chunk(goal)}", 10.0) == 0
        assert json.loads(capsys.readouterr().out)["category"] == goal
        assert query(cfg.model_copy(update={"transport": setup["client_cfg"]}), "all",
                     10.0) == 0
        assert keys.metrics_version(4) in json.loads(capsys.readouterr().out)

    # restart: the store is reloaded, evaluated versions are skipped, queries still answered
    with _evaluator(setup, run_dir, evaluator_id="ev1") as ev2:
        assert ev2.store.versions() == [1, 4]
        out = ev2.handle_notice(_notice(4, ckpt))
        assert out.status == "already_evaluated" and ev2.stats()["evaluated"] == 0
        replies, _ = _answered(client, keys.metrics_latest)
        assert parse_metrics(replies[0].payload, LIMIT)["version"] == 4
    served.close()
    assert sorted(p.name for p in (run_dir / "eval").iterdir()) == [
        "baseline_frontier.json", "index.json", "v1.json", "v4.json"]
    published.close()


@pytest.mark.timeout(30)
def test_query_reports_when_nothing_answers(setup, capsys):
    from services.evaluator.__main__ import query, selector

    cfg = setup["cfg"]
    # connected to nothing that serves this run: a clear error, exit status 1
    lonely = cfg.model_copy(update={"transport": cfg.transport.model_copy(
        update={"run_id": "nobody-here", "connect": ()})})
    assert query(lonely, "latest", 0.3) == 1
    err = capsys.readouterr().err
    assert "nothing answered ssag/nobody-here/metrics/latest within 0.3 s" in err
    keys = RunKeys("r")
    assert selector(keys, "v/7") == "ssag/r/metrics/v/7"
    assert selector(keys, "category/potted plant") == "ssag/r/metrics/category/potted_plant"
    assert selector(keys, "all") == "ssag/r/metrics/**"
    with pytest.raises(ValueError, match="latest, v/<N>"):
        selector(keys, "v/x")


@pytest.mark.timeout(90)
def test_a_restarted_evaluator_catches_up_on_the_notices_it_missed(setup, tmp_path):
    """The learner answers queries on ssag/<run>/checkpoint with its newest checkpoint's
    notice (here: the client plays the learner); an evaluator that was down when it was
    published asks on start and evaluates it."""
    keys = RunKeys(RUN)
    served = setup["client"].queryable(keys.checkpoint, lambda key, params: [
        (keys.checkpoint, _notice(2, setup["ckpt"]), "application/msgpack")])
    files = _serve(setup, {2: setup["ckpt"]})
    try:
        with _evaluator(setup, tmp_path / "run") as ev:
            caught: list[int] = []
            assert _wait(lambda: caught.append(ev.catch_up(1.0)) or caught[-1] > 0, 15)
            out = ev.poll(timeout=5)
            assert out is not None and out.status == "evaluated" and out.version == 2
            assert ev.store.versions() == [2]
            assert ev.catch_up(5.0) == 1 and ev.poll(timeout=1).status == "already_evaluated"
    finally:
        served.close()
        files.close()
