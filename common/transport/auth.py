"""Message authentication of the SSAG services: HMAC-SHA256 with a per-run secret.

Every message a service sends (trajectory chunks, weights, checkpoint notices, metrics, query
replies) carries in its Zenoh attachment ``SCHEME + HMAC-SHA256(secret, SCHEME ‖ 0 ‖ key ‖ 0
‖ encoding ‖ 0 ‖ payload)``: the MAC covers the header (key expression and encoding) and the
payload, so a message cannot be moved to another key, re-labelled or altered. The payload
itself is unchanged (metrics stay JSON text any Zenoh client prints).

The secret is read from the environment variable ``transport.secret_env`` (default
``SSAG_RUN_SECRET``) or the file ``transport.secret_file``, never from the command line (a
command line is visible to every user of the machine). With a secret, unsigned messages are
``unsigned`` and messages whose MAC does not verify ``bad_signature``: both dropped and
counted. Without one, nothing is signed or checked (a warning says so at session open).

What this does not do: hide anything (use TLS, :class:`~common.config.TransportConfig.tls`),
or stop a holder of the secret; a replayed signed message is only as harmful as its content
is old (weights and notices are ordered by version, chunks by sequence number).
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import stat
from pathlib import Path

from common.transport.codec import Reason

log = logging.getLogger(__name__)

SCHEME = b"ssag-hmac-sha256-v1"
MAC_BYTES = hashlib.sha256().digest_size
#: Shortest secret accepted: 128 bits (NIST SP 800-107's minimum HMAC key strength).
MIN_SECRET_BYTES = 16


class SecretError(ValueError):
    """A configured secret that cannot be used (unreadable, too short, world-readable)."""


def load_secret(secret_file: Path | None, secret_env: str) -> bytes | None:
    """The run secret: the environment variable ``secret_env`` if set and non-empty, else the
    contents of ``secret_file`` (surrounding whitespace stripped), else None."""
    value = os.environ.get(secret_env, "") if secret_env else ""
    if value:
        secret = value.strip().encode("utf-8")
        where = f"${secret_env}"
    elif secret_file is not None:
        path = Path(secret_file)
        try:
            mode = path.stat().st_mode
            secret = path.read_bytes().strip()
        except OSError as e:
            raise SecretError(f"transport.secret_file {path}: cannot read it ({e})") from None
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise SecretError(f"transport.secret_file {path}: readable by others (mode "
                              f"{stat.filemode(mode)}); chmod 600 it")
        where = str(path)
    else:
        return None
    if len(secret) < MIN_SECRET_BYTES:
        raise SecretError(f"run secret from {where}: {len(secret)} bytes, at least "
                          f"{MIN_SECRET_BYTES} needed")
    return secret


def write_secret(path: Path) -> Path:
    """Create ``path`` holding a new random secret (32 bytes, hex), mode 0600, unless it
    exists; the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return path
    with os.fdopen(fd, "w") as f:
        f.write(os.urandom(32).hex() + "\n")
    return path


class Signer:
    """Signs and verifies messages with one run secret (module docstring)."""

    def __init__(self, secret: bytes) -> None:
        if len(secret) < MIN_SECRET_BYTES:
            raise SecretError(f"a secret needs at least {MIN_SECRET_BYTES} bytes")
        self._secret = bytes(secret)

    def _mac(self, key: str, encoding: str, payload: bytes) -> bytes:
        m = hmac.new(self._secret, SCHEME, hashlib.sha256)
        m.update(b"\0" + key.encode("utf-8") + b"\0" + encoding.encode("utf-8") + b"\0")
        m.update(payload)
        return m.digest()

    def sign(self, key: str, encoding: str, payload: bytes) -> bytes:
        """The attachment of a message (scheme + MAC)."""
        return SCHEME + self._mac(key, encoding, payload)

    def check(self, key: str, encoding: str, payload: bytes,
              attachment: bytes | None) -> str | None:
        """None if ``attachment`` signs this message, else the reject reason
        (``unsigned`` / ``bad_signature``)."""
        if not attachment:
            return Reason.UNSIGNED.value
        if len(attachment) != len(SCHEME) + MAC_BYTES or not attachment.startswith(SCHEME):
            return Reason.BAD_SIGNATURE.value
        ok = hmac.compare_digest(attachment[len(SCHEME):], self._mac(key, encoding, payload))
        return None if ok else Reason.BAD_SIGNATURE.value


__all__ = ["MAC_BYTES", "MIN_SECRET_BYTES", "SCHEME", "SecretError", "Signer", "load_secret",
           "write_secret"]
