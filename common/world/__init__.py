"""The simulated world: scenes from real floor plans and other people's houses, a renderer,
noise models, a simulated detector, episodes, metrics and the ObjectNav gymnasium environment.

Three wings over a shared base: ``sources/`` (where scenes come from: R2V, ProcTHOR, the
generator, furniture placement), ``sim/`` (rendering, detector, noise, actions, the env) and
``task/`` (geodesics, episodes, episode sets, metrics). At the base: ``scene`` (the Scene
type), ``raster``, ``catalog`` (building and caching scenes), ``splits``, ``draw`` and ``demo``.

Importing this package registers ``SSAG/ObjectNav-v0`` with gymnasium (the environment module
itself is imported only when the environment is made).
"""

import gymnasium as _gym

ENV_ID = "SSAG/ObjectNav-v0"
if ENV_ID not in _gym.envs.registry:
    _gym.register(id=ENV_ID, entry_point="common.world.sim.env:ObjectNavEnv")
