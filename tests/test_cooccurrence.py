"""The object–room co-occurrence matrix (§3.2.2): counts and smoothing on hand-made scenes, the
versioned file's round trip and its corruption errors, and ProcTHOR's annotations."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from common.categories import OBJECT_CLASSES, OTHER_OBJECT, object_index, room_index
from common.config import WorldConfig
from common.ssag.cooccurrence import (
    DEFAULT_PATH,
    SCHEMA_VERSION,
    Cooccurrence,
    CooccurrenceError,
    estimate_cooccurrence,
    format_cooccurrence,
    load_cooccurrence,
    write_cooccurrence,
)
from common.world.scene import ObjectInstance, Room, Scene, SceneError

RES = 0.05
DATA = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()
BED, TOILET, CHAIR, FRIDGE = (object_index(n) for n in ("bed", "toilet", "chair", "refrigerator"))
BEDROOM, BATHROOM, KITCHEN, DINING = (room_index(n) for n in
                                      ("bedroom", "bathroom", "kitchen", "dining room"))


def two_room_scene(name: str, ids: tuple[int, int], types: tuple[int, int],
                   objects: list[tuple[int, tuple[float, float], int]]) -> Scene:
    """A 10 × 21 cell scene: room ids[0] in columns 0..9, a wall column 10, room ids[1] in
    columns 11..20. ``objects``: (category, centre (x, y) m, room id or −1)."""
    h, w = 10, 21
    walls = np.zeros((h, w), bool)
    walls[:, 10] = True
    room_map = np.full((h, w), -1, np.int16)
    room_map[:, :10] = ids[0]
    room_map[:, 11:] = ids[1]
    objs = tuple(ObjectInstance(id=i + 1, category=cat, center=c, size=(0.1, 0.1), yaw=0.0,
                                z_min=0.0, z_max=0.5, room=room)
                 for i, (cat, c, room) in enumerate(objects))
    return Scene(name=name, source="test", resolution=RES, walls=walls, floor=~walls,
                 room_map=room_map, rooms=(Room(ids[0], types[0]), Room(ids[1], types[1])),
                 objects=objs)


def hand_scenes() -> list[Scene]:
    left, right, wall = (0.2, 0.2), (0.8, 0.2), (0.525, 0.2)  # x = column · 0.05 m
    s1 = two_room_scene("a", (0, 1), (BEDROOM, BATHROOM), [
        (BED, left, 0), (BED, left, 0),  # two beds in the bedroom
        (TOILET, right, 1),
        (CHAIR, right, -1),  # no room: its centre lies in room 1 (bathroom)
        (CHAIR, wall, -1),  # no room, centre on the wall: skipped
        (OTHER_OBJECT, left, 0),  # not one of the 15 classes: ignored
    ])
    s2 = two_room_scene("b", (3, 5), (BEDROOM, KITCHEN), [
        (BED, left, 3), (FRIDGE, right, 5), (CHAIR, right, 5)])
    return [s1, s2]


@pytest.fixture(scope="module")
def cooc() -> Cooccurrence:
    return estimate_cooccurrence(iter(hand_scenes()), split="unit")


def test_counts(cooc: Cooccurrence) -> None:
    n = np.zeros((15, 7), int)
    n[BED, BEDROOM] = 3
    n[TOILET, BATHROOM] = 1
    n[CHAIR, BATHROOM] = 1
    n[CHAIR, KITCHEN] = 1
    n[FRIDGE, KITCHEN] = 1
    np.testing.assert_array_equal(cooc.instances, n)
    rooms = np.zeros(7, int)
    rooms[[BEDROOM, BATHROOM, KITCHEN]] = [2, 1, 1]
    np.testing.assert_array_equal(cooc.rooms_per_type, rooms)
    held = (n > 0).astype(int)
    held[BED, BEDROOM] = 2  # both bedrooms hold a bed (scene a's two beds count once)
    np.testing.assert_array_equal(cooc.rooms_with_object, held)
    assert (cooc.objects_by_centre, cooc.objects_skipped) == (1, 1)
    assert cooc.scenes == ("test/a", "test/b") and cooc.split == "unit"


def test_laplace_smoothed_matrices(cooc: Cooccurrence) -> None:
    m = cooc.matrix
    np.testing.assert_allclose(m.sum(axis=1), 1.0)
    # bed: 3 instances, all in bedrooms: (3 + 1) / (3 + 7) and 1/10 elsewhere
    assert m[BED, BEDROOM] == pytest.approx(0.4)
    assert m[BED, KITCHEN] == pytest.approx(0.1)
    # chair: one in a bathroom, one in a kitchen: 2/9 each, 1/9 elsewhere
    assert m[CHAIR, BATHROOM] == m[CHAIR, KITCHEN] == pytest.approx(2 / 9)
    assert m[CHAIR, BEDROOM] == pytest.approx(1 / 9)
    np.testing.assert_allclose(m[object_index("oven")], 1 / 7)  # never seen: uniform
    p = cooc.presence
    assert p[BED, BEDROOM] == pytest.approx((2 + 1) / (2 + 2))
    assert p[BED, BATHROOM] == pytest.approx((0 + 1) / (1 + 2))
    assert p[BED, DINING] == pytest.approx(0.5)  # no dining rooms: (0 + 1) / (0 + 2)
    half = estimate_cooccurrence(hand_scenes(), smoothing=0.5)
    assert half.matrix[BED, BEDROOM] == pytest.approx(3.5 / (3 + 7 * 0.5))
    assert half.presence[BED, BEDROOM] == pytest.approx(2.5 / 3.0)


def test_object_in_an_unknown_room_is_an_error() -> None:
    bad = two_room_scene("bad", (0, 1), (BEDROOM, BATHROOM), [(BED, (0.2, 0.2), 7)])
    with pytest.raises(SceneError, match="test/bad.*room 7"):
        estimate_cooccurrence([bad])


def test_validation_of_counts() -> None:
    z = np.zeros((15, 7), int)
    with pytest.raises(ValueError, match="shape"):
        Cooccurrence(np.zeros((14, 7), int), np.zeros(7, int), z)
    with pytest.raises(ValueError, match="integers"):
        Cooccurrence(z - 1, np.zeros(7, int), z)
    with pytest.raises(ValueError, match="exceeds"):
        Cooccurrence(z, np.zeros(7, int), z + 1)
    with pytest.raises(ValueError, match="smoothing"):
        Cooccurrence(z, np.zeros(7, int), z, smoothing=0.0)


def test_file_round_trip(cooc: Cooccurrence, tmp_path: Path) -> None:
    path = write_cooccurrence(tmp_path / "sub" / "cooc.json", cooc)
    assert sorted(p.name for p in path.parent.iterdir()) == ["cooc.json"]  # no temp file left
    doc = json.loads(path.read_text())
    assert doc["schema"] == "ssag.cooccurrence" and doc["version"] == SCHEMA_VERSION
    assert doc["source"] == {"split": "unit", "num_scenes": 2, "scenes": ["test/a", "test/b"]}
    assert doc["content_hash"] == cooc.content_hash
    back = load_cooccurrence(path)
    for name in ("instances", "rooms_per_type", "rooms_with_object"):
        np.testing.assert_array_equal(getattr(back, name), getattr(cooc, name))
    np.testing.assert_array_equal(back.matrix, cooc.matrix)
    assert (back.scenes, back.split, back.smoothing) == (cooc.scenes, cooc.split, 1.0)
    assert back.content_hash == cooc.content_hash
    write_cooccurrence(path, estimate_cooccurrence(hand_scenes()[:1]))  # overwrite in place
    assert load_cooccurrence(path).scenes == ("test/a",)


def _corrupt(path: Path, edit) -> None:
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))


def _set(doc: dict, dotted: str, value) -> None:
    *head, last = dotted.split(".")
    for k in head:
        doc = doc[k]
    doc[last] = value


@pytest.mark.parametrize("edit,match", [
    (lambda d: _set(d, "version", 99), "version 99"),
    (lambda d: _set(d, "schema", "other"), "schema"),
    (lambda d: _set(d, "object_classes", list(OBJECT_CLASSES[:14])), "object_classes"),
    (lambda d: d["counts"].pop("instances"), "missing field 'counts.instances'"),
    (lambda d: _set(d, "counts.instances", [[0] * 7] * 14), r"shape \(14, 7\)"),
    (lambda d: _set(d, "counts.rooms_per_type", [1, 1, 1, 1, 1, 1, -1]), ">= 0"),
    (lambda d: _set(d, "counts.rooms_per_type", [1.5, 1, 1, 1, 1, 1, 1]), "integer"),
    (lambda d: d["matrices"]["room_given_object"][3].__setitem__(0, 0.9), "rows.*'bed'.*sum"),
    (lambda d: d["matrices"]["room_given_object"][3].reverse(), "do not follow"),
    (lambda d: _set(d, "source.scenes", ["test/a"]), "content_hash"),
    (lambda d: _set(d, "matrices.room_given_object", "x"), "numeric"),
])
def test_corrupt_files_are_reported(cooc: Cooccurrence, tmp_path: Path, edit, match) -> None:
    path = write_cooccurrence(tmp_path / "cooc.json", cooc)
    _corrupt(path, edit)
    with pytest.raises(CooccurrenceError, match=match) as err:
        load_cooccurrence(path)
    assert str(path) in str(err.value)


def test_missing_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(CooccurrenceError, match="not found.*estimate_cooccurrence"):
        load_cooccurrence(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    with pytest.raises(CooccurrenceError, match="not valid JSON: line 1"):
        load_cooccurrence(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(CooccurrenceError, match="top level"):
        load_cooccurrence(bad)


def test_default_file() -> None:
    if DEFAULT_PATH.exists():  # once generated: it must load and be a proper M
        c = load_cooccurrence()
        np.testing.assert_allclose(c.matrix.sum(axis=1), 1.0)
        assert c.split and c.scenes
    else:
        with pytest.raises(CooccurrenceError, match=str(DEFAULT_PATH)):
            load_cooccurrence()


def test_format_table(cooc: Cooccurrence) -> None:
    text = format_cooccurrence(cooc)
    lines = text.splitlines()
    assert "P(room type c | object k)" in lines[0] and "2 scenes" in lines[0]
    assert "bedroom" in lines[1] and "corridor" in lines[1]
    bed = next(line for line in lines if line.startswith("bed "))
    assert bed.split()[1:] == ["0.400"] + ["0.100"] * 6 + ["3"]
    assert "skipped (centre on no room): 1" in lines[-1]
    assert "present" in format_cooccurrence(cooc, "presence").splitlines()[0]
    with pytest.raises(ValueError):
        format_cooccurrence(cooc, "other")  # type: ignore[arg-type]


@pytest.mark.skipif(not (DATA / "procthor").is_dir(), reason=f"no ProcTHOR data at {DATA}")
def test_procthor_annotations_give_the_expected_rooms() -> None:
    from common.world.sources.procthor import load_procthor

    houses = sorted((DATA / "procthor").glob("house_*.json"))
    if not houses:
        pytest.skip(f"no house_*.json in {DATA / 'procthor'}")
    c = estimate_cooccurrence([load_procthor(p, WorldConfig()) for p in houses])
    m = c.matrix
    for obj, room in (("bed", "bedroom"), ("toilet", "bathroom"), ("refrigerator", "kitchen"),
                      ("couch", "living room")):
        assert int(np.argmax(m[object_index(obj)])) == room_index(room), obj
    assert c.instances.sum() > 100
