"""``bench frontiers`` and ``mapping.explored_high_points``: frontier cells sorted against the
hand-built house's known geometry, and the ceiling above a wardrobe making frontier cells on
its footprint only in SemExp's explored rule."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bench.frontiers import SceneTruth, classify_cells
from common.categories import OTHER_OBJECT
from common.config import load_config
from common.goals.frontier import frontier_mask
from common.mapping.frames import map_from_world
from common.mapping.semantic_map import SemanticMap
from common.world.scene import ObjectInstance
from common.world.sim.noise import Pose
from common.world.sim.render import Renderer
from tests.scenes import two_room_house


def test_classes_of_hand_placed_points():
    """Couch footprint x ∈ [0.5, 1.4), the wall between the rooms x ∈ [5.5, 5.65), the open
    living room, a point beyond the plan, and floor 5 cm from a wall: navigable cells keep
    0.18 m (+ half a cell) from obstacles, so that point is ≈ 0.21 m from the nearest one."""
    truth = SceneTruth.of(two_room_house(), 0.18, 0.88)
    xs = np.array([1.0, 5.57, 3.0, -1.0, 3.0])
    ys = np.array([2.5, 1.0, 2.5, 2.0, 0.55])
    counts, labels = classify_cells((xs, ys), truth, snap=0.25)
    assert counts == {"object": 1, "wall": 1, "navigable": 2, "outside": 1, "free-far": 0}
    assert sum(labels.values()) == 1
    counts, _ = classify_cells((xs, ys), truth, snap=0.1)
    assert counts["free-far"] == 1 and counts["navigable"] == 1
    gap = float(truth.to_navigable[int(0.55 / 0.05), int(3.0 / 0.05)])
    assert 0.1 < gap < 0.25


@pytest.mark.parametrize("high_points,object_cells", [(True, "some"), (False, 0)])
def test_ceiling_above_a_wardrobe_makes_frontier_on_it_only_in_semexps_rule(high_points,
                                                                             object_cells):
    """A 2 m wardrobe (0.6 m deep) in the living room, the agent 2.2 m in front of it: the
    camera (0.88 m) sees its front face and, above it, the ceiling over its footprint. SemExp's
    rule marks those cells explored and (points above the band) obstacle-free, so frontier
    cells appear inside the wardrobe; with ``explored_high_points=False`` none do."""
    wardrobe = ObjectInstance(id=3, category=OTHER_OBJECT, center=(2.0, 2.5), size=(0.6, 2.0),
                              yaw=0.0, z_min=0.0, z_max=2.0, room=0, label="wardrobe")
    scene = dataclasses.replace(two_room_house(), objects=(wardrobe,))
    cfg = load_config(overrides=[f"perception.mapping.explored_high_points={high_points}"])
    sensor = cfg.env.sensor
    x, y, yaw = 4.5, 2.5, math.pi
    frame_ = Renderer(scene, sensor).render(x, y, yaw, rgb=False)
    m = SemanticMap(cfg.perception.mapping, sensor)
    no_labels = np.full(frame_.depth.shape[:2], -1, np.int16)
    m.update_first(frame_.depth, no_labels, np.zeros(no_labels.shape, np.float32))
    res = cfg.perception.mapping.resolution
    rr, cc = np.nonzero(frontier_mask(m.grid, res, cfg.goals.frontier_min_length,
                                      cfg.goals.clearance))
    frame = map_from_world(Pose(x, y, yaw), cfg.perception.mapping.map_size_cells, res)
    xw, yw = frame.map_to_world((cc + 0.5) * res, (rr + 0.5) * res)
    counts, labels = classify_cells((xw, yw), SceneTruth.of(scene, 0.18, 0.88), 0.25)
    assert counts["navigable"] > 50  # the room's own frontier, seen either way
    if object_cells == "some":
        assert counts["object"] >= 10 and set(labels) == {"wardrobe"}
    else:
        assert counts["object"] == 0 and counts["wall"] == 0
