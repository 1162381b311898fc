"""Actions, SE(2) poses, actuation noise, the pose sensor and the predicted dead-reckoning drift.

Facts checked against: hand-computed SE(2) products, Monte Carlo means/stds within confidence
bounds (normal theory), the closed forms of the drift (pure random walk; two-step heading error)
and a Monte Carlo of the real PoseSensor + integrate pipeline.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import AgentConfig, NoiseConfig
from common.world.sim.actions import Action, parse_action
from common.world.sim.noise import (
    ActuationModel,
    Motion,
    Pose,
    PoseSensor,
    compose,
    integrate,
    predicted_position_error_std,
    predicted_position_errors,
    relative_motion,
    wrap_angle,
)

AGENT = AgentConfig()
OFF = NoiseConfig(preset="off")
DEFAULT = NoiseConfig()
STRONG = NoiseConfig(preset="strong")


def _angle_diff(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


# ---- actions -------------------------------------------------------------------------------


def test_action_values_are_habitat_order() -> None:
    assert [int(a) for a in (Action.STOP, Action.FORWARD, Action.LEFT, Action.RIGHT)] == [
        0, 1, 2, 3]


@pytest.mark.parametrize(
    "value, expected",
    [
        (Action.LEFT, Action.LEFT), (0, Action.STOP), (np.int64(1), Action.FORWARD),
        ("forward", Action.FORWARD), ("move_forward", Action.FORWARD),
        ("MOVE-FORWARD", Action.FORWARD), ("turn_left", Action.LEFT), ("left", Action.LEFT),
        (" Turn Right ", Action.RIGHT), ("right", Action.RIGHT), ("stop", Action.STOP), (3,
        Action.RIGHT),
    ],
)
def test_parse_action_accepts(value: object, expected: Action) -> None:
    assert parse_action(value) is expected  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", ["jump", 4, -1, 1.0, True, None, "turn"])
def test_parse_action_rejects_with_clear_message(bad: object) -> None:
    with pytest.raises(ValueError) as e:
        parse_action(bad)  # type: ignore[arg-type]
    msg = str(e.value)
    assert repr(bad) in msg or str(bad) in msg
    assert "move_forward" in msg and "0 (STOP)" in msg


# ---- SE(2) ---------------------------------------------------------------------------------


def test_pose_wraps_yaw_and_rejects_nan() -> None:
    assert Pose(0, 0, 3 * math.pi).yaw == pytest.approx(math.pi)
    assert Pose(0, 0, -math.pi).yaw == pytest.approx(math.pi)
    assert Pose(0, 0, -math.pi / 2 - 2 * math.pi).yaw == pytest.approx(-math.pi / 2)
    with pytest.raises(ValueError, match="Pose.y"):
        Pose(0.0, float("nan"), 0.0)
    with pytest.raises(ValueError, match="Motion.dyaw"):
        Motion(0.0, 0.0, float("inf"))


def test_compose_hand_values() -> None:
    p = Pose(1.0, 2.0, math.pi / 2)  # facing +y; its left is -x
    q = compose(p, Motion(1.0, 0.0, 0.0))
    assert (q.x, q.y, q.yaw) == pytest.approx((1.0, 3.0, math.pi / 2))
    q = compose(p, Motion(0.0, 1.0, 0.0))
    assert (q.x, q.y) == pytest.approx((0.0, 2.0))
    # translate first, then rotate: the step uses the old heading
    q = compose(Pose(0, 0, 0), Motion(1.0, 0.0, math.pi / 2))
    assert (q.x, q.y, q.yaw) == pytest.approx((1.0, 0.0, math.pi / 2))
    # a LEFT turn is +yaw
    q = compose(Pose(0, 0, 0), ActuationModel(AGENT, OFF).commanded(Action.LEFT))
    assert q.yaw == pytest.approx(math.radians(30))


coord = st.floats(-50, 50, allow_nan=False)
ang = st.floats(-10, 10, allow_nan=False)
poses = st.builds(Pose, coord, coord, ang)


@settings(max_examples=200, deadline=None)
@given(poses, poses)
def test_relative_motion_inverts_compose(a: Pose, b: Pose) -> None:
    c = compose(a, relative_motion(a, b))
    assert c.x == pytest.approx(b.x, abs=1e-9) and c.y == pytest.approx(b.y, abs=1e-9)
    assert _angle_diff(c.yaw, b.yaw) < 1e-9


@settings(max_examples=200, deadline=None)
@given(poses, st.floats(-3, 3), st.floats(-3, 3), st.floats(-3.1, 3.1))
def test_compose_then_relative_motion_is_identity(a: Pose, f: float, lat: float, dy: float
                                                  ) -> None:
    m = relative_motion(a, compose(a, Motion(f, lat, dy)))
    assert (m.forward, m.lateral, m.dyaw) == pytest.approx((f, lat, dy), abs=1e-9)


# ---- actuation -----------------------------------------------------------------------------


def test_zero_noise_actuation_is_the_command() -> None:
    model = ActuationModel(AGENT, OFF)
    rng = np.random.default_rng(0)
    for a in Action:
        assert model.sample(a, rng) == model.commanded(a)
    assert model.commanded("forward") == Motion(0.25, 0.0, 0.0)
    assert model.commanded("right") == Motion(0.0, 0.0, -math.radians(30))


def test_stop_is_exactly_zero_even_with_strong_noise() -> None:
    model = ActuationModel(AGENT, STRONG)
    rng = np.random.default_rng(1)
    assert all(model.sample(Action.STOP, rng) == Motion(0.0, 0.0, 0.0) for _ in range(100))


def _check_mean_std(x: np.ndarray, mean: float, std: float) -> None:
    n = len(x)
    assert abs(x.mean() - mean) < 4.5 * std / math.sqrt(n) + 1e-12, (x.mean(), mean)
    # sample std of a normal: se ≈ std / sqrt(2n)
    assert abs(x.std(ddof=1) - std) < 4.5 * std / math.sqrt(2 * n) + 1e-12, (x.std(), std)


def test_actuation_noise_statistics() -> None:
    model = ActuationModel(AGENT, DEFAULT)
    rng = np.random.default_rng(2)
    n = 20000
    fw = np.array([model.sample(Action.FORWARD, rng).as_array() for _ in range(n)])
    _check_mean_std(fw[:, 0], 0.25, 0.02)
    _check_mean_std(fw[:, 1], 0.0, 0.01)
    _check_mean_std(fw[:, 2], 0.0, math.radians(1.5))
    lt = np.array([model.sample(Action.LEFT, rng).as_array() for _ in range(n)])
    _check_mean_std(lt[:, 2], math.radians(30), math.radians(1.5))
    assert not lt[:, :2].any()
    rt = np.array([model.sample("turn_right", rng).dyaw for _ in range(n)])
    _check_mean_std(rt, -math.radians(30), math.radians(1.5))


# ---- pose sensor and dead reckoning --------------------------------------------------------


def test_pose_sensor_zero_noise_and_statistics() -> None:
    rng = np.random.default_rng(3)
    m = Motion(0.23, -0.01, 0.4)
    r = PoseSensor(OFF).read(m, rng)
    assert r.dtype == np.float32 and r.shape == (3,)
    np.testing.assert_array_equal(r, np.array([0.23, -0.01, 0.4], dtype=np.float32))
    sensor = PoseSensor(STRONG)
    x = np.array([sensor.read(m, rng) for _ in range(20000)], dtype=np.float64)
    _check_mean_std(x[:, 0], 0.23, STRONG.pose_xy_std)
    _check_mean_std(x[:, 1], -0.01, STRONG.pose_xy_std)
    _check_mean_std(x[:, 2], 0.4, math.radians(STRONG.pose_yaw_std_deg))
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 4.5 / math.sqrt(len(x))


def _random_true_path(n: int, seed: int, noise: NoiseConfig = DEFAULT) -> list[Motion]:
    rng = np.random.default_rng(seed)
    model = ActuationModel(AGENT, noise)
    acts = rng.choice([Action.FORWARD, Action.LEFT, Action.RIGHT], size=n, p=[0.6, 0.2, 0.2])
    return [model.sample(a, rng) for a in acts]


def test_integrate_noiseless_readings_reproduces_trajectory() -> None:
    rng = np.random.default_rng(4)
    start = Pose(3.0, 4.0, 2.0)
    true, est = start, start
    sensor = PoseSensor(OFF)
    worst = 0.0
    for m in _random_true_path(500, seed=5):
        true = compose(true, m)
        est = integrate(est, sensor.read(m, rng))
        worst = max(worst, math.hypot(true.x - est.x, true.y - est.y),
                    _angle_diff(true.yaw, est.yaw))
    assert worst < 1e-5  # float32 rounding of the readings only


def test_integrate_rejects_bad_odometry() -> None:
    with pytest.raises(ValueError, match="shape"):
        integrate(Pose(0, 0, 0), [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        integrate(Pose(0, 0, 0), [1.0, float("nan"), 0.0])


# ---- predicted drift -----------------------------------------------------------------------


def test_drift_without_heading_noise_is_a_random_walk() -> None:
    noise = NoiseConfig(pose_xy_std=0.02, pose_yaw_std_deg=0.0)
    for n in (1, 10, 500):
        assert predicted_position_error_std(n, noise, 0.25) == pytest.approx(
            math.sqrt(2 * n) * 0.02, rel=1e-12)
    assert predicted_position_error_std(0, DEFAULT, 0.25) == 0.0


def test_drift_closed_forms_with_heading_noise() -> None:
    s = math.radians(2.0) ** 2
    noise = NoiseConfig(pose_xy_std=0.0, pose_yaw_std_deg=2.0)
    # step 1 uses the exact initial heading; step 2 is rotated by one heading error c:
    # E|L(e^{ic} - 1)|² = L²(2 - 2 E cos c) = 2L²(1 - e^{-s/2})
    assert predicted_position_error_std(1, noise, 0.5) == 0.0
    assert predicted_position_error_std(2, noise, 0.5) == pytest.approx(
        math.sqrt(2 * 0.25 * (1 - math.exp(-s / 2))), rel=1e-12)
    # small-angle closed form for a straight run
    n, L = 200, 0.25
    sy = math.radians(DEFAULT.pose_yaw_std_deg) ** 2
    sxy = DEFAULT.pose_xy_std
    approx = math.sqrt(2 * n * sxy**2 + sy * L**2 * (n - 1) * n * (2 * n - 1) / 6)
    assert predicted_position_error_std(n, DEFAULT, L) == pytest.approx(approx, rel=0.01)
    # per-step output agrees with the scalar function
    path = [Motion(L, 0.0, 0.0)] * 50
    per_step = predicted_position_errors(path, DEFAULT)
    assert per_step[-1] == pytest.approx(predicted_position_error_std(50, DEFAULT, L))
    assert np.all(np.diff(per_step) > 0)


def _monte_carlo_sq_errors(path: list[Motion], noise: NoiseConfig, runs: int, seed: int
                           ) -> np.ndarray:
    """Squared final position errors of dead reckoning with the real sensor + integrate."""
    rng = np.random.default_rng(seed)
    sensor = PoseSensor(noise)
    truth = Pose(0.0, 0.0, 0.3)
    for m in path:
        truth = compose(truth, m)
    out = np.empty(runs)
    for r in range(runs):
        est = Pose(0.0, 0.0, 0.3)
        for m in path:
            est = integrate(est, sensor.read(m, rng))
        out[r] = (est.x - truth.x) ** 2 + (est.y - truth.y) ** 2
    return out


@pytest.mark.parametrize(
    "noise, path_kind",
    [
        (NoiseConfig(pose_xy_std=0.02, pose_yaw_std_deg=0.0), "straight"),
        (NoiseConfig(pose_xy_std=0.0, pose_yaw_std_deg=1.0), "straight"),
        (NoiseConfig(pose_xy_std=0.03, pose_yaw_std_deg=1.5), "straight"),
        (NoiseConfig(pose_xy_std=0.03, pose_yaw_std_deg=1.5), "random"),
        (STRONG, "random"),
    ],
)
def test_predicted_drift_matches_monte_carlo(noise: NoiseConfig, path_kind: str) -> None:
    n = 80
    path = [Motion(0.25, 0.0, 0.0)] * n if path_kind == "straight" else _random_true_path(n, 7)
    sq = _monte_carlo_sq_errors(path, noise, runs=500, seed=11)
    predicted = predicted_position_errors(path, noise)[-1] ** 2
    se = sq.std(ddof=1) / math.sqrt(len(sq))
    assert abs(sq.mean() - predicted) < 4.5 * se, (sq.mean(), predicted, se)
    # and the heading term is not negligible where it is configured (the test can fail)
    if noise.pose_yaw_std_deg > 0 and path_kind == "straight":
        assert predicted > 3 * 2 * n * noise.pose_xy_std**2
