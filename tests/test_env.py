"""The ObjectNav gymnasium environment: API contract, motion, collisions, episode ends, reward."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import common.world  # noqa: F401  (registers SSAG/ObjectNav-v0)
from common.categories import goal_index
from common.config import load_config
from common.world.sim.actions import Action
from common.world.sim.env import ObjectNavEnv
from common.world.task.episodes import Episode
from tests.scenes import two_room_house

QUIET = ["env.noise.preset=off", "env.detector.preset=off"]


def make(overrides=(), **kw) -> ObjectNavEnv:
    cfg = load_config(overrides=list(overrides))
    return ObjectNavEnv(cfg, scenes=[two_room_house()], split="test", **kw)


def episode(env: ObjectNavEnv, x: float, y: float, yaw: float, goal: str = "bed") -> Episode:
    """An episode of the test scene starting at (x, y, yaw), its distance from the goal field."""
    from common.world.task.geodesic import goal_field

    scene = two_room_house()
    g = goal_index(goal)
    f = goal_field(scene, g, env.env_config.agent, env.env_config.task)
    return Episode(f"two_room:{x}:{y}", scene.name, "test", "test", g, (x, y, yaw),
                   f.at(x, y), 0)


def test_passes_gymnasium_env_checker():
    env = make()
    check_env(env, skip_render_check=True)


def test_registered_id_makes_the_env():
    env = gym.make("SSAG/ObjectNav-v0", scenes=[two_room_house()], split="test")
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert info["scene"] == "two_room"
    env.close()


def test_observation_contents_match_the_ground_truth_frame():
    env = make(QUIET)
    obs, _ = env.reset(seed=0)
    frame = env.frame
    assert obs["rgb"].shape == (480, 640, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (480, 640, 1)
    np.testing.assert_array_equal(obs["depth"][..., 0], frame.depth)
    # perfect detector: the label of every object pixel is its true class
    cats = {o.id: o.category for o in env.scene.objects}
    ids = frame.semantic
    expected = np.full(ids.shape, -1, dtype=np.int16)
    for oid, cat in cats.items():
        expected[ids == oid] = cat
    np.testing.assert_array_equal(obs["semantic"], expected)
    assert np.all((obs["confidence"] == 1.0) == (expected >= 0))
    np.testing.assert_array_equal(obs["odometry"], np.zeros(3, np.float32))


def test_noiseless_motion_is_exact_and_odometry_reports_it():
    env = make(QUIET)
    env.reset(options={"episode": episode(env, 2.5, 2.5, 0.0)})
    obs, _, _, _, info = env.step(Action.FORWARD)
    assert info["pose"] == pytest.approx((2.75, 2.5, 0.0))
    np.testing.assert_allclose(obs["odometry"], [0.25, 0.0, 0.0], atol=1e-6)
    obs, _, _, _, info = env.step(Action.LEFT)
    assert info["pose"][2] == pytest.approx(math.radians(30))
    np.testing.assert_allclose(obs["odometry"], [0.0, 0.0, math.radians(30)], atol=1e-6)
    env.step(Action.RIGHT)
    env.step(Action.RIGHT)
    assert env.pose.yaw == pytest.approx(-math.radians(30))


def test_collision_blocks_the_move_and_is_reported():
    env = make(QUIET)
    # 0.30 m from the living room's south wall (y = 0.5), facing it: the agent (r = 0.18) can
    # advance at most 0.12 m, so a 0.25 m step is blocked entirely (no sliding).
    env.reset(options={"episode": episode(env, 3.0, 0.8, -math.pi / 2)})
    obs, _, _, _, info = env.step(Action.FORWARD)
    assert info["collided"] is True
    assert info["pose"] == pytest.approx((3.0, 0.8, -math.pi / 2))
    np.testing.assert_allclose(obs["odometry"], 0.0, atol=1e-7)
    _, _, _, _, info = env.step(Action.LEFT)
    assert info["collided"] is False


def test_stop_terminates_and_counts_success_only_near_the_goal():
    env = make(QUIET)
    # the bed's west edge is at x = 7.5; x = 6.8 is 0.7 m from it: inside the success region
    env.reset(options={"episode": episode(env, 6.8, 2.5, 0.0)})
    _, reward, terminated, truncated, info = env.step(Action.STOP)
    assert terminated and not truncated
    assert info["metrics"]["success"] == 1.0 and info["metrics"]["spl"] == 1.0
    assert reward == pytest.approx(2.5 - 0.01)
    with pytest.raises(RuntimeError):
        env.step(Action.FORWARD)
    env.reset(options={"episode": episode(env, 2.0, 2.5, 0.0)})
    _, _, terminated, _, info = env.step(Action.STOP)
    assert terminated and info["metrics"]["success"] == 0.0
    assert info["metrics"]["dts"] > 3.0


def test_truncation_at_max_steps_without_stop():
    env = make(QUIET + ["env.task.max_steps=4"])
    env.reset(options={"episode": episode(env, 2.0, 2.5, 0.0)})
    for k in range(4):
        _, _, terminated, truncated, info = env.step(Action.LEFT)
        assert not terminated
        assert truncated == (k == 3)
    assert info["metrics"]["success"] == 0.0


def test_reward_is_the_privileged_part_of_eq10():
    env = make(QUIET)
    env.reset(options={"episode": episode(env, 2.5, 2.5, 0.0)})
    d0 = env.goal_field.at(2.5, 2.5)
    _, reward, _, _, info = env.step(Action.FORWARD)
    d1 = info["distance_to_success"]
    assert d0 - d1 == pytest.approx(0.25, abs=0.03)
    assert reward == pytest.approx(0.1 * (d0 - d1) - 0.01)


def test_same_seed_same_noisy_trajectory():
    def run(seed):
        env = make()
        obs, _ = env.reset(seed=seed)
        poses, odo = [], []
        for a in [1, 1, 2, 1, 3, 1, 1]:
            obs, *_, info = env.step(a)
            poses.append(info["pose"])
            odo.append(obs["odometry"].copy())
        return poses, np.array(odo), obs["semantic"].copy()

    a, b = run(5), run(5)
    assert a[0] == b[0]
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])
    c = run(6)
    assert c[0] != a[0]


def test_bad_actions_and_options_are_rejected_clearly():
    env = make(QUIET)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(7)
    with pytest.raises(TypeError, match="Episode"):
        env.reset(options={"episode": {"scene": "two_room"}})
    with pytest.raises(ValueError, match="render_mode"):
        make(render_mode="human")


def test_an_env_sampling_from_a_catalog_keeps_at_most_loaded_scenes_in_memory():
    """A training env samples episodes over many scenes; it keeps only the
    ``env.loaded_scenes`` most recently used ones (and their renderers), so a long-lived
    actor's memory stays flat, and still plays every scene."""
    import dataclasses

    base = two_room_house()
    loads: list[str] = []

    class Ref:
        def __init__(self, name):
            self.name = name

    class FakeCatalog:
        def refs(self, split):
            return [Ref(f"house{i}") for i in range(6)]

        def load_name(self, name):
            loads.append(name)
            return dataclasses.replace(base, name=name)

    cfg = load_config(overrides=[*QUIET, "env.loaded_scenes=2"])
    env = ObjectNavEnv(cfg, catalog=FakeCatalog(), split="train")
    seen = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        seen.add(info["scene"])
        env.step(1)
        assert len(env._loaded) <= 2 and len(env._renderers) <= 2
        assert info["scene"] in env._loaded and info["scene"] in env._renderers
    assert len(seen) >= 3  # more scenes played than kept
    assert len(loads) > len(set(loads))  # evicted ones are loaded again when drawn again
