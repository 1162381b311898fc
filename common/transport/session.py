"""Zenoh sessions for the SSAG services: the only module of the project that imports ``zenoh``.

:func:`open_session` builds the session from :class:`~common.config.TransportConfig` with the
settings NOTES.md found necessary on this kind of machine:

* listen on loopback (``tcp/127.0.0.1:0``, an OS-chosen port) and no multicast scouting unless
  configured (a peer otherwise listens on every interface and scouts the LAN);
* publishers with congestion control BLOCK and RELIABLE reliability (DROP lost 1 MiB
  messages even on loopback);
* subscriptions ignore the session's own puts by default (``Locality.REMOTE``);
* callbacks never raise into Zenoh and never block: they copy the payload and return
  (a blocked callback stalls every other callback of the session);
* queries are always dropped after replying (else the asking ``get`` waits its timeout);
* liveliness tokens are returned as objects the caller must keep (dropping one undeclares it);
* the session is a context manager, always closed (an unclosed session with callbacks hangs
  the interpreter at exit). Sessions do not survive ``fork``: start processes with ``spawn``.

Payloads cross this API as ``bytes`` and keys as ``str``, so the services need no Zenoh types.
"""

from __future__ import annotations

import collections
import json
import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from common.config import TransportConfig
from common.transport.auth import SecretError, Signer, load_secret
from common.transport.keys import KeyExprError
from common.transport.messages import MSGPACK_ENCODING

log = logging.getLogger(__name__)


class TransportError(RuntimeError):
    """A Zenoh session that cannot be opened (port in use, no router reachable, bad config)."""


@dataclass(frozen=True)
class Received:
    """One sample or reply: concrete key, payload bytes, encoding text, and ``auth``: None if
    it is signed with the run secret (or no secret is configured), else why not
    (``unsigned`` / ``bad_signature``: drop it and count that reason)."""

    key: str
    payload: bytes
    encoding: str
    auth: str | None = None


#: A queryable handler: (query key, query parameters) -> [(reply key, payload, encoding)].
QueryHandler = Callable[[str, str], Iterable[tuple[str, bytes, str]]]

#: Exceptions a queryable handler raises for an expected miss, answered as an error reply
#: without a traceback in the log: :class:`LookupError` (nothing stored under a well-formed
#: key, e.g. "version 9 has not been evaluated") and
#: :class:`~common.transport.keys.KeyExprError` (a key that is not one the handler serves).
EXPECTED_QUERY_ERRORS: tuple[type[Exception], ...] = (LookupError, KeyExprError)


def zenoh_config(config: TransportConfig) -> zenoh.Config:
    """The ``zenoh.Config`` of a :class:`TransportConfig`."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(config.mode))
    conf.insert_json5("listen/endpoints", json.dumps(list(config.listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(config.connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(config.multicast_scouting))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(config.gossip_scouting))
    conf.insert_json5("adminspace/enabled", json.dumps(config.adminspace))
    conf.insert_json5("transport/link/tx/lease", json.dumps(round(config.lease_s * 1000)))
    # Zenoh's own receive limit: twice ours, so that moderately oversized messages still reach
    # the decoders and are counted as "oversized"; far larger ones Zenoh drops itself.
    conf.insert_json5("transport/link/rx/max_message_size",
                      json.dumps(min(2 * config.max_message_bytes + (1 << 20), 1 << 31)))
    _security(conf, config)
    return conf


def _read_text(path: Any, what: str) -> str:
    try:
        return Path(path).read_text(encoding="utf-8").strip()
    except OSError as e:
        raise TransportError(f"transport.{what} {path}: cannot read it ({e})") from None


def _security(conf: zenoh.Config, config: TransportConfig) -> None:
    """TLS certificates, user/password and access control (TransportConfig's fields)."""
    for name, value in config.tls.model_dump().items():
        if value is not None:
            conf.insert_json5(f"transport/link/tls/{name}", json.dumps(
                value if isinstance(value, bool) else str(value)))
    if config.user is not None:
        if config.password_file is None:
            raise TransportError("transport.user needs transport.password_file")
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(config.user))
        conf.insert_json5("transport/auth/usrpwd/password",
                          json.dumps(_read_text(config.password_file, "password_file")))
    if config.users_file is not None:
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(
            str(config.users_file)))
    if config.access_control_file is not None:
        text = _read_text(config.access_control_file, "access_control_file")
        try:
            conf.insert_json5("access_control", text)
        except zenoh.ZError as e:
            raise TransportError(f"transport.access_control_file {config.access_control_file}"
                                 f": not a Zenoh access_control section ({e})") from None


