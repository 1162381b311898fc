"""Top-down drawings of scenes, episodes and trajectories (matplotlib, written as PNG).

Drawn with ``origin="lower"``: x to the right, y up, so a positive yaw turns counter-clockwise
(see :mod:`common.world.scene`). Rooms are coloured by type, walls black, door openings marked,
objects drawn as their footprints and labelled with their class.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch, Polygon  # noqa: E402

from common.categories import GOAL_CLASSES, NUM_GOAL_CLASSES, ROOM_CLASSES  # noqa: E402
from common.world.scene import Scene  # noqa: E402

#: Room-type fill colours (RGB in [0, 1]), in ROOM_CLASSES order.
ROOM_COLOURS = np.array(
    [
        [0.70, 0.80, 0.95],  # bedroom
        [0.70, 0.93, 0.93],  # bathroom
        [0.98, 0.85, 0.65],  # dining room
        [0.98, 0.75, 0.75],  # kitchen
        [0.80, 0.93, 0.72],  # living room
        [0.88, 0.85, 0.95],  # corridor
        [0.85, 0.85, 0.85],  # None
    ]
)
OUTDOORS = np.array([1.0, 1.0, 1.0])
DOOR_OPENING = np.array([1.0, 0.95, 0.55])
WALL = np.array([0.1, 0.1, 0.1])

#: Object colours: the six goals get strong colours, other classes muted, OTHER grey.
GOAL_COLOURS = ["#d62728", "#9467bd", "#2ca02c", "#1f77b4", "#17becf", "#ff7f0e"]


def object_colour(category: int) -> str:
    if 0 <= category < NUM_GOAL_CLASSES:
        return GOAL_COLOURS[category]
    return "#8c6d31" if category >= 0 else "#7f7f7f"


def scene_image(scene: Scene) -> np.ndarray:
    """RGB float image (H, W, 3) of rooms by type, door openings, walls and outdoors."""
    img = np.empty(scene.shape + (3,), dtype=np.float32)
    img[:] = OUTDOORS
    types = scene.room_type_map()
    inside = types >= 0
    img[inside] = ROOM_COLOURS[types[inside]]
    img[scene.floor & ~inside] = DOOR_OPENING
    img[scene.walls] = WALL
    return img


def draw_scene(
    scene: Scene,
    ax: plt.Axes | None = None,
    *,
    label_objects: bool = True,
    success_region: np.ndarray | None = None,
    trajectory: Sequence[tuple[float, float]] | None = None,
    start: tuple[float, float, float] | None = None,
    title: str | None = None,
) -> plt.Axes:
    """Draw a scene top-down on ``ax`` (a new figure if None) and return the axes."""
    if ax is None:
        w, h = scene.extent
        _, ax = plt.subplots(figsize=(min(16, 3 + w * 0.6), min(16, 2 + h * 0.6)))
    w, h = scene.extent
    ax.imshow(scene_image(scene), origin="lower", extent=(0, w, 0, h), interpolation="nearest")
    if success_region is not None and success_region.any():
        overlay = np.zeros(scene.shape + (4,), dtype=np.float32)
        overlay[success_region] = (0.9, 0.1, 0.1, 0.35)
        ax.imshow(overlay, origin="lower", extent=(0, w, 0, h), interpolation="nearest")
    for obj in scene.objects:
        ax.add_patch(Polygon(obj.corners(), closed=True, facecolor=object_colour(obj.category),
                             edgecolor="black", linewidth=0.4, alpha=0.85))
        if label_objects and obj.category >= 0:
            ax.text(obj.center[0], obj.center[1], obj.category_name, fontsize=5,
                    ha="center", va="center", color="black")
    for door in scene.doors:
        ax.plot(*door.center, marker="s", markersize=3, color="#e6550d")
    if trajectory is not None and len(trajectory) > 1:
        t = np.asarray(trajectory)
        ax.plot(t[:, 0], t[:, 1], "-", color="#d62728", linewidth=1.2)
        ax.plot(t[-1, 0], t[-1, 1], "o", color="#d62728", markersize=4)
    if start is not None:
        x, y, yaw = start
        ax.arrow(x, y, 0.4 * np.cos(yaw), 0.4 * np.sin(yaw), width=0.05, color="#08519c")
    handles = [Patch(color=ROOM_COLOURS[i], label=n) for i, n in enumerate(ROOM_CLASSES)]
    handles += [Patch(color=GOAL_COLOURS[i], label=n) for i, n in enumerate(GOAL_CLASSES)]
    ax.legend(handles=handles, fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{scene.source}/{scene.name}", fontsize=9)
    ax.set_aspect("equal")
    return ax


def save_scene_png(scene: Scene, path: str | Path, **kwargs) -> Path:
    """Draw a scene (see :func:`draw_scene` for options) and write it as a PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ax = draw_scene(scene, **kwargs)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=150)
    plt.close(ax.figure)
    return path


def save_frames_png(rgb: np.ndarray, depth: np.ndarray, semantic: np.ndarray,
                    path: str | Path, title: str = "", none_value: int = 0) -> Path:
    """Write one first-person observation (RGB, depth, semantic ids or labels) side by side;
    ``none_value`` marks "nothing" in ``semantic`` (0 for instance ids, −1 for labels)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    axes[0].imshow(rgb)
    axes[0].set_title("RGB", fontsize=8)
    d = axes[1].imshow(np.squeeze(depth), cmap="viridis")
    axes[1].set_title("depth (m)", fontsize=8)
    fig.colorbar(d, ax=axes[1], fraction=0.035)
    sem = np.asarray(semantic).astype(np.int64)
    cmap = plt.get_cmap("tab20").copy()
    cmap.set_bad("white")
    axes[2].imshow(np.ma.masked_equal(np.where(sem != none_value, sem % 20, -1), -1),
                   cmap=cmap, vmin=0, vmax=19, interpolation="nearest")
    axes[2].set_title("semantic", fontsize=8)
    for a in axes:
        a.axis("off")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
