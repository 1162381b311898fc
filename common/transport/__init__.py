"""Transport layer of the SSAG services (issue 5): keys, msgpack codec, typed messages,
policy-lag filtering and Zenoh sessions. Only :mod:`common.transport.session` imports Zenoh;
import it explicitly (``from common.transport.session import open_session``)."""

from __future__ import annotations

from common.transport.codec import (
    ALLOWED_DTYPES,
    QUANTISATION_ERROR,
    BadDtype,
    BadShape,
    BadValue,
    HashMismatch,
    MalformedMessage,
    MessageError,
    OversizedMessage,
    Reason,
    WrongSchema,
    WrongVersion,
    dequantise_map,
    quantise_map,
)
from common.transport.keys import KeyExprError, MetricsQuery, RunKeys, category_chunk, validate_id
from common.transport.messages import (
    EDGE_DIM,
    JSON_ENCODING,
    MSGPACK_ENCODING,
    NODE_DIM,
    CheckpointNotice,
    TrajectoryChunk,
    Weights,
    bytes_per_transition,
    metrics_json,
    pack_graphs,
    parse_metrics,
    state_hash,
    state_spec,
)
from common.transport.staleness import REJECT_REASONS, PolicyLagFilter, RejectCounter

__all__ = [
    "ALLOWED_DTYPES", "QUANTISATION_ERROR", "BadDtype", "BadShape", "BadValue",
    "HashMismatch",
    "MalformedMessage", "MessageError", "OversizedMessage", "Reason", "WrongSchema",
    "WrongVersion", "dequantise_map", "quantise_map", "KeyExprError", "MetricsQuery", "RunKeys",
    "category_chunk", "validate_id", "EDGE_DIM", "JSON_ENCODING", "MSGPACK_ENCODING", "NODE_DIM",
    "CheckpointNotice", "TrajectoryChunk", "Weights", "bytes_per_transition", "metrics_json",
    "pack_graphs", "parse_metrics", "state_hash", "state_spec", "REJECT_REASONS", "PolicyLagFilter",
    "RejectCounter",
]