def _reply_err(query: zenoh.Query, error: Exception) -> None:
    """Answer ``query`` with ``"<Type>: <message>"`` (never raising into Zenoh)."""
    try:
        query.reply_err(f"{type(error).__name__}: {error}".encode(),
                        encoding=zenoh.Encoding("text/plain"))
    except zenoh.ZError as e:  # the session is closing: nobody to answer
        log.debug("error reply to %s not sent: %s", query.key_expr, e)


class Handle:
    """A declared Zenoh entity (subscriber, queryable, token, publisher); ``close()`` undeclares
    it. The session keeps a reference too (Zenoh undeclares a dropped liveliness token), so an
    entity lives until its handle or its session is closed."""

    def __init__(self, entity: Any, key: str) -> None:
        self._entity = entity
        self.key = key

    def close(self) -> None:
        if self._entity is not None:
            try:
                self._entity.undeclare()
            except zenoh.ZError as e:  # already undeclared / session closed
                log.debug("undeclare %s: %s", self.key, e)
            self._entity = None

    def __enter__(self) -> Handle:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class Publisher(Handle):
    """A BLOCK + RELIABLE publisher on one key (each put signed when a secret is set)."""

    def __init__(self, entity: zenoh.Publisher, key: str, encoding: str,
                 signer: Signer | None = None) -> None:
        super().__init__(entity, key)
        self.encoding = encoding
        self._signer = signer

    def put(self, payload: bytes) -> None:
        if self._entity is None:
            raise RuntimeError(f"publisher on {self.key} is closed")
        if self._signer is None:
            self._entity.put(payload)
        else:
            self._entity.put(payload, attachment=self._signer.sign(self.key, self.encoding,
                                                                   payload))

    @property
    def matched(self) -> bool:
        """Whether a subscriber matching this key is known (anywhere, this session included)."""
        return self._entity is not None and bool(self._entity.matching_status)

    def put_until(self, payload: bytes, done: Callable[[], bool], timeout: float,
                  period: float = 0.1) -> bool:
        """Put ``payload`` every ``period`` s until ``done()`` (e.g. "the subscriber got
        one"), at most ``timeout`` s; whether it was done (at least one put is made).
        :meth:`wait_matched` is not enough before a first put: in peer mode the matching
        status turns true before the remote subscription is known, and a put made then is
        lost (measured on loopback).
        Samples of one publisher arrive in order, so everything put later arrives after the
        probes that arrive at all."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.put(payload)
            end = min(time.monotonic() + period, deadline)
            while time.monotonic() < end:
                if done():  # asked once per poll: done() may consume what it saw
                    return True
                time.sleep(0.005)
        return False

    def wait_matched(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for a matching subscriber; whether one is there (in peer
        mode possibly before its subscription is known: see :meth:`put_until`)."""
        deadline = time.monotonic() + timeout
        while not self.matched:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)
        return True


