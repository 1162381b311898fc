"""Issue 11: a multi-host rehearsal on loopback. Learner (Zenoh router), two actors and the
evaluator (clients) run as separate processes, each in its own working folder with no shared
file (each holds its own copy of the run secret, the CA and its credentials), configured from
deploy/*.toml with the router address replaced by 127.0.0.2 (small networks and batches set
with --set for speed), over TLS with user/password, the ACL and the run secret. One actor is
SIGKILLed mid-run and restarted: it rejoins with the newest weights; then the learner is
SIGKILLed and resumed: the clients reconnect and re-sync, training goes on. End to end:
weights out, trajectories in, checkpoints fetched over Zenoh and evaluated, metrics read by a
client in a fifth folder. Loopback addresses only."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from services.runtime import free_loopback_port
from tests.polling import wait_until
from tests.test_security import _certificates
from tests.test_services import TINY

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.2"  # the "learner host"; the certificate names it
FAST = [o for o in TINY if not o.startswith("services.runs_dir")] + [
    "services.chunk_length=2", "services.batch_chunks=2", "ppo.num_minibatches=1",
    "services.checkpoint_every=1", "services.weights_resync_s=1", "transport.lease_s=3",
    "transport.query_timeout_s=5"]


def _host(tmp: Path, name: str, certs: dict[str, Path], extra: dict[str, str]) -> Path:
    """A host's working folder: secrets/ (its own copies) and deploy/acl.json5."""
    folder = tmp / name
    (folder / "secrets").mkdir(parents=True)
    (folder / "deploy").mkdir()
    shutil.copy(ROOT / "deploy" / "acl.json5", folder / "deploy" / "acl.json5")
    shutil.copy(certs["ca"], folder / "secrets" / "ca.pem")
    secret = folder / "secrets" / "run.secret"
    secret.write_text("a run secret shared by every host, 32+ bytes\n")
    secret.chmod(0o600)
    for fname, text in extra.items():
        (folder / "secrets" / fname).write_text(text)
    return folder


