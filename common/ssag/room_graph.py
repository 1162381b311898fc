"""The room graph G_t of the SSAG (§3.2): nodes = rooms of a label map with 31-d features
(§3.2.2, :mod:`common.ssag.node_features`), edges = adjacent rooms with 8-d features (§3.2.3,
:mod:`common.ssag.edge_features`).

:func:`build_room_graph` turns one semantic map (``(19, H, W)`` float32, layout of
:mod:`common.mapping.channels`) and one room label map (int32 ``H×W``: 0 = no room, positive =
persistent room ids, e.g. from :mod:`common.ssag.segmentation`) into a :class:`RoomGraph`.
Nodes are the room ids present in the map, in increasing id order (node ``i`` ↔
``room_ids[i]``). Frames: cell ``(row, col)``; map x = column, y = row, a cell's centre at
``((col + ½)·res, (row + ½)·res)`` metres, as :mod:`common.world.scene`.

Cost: one pass over the map for per-room sums (numba), one for adjacency, a bounded
breadth-first expansion into unknown space, and OpenCV contour work on each room's bounding
box; no per-room full-map operations.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES
from common.config import GraphConfig
from common.ssag.edge_features import EDGE_DIM, edge_features, empty_edges, find_contacts
from common.ssag.node_features import (
    EXP,
    GEO,
    NODE_DIM,
    OBJ,
    PRIOR,
    check_inputs,
    compact_labels,
    exploration_features,
    extent_map,
    object_scores,
    prior_evidence,
    room_type_prior,
    scan_rooms,
)
from common.ssag.shape_features import NUM_GEO, measure_u8, normalise_shape

if TYPE_CHECKING:
    from torch_geometric.data import Data


@dataclass(frozen=True, eq=False)
class RoomGraph:
    """One SSAG graph. Arrays are read-only; ``N`` nodes, ``E`` directed edges.

    ``node_features`` columns: :data:`GEO` (6), :data:`OBJ` (15, Eq. 1), :data:`EXP` (3,
    Eq. 2–4), :data:`PRIOR` (7, Eq. 6). ``edge_index[:, e] = (source, target)`` with both
    directions of every undirected edge, in (source, target) order; ``edge_features`` as
    :mod:`common.ssag.edge_features`.
    """

    GEO: ClassVar[slice] = GEO
    OBJ: ClassVar[slice] = OBJ
    EXP: ClassVar[slice] = EXP
    PRIOR: ClassVar[slice] = PRIOR

    room_ids: np.ndarray  #: int64 (N,) room id of each node, increasing
    node_features: np.ndarray  #: float32 (N, 31)
    edge_index: np.ndarray  #: int64 (2, E)
    edge_features: np.ndarray  #: float32 (E, 8)
    centroids: np.ndarray  #: float64 (N, 2) (x, y) metres, mean of the room's cell centres
    areas: np.ndarray  #: float64 (N,) m², the room's own cells |R_i| · res²
    labels: np.ndarray  #: int32 (H, W) the room label map (a copy)
    prior: np.ndarray  #: float32 (N, 7) p^h of Eq. (6)
    object_scores: np.ndarray  #: float32 (N, 15) W_k of Eq. (5) (= S^k in "eq1" mode)
    object_mass: np.ndarray  #: float32 (N, 15) Σ_{R_i} P_sem^k in cells (Eq. 1's numerator)
    door_centers: np.ndarray  #: float64 (E, 2) (x, y) metres of each edge's contact centre
    resolution: float  #: m per cell

    def __post_init__(self) -> None:
        n, e = self.room_ids.shape[0], self.edge_index.shape[1]
        expect = {
            "room_ids": (n,), "node_features": (n, NODE_DIM), "edge_index": (2, e),
            "edge_features": (e, EDGE_DIM), "centroids": (n, 2), "areas": (n,),
            "prior": (n, NUM_ROOM_CLASSES), "object_scores": (n, NUM_OBJECT_CLASSES),
            "object_mass": (n, NUM_OBJECT_CLASSES), "door_centers": (e, 2),
        }
        for name, shape in expect.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ValueError(f"RoomGraph.{name}: shape {got}, expected {shape}")
        if self.labels.ndim != 2:
            raise ValueError(f"RoomGraph.labels must be 2-D, got shape {self.labels.shape}")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v.flags.writeable = False

    # ---- size -----------------------------------------------------------------------------

    @property
    def num_nodes(self) -> int:
        return int(self.room_ids.shape[0])

    @property
    def num_edges(self) -> int:
        """Directed edges (twice the number of adjacent room pairs)."""
        return int(self.edge_index.shape[1])

    # ---- lookups --------------------------------------------------------------------------

    def node_of_room(self, room_id: int) -> int:
        """Node index of a room id; ``KeyError`` if the room is not in this graph."""
        k = int(np.searchsorted(self.room_ids, room_id))
        if k < self.num_nodes and int(self.room_ids[k]) == int(room_id):
            return k
        raise KeyError(f"room {room_id} is not in this graph (rooms {self.room_ids.tolist()})")

    def mask(self, i: int) -> np.ndarray:
        """Cells (bool ``H×W``) of node ``i``'s room."""
        if not 0 <= i < self.num_nodes:
            raise IndexError(f"node {i} outside 0..{self.num_nodes - 1}")
        return self.labels == self.room_ids[i]

    def neighbors(self, i: int) -> np.ndarray:
        """Node indices adjacent to node ``i``, increasing."""
        return self.edge_index[1, self.edge_index[0] == i].copy()

    def to_pyg(self) -> Data:
        """A ``torch_geometric.data.Data``: ``x`` (N, 31), ``edge_index`` (2, E),
        ``edge_attr`` (E, 8), ``pos`` (N, 2) centroids in m, ``prior`` (N, 7), ``room_ids``
        (N,), ``num_nodes`` N (all float32 / int64, copies)."""
        import torch
        from torch_geometric.data import Data

        return Data(
            x=torch.tensor(self.node_features, dtype=torch.float32),
            edge_index=torch.tensor(self.edge_index, dtype=torch.long),
            edge_attr=torch.tensor(self.edge_features, dtype=torch.float32),
            pos=torch.tensor(self.centroids, dtype=torch.float32),
            prior=torch.tensor(self.prior, dtype=torch.float32),
            room_ids=torch.tensor(self.room_ids, dtype=torch.long),
            num_nodes=self.num_nodes,
        )


