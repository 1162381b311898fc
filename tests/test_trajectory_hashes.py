"""Behaviour pinned across refactors (issue 12): the action sequence, trajectory and metrics of
``frontier``, ``ssag-prior`` and ``ssag`` on two short ``val_std`` episodes (a generated and an
R2V house, 54–67 steps of ``ssag``: two graph rebuilds, goal selections, the STOP) hash to the
values recorded before the one-loop / room-type / config refactor. A change here is a change of
behaviour: record the new hash only when that change is meant (and say so in the commit).

The truthful explored rule (``perception.mapping.explored_high_points=False``) changed the
defaults' trajectories on purpose; with SemExp's rule the agents still play the hashes recorded
before it (:data:`RECORDED_SEMEXP_EXPLORED`). So did planning to the STOP region
(``goals.approach_stop_region``); with it off they play the hashes recorded before it
(:data:`RECORDED_GOAL_CELLS`). Mean pooling of the PoE experts (``goals.pooling``, the default
since it was measured) changes no choice on these two episodes; the older hashes were recorded
with max pooling, so their rows set it.

World version 2 (furniture keeps 0.56 m walkways, ``world.placement.walkway_radius``) changed
the scenes and with them the episode sets; the hashes before it are played on world 1's set
(``bench/episodes/world1/val_std.json``) with ``world.placement.walkway_radius=null``, and
still hold there."""

from __future__ import annotations

import hashlib
import json

import pytest

from common.agents.harness import EpisodeRun
from common.agents.registry import make_agent
from common.config import load_config
from tests.scenes import needs_data

#: indices in val_std.json (world 2: gen_00120:semexp-000, 01_c1_…_0004:semexp-000) and in
#: world1/val_std.json (gen_00120:semexp-000, 01_24_…_0002:semexp-000)
EPISODES = (3, 10)
#: sha256[:16] of [[actions, trajectory (mm), metrics (6 decimals), collisions, stopped], ...]
#: with the defaults in world 2 (walkways kept, ``world.placement.walkway_radius``), recorded
#: when it became the default.
RECORDED_WORLD2 = {
    "frontier": "c40fbe24747bb02a",
    "ssag-prior": "d83fc9b4f90f9b3e",
    "ssag": "d83fc9b4f90f9b3e",  # the GAT changes no choice on these two
}
#: World 1 (``world.placement.walkway_radius=null``, world1/val_std.json), with the planner
#: heading for the STOP region once the goal is on the map (``goals.approach_stop_region``,
#: recorded when it became the default).
RECORDED = {
    "frontier": "3278ebae22c7df9c",
    "ssag-prior": "0cca1e0d7e527bdf",
    "ssag": "0cca1e0d7e527bdf",  # the GAT changes no choice on these two: the prior's path
}
#: Heading for the goal cells themselves (``goals.approach_stop_region=false``): the hashes
#: recorded before that field, unchanged by it.
RECORDED_GOAL_CELLS = {
    "frontier": "b99101be75322ac2",  # its choices happen not to change on these two
    "ssag-prior": "79940fae01350108",
    "ssag": "79940fae01350108",
}
#: The same with ``perception.mapping.explored_high_points=True`` (recorded before that field).
RECORDED_SEMEXP_EXPLORED = {
    "frontier": "b99101be75322ac2",
    "ssag-prior": "9d7f4c1b75419afb",
    "ssag": "9d7f4c1b75419afb",
}


def played(name: str, episodes, scenes, cfg) -> str:
    from common.world.sim.env import ObjectNavEnv

    rec = []
    for e in episodes:
        env = ObjectNavEnv(cfg, scenes=[scenes[e.scene]], episodes=[e])
        run = EpisodeRun(env, make_agent(name, cfg, seed=e.seed), e)
        while not run.step():
            pass
        r = run.result()
        rec.append([run.actions, r.trajectory, {k: round(v, 6) for k, v in r.metrics.items()},
                    r.collisions, r.stopped])
    return hashlib.sha256(json.dumps(rec, sort_keys=True).encode()).hexdigest()[:16]


@needs_data
@pytest.mark.parametrize("world,overrides,recorded", [
    (2, (), RECORDED_WORLD2),
    (1, (), RECORDED),
    (1, ("goals.pooling=max",), RECORDED),
    (1, ("goals.pooling=max", "goals.approach_stop_region=false"), RECORDED_GOAL_CELLS),
    (1, ("goals.pooling=max", "goals.approach_stop_region=false",
         "perception.mapping.explored_high_points=true"), RECORDED_SEMEXP_EXPLORED)])
def test_agents_play_the_recorded_trajectories(world, overrides, recorded):
    from common.world.catalog import SceneCatalog
    from common.world.task.episodes import load_episodes
    from tests.test_bench_nav import VAL_STD, VAL_STD_WORLD1, WORLD1

    if world == 1:
        cfg = load_config(overrides=[WORLD1, *overrides])
        episodes = [load_episodes(VAL_STD_WORLD1)[k] for k in EPISODES]
    else:
        cfg = load_config(overrides=list(overrides))
        episodes = [load_episodes(VAL_STD)[k] for k in EPISODES]
    cat = SceneCatalog(cfg.world, cfg.env.agent)
    scenes = {e.scene: cat.load(cat.find(e.scene)) for e in episodes}
    got = {name: played(name, episodes, scenes, cfg) for name in recorded}
    assert got == recorded
