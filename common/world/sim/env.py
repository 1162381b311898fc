"""The ObjectNav gymnasium environment, registered as ``SSAG/ObjectNav-v0``.

One step: parse the action → sample the actuated motion (noise model) → block it if the path
leaves the navigable space (no sliding, as habitat-lab's ObjectNav) → read the noisy odometry of
the motion that really happened → render RGB, depth and the ground-truth instance image at the
true pose → run the simulated detector → update the metrics.

Observation (a ``Dict`` space):

* ``rgb`` uint8 (H, W, 3); ``depth`` float32 (H, W, 1), metres along the optical axis, clipped
  to [min_depth, max_depth] like habitat's depth sensor;
* ``semantic`` int16 (H, W): the detector's class per pixel (−1 none) and ``confidence``
  float32 (H, W); consumers keep pixels above ``detector.confidence_threshold`` (0.9, §4.1);
* ``odometry`` float32 (3,): the pose sensor's reading of the last motion ``[dx, dy, dyaw]`` in
  the previous agent frame (dx forward, dy left, radians); zeros after reset. The agent never
  sees its true pose: it integrates these readings (:func:`common.world.sim.noise.integrate`);
* ``goal`` Discrete(6): index into ``GOAL_CLASSES``.

An episode terminates on STOP and is truncated at ``task.max_steps`` (500). ``info`` carries the
privileged facts a benchmark needs (true pose, collisions, geodesic distance, and the metrics at
the end); the ground-truth frame is ``env.unwrapped.frame``.

Reward: the privileged part of Eq. (10), see :class:`common.config.EnvRewardConfig`.
"""

from __future__ import annotations

import collections
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from common.categories import GOAL_CLASSES, NUM_GOAL_CLASSES, NUM_OBJECT_CLASSES
from common.config import EnvConfig, SSAGConfig
from common.world.catalog import SceneCatalog
from common.world.scene import Scene, SceneRejected
from common.world.sim.actions import Action, parse_action
from common.world.sim.detector import Detections, SimulatedDetector
from common.world.sim.noise import (
    ActuationModel,
    Motion,
    Pose,
    PoseSensor,
    compose,
    relative_motion,
)
from common.world.sim.render import Frame, Renderer
from common.world.task.episodes import Episode, NoMobileStart, generate_episodes, scene_goals
from common.world.task.geodesic import GoalField, goal_field
from common.world.task.metrics import MetricSet
from common.world.task.motion import segment_navigable

log = logging.getLogger(__name__)