def check_cooccurrence(cooccurrence: np.ndarray) -> np.ndarray:
    """Validate M (15, 7): finite and non-negative; returns it as float64."""
    m = np.asarray(cooccurrence, dtype=np.float64)
    if m.shape != (NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES):
        raise ValueError(f"cooccurrence: expected shape ({NUM_OBJECT_CLASSES}, "
                         f"{NUM_ROOM_CLASSES}) (objects × room types), got {m.shape}")
    if not np.all(np.isfinite(m)) or (m < 0).any():
        raise ValueError("cooccurrence: entries must be finite and >= 0")
    return m


def _empty_graph(labels: np.ndarray, resolution: float) -> RoomGraph:
    e = empty_edges()
    return RoomGraph(
        room_ids=np.zeros(0, np.int64), node_features=np.zeros((0, NODE_DIM), np.float32),
        edge_index=e.edge_index, edge_features=e.features, centroids=np.zeros((0, 2)),
        areas=np.zeros(0), labels=labels.copy(), prior=np.zeros((0, NUM_ROOM_CLASSES),
                                                                np.float32),
        object_scores=np.zeros((0, NUM_OBJECT_CLASSES), np.float32),
        object_mass=np.zeros((0, NUM_OBJECT_CLASSES), np.float32),
        door_centers=e.door_centers, resolution=float(resolution),
    )


def build_room_graph(semantic_map: np.ndarray, rooms: np.ndarray, cooccurrence: np.ndarray,
                     config: GraphConfig, resolution: float) -> RoomGraph:
    """The SSAG room graph of one map (module docstring).

    ``semantic_map`` float32 (19, H, W); ``rooms`` int32 (H, W), 0 = no room; ``cooccurrence``
    M (15, 7) of Eq. (5) (rows P(room type | object), e.g.
    ``load_cooccurrence().matrix``); ``resolution`` m per cell. Raises ``ValueError`` naming
    the argument on malformed input.
    """
    sem, original_labels = check_inputs(semantic_map, rooms, resolution)
    m = check_cooccurrence(cooccurrence)
    labels, original_ids = compact_labels(original_labels)
    scan = scan_rooms(sem, labels)
    n = scan.num_rooms
    if n == 0:
        return _empty_graph(labels, resolution)
    if not np.all(np.isfinite(scan.mass)):
        bad = scan.ids[~np.isfinite(scan.mass).all(axis=1)].tolist()
        raise ValueError(f"semantic_map: non-finite semantic values inside rooms {bad}")

    # v_geo: contour measures on each room's bounding box
    geo = np.empty((n, NUM_GEO), dtype=np.float64)
    for i, (r0, r1, c0, c1) in enumerate(scan.bbox.tolist()):
        crop = (labels[r0:r1 + 1, c0:c1 + 1] == scan.ids[i]).view(np.uint8)
        geo[i] = normalise_shape(measure_u8(crop), resolution, config.area_norm,
                                 config.perimeter_norm)

    s_obj = object_scores(scan.mass, scan.counts)  # Eq. (1)
    w = prior_evidence(scan.mass, scan.counts, resolution, config.prior_evidence)
    prior = room_type_prior(w, m, config.prior_scale)  # Eq. (5)-(6)
    ext, ebox = extent_map(sem, labels, scan, config, resolution)
    v_exp = exploration_features(sem, ext, ebox, scan, config)  # Eq. (2)-(4)

    x = np.empty((n, NODE_DIM), dtype=np.float32)
    x[:, GEO] = geo
    x[:, OBJ] = s_obj
    x[:, EXP] = v_exp
    x[:, PRIOR] = prior
    centroids = np.stack([(scan.col_mean + 0.5) * resolution,
                          (scan.row_mean + 0.5) * resolution], axis=1)

    contacts = find_contacts(labels, scan.lut, n, config.adjacency_radius)
    edges = edge_features(contacts, centroids, prior, s_obj, config, resolution)
    room_ids = scan.ids if original_ids is None else original_ids[scan.ids - 1]
    return RoomGraph(
        room_ids=room_ids.astype(np.int64), node_features=x, edge_index=edges.edge_index,
        edge_features=edges.features, centroids=centroids,
        areas=scan.counts * (resolution * resolution), labels=original_labels.copy(),
        prior=prior.astype(np.float32), object_scores=w.astype(np.float32),
        object_mass=scan.mass.astype(np.float32), door_centers=edges.door_centers,
        resolution=float(resolution),
    )
