"""Issue 11: disk faults never kill the learner or lose what it wrote: failed log and
checkpoint writes are counted and training goes on; checkpoints are fsynced before the
rename; a corrupt newest checkpoint falls back to the newest intact one; --resume without a
checkpoint and a fresh start over existing checkpoints are refused, changing nothing."""

from __future__ import annotations

import errno
import hashlib
import logging
import os

import pytest
import torch

from common.policy import ppo
from services.learner.checkpoints import checkpoint_path, list_checkpoints
from services.learner.learner import LearnerCore, ResumeError
from services.learner.service import LearnerService
from tests.test_services import synthetic_chunk, tiny

LIMIT = 1 << 26


def _update(core: LearnerCore):
    for k in range(2):  # seq: rising over the test (a repeated one is a duplicate)
        core.offer(synthetic_chunk(core.config, core.version, seq=core.offered, seed=k,
                                   incarnation=core.incarnation).encode(LIMIT))
    res = core.update()
    assert res is not None
    return res


class _Pub:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.sent.append(payload)


def test_failed_log_and_checkpoint_writes_are_counted_and_training_goes_on(tmp_path,
                                                                            monkeypatch):
    cfg = tiny(tmp_path, "transport.run_id=disk")
    service = LearnerService(cfg)
    core, pub = service.core, _Pub()
    service.metrics_path.mkdir()  # learner.jsonl cannot be opened for append
    service._log(_update(core))
    service._status()
    service._checkpoint(pub)
    assert service.disk_errors == {"learner.jsonl": 1} and len(pub.sent) == 1
    good = checkpoint_path(service.dir, 1)
    digest = hashlib.sha256(good.read_bytes()).hexdigest()

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ppo.torch, "save", disk_full)
    service._log(_update(core))
    service._checkpoint(pub)  # v2 cannot be written: nothing announced, nothing half-written
    assert service.disk_errors == {"learner.jsonl": 2, "checkpoint": 1} and len(pub.sent) == 1
    assert [v for v, _ in list_checkpoints(service.dir)] == [1]
    assert sorted(p.name for p in good.parent.iterdir()) == [good.name]  # no temp file
    assert hashlib.sha256(good.read_bytes()).hexdigest() == digest
    monkeypatch.undo()
    service._checkpoint(pub)  # the disk has room again
    assert [v for v, _ in list_checkpoints(service.dir)] == [1, 2] and len(pub.sent) == 2
    assert core.version == 2


def test_checkpoints_are_fsynced_before_the_rename(tmp_path, monkeypatch):
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(ppo.os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd)))
    monkeypatch.setattr(ppo.os, "replace",
                        lambda a, b: (events.append("replace"), real_replace(a, b)))
    model = torch.nn.Linear(2, 2)
    ppo.save_policy(tmp_path / "p.pt", model)
    assert events == ["fsync", "replace", "fsync"]  # file, rename, folder
    assert ppo.load_policy(tmp_path / "p.pt", torch.nn.Linear(2, 2)) == {}


def test_a_corrupt_newest_checkpoint_falls_back_to_the_newest_intact_one(tmp_path, caplog):
    cfg = tiny(tmp_path, "services.keep_checkpoints=5")
    run = tmp_path / "run"
    core = LearnerCore(cfg, run)
    for _ in range(3):
        _update(core)
        core.checkpoint()
    v3 = checkpoint_path(run, 3)
    v3.write_bytes(v3.read_bytes()[:1000])  # torn by a crash of another writer
    checkpoint_path(run, 2).write_bytes(b"not a checkpoint")
    caplog.set_level(logging.WARNING, logger="services.learner.learner")
    resumed = LearnerCore(cfg, run, resume=True)
    assert resumed.version == 1 and resumed.resumed_from == checkpoint_path(run, 1)
    assert [p.name for p in resumed.quarantined] == ["policy_v000003.pt", "policy_v000002.pt"]
    assert all(p.parent.name == "corrupt" and p.exists() for p in resumed.quarantined)
    said = [r.getMessage() for r in caplog.records]
    assert any("v3" in m and "falling back" in m for m in said), said
    assert [v for v, _ in list_checkpoints(run)] == [1]
    _update(resumed)  # goes on from v1, in a new incarnation
    assert (resumed.incarnation, resumed.version) == (2, 2)


def test_resume_without_checkpoints_and_fresh_starts_over_them_are_refused(tmp_path):
    from services.learner.__main__ import main

    cfg = tiny(tmp_path)
    with pytest.raises(ResumeError, match="no checkpoint"):
        LearnerCore(cfg, tmp_path / "empty", resume=True)
    run = tmp_path / "run"
    core = LearnerCore(cfg, run)
    _update(core)
    path = core.checkpoint().path
    before = {p.name: p.read_bytes() for p in (run / "checkpoints").iterdir()}
    with pytest.raises(ResumeError, match="--resume"):
        LearnerCore(cfg, run)
    assert {p.name: p.read_bytes() for p in (run / "checkpoints").iterdir()} == before
    assert os.path.exists(path)
    rc = main(["--resume", "--set", f"services.runs_dir={tmp_path}",
               "--set", "transport.run_id=nothing-here"])
    assert rc == 2
