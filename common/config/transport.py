"""Transport and services: Zenoh sessions, messages, actor/learner/evaluator settings."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from common.config.base import Strict

# --------------------------------------------------------------------------------------------
# Transport: Zenoh sessions and messages of the actor/learner/evaluator services (§4.2)
# --------------------------------------------------------------------------------------------


class TLSConfig(Strict):
    """Zenoh TLS links (``tls/<host>:<port>`` endpoints; Zenoh's ``transport/link/tls``
    section). PEM files; paths, never key material, in the configuration."""

    root_ca_certificate: Path | None = Field(None, description="CA that signed the peers' "
                                             "certificates (a client verifies the router)")
    listen_certificate: Path | None = Field(None, description="this host's certificate "
                                            "(a listener: the learner's router)")
    listen_private_key: Path | None = Field(None, description="its private key (mode 600)")
    connect_certificate: Path | None = Field(None, description="client certificate (mTLS)")
    connect_private_key: Path | None = Field(None, description="its private key (mTLS)")
    enable_mtls: bool = Field(False, description="the listener requires client certificates "
                              "signed by root_ca_certificate")
    verify_name_on_connect: bool = Field(True, description="a client checks that the "
                                         "router's certificate names the host it dialled")


class TransportConfig(Strict):
    """Zenoh session and message limits (``common/transport``). The paper (§4.2) trains with
    PPO but says nothing of distribution; the defaults follow NOTES.md (Zenoh traps found on
    this machine; Sample Factory's ``max_policy_lag``)."""

    run_id: str = Field("local", min_length=1, max_length=128, pattern=r"^[^/*$#?]+$",
                        description="namespace of every key: ssag/<run_id>/... (ours)")
    mode: Literal["peer", "client", "router"] = Field(
        "peer", description="Zenoh mode; multi-machine: actors/evaluator 'client' to routers "
        "(NOTES.md: peers do not route for other peers)")
    listen: tuple[str, ...] = Field(("tcp/127.0.0.1:0",), description="listen endpoints; "
                                    "loopback, OS-chosen port by default (NOTES.md: a peer "
                                    "listens on all interfaces unless told); a hub sets a port")
    connect: tuple[str, ...] = Field((), description="endpoints to connect to (a hub peer or "
                                     "routers, e.g. 'tcp/10.0.0.1:7447')")
    multicast_scouting: bool = Field(False, description="UDP multicast discovery (NOTES.md: "
                                     "off for local runs and tests)")
    gossip_scouting: bool = Field(True, description="learn other peers' locators through "
                                  "connected ones (Zenoh default), so peers of one hub mesh")
    adminspace: bool = Field(True, description="read-only Zenoh admin space; lets "
                             "TransportSession.locators() report a port-0 listener's port")
    lease_s: float = Field(10.0, ge=0.5, le=600.0, description="s without traffic before a "
                           "peer (and its liveliness tokens) is declared gone (Zenoh default "
                           "10 s; NOTES.md)")
    max_message_bytes: int = Field(64 * 2**20, ge=1024, le=2**30, description="largest "
                                   "encoded message accepted or sent (ours; Zenoh's own link "
                                   "limit is 1 GiB)")
    zlib_level: int = Field(1, ge=0, le=9, description="zlib level of the map planes in "
                            "trajectory chunks (0 stores them; 1, the fastest, was chosen by "
                            "measuring actor encode and learner decode time: bench train)")
    max_policy_lag: int = Field(2, ge=0, le=1_000_000, description="learner drops chunks "
                                "more than this many policy versions old (NOTES.md: Sample "
                                "Factory max_policy_lag; ours)")
    query_timeout_s: float = Field(5.0, gt=0, le=600.0, description="s a get() waits for "
                                   "replies (ours)")
    secret_file: Path | None = Field(None, description="file holding the run secret (mode "
                                     "600): every message is signed with HMAC-SHA256 and "
                                     "unsigned ones are dropped (common/transport/auth.py)")
    secret_env: str = Field("SSAG_RUN_SECRET", description="environment variable holding the "
                            "run secret; wins over secret_file ('' = ignore the environment)")
    tls: TLSConfig = Field(default_factory=TLSConfig, description="Zenoh TLS certificates "
                           "(used by tls/... endpoints)")
    user: str | None = Field(None, description="Zenoh user/password authentication: this "
                             "client's user name")
    password_file: Path | None = Field(None, description="file holding this client's Zenoh "
                                       "password (never the password itself here)")
    users_file: Path | None = Field(None, description="router side: Zenoh's dictionary file "
                                    "of 'user:password' lines accepted")
    access_control_file: Path | None = Field(None, description="JSON5 file with Zenoh's "
                                             "'access_control' section (rules, subjects, "
                                             "policies), e.g. deploy/acl.json5")

    @model_validator(mode="after")
    def _endpoints(self) -> TransportConfig:
        for name in ("listen", "connect"):
            for ep in getattr(self, name):
                if "/" not in ep or ep.startswith("/") or ep.endswith("/"):
                    raise ValueError(f"{name}: endpoint {ep!r} is not of the form "
                                     "'<protocol>/<address>' (e.g. 'tcp/127.0.0.1:7447')")
        if self.mode == "client" and not self.connect:
            raise ValueError("mode 'client' needs at least one connect endpoint (a router)")
        return self


class ServicesConfig(Strict):
    """The actor / learner services (``services/``) around PPO (§4.2): rollout geometry and
    checkpoints. A PPO batch is ``batch_chunks`` chunks of ``chunk_length`` global decisions
    (cleanrl's T × B rollout; ``ppo.num_minibatches`` must divide ``batch_chunks``)."""

    envs_per_actor: int = Field(1, ge=1, le=64, description="environments per actor process "
                                "(ours)")
    # Seeds: actor i of a local run gets seed + actor_seed_stride·i, environment j of an actor
    # its seed + env_seed_stride·j (a prime: the streams of actors and envs never coincide).
    actor_seed_stride: int = Field(1000, ge=1, description="seed offset between actors")
    env_seed_stride: int = Field(7919, ge=1, description="seed offset between an actor's "
                                 "environments")
    chunk_length: int = Field(8, ge=1, le=4096, description="global decisions per trajectory "
                              "chunk = PPO rollout length T (ours; §4.2 gives none)")
    batch_chunks: int = Field(4, ge=1, le=4096, description="chunks per PPO update = rollout "
                              "columns B (ours)")
    learner_device: Literal["cpu", "cuda"] = Field("cpu", description="where the learner "
                                                   "runs the policy and PPO (cuda: a CUDA "
                                                   "build of torch on the learner host; "
                                                   "checked at learner start); actors always "
                                                   "act on the CPU and weights travel as CPU "
                                                   "tensors")
    checkpoint_every: int = Field(5, ge=1, description="PPO updates between checkpoints")
    keep_checkpoints: int = Field(3, ge=1, description="newest checkpoint files kept")
    runs_dir: Path = Field(Path("runs"), description="run folders: <runs_dir>/<run_id>/")
    label_rooms: bool = Field(True, description="the actor labels graph nodes with their true "
                              "room type for the auxiliary loss (privileged, training only)")
    inbox_limit: int = Field(256, ge=1, description="chunks waiting at the learner before the "
                             "oldest are dropped (ours)")
    weights_timeout_s: float = Field(10.0, gt=0, le=600.0, description="s an actor waits for "
                                     "the learner's weights at start (late joiner)")
    weights_resync_s: float = Field(5.0, gt=0, le=3600.0, description="s between an actor's "
                                    "queries of the learner's newest weights (re-sync after a "
                                    "learner restart or a lost message; ours)")
    weights_republish_s: float = Field(10.0, gt=0, le=3600.0, description="s between the "
                                       "learner's re-publications of its current weights "
                                       "(ours)")
    episode_history: int = Field(1000, ge=1, le=1_000_000, description="newest finished "
                                 "training episodes an actor keeps in memory (all are in "
                                 "<run>/actors/<id>.jsonl; totals are counted exactly; ours)")

    @model_validator(mode="after")
    def _history_holds_one_step(self) -> ServicesConfig:
        # one actor step can end an episode in every environment; the service logs after
        # each step, so the history must hold that many or records would be lost unlogged
        if self.episode_history < self.envs_per_actor:
            raise ValueError(f"episode_history ({self.episode_history}) must be >= "
                             f"envs_per_actor ({self.envs_per_actor})")
        return self


