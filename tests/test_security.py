"""Issue 11: authentication (HMAC-SHA256 with a per-run secret) and Zenoh TLS on loopback.

Certificates are made in the test with ``openssl`` (a CA and a server certificate for
127.0.0.1); every endpoint is on 127.0.0.1."""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

from common.config import ConfigError, TLSConfig, TransportConfig
from common.transport.auth import SCHEME, SecretError, Signer, load_secret, write_secret
from common.transport.keys import RunKeys
from common.transport.messages import CheckpointNotice, Weights, metrics_json
from tests.polling import wait_until
from tests.test_services import house_envs, synthetic_chunk, tiny

SECRET = b"0123456789abcdef0123456789abcdef"


def test_the_mac_covers_key_encoding_and_payload():
    s = Signer(SECRET)
    att = s.sign("ssag/r/weights", "application/msgpack", b"payload")
    assert att.startswith(SCHEME) and len(att) == len(SCHEME) + 32
    assert s.check("ssag/r/weights", "application/msgpack", b"payload", att) is None
    for key, enc, payload in [("ssag/r/checkpoint", "application/msgpack", b"payload"),
                              ("ssag/r/weights", "application/json", b"payload"),
                              ("ssag/r/weights", "application/msgpack", b"payloaD")]:
        assert s.check(key, enc, payload, att) == "bad_signature"
    assert s.check("ssag/r/weights", "application/msgpack", b"payload", None) == "unsigned"
    assert s.check("ssag/r/weights", "application/msgpack", b"payload", att[:-1]) == \
        "bad_signature"
    other = Signer(b"another secret of 32 bytes......")
    assert other.check("ssag/r/weights", "application/msgpack", b"payload", att) == \
        "bad_signature"
    with pytest.raises(SecretError):
        Signer(b"short")


def test_the_secret_comes_from_the_environment_or_a_private_file(tmp_path, monkeypatch):
    monkeypatch.delenv("SSAG_TEST_SECRET", raising=False)
    assert load_secret(None, "SSAG_TEST_SECRET") is None
    path = write_secret(tmp_path / "secret")
    assert oct(path.stat().st_mode & 0o777) == "0o600" and len(load_secret(path, "")) == 64
    assert write_secret(path).read_bytes() == path.read_bytes()  # never replaced
    monkeypatch.setenv("SSAG_TEST_SECRET", "x" * 20)
    assert load_secret(path, "SSAG_TEST_SECRET") == b"x" * 20  # the environment wins
    monkeypatch.setenv("SSAG_TEST_SECRET", "short")
    with pytest.raises(SecretError, match="at least 16"):
        load_secret(path, "SSAG_TEST_SECRET")
    path.chmod(0o644)
    with pytest.raises(SecretError, match="chmod 600"):
        load_secret(path, "")
    with pytest.raises(SecretError, match="cannot read"):
        load_secret(tmp_path / "missing", "")


def test_transport_security_fields_reach_zenoh(tmp_path):
    from common.transport.session import TransportError, zenoh_config

    (tmp_path / "pw").write_text("hunter22\n")
    (tmp_path / "acl.json5").write_text('{enabled: true, default_permission: "deny", '
                                        'rules: [], subjects: [], policies: []}')
    cfg = TransportConfig(
        mode="client", listen=(), connect=("tls/127.0.0.1:7447",),
        tls=TLSConfig(root_ca_certificate=tmp_path / "ca.pem"), user="actor",
        password_file=tmp_path / "pw", access_control_file=tmp_path / "acl.json5")
    conf = zenoh_config(cfg)
    assert conf.get_json("transport/link/tls/root_ca_certificate") == \
        f'"{tmp_path / "ca.pem"}"'
    assert conf.get_json("transport/auth/usrpwd/user") == '"actor"'
    assert conf.get_json("transport/auth/usrpwd/password") == '"hunter22"'
    assert '"default_permission":"deny"' in conf.get_json("access_control")
    with pytest.raises(TransportError, match="password_file"):
        zenoh_config(cfg.model_copy(update={"password_file": None}))
    with pytest.raises(ConfigError, match="tls"):
        from common.config import load_config
        load_config(overrides=["transport.tls.enable_mtls=maybe"])