def _start(folder: Path, args: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SSAG_RUN_SECRET": ""}
    return subprocess.Popen([sys.executable, *args], cwd=folder, env=env,
                            stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _wait(cond, timeout: float, procs=()) -> bool:
    return wait_until(cond, timeout, step=0.25, procs=procs)


def _status(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for test certs")
def test_multi_host_rehearsal_on_loopback(tmp_path):
    certs = _certificates(tmp_path, ip=HOST)
    endpoint = f"tls/{HOST}:{free_loopback_port()}"
    learner = _host(tmp_path, "learner", certs, {
        "zenoh_users.txt": "actor:actor-pw-123\nevaluator:eval-pw-456\n"})
    shutil.copy(certs["cert"], learner / "secrets" / "learner.pem")
    shutil.copy(certs["key"], learner / "secrets" / "learner.key")
    actors = [_host(tmp_path, f"actor{i}", certs, {"actor.password": "actor-pw-123\n"})
              for i in range(2)]
    evaluator = _host(tmp_path, "evaluator", certs, {"evaluator.password": "eval-pw-456\n"})
    client = _host(tmp_path, "client", certs, {"evaluator.password": "eval-pw-456\n"})
    sets = [a for o in FAST for a in ("--set", o)]
    addr = ["--set", f'transport.connect=["{endpoint}"]']
    logs = tmp_path / "logs"
    logs.mkdir()
    procs: dict[str, subprocess.Popen] = {}
    try:
        procs["learner"] = _start(learner, [
            "-m", "services.learner", "--config", str(ROOT / "deploy" / "learner.toml"),
            *sets, "--set", f'transport.listen=["{endpoint}"]'], logs / "learner.log")
        status = learner / "runs" / "exp1" / "learner_status.json"
        assert _wait(status.exists, 120, procs.values()), (logs / "learner.log").read_text()
        for i, folder in enumerate(actors):
            procs[f"a{i}"] = _start(folder, [
                "-m", "services.actor", "--actor-id", f"a{i}", "--seed", str(i),
                "--config", str(ROOT / "deploy" / "actor.toml"), *sets, *addr],
                logs / f"a{i}.log")
        procs["evaluator"] = _start(evaluator, [
            "-m", "services.evaluator", "--config", str(ROOT / "deploy" / "evaluator.toml"),
            "--episodes", "1", "--sources", "generated", *sets, *addr], logs / "ev.log")
        tail = lambda: {k: (logs / f"{k}.log").read_text()[-1500:]  # noqa: E731
                        for k in ("learner", "a0", "a1", "ev")}
        def a1_streams() -> list[dict]:
            return [v for k, v in _status(status).get("streams", {}).items()
                    if k.startswith("a1@")]

        # a1's first stream must have reached the learner before it is killed (on a quiet
        # machine a0 alone can make version 1, and a killed a1 then left no stream to rejoin)
        assert _wait(lambda: _status(status).get("version", 0) >= 1 and any(
            v["received"] > 0 for v in a1_streams()), 300, procs.values()), tail()
        procs["a1"].send_signal(signal.SIGKILL)  # mid-episode: its partial chunk is lost
        procs["a1"].wait(30)
        procs["a1"] = _start(actors[1], [
            "-m", "services.actor", "--actor-id", "a1", "--seed", "1",
            "--config", str(ROOT / "deploy" / "actor.toml"), *sets, *addr], logs / "a1.log")

        def rejoined() -> bool:  # a second stream of a1 whose chunks the learner took
            a1 = a1_streams()
            return len(a1) == 2 and min(v["received"] for v in a1) > 0

        assert _wait(rejoined, 300, procs.values()), tail()
        assert _status(status)["actors_lost"] >= 1  # the SIGKILLed actor's token went
        # the learner host crashes (SIGKILL, maybe mid-update or mid-checkpoint) and is
        # resumed: a new incarnation from its newest intact checkpoint; the clients reconnect
        # and re-sync on their own, training goes on
        before = _status(status)
        procs["learner"].send_signal(signal.SIGKILL)
        procs["learner"].wait(30)
        procs["learner"] = _start(learner, [
            "-m", "services.learner", "--config", str(ROOT / "deploy" / "learner.toml"),
            "--resume", *sets, "--set", f'transport.listen=["{endpoint}"]'],
            logs / "learner.log")
        assert _wait(lambda: _status(status).get("incarnation") == 2 and
                     _status(status).get("version", 0) > before["version"], 300,
                     procs.values()), tail()
        assert _status(status)["updates"] > before["updates"]  # counters went on
        # the evaluator fetched a checkpoint over Zenoh (no shared folder) and evaluated it
        evals = evaluator / "runs" / "exp1" / "eval"
        assert _wait(lambda: any(evals.glob("v*.json")), 300, procs.values()), tail()
        assert not (evaluator / "runs" / "exp1" / "checkpoints").exists()
        out = subprocess.run(
            [sys.executable, "-m", "services.evaluator", "query", "latest", "--config",
             str(ROOT / "deploy" / "evaluator.toml"), *sets, *addr, "--timeout", "20"],
            cwd=client, env={**os.environ, "PYTHONPATH": str(ROOT), "SSAG_RUN_SECRET": ""},
            capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr[-3000:]
        latest = json.loads(out.stdout)
        assert latest["version"] >= 1
        assert latest["checkpoint"]["path"] == f"ssag/exp1/ckpt/{latest['version']}"
        # both actors re-synced with the resumed learner: chunks of each arrived since (under
        # load this takes a while; the status after the resume may still show only the
        # counters restored from the checkpoint)
        assert _wait(lambda: {k.split("@")[0] for k in _status(status).get("streams", {})}
                     == {"a0", "a1"}, 300, procs.values()), tail()
        procs["learner"].send_signal(signal.SIGTERM)  # a clean stop: last checkpoint
        assert procs["learner"].wait(120) == 0, tail()
        final = _status(status)
        assert final["stopped"] and final["version"] >= 2
        assert final["reject_unsigned"] == final["reject_bad_signature"] == 0
        assert {k.split("@")[0] for k in final["streams"]} == {"a0", "a1"}  # since resume
        assert final["incarnation"] == 2
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)