class Inbox(Handle):
    """A subscription whose callback queues payloads for the service to take with
    :meth:`get` / :meth:`drain`. At most ``maxlen`` items wait (0 = unbounded); beyond that the
    oldest is dropped and counted in ``overflowed`` (the callback never blocks)."""

    def __init__(self, key: str, maxlen: int) -> None:
        super().__init__(None, key)
        self._items: collections.deque[Received] = collections.deque(maxlen=maxlen or None)
        self._cond = threading.Condition()
        self.overflowed = 0

    def _push(self, item: Received) -> None:
        with self._cond:
            if self._items.maxlen is not None and len(self._items) == self._items.maxlen:
                self.overflowed += 1
            self._items.append(item)
            self._cond.notify()

    def get(self, timeout: float) -> Received | None:
        """The oldest waiting item, waiting up to ``timeout`` s; None if none came."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not self._items:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            return self._items.popleft()

    def drain(self) -> list[Received]:
        """Everything waiting now, oldest first, without blocking."""
        with self._cond:
            out = list(self._items)
            self._items.clear()
            return out


class TransportSession:
    """An open Zenoh session (use :func:`open_session` in a ``with`` block). ``secret``
    (default: :func:`~common.transport.auth.load_secret` of the config) signs what it sends
    and checks what it receives (:class:`Received` ``auth``)."""

    def __init__(self, config: TransportConfig, secret: bytes | None | str = "config") -> None:
        self.config = config
        if isinstance(secret, str):
            try:
                secret = load_secret(config.secret_file, config.secret_env)
            except SecretError as e:
                raise TransportError(str(e)) from None
        self.signer = Signer(secret) if secret is not None else None
        if self.signer is None:
            auth_log = logging.getLogger("common.transport.auth")
            (auth_log.warning if config.mode != "peer" else auth_log.debug)(
                "no run secret (transport.secret_file / $%s): messages are not "
                "authenticated", config.secret_env)
        try:
            self._session: zenoh.Session | None = zenoh.open(zenoh_config(config))
        except zenoh.ZError as e:
            raise TransportError(f"cannot open a Zenoh {config.mode} session (listen "
                                 f"{list(config.listen)}, connect {list(config.connect)}): "
                                 f"{e}") from None
        self._handles: list[Handle] = []

    # --- lifecycle ----------------------------------------------------------------------------
    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise RuntimeError("the transport session is closed")
        return self._session

    @property
    def zid(self) -> str:
        return str(self.session.zid())

    def close(self) -> None:
        """Undeclare everything declared through this object, then close the session."""
        if self._session is None:
            return
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()
        self._session.close()
        self._session = None

    def __enter__(self) -> TransportSession:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _keep(self, handle: Handle) -> Any:
        self._handles.append(handle)
        return handle

    def locators(self, timeout: float = 2.0) -> list[str]:
        """Endpoints this session listens on, ports resolved (``tcp/127.0.0.1:0`` →
        ``tcp/127.0.0.1:40123``), read from the admin space (``adminspace`` must be on)."""
        if not self.config.adminspace:
            raise RuntimeError("locators() needs TransportConfig.adminspace = True")
        key = f"@/{self.zid}/{self.config.mode}"
        for reply in self.session.get(key, timeout=timeout):
            if reply.ok is not None:
                return list(json.loads(reply.ok.payload.to_bytes()).get("locators", []))
        return []

    def peers(self) -> list[str]:
        """Zenoh ids of the peers and routers this session has a transport to."""
        info = self.session.info
        return [str(z) for z in (*info.peers_zid(), *info.routers_zid())]

    # --- publish / subscribe ------------------------------------------------------------------
    def publisher(self, key: str, encoding: str = MSGPACK_ENCODING) -> Publisher:
        """A BLOCK + RELIABLE publisher (trajectories, weights, notices; NOTES.md)."""
        pub = self.session.declare_publisher(
            key, encoding=zenoh.Encoding(encoding),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE)
        return self._keep(Publisher(pub, key, encoding, self.signer))

    def _attachment(self, key: str, encoding: str, payload: bytes) -> bytes | None:
        return None if self.signer is None else self.signer.sign(key, encoding, payload)

    def _received(self, sample: zenoh.Sample) -> Received:
        key, payload, enc = str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding)
        auth = None
        if self.signer is not None:
            att = sample.attachment
            auth = self.signer.check(key, enc, payload, None if att is None else att.to_bytes())
        return Received(key, payload, enc, auth)

    def put(self, key: str, payload: bytes, encoding: str = MSGPACK_ENCODING) -> None:
        """One-off BLOCK put (for rare messages; use :meth:`publisher` for streams)."""
        self.session.put(key, payload, encoding=zenoh.Encoding(encoding),
                         congestion_control=zenoh.CongestionControl.BLOCK,
                         attachment=self._attachment(key, encoding, payload))

    def _declare_subscriber(self, key: str, callback: Callable[[Received], None],
                            remote_only: bool) -> zenoh.Subscriber:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                callback(self._received(sample))
            except Exception:
                log.exception("subscriber callback on %s failed", key)

        origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
        return self.session.declare_subscriber(key, on_sample, allowed_origin=origin)

    def subscribe(self, key: str, callback: Callable[[Received], None], *,
                  remote_only: bool = True) -> Handle:
        """Call ``callback(Received)`` for each sample on ``key`` (in a Zenoh thread: it must
        return quickly; exceptions are logged, never raised into Zenoh). ``remote_only``
        ignores this session's own puts."""
        return self._keep(Handle(self._declare_subscriber(key, callback, remote_only), key))

    def inbox(self, key: str, *, maxlen: int = 0, remote_only: bool = True) -> Inbox:
        """A subscription that queues samples (:class:`Inbox`) instead of calling back."""
        box = Inbox(key, maxlen)
        box._entity = self._declare_subscriber(key, box._push, remote_only)
        return self._keep(box)

    # --- queries ------------------------------------------------------------------------------
    def queryable(self, key: str, handler: QueryHandler, *, remote_only: bool = False) -> Handle:
        """Answer ``get`` queries on ``key``: ``handler(query key, parameters)`` returns the
        replies ``(key, payload, encoding)``; an exception becomes an error reply
        ``"<Type>: <message>"``. An expected miss (:data:`EXPECTED_QUERY_ERRORS`) is logged at
        DEBUG; anything else with its traceback. Every query is dropped afterwards so the
        asker never waits for its timeout."""

        def on_query(query: zenoh.Query) -> None:
            with query:
                asked = str(query.key_expr)
                try:
                    replies = list(handler(asked, str(query.parameters)))
                    for rkey, payload, encoding in replies:
                        query.reply(rkey, payload, encoding=zenoh.Encoding(encoding),
                                    attachment=self._attachment(rkey, encoding, payload))
                except EXPECTED_QUERY_ERRORS as e:
                    log.debug("queryable on %s: no answer to %s: %s", key, asked, e)
                    _reply_err(query, e)
                except Exception as e:
                    log.exception("queryable on %s failed on %s", key, asked)
                    _reply_err(query, e)

        origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
        q = self.session.declare_queryable(key, on_query, allowed_origin=origin)
        return self._keep(Handle(q, key))

    def get(self, selector: str, timeout: float | None = None) -> tuple[list[Received],
                                                                        list[str]]:
        """Query ``selector``; ``(replies, errors)`` once every queryable answered or after
        ``timeout`` s (default ``query_timeout_s``)."""
        t = self.config.query_timeout_s if timeout is None else timeout
        replies: list[Received] = []
        errors: list[str] = []
        for reply in self.session.get(selector, timeout=t):
            if reply.ok is not None:
                replies.append(self._received(reply.ok))
            elif reply.err is not None:
                errors.append(reply.err.payload.to_bytes().decode("utf-8", "replace"))
        return replies, errors

    # --- liveliness ---------------------------------------------------------------------------
    def liveliness_token(self, key: str) -> Handle:
        """Declare a liveliness token; it lives until the handle (or the session) is closed,
        or the process dies (peers see it go within ``lease_s`` at worst)."""
        return self._keep(Handle(self.session.liveliness().declare_token(key), key))

    def alive(self, key: str, timeout: float | None = None) -> list[str]:
        """Keys of the liveliness tokens currently matching ``key``, sorted."""
        t = self.config.query_timeout_s if timeout is None else timeout
        found = {str(r.ok.key_expr) for r in self.session.liveliness().get(key, timeout=t)
                 if r.ok is not None}
        return sorted(found)

    def watch_liveliness(self, key: str, callback: Callable[[str, bool], None], *,
                         history: bool = True) -> Handle:
        """``callback(token key, alive)`` on each token appearing (True) or going (False);
        with ``history``, tokens already present are reported first."""

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception:
                log.exception("liveliness callback on %s failed", key)

        sub = self.session.liveliness().declare_subscriber(key, on_sample, history=history)
        return self._keep(Handle(sub, key))


def open_session(config: TransportConfig,
                 secret: bytes | None | str = "config") -> TransportSession:
    """Open a Zenoh session; use it as ``with open_session(cfg) as s: ...`` (always closed).
    ``secret``: the run secret (bytes), None for none, default read from the config."""
    return TransportSession(config, secret)