def _certificates(folder: Path, ip: str = "127.0.0.1") -> dict[str, Path]:
    """A CA and a certificate for ``ip`` signed by it (EC P-256, valid one day)."""
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    run = lambda *a: subprocess.run(["openssl", *a], cwd=folder, check=True,  # noqa: E731
                                    capture_output=True, timeout=60)
    run("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1", "-subj",
        "/CN=ssag-test-ca", "-addext", "basicConstraints=critical,CA:TRUE",
        "-addext", "keyUsage=critical,keyCertSign,cRLSign")
    run("req", *ec, "-keyout", "host.key", "-out", "host.csr", "-subj", f"/CN={ip}")
    (folder / "ext.cnf").write_text(f"subjectAltName=IP:{ip}\nbasicConstraints=CA:FALSE\n"
                                    "extendedKeyUsage=serverAuth,clientAuth\n")
    run("x509", "-req", "-in", "host.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "host.pem", "-days", "1", "-extfile", "ext.cnf")
    return {"ca": folder / "ca.pem", "cert": folder / "host.pem", "key": folder / "host.key"}


def _wait(cond, timeout: float) -> bool:
    return wait_until(cond, timeout, step=0.05)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for test certs")
@pytest.mark.timeout(240)
def test_over_tls_a_rogue_without_the_secret_changes_nothing(tmp_path, capsys):
    """Learner (router, TLS listener) and actor (client) over TLS with the run secret train;
    a rogue client that can reach the router over TLS (it has the CA: TLS authenticates the
    router, not its clients) but not the secret publishes weights of incarnation 10**9,
    chunks, a checkpoint notice and answers metrics queries; another signs with a wrong
    secret. Nothing of it is loaded or counted as data: the actor keeps the learner's
    weights, the learner counts the forgeries (unsigned / bad_signature) and trains on,
    the metrics query drops the forged reply."""
    from common.transport.session import open_session
    from services.actor.service import ActorService
    from services.evaluator.__main__ import query
    from services.learner.learner import LearnerCore
    from services.learner.service import LearnerService
    from services.runtime import free_loopback_port

    certs = _certificates(tmp_path)
    secret_file = tmp_path / "secret"
    secret_file.write_bytes(SECRET)
    os.chmod(secret_file, 0o600)
    endpoint = f"tls/127.0.0.1:{free_loopback_port()}"
    base = tiny(tmp_path, "transport.run_id=rogue", f"transport.secret_file={secret_file}",
                "services.weights_resync_s=0.5", "transport.secret_env=''")
    t = base.transport
    router = t.model_copy(update={"mode": "router", "listen": (endpoint,), "connect": (),
                                  "tls": TLSConfig(listen_certificate=certs["cert"],
                                                   listen_private_key=certs["key"])})
    client = t.model_copy(update={"mode": "client", "listen": (), "connect": (endpoint,),
                                  "tls": TLSConfig(root_ca_certificate=certs["ca"])})
    lcfg = base.model_copy(update={"transport": router})
    acfg = base.model_copy(update={"transport": client})
    learner = LearnerService(lcfg, max_updates=4)
    actor = ActorService(acfg, "a0", env_factory=house_envs, seed=1, log_episodes=False)
    lstop, astop = threading.Event(), threading.Event()
    lt = threading.Thread(target=learner.run, args=(lstop,), daemon=True)
    at = threading.Thread(target=actor.run, args=(astop,), daemon=True)
    lt.start()
    assert learner.ready.wait(30)
    at.start()
    keys = RunKeys("rogue")
    core = learner.core
    try:
        assert _wait(lambda: actor.loop.key is not None, 60)
        forged_state = LearnerCore(base, tmp_path / "forger").weights().state
        evil = Weights.from_state(7, {k: np.ones_like(v) for k, v in forged_state.items()},
                                  incarnation=10**9).encode(1 << 26)
        chunk = synthetic_chunk(base, 0, seq=0).encode(1 << 26)
        notice = CheckpointNotice(10**9, "/dev/zero", "ab" * 32, incarnation=10**9)
        for secret, reason in ((None, "unsigned"), (b"not the run secret, 32 bytes...",
                                                     "bad_signature")):
            with open_session(client, secret=secret) as rogue:
                rogue.queryable(keys.metrics_all, lambda k, p: [(
                    keys.metrics_latest, metrics_json({"version": 10**9, "SR": 1.0}),
                    "application/json")])
                w_pub, t_pub = rogue.publisher(keys.weights), rogue.publisher(keys.traj("a0"))
                n_pub = rogue.publisher(keys.checkpoint)
                assert w_pub.put_until(evil, lambda r=reason: actor.rejects[r] > 0, 30)
                assert t_pub.put_until(chunk, lambda r=reason: core.rejects[r] > 0, 30)
                n_pub.put(notice.encode(1 << 20))
                capsys.readouterr()
                qcfg = base.model_copy(update={"transport": client})
                assert query(qcfg, "latest", 3.0) == 1  # only the forged reply came
                assert reason in capsys.readouterr().err
        assert actor.loop.key[0] == core.incarnation == 1
        lt.join(120)
        assert not lt.is_alive() and core.version == 4  # trained on the actor's chunks
        assert _wait(lambda: actor.loop.key == (1, 4), 30)
        acting = actor.loop.slots[0].agent.network.state_dict()
        assert not all(bool((v == 1).all()) for v in acting.values() if v.is_floating_point())
    finally:
        astop.set()
        lstop.set()
        at.join(60)
        lt.join(60)
    assert not at.is_alive() and not lt.is_alive()


@pytest.mark.timeout(60)
def test_the_router_acl_keeps_an_actor_to_its_own_keys(tmp_path):
    """deploy/acl.json5 with user/password on the router: the user 'actor' puts chunks, but
    its puts on the learner's weights key never arrive; a wrong password gets no link."""
    from common.transport.session import TransportError, open_session
    from services.runtime import free_loopback_port

    root = Path(__file__).resolve().parents[1]
    (tmp_path / "users").write_text("actor:pw-actor-123\nevaluator:pw-eval-456\n")
    (tmp_path / "pw").write_text("pw-actor-123\n")
    (tmp_path / "bad").write_text("guessed\n")
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    router = TransportConfig(run_id="t", mode="router", listen=(endpoint,),
                             users_file=tmp_path / "users",
                             access_control_file=root / "deploy" / "acl.json5")
    client = TransportConfig(run_id="t", mode="client", listen=(), connect=(endpoint,),
                             user="actor", password_file=tmp_path / "pw")
    with open_session(router, secret=None) as r:
        trajs, weights = r.inbox("ssag/t/traj/*"), r.inbox("ssag/t/weights")
        with open_session(client, secret=None) as c:
            assert c.publisher("ssag/t/traj/a0").put_until(
                b"chunk", lambda: trajs.get(timeout=0) is not None, 20)
            assert not c.publisher("ssag/t/weights").put_until(
                b"forged", lambda: weights.get(timeout=0) is not None, 2)
        wrong = client.model_copy(update={"password_file": tmp_path / "bad"})
        try:
            with open_session(wrong, secret=None) as w:
                assert w.peers() == []
        except TransportError:
            pass


def test_deploy_configs_use_tls_the_run_secret_and_the_acl():
    from common.config import load_config

    root = Path(__file__).resolve().parents[1] / "deploy"
    learner = load_config(root / "learner.toml").transport
    assert all(ep.startswith("tls/") and "0.0.0.0" not in ep for ep in learner.listen)
    assert not learner.adminspace and learner.access_control_file is not None
    assert learner.tls.listen_certificate and learner.tls.listen_private_key
    for name in ("actor", "evaluator"):
        t = load_config(root / f"{name}.toml").transport
        assert t.connect == learner.listen and t.secret_file == learner.secret_file
        assert t.user == name and t.password_file and t.tls.root_ca_certificate