class ObjectNavEnv(gym.Env):
    """ObjectNav in our own world (see the module docstring).

    Scenes come from, in order of precedence: ``scenes`` (Scene objects), or the scene catalog
    of ``config.world`` restricted to ``split`` and ``sources``. Episodes: ``episodes`` are played
    in order (looping), or ``reset(options={"episode": ep})`` plays one; otherwise each reset
    samples a scene, a goal present in it and a start 1–30 m from the success region.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        config: SSAGConfig | None = None,
        *,
        scenes: Sequence[Scene] | None = None,
        episodes: Sequence[Episode] | None = None,
        split: str = "train",
        sources: Sequence[str] | None = None,
        catalog: SceneCatalog | None = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        self.config = config or SSAGConfig()
        env: EnvConfig = self.config.env
        self.env_config = env
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; use 'rgb_array' or None")
        self.render_mode = render_mode
        self.split = split
        self._scenes: dict[str, Scene] = {s.name: s for s in scenes or ()}  # given: kept
        #: scenes loaded from the catalog, least recently used first (``env.loaded_scenes``)
        self._loaded: collections.OrderedDict[str, Scene] = collections.OrderedDict()
        self._catalog = catalog
        if not self._scenes and self._catalog is None:
            kw = {} if sources is None else {"sources": tuple(sources)}
            self._catalog = SceneCatalog(self.config.world, env.agent, **kw)
        self._scene_names: list[str] = (
            list(self._scenes) if scenes else [r.name for r in self._catalog.refs(split)]
        )
        if not self._scene_names:
            raise ValueError(f"no scenes for split {split!r}")
        self._episodes = list(episodes or ())
        self._episode_cursor = 0

        h, w = env.sensor.height, env.sensor.width
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "depth": spaces.Box(env.sensor.min_depth, env.sensor.max_depth, (h, w, 1),
                                    np.float32),
                "semantic": spaces.Box(-1, NUM_OBJECT_CLASSES - 1, (h, w), np.int16),
                "confidence": spaces.Box(0.0, 1.0, (h, w), np.float32),
                # one step moves at most forward_step (+ noise): ±2 m and ±π bound a reading
                "odometry": spaces.Box(np.array([-2.0, -2.0, -np.pi], np.float32),
                                       np.array([2.0, 2.0, np.pi], np.float32), (3,),
                                       np.float32),
                "goal": spaces.Discrete(NUM_GOAL_CLASSES),
            }
        )
        self.action_space = spaces.Discrete(len(Action))

        self._actuation = ActuationModel(env.agent, env.noise)
        self._pose_sensor = PoseSensor(env.noise)
        self._renderers: dict[str, Renderer] = {}
        self._navigable: dict[str, np.ndarray] = {}
        # unusable scenes -> how many draws of np_random their discovery took
        self._bad_scenes: dict[str, int] = {}

        self.scene: Scene | None = None
        self.episode: Episode | None = None
        self.goal_field: GoalField | None = None
        self.pose: Pose | None = None
        self.frame: Frame | None = None
        self.detections: Detections | None = None
        self.metrics = MetricSet()
        self._detector: SimulatedDetector | None = None
        self._steps = 0
        self._done = True
        self._distance = 0.0

    # ---- scenes and episodes --------------------------------------------------------------

    def _scene(self, name: str) -> Scene:
        if name in self._loaded:
            self._loaded.move_to_end(name)
            return self._loaded[name]
        if name not in self._scenes:
            if self._catalog is None:
                raise KeyError(f"episode scene {name!r} is not among the env's scenes")
            self._loaded[name] = self._catalog.load_name(name)
            while len(self._loaded) > self.env_config.loaded_scenes:  # bounded memory
                old, _ = self._loaded.popitem(last=False)
                self._renderers.pop(old, None)
                self._navigable.pop(old, None)
            return self._loaded[name]
        return self._scenes[name]

    def _sample_episode(self) -> Episode:
        """An episode of a scene drawn from the split with ``np_random``. The draws do not
        depend on what this env played before: a scene found unusable earlier (rejected, no
        valid goal, no mobile start) is skipped after the same draws its discovery took, so a
        seeded reset gives the same episode in a fresh env and in one that has played others
        (a collector's workers, whichever episodes each happens to get)."""
        rng = self.np_random
        names = self._scene_names
        for _ in range(50):
            if len(self._bad_scenes) >= len(names):
                break
            name = names[int(rng.integers(len(names)))]
            if name in self._bad_scenes:
                rng.integers(2**31, size=self._bad_scenes[name])  # its discovery's draws
                continue
            try:
                scene = self._scene(name)
            except SceneRejected:
                self._bad_scenes[name] = 0
                continue
            goals = scene_goals(scene, self.env_config.agent, self.env_config.task,
                                self._cache_dir())
            if goals:
                # one episode per valid goal (round-robin), then a uniform pick among them
                try:
                    eps = generate_episodes(
                        scene, self.split, len(goals), int(rng.integers(2**31)),
                        self.env_config.agent, self.env_config.task, self._cache_dir(),
                    )
                except NoMobileStart as e:
                    log.warning("skipping scene %s: %s", name, e)
                    self._bad_scenes[name] = 1
                    continue
                return eps[int(rng.integers(len(eps)))]
            self._bad_scenes[name] = 0
        raise RuntimeError(f"no scene of split {self.split!r} yields a valid episode")

    def _cache_dir(self):
        return self.config.world.cache_dir / "geodesic"

    def goal_field_of(self, goal: int) -> GoalField:
        """The goal field of category ``goal`` in the present episode's scene (the same cache
        as the episode's own; privileged: for labels, never for an agent)."""
        if self.scene is None:
            raise RuntimeError("goal_field_of: no episode yet (call reset first)")
        env = self.env_config
        return goal_field(self.scene, goal, env.agent, env.task, self._cache_dir())

    # ---- gymnasium API --------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        if "episode" in options:
            episode = options["episode"]
            if not isinstance(episode, Episode):
                raise TypeError("options['episode'] must be an Episode")
        elif self._episodes:
            episode = self._episodes[self._episode_cursor % len(self._episodes)]
            self._episode_cursor += 1
        else:
            episode = self._sample_episode()

        self.episode = episode
        self.scene = self._scene(episode.scene)
        env = self.env_config
        self.goal_field = goal_field(self.scene, episode.goal, env.agent, env.task,
                                     self._cache_dir())
        if self.scene.name not in self._renderers:
            self._renderers[self.scene.name] = Renderer(self.scene, env.sensor)
            self._navigable[self.scene.name] = self.goal_field.navigable
        self._detector = SimulatedDetector(env.detector, self.scene.objects)
        self._detector.reset(self.np_random)
        x, y, yaw = episode.start
        self.pose = Pose(x, y, yaw)
        self._steps = 0
        self._done = False
        self.metrics.reset(episode, self.goal_field)
        self._distance = self.goal_field.at(x, y)
        obs = self._observe(np.zeros(3, dtype=np.float32))
        return obs, self._info(collided=False)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        if self._done or self.pose is None:
            raise RuntimeError("step() called before reset() or after the episode ended")
        act = parse_action(int(action) if isinstance(action, np.integer) else action)
        env = self.env_config
        self._steps += 1
        old = self.pose
        collided = False
        if act == Action.STOP:
            new = old
        else:
            motion = self._actuation.sample(act, self.np_random)
            new = compose(old, motion)
            if (motion.forward != 0.0 or motion.lateral != 0.0) and not self._path_free(old, new):
                collided = True
                new = compose(old, Motion(0.0, 0.0, motion.dyaw))
        self.pose = new
        odometry = self._pose_sensor.read(relative_motion(old, new), self.np_random)
        stopped = act == Action.STOP
        self.metrics.update(new.x, new.y, stopped, self._steps)

        assert self.goal_field is not None
        dist = self.goal_field.at(new.x, new.y)
        reward = -env.reward.time_penalty
        if math.isfinite(dist) and math.isfinite(self._distance):
            reward += env.reward.distance_coef * (self._distance - dist)
        self._distance = dist
        terminated = stopped
        truncated = (not terminated) and self._steps >= env.task.max_steps
        if terminated and self.goal_field.is_success(new.x, new.y):
            reward += env.reward.success_reward
        self._done = terminated or truncated
        obs = self._observe(odometry)
        info = self._info(collided=collided)
        if self._done:
            info["metrics"] = self.metrics.results()
        return obs, float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array" and self.frame is not None:
            return self.frame.rgb
        return None

    # ---- internals ------------------------------------------------------------------------

    def _path_free(self, a: Pose, b: Pose) -> bool:
        """True if every point of the straight path a→b (sampled every ≤ res/2) is navigable
        (:func:`~common.world.task.motion.segment_navigable`)."""
        assert self.scene is not None
        return segment_navigable(self._navigable[self.scene.name], self.scene.resolution,
                                 a.x, a.y, b.x, b.y)

    def _observe(self, odometry: np.ndarray) -> dict[str, Any]:
        assert self.scene is not None and self.pose is not None and self.episode is not None
        assert self._detector is not None
        renderer = self._renderers[self.scene.name]
        frame = renderer.render(self.pose.x, self.pose.y, self.pose.yaw,
                                rgb=self.env_config.render_rgb)
        self.frame = frame
        det = self._detector.detect(frame.semantic, frame.depth, self.np_random)
        self.detections = det
        return {
            "rgb": frame.rgb,
            "depth": frame.depth[..., None],
            "semantic": det.labels,
            "confidence": det.confidence,
            "odometry": np.clip(np.asarray(odometry, dtype=np.float32),
                                self.observation_space["odometry"].low,
                                self.observation_space["odometry"].high),
            "goal": int(self.episode.goal),
        }

    def _info(self, *, collided: bool) -> dict[str, Any]:
        assert self.pose is not None and self.episode is not None and self.scene is not None
        return {
            "collided": collided,
            "pose": (self.pose.x, self.pose.y, self.pose.yaw),
            "distance_to_success": self._distance,
            "scene": self.scene.name,
            "episode_id": self.episode.episode_id,
            "goal_name": GOAL_CLASSES[self.episode.goal],
            "steps": self._steps,
        }

