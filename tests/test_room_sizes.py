"""Room type given floor area (``common/ssag/room_sizes.py``): bins, counts on a hand-built
scene, the smoothed row by hand, and the file's refusals."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from common.categories import NUM_ROOM_CLASSES, room_index
from common.ssag.room_sizes import (
    AREA_EDGES_M2,
    NUM_AREA_BINS,
    RoomSizesError,
    area_bin,
    count_room_types_by_area,
    load_room_sizes,
    type_given_area,
    write_room_sizes,
)
from tests.scenes import two_room_house


def test_area_bins_are_closed_below_and_open_above() -> None:
    assert area_bin(0.0) == 0 and area_bin(1.99) == 0 and area_bin(2.0) == 1
    assert area_bin(15.4) == 4 and area_bin(20.0) == 5 and area_bin(1e6) == NUM_AREA_BINS - 1
    assert AREA_EDGES_M2[-1] == math.inf
    with pytest.raises(ValueError, match="area_m2"):
        area_bin(-1.0)


def test_counts_of_the_two_room_house_and_the_smoothed_row_by_hand() -> None:
    """Its living room has 20.0 m² (bin 16-25), its bedroom 15.4 m² (bin 11-16)."""
    counts = count_room_types_by_area([two_room_house()] * 3)
    assert counts.sum() == 6
    assert counts[5, room_index("living room")] == 3 and counts[4, room_index("bedroom")] == 3
    # bin 11-16: 3 bedrooms; Laplace 1 over 7 types -> (3 + 1) / (3 + 7) for bedroom
    p = type_given_area(counts, 12.0)
    assert p[room_index("bedroom")] == pytest.approx(0.4)
    assert p[room_index("kitchen")] == pytest.approx(0.1) and p.sum() == pytest.approx(1.0)
    assert np.allclose(type_given_area(counts, 1.0), 1 / NUM_ROOM_CLASSES)


def test_the_file_round_trips_and_refuses_what_is_wrong(tmp_path) -> None:
    counts = count_room_types_by_area([two_room_house()])
    path = write_room_sizes(tmp_path / "sizes.json", counts, "train", 1)
    assert np.array_equal(load_room_sizes(path), counts)
    doc = json.loads(path.read_text())
    for field, value, match in (("schema", "other/1", "schema"),
                                ("counts", [[1.5] * 7] * NUM_AREA_BINS, "integer counts"),
                                ("area_edges_m2", [0, 1, None], "area_edges_m2")):
        bad = tmp_path / f"bad_{field}.json"
        bad.write_text(json.dumps(doc | {field: value}))
        with pytest.raises(RoomSizesError, match=match):
            load_room_sizes(bad)
    with pytest.raises(RoomSizesError, match="not found.*room-sizes --write"):
        load_room_sizes(tmp_path / "missing.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(RoomSizesError, match="cannot read"):
        load_room_sizes(tmp_path / "junk.json")


def test_the_packaged_counts_load_and_say_bedroom_for_a_bedroom_sized_room() -> None:
    p = type_given_area(load_room_sizes(), 12.0)
    assert int(np.argmax(p)) == room_index("bedroom")


def test_the_command_shows_the_packaged_counts_and_never_counts_the_test_split(capsys) -> None:
    from common.ssag.__main__ import main

    assert main(["room-sizes"]) == 0
    assert "bedroom" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="test split is never used"):
        main(["room-sizes", "--write", "--split", "test"])
