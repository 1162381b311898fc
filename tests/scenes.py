"""Small hand-built scenes shared by tests (geometry known exactly)."""

from __future__ import annotations

import numpy as np
import pytest

from common.categories import object_index, room_index
from common.world.scene import Door, ObjectInstance, Room, Scene

RES = 0.05


def _data_dir():
    from common.config import WorldConfig

    return WorldConfig().procthor_dir.parent


#: Skip a test that reads the shared data folder (``../shared/data``) when it is absent.
needs_data = pytest.mark.skipif(not (_data_dir() / "procthor").is_dir(),
                                reason="shared data (../shared/data) not found")


def two_room_house() -> Scene:
    """A living room x ∈ [0.5, 5.5) and a bedroom x ∈ [5.65, 9.5), both y ∈ [0.5, 4.5),
    split by a 0.15 m wall at x ∈ [5.5, 5.65) with a 1.0 m door at y ∈ [2.0, 3.0).
    A couch against the living room's west wall, a bed against the bedroom's east wall."""
    h, w = 100, 200  # 5 m × 10 m
    walls = np.ones((h, w), dtype=bool)
    room_map = np.full((h, w), -1, dtype=np.int16)
    walls[10:90, 10:110] = False
    room_map[10:90, 10:110] = 0
    walls[10:90, 113:190] = False
    room_map[10:90, 113:190] = 1
    walls[40:60, 110:113] = False  # the door opening
    floor = ~walls
    couch = ObjectInstance(id=1, category=object_index("couch"), center=(0.95, 2.5),
                           size=(0.9, 2.0), yaw=0.0, z_min=0.0, z_max=0.85, room=0)
    bed = ObjectInstance(id=2, category=object_index("bed"), center=(8.5, 2.5),
                         size=(2.0, 1.6), yaw=0.0, z_min=0.0, z_max=0.55, room=1)
    return Scene(
        name="two_room", source="test", resolution=RES, walls=walls, floor=floor,
        room_map=room_map,
        rooms=(Room(0, room_index("living room"), "living"), Room(1, room_index("bedroom"))),
        doors=(Door((5.575, 2.5), 1.0, np.pi / 2, (0, 1)),),
        objects=(couch, bed),
    )
