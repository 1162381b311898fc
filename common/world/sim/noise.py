"""SE(2) poses and motions, actuation noise and the noisy pose sensor (odometry).

Frames follow :mod:`common.world.scene`: world ``x`` along grid columns, ``y`` along grid rows,
yaw measured from ``+x`` towards ``+y`` and wrapped to ``(-π, π]``; a ``LEFT`` turn is ``+yaw``.
A :class:`Motion` is a rigid motion expressed in the agent's frame *before* the motion:
``forward`` along the old heading, ``lateral`` to the agent's left (towards the ``+yaw`` side),
``dyaw`` the change of heading. :func:`compose` applies it by first translating by
``(forward, lateral)`` in the pose's frame and then rotating by ``dyaw`` — the SE(2) product
``T(pose) · T(motion)``.

Two independent noise sources (:class:`common.config.NoiseConfig`, Gaussian, per step):

* **Actuation** (:class:`ActuationModel`): what the body actually does for an action. FORWARD
  moves ``forward_step + N(0, forward_std)`` along the heading, ``N(0, drift_std)`` across it and
  turns by ``N(0, turn_std_deg)``; LEFT/RIGHT turn by ``±turn_deg + N(0, turn_std_deg)``; STOP
  does exactly nothing. Presets (forward/drift m, turn °): off 0/0/0, default 0.02/0.01/1.5,
  strong 0.05/0.03/4.0. The environment applies the sampled motion (and blocks it on collision),
  so actuation noise moves the *true* agent; it does not by itself make the agent lost.
* **Pose sensor** (:class:`PoseSensor`): each step it reports the true motion since the last step
  (after collisions) as ``[dx, dy, dyaw]`` in the previous agent frame, with ``N(0, pose_xy_std)``
  added to ``dx`` and ``dy`` and ``N(0, pose_yaw_std_deg)`` (in radians) to ``dyaw`` — SemExp's
  ``sensor_pose``. Presets (xy m, yaw °): off 0/0, default 0.01/0.5, strong 0.03/1.5. Dead
  reckoning (:func:`integrate`) of these readings is what the mapper sees as the agent's pose.

Predicted drift of dead reckoning (derived in :func:`predicted_position_errors`, verified by
Monte Carlo in ``tests/test_noise.py``): with per-step reading errors ``(a_k, b_k, c_k)``, std
``σ = pose_xy_std`` on the two translations and ``σθ = pose_yaw_std`` (rad) on the heading, the
mean squared position error after ``n`` steps of a known true path is, exactly,

    E‖p̂ₙ − pₙ‖² = 2nσ² + Σ_{j,k=1..n} (u_j · u_k) · C_{j−1,k−1},
    C_{pq} = 1 − e^{−sp/2} − e^{−sq/2} + e^{−s|p−q|/2},   s = σθ²,

where ``u_k`` is the true world displacement of step ``k``. To first order in ``s`` this is
``2nσ² + σθ² Σ_{j<n} ‖pₙ − p_j‖²`` (each heading error rotates the rest of the path about the
point where it happened); for ``n`` straight steps of length ``L`` it is
``2nσ² + σθ² L² (n−1)n(2n−1)/6`` — a √n random walk from the translation noise plus an
``n^{3/2}`` growth from the accumulated heading error. At the default preset the translation part
alone is ``√(2n)·0.01`` m (0.32 m RMS after 500 steps, 0.22 m per axis); the heading part
dominates on long straight runs (≈ 14 m RMS after 500 straight 0.25 m steps) and is far smaller on
real indoor paths, whose points stay within a few metres of the end point (≈ 0.8 m for 500 steps
within 4 m RMS of the final position).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.config import AgentConfig, NoiseConfig
from common.world.sim.actions import Action, parse_action


def wrap_angle(a: float) -> float:
    """``a`` wrapped to ``(-π, π]``."""
    w = math.pi - math.fmod(math.pi - a, 2.0 * math.pi)
    if w <= -math.pi:  # fmod keeps the sign of its argument
        w += 2.0 * math.pi
    elif w > math.pi:
        w -= 2.0 * math.pi
    return w


def _check_finite(what: str, **values: float) -> None:
    for k, v in values.items():
        if not math.isfinite(v):
            raise ValueError(f"{what}.{k} must be finite, got {v!r}")


@dataclass(frozen=True)
class Pose:
    """Agent pose in the world frame: position (m) and yaw (rad, wrapped to ``(-π, π]``)."""

    x: float
    y: float
    yaw: float

    def __post_init__(self) -> None:
        _check_finite("Pose", x=self.x, y=self.y, yaw=self.yaw)
        object.__setattr__(self, "x", float(self.x))
        object.__setattr__(self, "y", float(self.y))
        object.__setattr__(self, "yaw", wrap_angle(float(self.yaw)))

    def as_array(self) -> np.ndarray:
        """``[x, y, yaw]`` as float64."""
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)


@dataclass(frozen=True)
class Motion:
    """A rigid motion in the agent's frame before it: ``forward`` (m, along the heading),
    ``lateral`` (m, to the agent's left) and ``dyaw`` (rad, positive = left turn; not wrapped)."""

    forward: float
    lateral: float
    dyaw: float

    def __post_init__(self) -> None:
        _check_finite("Motion", forward=self.forward, lateral=self.lateral, dyaw=self.dyaw)
        object.__setattr__(self, "forward", float(self.forward))
        object.__setattr__(self, "lateral", float(self.lateral))
        object.__setattr__(self, "dyaw", float(self.dyaw))

    def as_array(self) -> np.ndarray:
        """``[forward, lateral, dyaw]`` as float64."""
        return np.array([self.forward, self.lateral, self.dyaw], dtype=np.float64)


ZERO_MOTION = Motion(0.0, 0.0, 0.0)


def compose(pose: Pose, motion: Motion) -> Pose:
    """The pose after ``motion``: translate by ``(forward, lateral)`` in ``pose``'s frame, *then*
    rotate by ``dyaw`` (so the translation uses the old heading)."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return Pose(
        pose.x + c * motion.forward - s * motion.lateral,
        pose.y + s * motion.forward + c * motion.lateral,
        pose.yaw + motion.dyaw,
    )


def relative_motion(a: Pose, b: Pose) -> Motion:
    """The motion taking ``a`` to ``b`` in ``a``'s frame: ``compose(a, relative_motion(a, b))``
    equals ``b`` (up to rounding); ``dyaw`` is wrapped to ``(-π, π]``."""
    dx, dy = b.x - a.x, b.y - a.y
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Motion(c * dx + s * dy, -s * dx + c * dy, wrap_angle(b.yaw - a.yaw))


class ActuationModel:
    """What the body does for each action: the commanded motion plus Gaussian actuation noise.

    FORWARD: ``Motion(forward_step + N(0, forward_std), N(0, drift_std), N(0, turn_std_deg))`` —
    the heading noise of a forward step uses ``turn_std_deg`` as ``NoiseConfig`` documents
    ("deg per action (turns and forward)"); LEFT/RIGHT: ``Motion(0, 0, ±turn_deg +
    N(0, turn_std_deg))`` (angles converted to radians); STOP: exactly zero (draws nothing).
    The environment applies the sample and blocks it on collision.
    """

    def __init__(self, agent: AgentConfig, noise: NoiseConfig) -> None:
        self.agent = agent
        self.noise = noise
        self._turn = math.radians(agent.turn_deg)
        self._turn_std = math.radians(noise.turn_std_deg)

    def commanded(self, action: Action | int | str) -> Motion:
        """The noiseless motion of ``action``."""
        a = parse_action(action)
        if a is Action.FORWARD:
            return Motion(self.agent.forward_step, 0.0, 0.0)
        if a is Action.LEFT:
            return Motion(0.0, 0.0, self._turn)
        if a is Action.RIGHT:
            return Motion(0.0, 0.0, -self._turn)
        return ZERO_MOTION

    def sample(self, action: Action | int | str, rng: np.random.Generator) -> Motion:
        """One noisy realisation of ``action`` (draw order: along, across, heading for FORWARD;
        one heading draw for a turn; none for STOP)."""
        a = parse_action(action)
        if a is Action.STOP:
            return ZERO_MOTION
        if a is Action.FORWARD:
            n = rng.standard_normal(3)
            return Motion(
                self.agent.forward_step + self.noise.forward_std * n[0],
                self.noise.drift_std * n[1],
                self._turn_std * n[2],
            )
        sign = 1.0 if a is Action.LEFT else -1.0
        return Motion(0.0, 0.0, sign * self._turn + self._turn_std * rng.standard_normal())


class PoseSensor:
    """Noisy odometry: the true motion since the last step plus Gaussian reading noise.

    ``read`` returns float32 ``[dx, dy, dyaw]`` in the previous agent frame (dx forward, dy
    left, dyaw rad) with ``N(0, pose_xy_std)`` on dx and dy and ``N(0, pose_yaw_std_deg)``
    (converted to rad) on dyaw, independent per step; every step is read, turns and blocked
    moves included. :func:`integrate` is its noiseless inverse; the resulting drift is
    :func:`predicted_position_errors`.
    """

    def __init__(self, noise: NoiseConfig) -> None:
        self.noise = noise
        self._std = np.array(
            [noise.pose_xy_std, noise.pose_xy_std, math.radians(noise.pose_yaw_std_deg)]
        )

    def read(self, true_motion: Motion, rng: np.random.Generator) -> np.ndarray:
        """The odometry reading (3,) float32 for one step's true motion."""
        if not isinstance(true_motion, Motion):
            raise ValueError(f"PoseSensor.read needs a Motion, got {type(true_motion).__name__}")
        out = true_motion.as_array() + self._std * rng.standard_normal(3)
        return out.astype(np.float32)


def integrate(pose: Pose, odometry: np.ndarray | Sequence[float]) -> Pose:
    """Dead reckoning: ``pose`` advanced by one odometry reading ``[dx, dy, dyaw]`` (the exact
    inverse of :meth:`PoseSensor.read` at zero noise, up to float32 rounding of the reading)."""
    odo = np.asarray(odometry, dtype=np.float64)
    if odo.shape != (3,):
        raise ValueError(f"odometry must have shape (3,) [dx, dy, dyaw], got {odo.shape}")
    if not np.isfinite(odo).all():
        raise ValueError(f"odometry must be finite, got {odo.tolist()}")
    return compose(pose, Motion(float(odo[0]), float(odo[1]), float(odo[2])))


def predicted_position_errors(motions: Sequence[Motion], noise: NoiseConfig) -> np.ndarray:
    """RMS dead-reckoning position error (m) after each step of a known true path.

    ``motions`` are the true per-step motions (what :class:`PoseSensor` reads); the estimate
    starts at the true pose. Returns ``r`` (n,) with ``r[m-1] = sqrt(E‖p̂_m − p_m‖²)``.

    Derivation. Let the reading of step ``k`` be the true motion plus ``(a_k, b_k, c_k)``,
    ``a, b ~ N(0, σ²)``, ``c ~ N(0, s)``, ``s = σθ²``. The estimated heading before step ``k`` is
    the true one plus ``Θ_{k−1} = c_1 + … + c_{k−1}``, so with complex numbers for 2-D vectors
    and ``u_k`` the true world displacement of step ``k``

        p̂_n − p_n = Σ_k (e^{iΘ_{k−1}} − 1) u_k + Σ_k e^{i(ψ_{k−1}+Θ_{k−1})} (a_k + i b_k).

    Given the ``c``'s, the second sum is isotropic N(0, nσ²I) (each term is an isotropic
    Gaussian rotated by an angle independent of it), so it adds ``2nσ²`` and is uncorrelated with
    the first. For the first, ``E e^{iΘ_p} = e^{−sp/2}`` and ``E e^{i(Θ_p−Θ_q)} = e^{−s|p−q|/2}``
    give ``E|Σ(e^{iΘ_{k−1}}−1)u_k|² = Σ_{j,k} (u_j·u_k) C_{j−1,k−1}`` with
    ``C_pq = 1 − e^{−sp/2} − e^{−sq/2} + e^{−s|p−q|/2}``. No small-angle approximation is made.
    """
    n = len(motions)
    out = np.zeros(n, dtype=np.float64)
    if n == 0:
        return out
    sigma = noise.pose_xy_std
    s = math.radians(noise.pose_yaw_std_deg) ** 2
    fwd = np.array([m.forward for m in motions])
    lat = np.array([m.lateral for m in motions])
    dyaw = np.array([m.dyaw for m in motions])
    heading = np.concatenate([[0.0], np.cumsum(dyaw)[:-1]])  # true heading before each step
    u = np.exp(1j * heading) * (fwd + 1j * lat)
    ux, uy = u.real, u.imag
    p = np.arange(n, dtype=np.float64)
    e_half = np.exp(-0.5 * s * p)  # E e^{iΘ_p}
    acc = 0.0  # Σ_{p,q<m} (u_p·u_q) C_pq
    for m in range(n):
        if s > 0.0:
            q = p[:m]
            c_row = 1.0 - e_half[m] - e_half[:m] + np.exp(-0.5 * s * (m - q))
            cross = float(np.dot(ux[m] * ux[:m] + uy[m] * uy[:m], c_row))
            acc += 2.0 * cross + (ux[m] ** 2 + uy[m] ** 2) * (2.0 - 2.0 * e_half[m])
        out[m] = math.sqrt(2.0 * (m + 1) * sigma**2 + acc)
    return out


def predicted_position_error_std(n_steps: int, noise: NoiseConfig, step_length: float) -> float:
    """RMS dead-reckoning position error (m) after ``n_steps`` straight steps of
    ``step_length`` m: ``sqrt(E‖p̂_n − p_n‖²)`` by :func:`predicted_position_errors`.

    ≈ ``sqrt(2nσ² + σθ² L² (n−1)n(2n−1)/6)`` while ``nσθ²`` is small; with no heading noise it is
    exactly ``sqrt(2n)·σ`` (each axis ``sqrt(n)·σ``). A straight run is the worst case of the
    heading term for a given path length; use :func:`predicted_position_errors` for a real path.
    """
    if n_steps < 0:
        raise ValueError(f"n_steps must be >= 0, got {n_steps}")
    if not (math.isfinite(step_length) and step_length >= 0):
        raise ValueError(f"step_length must be finite and >= 0, got {step_length}")
    if n_steps == 0:
        return 0.0
    path = [Motion(step_length, 0.0, 0.0)] * n_steps
    return float(predicted_position_errors(path, noise)[-1])
