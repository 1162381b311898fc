"""Every category the system knows, in one place.

* ``OBJECT_CLASSES``: the 15 semantic classes of SemExp (COCO names), one semantic map channel
  each, in SemExp's order. The six ObjectNav goals are the first six (paper §3.1).
* ``GOAL_CLASSES``: the six goal categories, ``GOAL_CLASSES[i] == OBJECT_CLASSES[i]``.
* ``ROOM_CLASSES``: the seven room classes of §3.1; index 6 (``"None"``) is "not a room type
  we name" (closets, balconies, stairs, unlabelled space).

Indices are part of every stored artefact (scene caches, episode files, co-occurrence matrix,
checkpoints), so these tuples are append-only.
"""

from __future__ import annotations

OBJECT_CLASSES: tuple[str, ...] = (
    "chair",
    "couch",
    "potted plant",
    "bed",
    "toilet",
    "tv",
    "dining table",
    "oven",
    "sink",
    "refrigerator",
    "book",
    "clock",
    "vase",
    "cup",
    "bottle",
)
NUM_OBJECT_CLASSES = len(OBJECT_CLASSES)

GOAL_CLASSES: tuple[str, ...] = OBJECT_CLASSES[:6]
NUM_GOAL_CLASSES = len(GOAL_CLASSES)

ROOM_CLASSES: tuple[str, ...] = (
    "bedroom",
    "bathroom",
    "dining room",
    "kitchen",
    "living room",
    "corridor",
    "None",
)
NUM_ROOM_CLASSES = len(ROOM_CLASSES)
ROOM_NONE = ROOM_CLASSES.index("None")

#: Category index of an object instance that is an obstacle but none of the 15 classes
#: (a dresser, a bathtub, a counter): it is rendered and blocks motion, never detected.
OTHER_OBJECT = -1


class UnknownCategoryError(ValueError):
    """A category name or index that is not one of ours."""


def _index(name: str, table: tuple[str, ...], what: str) -> int:
    key = name.strip().lower().replace("_", " ")
    for i, entry in enumerate(table):
        if entry.lower() == key:
            return i
    raise UnknownCategoryError(f"unknown {what} {name!r}; expected one of {list(table)}")


def object_index(name: str) -> int:
    """Index of an object class by name (case and ``_``/space insensitive)."""
    return _index(name, OBJECT_CLASSES, "object class")


def goal_index(name: str) -> int:
    """Index of a goal class by name; raises :class:`UnknownCategoryError` for non-goals."""
    return _index(name, GOAL_CLASSES, "goal category")


def room_index(name: str) -> int:
    """Index of a room class by name (``"living_room"`` and ``"living room"`` both work)."""
    return _index(name, ROOM_CLASSES, "room class")


def check_object_index(i: int) -> int:
    """Return ``i`` if it is a valid object class index or :data:`OTHER_OBJECT`."""
    if i != OTHER_OBJECT and not 0 <= i < NUM_OBJECT_CLASSES:
        raise UnknownCategoryError(f"object class index {i} outside 0..{NUM_OBJECT_CLASSES - 1}")
    return int(i)


def check_room_index(i: int) -> int:
    """Return ``i`` if it is a valid room class index."""
    if not 0 <= i < NUM_ROOM_CLASSES:
        raise UnknownCategoryError(f"room class index {i} outside 0..{NUM_ROOM_CLASSES - 1}")
    return int(i)


def check_goal_index(i: int) -> int:
    """Return ``i`` if it is a valid goal category index."""
    if not 0 <= i < NUM_GOAL_CLASSES:
        raise UnknownCategoryError(f"goal category index {i} outside 0..{NUM_GOAL_CLASSES - 1}")
    return int(i)
