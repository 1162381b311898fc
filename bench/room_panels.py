"""Segmentations drawn side by side as PNG panels (``bench rooms`` and ``--online``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def colour(labels: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
    """Room labels as RGB: one fixed random colour per label, white outside rooms, dark grey
    on obstacles."""
    rng = np.random.default_rng(7)
    pal = rng.integers(70, 250, size=(int(labels.max()) + 1, 3)).astype(np.uint8)
    pal[0] = (255, 255, 255)
    img = pal[labels]
    img[obstacle & (labels == 0)] = (40, 40, 40)
    return img


def write_panel(path: Path, title: str, obstacle: np.ndarray,
                panels: list[tuple[str, np.ndarray]]) -> None:
    """One PNG of labelled grids side by side, each under its name, the title above."""
    tiles = []
    for name, lab in panels:
        img = colour(lab, obstacle)
        scale = max(1, 320 // max(img.shape[:2]))
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        bar = np.full((22, img.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, name, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        tiles.append(np.vstack([bar, img]))
    h = max(t.shape[0] for t in tiles)
    tiles = [np.vstack([t, np.full((h - t.shape[0], t.shape[1], 3), 255, np.uint8)])
             for t in tiles]
    sep = np.full((h, 6, 3), 255, np.uint8)
    row = np.hstack([x for t in tiles for x in (t, sep)][:-1])
    head = np.full((26, row.shape[1], 3), 255, np.uint8)
    cv2.putText(head, title, (4, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.vstack([head, row]))
