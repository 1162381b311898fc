"""Key expressions of the SSAG services, namespaced by run (issue 5, "Services over Zenoh").

Every key starts with ``ssag/<run>/``::

    ssag/<run>/traj/<actor>                  trajectory chunks of one actor (msgpack)
    ssag/<run>/weights                       versioned policy weights (msgpack; + queryable)
    ssag/<run>/checkpoint                    checkpoint notices (msgpack; + queryable: newest)
    ssag/<run>/ckpt/<N>                      checkpoint file of version N (queryable, bytes)
    ssag/<run>/metrics/latest                newest evaluator metrics (JSON)
    ssag/<run>/metrics/v/<N>                 metrics of policy version N (JSON)
    ssag/<run>/metrics/category/<cat>        newest metrics of one goal category (JSON)
    ssag/<run>/alive/<role>/<id>             liveliness tokens

Ids (run, actor, role, id, category) are single key chunks: non-empty, without ``/`` and
without the characters Zenoh gives a meaning (``*`` wildcards, ``$`` sub-chunk wildcards,
``#`` and ``?`` selector syntax). Categories with spaces (``potted plant``) are written with
``_`` (:func:`category_chunk`). Plain string code: no Zenoh import here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ROOT = "ssag"
FORBIDDEN_CHARS = frozenset("/*$#?")
ROLES = ("actor", "learner", "evaluator")


class KeyExprError(ValueError):
    """An id that cannot be one key chunk, or a key that is not an SSAG key."""


def validate_id(value: object, what: str = "id") -> str:
    """Return ``value`` if it is a valid single key chunk, else raise :class:`KeyExprError`."""
    if not isinstance(value, str):
        raise KeyExprError(f"{what} must be a string, got {type(value).__name__}")
    if not value:
        raise KeyExprError(f"{what} must not be empty")
    bad = sorted(set(value) & FORBIDDEN_CHARS)
    if bad:
        raise KeyExprError(f"{what} {value!r} contains forbidden character(s) {''.join(bad)!r} "
                        "(no '/', '*', '$', '#', '?' in a key chunk)")
    if value != value.strip():
        raise KeyExprError(f"{what} {value!r} has leading or trailing whitespace")
    return value


def category_chunk(category: str) -> str:
    """Key chunk of a goal category name: spaces become ``_`` (``potted plant`` →
    ``potted_plant``)."""
    return validate_id(validate_id(category, "category").replace(" ", "_"), "category")


@dataclass(frozen=True)
class MetricsQuery:
    """What a concrete metrics key asks for (:meth:`RunKeys.parse_metrics`)."""

    kind: Literal["latest", "version", "category"]
    version: int | None = None
    category: str | None = None


class RunKeys:
    """All key expressions of one run. ``RunKeys("r1").traj("a0") == "ssag/r1/traj/a0"``."""

    def __init__(self, run: str) -> None:
        self.run = validate_id(run, "run id")
        self.prefix = f"{ROOT}/{self.run}"

    # --- trajectories -------------------------------------------------------------------------
    def traj(self, actor: str) -> str:
        return f"{self.prefix}/traj/{validate_id(actor, 'actor id')}"

    @property
    def traj_all(self) -> str:
        """Subscription of the learner: every actor's chunks."""
        return f"{self.prefix}/traj/*"

    def actor_of_traj(self, key: str) -> str:
        """Actor id of a concrete ``traj`` key; :class:`KeyExprError` for any other key."""
        return self._one_chunk_after(key, "traj", "actor id")

    # --- weights, checkpoints -----------------------------------------------------------------
    @property
    def weights(self) -> str:
        return f"{self.prefix}/weights"

    @property
    def checkpoint(self) -> str:
        return f"{self.prefix}/checkpoint"

    def checkpoint_file(self, version: int) -> str:
        """The learner's queryable serving the bytes of checkpoint ``version``."""
        if isinstance(version, bool) or not isinstance(version, int) or version < 0:
            raise KeyExprError(f"checkpoint version must be an int >= 0, got {version!r}")
        return f"{self.prefix}/ckpt/{version}"

    @property
    def checkpoint_files(self) -> str:
        return f"{self.prefix}/ckpt/*"

    def version_of_checkpoint_file(self, key: str) -> int:
        """The version of a concrete ``ckpt/<N>`` key; :class:`KeyExprError` otherwise."""
        rest = self._one_chunk_after(key, "ckpt", "version")
        if not (rest.isdigit() and rest.isascii()):
            raise KeyExprError(f"{key!r} is not ssag/{self.run}/ckpt/<version>")
        return int(rest)

    # --- metrics ------------------------------------------------------------------------------
    @property
    def metrics_all(self) -> str:
        """Queryable / subscription key of the evaluator: ``ssag/<run>/metrics/**``."""
        return f"{self.prefix}/metrics/**"

    @property
    def metrics_latest(self) -> str:
        return f"{self.prefix}/metrics/latest"

    def metrics_version(self, version: int) -> str:
        if isinstance(version, bool) or not isinstance(version, int) or version < 0:
            raise KeyExprError(f"metrics version must be an int >= 0, got {version!r}")
        return f"{self.prefix}/metrics/v/{version}"

    def metrics_category(self, category: str) -> str:
        return f"{self.prefix}/metrics/category/{category_chunk(category)}"

    def parse_metrics(self, key: str) -> MetricsQuery:
        """The :class:`MetricsQuery` of a concrete metrics key; :class:`KeyExprError` otherwise
        (wildcard keys included: a queryable answers those with every concrete key)."""
        rest = self._rest(key, "metrics")
        parts = rest.split("/")
        if parts == ["latest"]:
            return MetricsQuery("latest")
        if len(parts) == 2 and parts[0] == "v" and parts[1].isdigit() and parts[1].isascii():
            return MetricsQuery("version", version=int(parts[1]))
        if len(parts) == 2 and parts[0] == "category":
            return MetricsQuery("category", category=validate_id(parts[1], "category"))
        raise KeyExprError(f"{key!r} is not a concrete metrics key (latest, v/<N>, "
                        "category/<cat>)")

    # --- liveliness ---------------------------------------------------------------------------
    def alive(self, role: str, ident: str) -> str:
        return f"{self.prefix}/alive/{self._role(role)}/{validate_id(ident, 'id')}"

    def alive_role(self, role: str) -> str:
        """Every token of one role: ``ssag/<run>/alive/<role>/*``."""
        return f"{self.prefix}/alive/{self._role(role)}/*"

    @property
    def alive_all(self) -> str:
        return f"{self.prefix}/alive/**"

    def parse_alive(self, key: str) -> tuple[str, str]:
        """``(role, id)`` of a concrete liveliness key; :class:`KeyExprError` otherwise."""
        parts = self._rest(key, "alive").split("/")
        if len(parts) != 2:
            raise KeyExprError(f"{key!r} is not ssag/{self.run}/alive/<role>/<id>")
        return self._role(parts[0]), validate_id(parts[1], "id")

    # --- helpers ------------------------------------------------------------------------------
    @staticmethod
    def _role(role: str) -> str:
        validate_id(role, "role")
        if role not in ROLES:
            raise KeyExprError(f"role {role!r} is not one of {ROLES}")
        return role

    def _rest(self, key: str, section: str) -> str:
        head = f"{self.prefix}/{section}/"
        if not isinstance(key, str) or not key.startswith(head) or len(key) == len(head):
            raise KeyExprError(f"{key!r} is not under {head}")
        rest = key[len(head):]
        if set(rest) & (FORBIDDEN_CHARS - {"/"}):
            raise KeyExprError(f"{key!r} is not a concrete key (wildcards)")
        return rest

    def _one_chunk_after(self, key: str, section: str, what: str) -> str:
        rest = self._rest(key, section)
        if "/" in rest:
            raise KeyExprError(f"{key!r} is not ssag/{self.run}/{section}/<{what}>")
        return validate_id(rest, what)
