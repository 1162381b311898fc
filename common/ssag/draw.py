"""PNG drawings of the perception stage: the semantic map, the room segmentation and the SSAG
room graph over it, each node labelled with its top room types (``python -m common.ssag show``).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from common.categories import NUM_OBJECT_CLASSES, OBJECT_CLASSES, ROOM_CLASSES  # noqa: E402
from common.mapping.channels import (  # noqa: E402
    EXPLORED,
    OBSTACLE,
    PAST_LOCATIONS,
    SEMANTIC_START,
)
from common.ssag.room_graph import RoomGraph  # noqa: E402

_OBJECT_COLOURS = plt.get_cmap("tab20")(np.arange(NUM_OBJECT_CLASSES) % 20)[:, :3]


def semantic_map_image(grid: np.ndarray) -> np.ndarray:
    """RGB of a semantic map: unknown white, explored light grey, obstacles dark grey, the
    estimated trajectory blue, semantic cells (P_sem > 0) in their class colour."""
    _, h, w = grid.shape
    img = np.ones((h, w, 3))
    img[grid[EXPLORED] > 0.5] = (0.88, 0.88, 0.88)
    img[grid[OBSTACLE] > 0.5] = (0.35, 0.35, 0.35)
    img[grid[PAST_LOCATIONS] > 0.5] = (0.2, 0.45, 0.95)
    sem = grid[SEMANTIC_START:SEMANTIC_START + NUM_OBJECT_CLASSES]
    best = sem.argmax(axis=0)
    has = sem.max(axis=0) > 0
    img[has] = _OBJECT_COLOURS[best[has]]
    return img


def rooms_image(rooms: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """RGB of a room label map: each room id its own colour, obstacles dark, rest white."""
    h, w = rooms.shape
    img = np.ones((h, w, 3))
    palette = plt.get_cmap("tab20")(np.arange(20))[:, :3]
    ids = rooms > 0
    img[ids] = palette[(rooms[ids] - 1) % 20] * 0.8 + 0.2
    img[grid[OBSTACLE] > 0.5] = (0.2, 0.2, 0.2)
    return img


def _crop(grid: np.ndarray, margin: int = 10) -> tuple[slice, slice]:
    seen = grid[EXPLORED] > 0.5
    if not seen.any():
        return slice(None), slice(None)
    rows, cols = np.nonzero(seen)
    h, w = seen.shape
    return (slice(max(rows.min() - margin, 0), min(rows.max() + margin + 1, h)),
            slice(max(cols.min() - margin, 0), min(cols.max() + margin + 1, w)))


def draw_graph(ax, graph: RoomGraph, room_probs: np.ndarray | None, r0: int, c0: int) -> None:
    """Nodes at centroids labelled with their two most likely room types, edges as lines."""
    res = graph.resolution
    probs = graph.prior if room_probs is None else room_probs
    pts = graph.centroids / res - 0.5  # (x, y) metres → (col, row) cell coordinates
    for s, t in graph.edge_index.T.tolist():
        if s < t:
            ax.plot([pts[s, 0] - c0, pts[t, 0] - c0], [pts[s, 1] - r0, pts[t, 1] - r0],
                    color="black", lw=1.5, zorder=2)
    for i in range(graph.num_nodes):
        top = np.argsort(-probs[i])[:2]
        text = "\n".join(f"{ROOM_CLASSES[k]} {probs[i, k]:.2f}" for k in top)
        ax.scatter([pts[i, 0] - c0], [pts[i, 1] - r0], s=60, c="red", zorder=3)
        ax.annotate(f"#{int(graph.room_ids[i])}\n{text}", (pts[i, 0] - c0, pts[i, 1] - r0),
                    fontsize=6, ha="center", va="bottom", zorder=4,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", alpha=0.75, lw=0))


def save_perception_png(grid: np.ndarray, rooms: np.ndarray, graph: RoomGraph, path: str | Path,
                        *, title: str = "", room_probs: np.ndarray | None = None) -> Path:
    """Three panels: semantic map, segmentation by room, graph over the segmentation."""
    rs, cs = _crop(grid)
    fig, axes = plt.subplots(1, 3, figsize=(16, 6))
    axes[0].imshow(semantic_map_image(grid)[rs, cs], interpolation="nearest")
    axes[0].set_title("semantic map")
    present = np.flatnonzero(grid[SEMANTIC_START:SEMANTIC_START + NUM_OBJECT_CLASSES]
                             .reshape(NUM_OBJECT_CLASSES, -1).max(axis=1) > 0)
    for k in present:
        axes[0].plot([], [], "s", color=_OBJECT_COLOURS[k], label=OBJECT_CLASSES[k])
    if len(present):
        axes[0].legend(fontsize=6, loc="lower right")
    axes[1].imshow(rooms_image(rooms, grid)[rs, cs], interpolation="nearest")
    axes[1].set_title(f"room segmentation ({len(np.unique(rooms[rooms > 0]))} rooms)")
    axes[2].imshow(rooms_image(rooms, grid)[rs, cs], interpolation="nearest", alpha=0.6)
    draw_graph(axes[2], graph, room_probs, rs.start or 0, cs.start or 0)
    axes[2].set_title(f"SSAG: {graph.num_nodes} nodes, {graph.num_edges // 2} edges "
                      "(top room types)")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
