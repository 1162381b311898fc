"""Navigation harness and agents: episode loop, privileged access, results, the oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.agents.harness import EpisodeResult, benchmark_episodes, run_episode
from common.agents.oracle_path import OraclePathAgent
from common.agents.registry import make_agent
from common.config import load_config
from common.world.catalog import SceneCatalog
from common.world.sim.actions import Action
from tests.scenes import needs_data
from tests.test_env import QUIET, episode, make


def test_oracle_path_reaches_the_bed_and_stops_with_near_optimal_spl():
    env = make(QUIET)
    ep = episode(env, 1.5, 1.0, 3.0, goal="bed")  # far corner of the living room
    cfg = load_config(overrides=QUIET)
    r = run_episode(env, OraclePathAgent(cfg.env.agent), ep)
    assert r.stopped and r.metrics["success"] == 1.0
    # The noiseless path through the door is at most a few turns longer than the geodesic.
    assert r.metrics["spl"] > 0.85
    assert r.collisions == 0


def test_oracle_path_with_default_noise_still_succeeds():
    env = make()
    ep = episode(env, 1.5, 1.0, 3.0, goal="bed")
    cfg = load_config()
    r = run_episode(env, OraclePathAgent(cfg.env.agent), ep)
    assert r.metrics["success"] == 1.0


def test_privileged_agents_need_truth_and_others_never_get_it():
    cfg = load_config(overrides=QUIET)
    with pytest.raises(ValueError, match="privileged"):
        OraclePathAgent(cfg.env.agent).reset({}, None)

    seen = []

    class Spy:
        name = "spy"
        privileged = False

        def reset(self, obs, truth):
            seen.append(truth)

        def act(self, obs, truth, collided):
            seen.append(truth)
            return 0  # STOP

    env = make(QUIET)
    r = run_episode(env, Spy(), episode(env, 2.0, 2.0, 0.0))
    assert seen == [None, None] and r.stopped and r.metrics["success"] == 0.0


def test_episode_result_json_round_trip():
    env = make(QUIET)
    cfg = load_config(overrides=QUIET)
    r = run_episode(env, OraclePathAgent(cfg.env.agent), episode(env, 3.0, 2.5, 0.0))
    back = EpisodeResult.from_json(r.to_json())
    assert back == r


def test_unknown_agent_names_the_known_ones():
    with pytest.raises(ValueError, match="oracle-path"):
        make_agent("no-such-agent", load_config())


@needs_data
def test_benchmark_episodes_cover_sources_and_rotate_goals():
    cfg = load_config()
    cat = SceneCatalog(cfg.world, cfg.env.agent, sources=("procthor", "generated"))
    eps = benchmark_episodes(cat, cfg, "val", 6)
    assert len(eps) == 6
    assert {e.source for e in eps} == {"procthor", "generated"}
    assert len({e.goal for e in eps}) >= 3
    assert all(e.split == "val" for e in eps)
    assert eps == benchmark_episodes(cat, cfg, "val", 6)  # deterministic


@pytest.mark.parametrize("name", ["frontier", "ssag-prior", "oracle-rooms"])
def test_map_based_agents_find_the_bed_in_the_next_room_and_stop(name):
    """The bed is behind the door, unseen from the start; each agent must explore, detect it
    on its map and STOP within the success distance (noise off, perfect detector)."""
    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 1.5, 1.0, 3.0, goal="bed")
    r = run_episode(env, make_agent(name, cfg), ep)
    assert r.stopped and r.metrics["success"] == 1.0, r.metrics
    assert r.agent_stats["goal_seen_at"] is not None
    assert r.metrics["steps"] < 200


def test_ssag_runs_the_gat_once_per_room_graph():
    """Goals are re-selected far more often than the graph is rebuilt: the GAT fusion is
    evaluated once per RoomGraph object and reused, with the values a fresh inference gives."""
    import torch

    from common.agents.room_types import GATRoomTypes
    from common.reasoning import load_default_reasoner

    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    agent = make_agent("ssag", cfg)
    run_episode(env, agent, episode(env, 1.5, 1.0, 3.0, goal="bed"))
    graph = agent.perception.graph
    assert graph.num_nodes >= 2
    types = GATRoomTypes.from_config(cfg)
    first = types.probs(graph)
    first[:] = -1.0  # callers get a copy: the cache cannot be corrupted through it
    again = types.probs(graph)
    assert (types.misses, types.hits) == (1, 1)
    model = load_default_reasoner().eval()
    with torch.no_grad():
        fresh = model.fused(graph.to_pyg(), lam=cfg.reasoning.fusion_lambda).double().numpy()
    np.testing.assert_allclose(again, fresh, rtol=1e-6)
    rebuilt = agent.perception.refresh()  # a new graph object: a new inference
    types.probs(rebuilt)
    assert types.misses == 2



def test_poe_selection_is_reused_only_while_its_inputs_are_unchanged():
    """The memo of ``ModularAgent._select``: the same map, graph, cell and retired cells give
    the selection of a fresh ``poe_goal`` without running it; a changed map runs it again."""
    import common.agents.modular as modular

    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    agent = make_agent("ssag-prior", cfg)
    obs, _ = env.reset(options={"episode": episode(env, 1.5, 1.0, 3.0, goal="bed")})
    agent.reset(obs, None)
    for _ in range(40):  # until the PoE has a goal cell (none while nothing is selectable)
        obs, *_ = env.step(agent.act(obs, None, False))
        if agent._select(None) is not None and agent.selection.goal_cell is not None:
            break
    assert agent.selection.goal_cell is not None
    calls = []
    real = modular.poe_goal

    def counting(*a, **k):
        calls.append(1)
        return real(*a, **k)

    modular.poe_goal = counting
    try:
        first = agent._select(None)  # the loop's selection had the same inputs: reused
        again = agent._select(None)
        assert calls == [] and again == first
        graph, probs = agent._goal_graph(None)
        fresh = real(agent.perception.map.grid, graph.labels, probs, agent.p_obj_room,
                     agent.goal, agent.perception.map.pose, agent.res, cfg.goals,
                     room_ids=graph.room_ids, retired=agent._retired_mask())
        assert fresh.goal_cell == again
        agent.perception.map._grid[modular.OBSTACLE, 0, 0] = 1.0  # a changed map: run again
        agent._select(None)
        assert len(calls) == 1
        agent._select(None)
        assert len(calls) == 1
        agent._retire((5, 5))  # new retired cells (a map corner): run again
        agent._select(None)
        assert len(calls) == 2
    finally:
        modular.poe_goal = real


def _fake_bed_ahead(verify: bool, *overrides: str):
    from common.mapping.channels import semantic_channel

    over = [*QUIET, f"goals.verify_before_stop={str(verify).lower()}", *overrides]
    cfg = load_config(overrides=over)
    env = make(QUIET)
    ep = episode(env, 2.0, 2.5, 0.0, goal="bed")
    agent = make_agent("frontier", cfg)
    obs, info = env.reset(options={"episode": ep})
    agent.reset(obs, None)
    r0, c0 = agent.perception.map.agent_cell
    # a confident 12×12-cell (0.36 m²) "bed" 0.4–1.0 m ahead, where there is none
    agent.perception.map._grid[semantic_channel(3), r0 - 6:r0 + 6, c0 + 8:c0 + 20] = 0.95
    return env, agent, obs


def test_agent_stops_wrongly_at_a_false_detection_without_verification():
    """A confident false 'bed' blob on the map ends in a wrong STOP: the harness counts it as a
    failure, it is not hidden."""
    env, agent, obs = _fake_bed_ahead(verify=False)
    assert int(agent.act(obs, None, False)) == 0  # STOP
    obs, _, terminated, _, info = env.step(0)
    assert terminated and info["metrics"]["success"] == 0.0


def test_look_before_stop_rejects_a_false_detection():
    """With verification the agent looks at the blob, sees no bed in its frames and rejects
    the blob instead of stopping."""
    env, agent, obs = _fake_bed_ahead(verify=True)
    actions = []
    for _ in range(3):
        a = int(agent.act(obs, None, False))
        actions.append(a)
        obs, _, terminated, _, _ = env.step(a)
        assert not terminated
    assert 0 not in actions and agent.rejections == 1


def test_look_before_stop_votes_over_facing_frames():
    """The detector draws a confidence per frame, so a true goal can fall under the threshold
    in one frame: one failed facing frame must not reject it. The agent turns away and back
    between facing frames and STOPs on a majority of frames that show the goal confidently."""
    from common.world.sim.noise import Pose

    env, agent, obs = _fake_bed_ahead(True, "goals.verify_frames=3", "goals.verify_min_passes=2")
    pose = agent.perception.map.pose
    mask = np.zeros(agent.perception.map.grid.shape[1:], dtype=bool)
    r0, c0 = agent.perception.map.agent_cell
    mask[r0 - 6:r0 + 6, c0 + 8:c0 + 20] = True
    shape = np.asarray(obs["semantic"]).shape

    def frame(confidence: float) -> dict:
        return {**obs, "semantic": np.full(shape, 3, dtype=np.int16),  # bed everywhere
                "confidence": np.full(shape, confidence, dtype=np.float32),
                "depth": np.full(shape, 0.6, dtype=np.float32)}

    facing = Pose(pose.x, pose.y, 0.0)
    turned = Pose(pose.x, pose.y, math.radians(30.0))
    # a majority: 2 of 3 facing frames
    assert agent._verify(frame(0.86), mask, facing) == Action.LEFT  # under 0.9: look again
    assert agent._verify(frame(0.0), mask, turned) == Action.RIGHT  # back to face it
    assert agent._verify(frame(0.95), mask, facing) == Action.LEFT  # 1 of 3: look again
    assert agent._verify(frame(0.0), mask, turned) == Action.RIGHT
    assert agent._verify(frame(0.95), mask, facing) == Action.STOP  # 2 of 3
    assert agent.rejections == 0
    # two failed facing frames reject the blob
    agent.verify_failures = agent.verify_turns = agent.verify_passes = 0
    assert agent._verify(frame(0.97), mask, facing) == Action.LEFT
    assert agent._verify(frame(0.0), mask, turned) == Action.RIGHT
    assert agent._verify(frame(0.86), mask, facing) == Action.LEFT
    assert agent._verify(frame(0.0), mask, turned) == Action.RIGHT
    assert agent._verify(frame(0.5), mask, facing) is None and agent.rejections == 1
    # the default (any of 2 facing frames): one confident facing frame is enough
    _, agent, _ = _fake_bed_ahead(True)
    assert agent._verify(frame(0.86), mask, facing) == Action.LEFT
    assert agent._verify(frame(0.0), mask, turned) == Action.RIGHT
    assert agent._verify(frame(0.95), mask, facing) == Action.STOP


def _play_policy_agent(record: bool, sample: bool, overrides=()):
    from common.agents.policy_agent import PolicyAgent
    from common.ssag.cooccurrence import load_cooccurrence

    over = [*QUIET, "perception.graph_interval=5", *overrides]
    cfg = load_config(overrides=over)
    env = make(over)
    ep = episode(env, 1.5, 1.0, 3.0, goal="bed")
    agent = PolicyAgent(cfg, load_cooccurrence(), seed=3, sample=sample, record=record)
    obs, info = env.reset(seed=0, options={"episode": ep})
    agent.reset(obs, None, info)
    collided, actions = False, []
    while True:
        a = agent.act(obs, None, collided, info=info)
        actions.append(int(a))
        obs, _, term, trunc, info = env.step(a)
        collided = info["collided"]
        if term or trunc:
            agent.finish(info, success=info["metrics"]["success"] > 0.5)
            return agent, info, actions


def test_policy_agent_records_decisions_with_consistent_log_probs_and_rewards():
    import torch

    from common.policy.actions import action_distribution
    from common.policy.observation import collate

    agent, info, _ = _play_policy_agent(record=True, sample=True,
                                        overrides=["env.task.max_steps=40"])
    ds = agent.decisions
    assert len(ds) >= 2 and ds[0].start and not any(d.start for d in ds[1:])
    assert ds[-1].done and not any(d.done for d in ds[:-1])
    # replaying the recorded states through the network gives the recorded log-probs/values
    h = torch.from_numpy(ds[0].hidden)[None]
    for d in ds:
        out = agent.network(collate([d.obs]), h, torch.tensor([1.0 if d.start else 0.0]))
        dist = action_distribution(out.logits, torch.from_numpy(d.log_prior)[None])
        lp = float(dist.log_prob(torch.tensor([d.action]))[0].detach())
        assert lp == pytest.approx(d.log_prob, abs=1e-4)
        assert float(out.value[0].detach()) == pytest.approx(d.value, abs=1e-4)
        assert np.isfinite(d.log_prior).all() or (d.log_prior <= -1e8).any()
        h = out.hidden.detach()


def test_policy_agent_rewards_cover_every_env_step_once():
    """With only the time term of Eq. (10) on, the decisions' rewards sum to −0.01 per step."""
    over = ["env.task.max_steps=40", "reward.distance_coef=0", "reward.coverage_coef=0",
            "reward.use_room_reward=false"]
    agent, info, actions = _play_policy_agent(record=True, sample=True, overrides=over)
    total = sum(d.reward for d in agent.decisions)
    assert total == pytest.approx(-0.01 * len(actions), abs=1e-6)


def test_greedy_policy_agent_is_deterministic():
    _, info1, a1 = _play_policy_agent(record=False, sample=False,
                                      overrides=["env.task.max_steps=30"])
    _, info2, a2 = _play_policy_agent(record=False, sample=False,
                                      overrides=["env.task.max_steps=30"])
    assert a1 == a2 and info1["metrics"] == info2["metrics"]


def test_packaged_warm_start_fits_the_default_network_and_differs_from_the_fine_tuned():
    """``ssag-ppo-warmstart.pt`` (what ``--init-from`` takes) loads into the default network;
    the packaged ``ssag-ppo.pt`` is that network after PPO: same shapes, other weights."""
    import torch

    from common.policy.defaults import DEFAULT_POLICIES, WARM_START
    from common.policy.network import PolicyNetwork
    from common.policy.ppo import load_policy

    cfg = load_config()
    nets = []
    for path in (WARM_START, DEFAULT_POLICIES["ssag-ppo"]):
        net = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
        load_policy(path, net)
        nets.append(net.state_dict())
    assert nets[0].keys() == nets[1].keys()
    assert not torch.equal(nets[0]["actor.weight"].float(), nets[1]["actor.weight"].float())


@pytest.mark.parametrize("name", ["ssag-ppo", "semexp"])
def test_trained_policy_agents_load_their_checkpoint(tmp_path, name):
    from common.policy.network import PolicyNetwork
    from common.policy.ppo import save_policy

    over = [*QUIET, "env.task.max_steps=20"]
    if name == "semexp":
        over += ["policy.use_graph_stream=false", "policy.use_poe=false"]
    cfg = load_config(overrides=over)
    # no policy.checkpoint: the packaged warm start, which fits only the default network
    wide = load_config(overrides=[*over, "policy.hidden_size=32"])
    with pytest.raises(ValueError, match=f"common/policy/data/{name}.pt"):
        make_agent(name, wide)
    net = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size)
    path = tmp_path / "policy.pt"
    save_policy(path, net)
    cfg = load_config(overrides=[*over, f"policy.checkpoint={path}"])
    agent = make_agent(name, cfg)
    assert agent.name == name and (agent.network.gat is None) == (name == "semexp")
    env = make(over)
    r = run_episode(env, agent, episode(env, 1.5, 1.0, 3.0, goal="bed"))
    assert r.agent == name and r.metrics["steps"] <= 20
    # a policy trained against mean-pooled experts is refused by a max-pooling config
    save_policy(path, net, expert_pooling="mean")
    with pytest.raises(ValueError, match="policy.expert_pooling=mean"):
        make_agent(name, cfg)
    mean = load_config(overrides=[*over, f"policy.checkpoint={path}",
                                  "policy.expert_pooling=mean"])
    assert make_agent(name, mean).config.goals.pooling == "mean"


def test_policy_decides_once_per_interval_unless_told_otherwise():
    """§3.4 / SemExp: one global decision per long-term-goal interval (graph_interval = 5 here);
    goals reached in between are bridged by the nearest frontier, not by decisions."""
    agent, _, actions = _play_policy_agent(record=True, sample=True,
                                           overrides=["env.task.max_steps=40"])
    assert len(agent.decisions) <= len(actions) // 5 + 1
    free, _, free_actions = _play_policy_agent(
        record=True, sample=True,
        overrides=["env.task.max_steps=40", "policy.decide_at_interval=false"])
    assert len(free.decisions) >= len(agent.decisions)


def _privileged_in_the_living_room(name: str):
    """``(cfg, env, episode, agent, obs, info)``: the privileged agent ``name`` in the two-room
    house, noise off, reset at (2.0, 2.5) facing the door, goal bed; the agent not yet reset."""
    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 2.0, 2.5, 0.0, goal="bed")
    agent = make_agent(name, cfg)
    assert agent.privileged
    obs, info = env.reset(seed=0, options={"episode": ep})
    return cfg, env, ep, agent, obs, info


def test_oracle_graph_nodes_are_the_explored_true_rooms_with_their_types():
    """Two-room house, noise off, start in the living room facing the door: after a few
    steps only the explored part of the true rooms are nodes, with their true types, and
    every node cell is explored and lies in its true room."""
    from common.categories import room_index
    from common.mapping.channels import EXPLORED
    from common.mapping.frames import map_from_world
    from common.world.sim.noise import Pose

    cfg, env, ep, agent, obs, info = _privileged_in_the_living_room("oracle-graph")
    from common.agents.agent import Truth

    truth = Truth(env.scene, env.goal_field, info["pose"])
    agent.reset(obs, truth)
    graph, probs = agent.true_graph(truth)
    grid = agent.perception.map.grid
    explored = grid[EXPLORED] > 0.5
    # both rooms are in view through the open door from (2, 2.5) facing +x
    assert graph.room_ids.tolist() == [1, 2]  # Room.id + 1
    assert probs.argmax(axis=1).tolist() == [room_index("living room"), room_index("bedroom")]
    assert np.allclose(probs.sum(axis=1), 1.0) and set(np.unique(probs)) == {0.0, 1.0}
    lab = graph.labels
    assert not (lab[~explored] > 0).any()
    # every node cell maps back into its true room (exact: yaw 0, start on a cell corner)
    frame = map_from_world(Pose(*info["pose"]), lab.shape[0], 0.05)
    rr, cc = np.nonzero(lab > 0)
    xw, yw = frame.map_to_world((cc + 0.5) * 0.05, (rr + 0.5) * 0.05)
    true = env.scene.room_map[np.floor(yw / 0.05).astype(int), np.floor(xw / 0.05).astype(int)]
    assert np.array_equal(true + 1, lab[rr, cc])
    # and the explored part of a true room is all of it in the node (nothing else dropped)
    world_ids = frame.world_grid_to_map(env.scene.room_map.astype(np.int64) + 1, 0.05, fill=0)
    assert np.array_equal(lab, np.where(explored, world_ids, 0))


def test_oracle_layout_nodes_are_all_true_rooms_seen_or_not():
    """oracle-layout: at reset, facing away from the door, the unseen bedroom is already a node
    with its true type and all its cells, explored or not; oracle-graph has only what it saw."""
    from common.agents.agent import Truth
    from common.categories import room_index
    from common.mapping.channels import EXPLORED
    from common.mapping.frames import map_from_world
    from common.world.sim.noise import Pose

    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 2.5, 2.5, math.pi, goal="bed")  # living room, back to the door
    obs, info = env.reset(seed=0, options={"episode": ep})
    truth = Truth(env.scene, env.goal_field, info["pose"])
    layout, graph_agent = make_agent("oracle-layout", cfg), make_agent("oracle-graph", cfg)
    assert layout.privileged and layout.name == "oracle-layout"
    layout.reset(obs, truth)
    graph_agent.reset(obs, truth)
    g, probs = layout.true_graph(truth)
    assert g.room_ids.tolist() == [1, 2]
    assert probs.argmax(axis=1).tolist() == [room_index("living room"), room_index("bedroom")]
    seen, _ = graph_agent.true_graph(truth)
    assert 2 not in seen.room_ids.tolist()  # the bedroom is behind the agent
    frame = map_from_world(Pose(*info["pose"]), g.labels.shape[0], 0.05)
    world_ids = frame.world_grid_to_map(env.scene.room_map.astype(np.int64) + 1, 0.05, fill=0)
    assert np.array_equal(g.labels, world_ids)
    explored = layout.perception.map.grid[EXPLORED] > 0.5
    assert (g.labels[~explored] == 2).any() and not (seen.labels[~explored] > 0).any()


def test_success_cell_on_path_is_where_the_geodesic_enters_the_success_region():
    """Two-room house, goal bed (x 7.5–9.5, y 1.7–3.3; success = within 1 m of it): from the
    living room the shortest path comes through the door (y 2–3) and enters the region at its
    west edge, x ≈ 6.5; from inside a wall there is no path."""
    from common.agents.oracle_goal import success_cell_on_path

    env = make(QUIET)
    env.reset(seed=0, options={"episode": episode(env, 2.5, 2.5, 0.0, goal="bed")})
    field = env.goal_field
    r, c = success_cell_on_path(field, 2.5, 2.5)
    assert field.success_region[r, c] and field.distance_to_success[r, c] == 0
    x, y = (c + 0.5) * field.resolution, (r + 0.5) * field.resolution
    assert 6.4 <= x <= 6.6 and 2.0 <= y <= 3.0, (x, y)
    assert success_cell_on_path(field, 5.55, 1.0) is None  # the dividing wall
    assert success_cell_on_path(field, 6.8, 2.5) == field.cell(6.8, 2.5)  # already there


def test_oracle_goal_heads_for_the_true_goal_before_seeing_it():
    """Back to the door in the living room: oracle-goal's long-term goal is the bed's west
    edge behind the wall (the footprint cell nearest where the shortest path enters the
    success region, sent into its map), and it finds the bed."""
    from common.agents.agent import Truth
    from common.agents.oracle_goal import nearest_instance_cell, success_cell_on_path
    from common.categories import goal_index

    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 2.5, 2.5, math.pi, goal="bed")
    agent = make_agent("oracle-goal", cfg)
    assert agent.privileged and agent.name == "oracle-goal"
    obs, info = env.reset(seed=0, options={"episode": ep})
    agent.reset(obs, Truth(env.scene, env.goal_field, info["pose"]))
    r, c = nearest_instance_cell(env.scene, goal_index("bed"),
                                 success_cell_on_path(env.goal_field, 2.5, 2.5))
    assert 7.5 <= (c + 0.5) * 0.05 <= 7.55 and 2.0 <= (r + 0.5) * 0.05 <= 3.0  # the bed's edge
    # yaw π: map x = 2.5 - world x (+ the map centre), map y = 2.5 - world y (+ centre)
    centre = agent.perception.map.size * agent.res / 2
    wx, wy = (c + 0.5) * 0.05, (r + 0.5) * 0.05
    expect = (int((centre + (2.5 - wy)) // agent.res), int((centre + (2.5 - wx)) // agent.res))
    assert abs(agent.oracle_cell[0] - expect[0]) <= 1 and abs(agent.oracle_cell[1] - expect[1]) <= 1
    res = run_episode(make(QUIET), make_agent("oracle-goal", cfg), ep)
    assert res.stopped and res.metrics["success"] == 1.0, res.metrics
    with pytest.raises(ValueError, match="privileged"):
        make_agent("oracle-goal", cfg).reset(obs, None)


def test_inmost_cell_is_the_middle_of_a_rectangle():
    from common.agents.oracle_room_search import inmost_cell

    mask = np.zeros((30, 40), dtype=bool)
    mask[5:14, 10:31] = True  # 9 × 21 cells: one middle cell
    assert inmost_cell(mask) == (9, 20)
    with pytest.raises(ValueError, match="no cell"):
        inmost_cell(np.zeros((4, 4), dtype=bool))


def test_oracle_room_search_goes_to_the_bedroom_first_for_a_bed():
    """Back to the door in the living room, goal bed: the room of the best P(bed | type) over
    distance is the unseen bedroom (P 0.94 against the living room's 0.02 next to the agent),
    so the first long-term goal is the bedroom's middle; the agent finds the bed."""
    from common.agents.agent import Truth
    from common.agents.oracle_room_search import inmost_cell
    from common.mapping.frames import map_from_world
    from common.world.sim.noise import Pose

    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 2.5, 2.5, math.pi, goal="bed")
    obs, info = env.reset(seed=0, options={"episode": ep})
    agent = make_agent("oracle-room-search", cfg)
    agent.reset(obs, Truth(env.scene, env.goal_field, info["pose"]))
    assert agent.next_room() == 2  # Room.id 1 + 1: the bedroom
    frame = map_from_world(Pose(*info["pose"]), agent.perception.map.size, 0.05)
    bedroom = frame.world_grid_to_map((env.scene.room_map == 1).astype(np.int64), 0.05, fill=0)
    assert agent.room_cell[2] == inmost_cell(bedroom > 0)
    r = run_episode(make(QUIET), make_agent("oracle-room-search", cfg), ep)
    assert r.stopped and r.metrics["success"] == 1.0, r.metrics


@pytest.mark.parametrize("knows", ["area", "uniform"])
def test_oracle_room_search_values_rooms_by_their_size_or_not_at_all(knows):
    """The two-room house: the living room has 20.0 m² (bin 16-25 m²), the bedroom 15.4 m²
    (bin 11-16 m²). With ``room_types=area`` each room is worth P(bed | type) averaged over
    P(type | its bin) of the packaged counts, whatever its true type; with ``uniform`` 1."""
    from common.agents.agent import Truth
    from common.categories import object_index
    from common.ssag.room_sizes import load_room_sizes, type_given_area

    over = [*QUIET, f"agents.oracle_room_search.room_types={knows}"]
    env = make(QUIET)
    ep = episode(env, 2.5, 2.5, math.pi, goal="bed")
    obs, info = env.reset(seed=0, options={"episode": ep})
    agent = make_agent("oracle-room-search", load_config(overrides=over))
    agent.reset(obs, Truth(env.scene, env.goal_field, info["pose"]))
    if knows == "uniform":
        assert agent.room_value == {1: 1.0, 2: 1.0}
        return
    counts = load_room_sizes()
    bed = agent.p_obj_room[object_index("bed")]
    assert agent.room_value[1] == pytest.approx(float(bed @ type_given_area(counts, 20.0)))
    assert agent.room_value[2] == pytest.approx(float(bed @ type_given_area(counts, 15.4)))
    # a bedroom-sized room is worth more for a bed (0.73 of 11-16 m² rooms are bedrooms)
    assert agent.room_value[2] > 2 * agent.room_value[1]


def test_oracle_graph_needs_truth_and_finds_the_bed():
    cfg = load_config(overrides=QUIET)
    agent = make_agent("oracle-graph", cfg)
    with pytest.raises(ValueError, match="privileged"):
        agent.true_graph(None)
    env = make(QUIET)
    r = run_episode(env, agent, episode(env, 1.5, 1.0, 3.0, goal="bed"))
    assert r.agent == "oracle-graph"
    assert r.stopped and r.metrics["success"] == 1.0, r.metrics


def test_final_graph_of_oracle_graph_is_its_true_graph_and_ssag_draws_its_own(tmp_path):
    """The episode PNG draws the graph an agent navigated by: oracle-graph's explored true
    rooms (labels = Room.id + 1, one-hot true types), ssag's own segments with GAT types."""
    from common.agents.harness import save_agent_map_png
    from common.categories import room_index

    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    agent = make_agent("oracle-graph", cfg)
    run_episode(env, agent, episode(env, 1.5, 1.0, 3.0, goal="bed"))
    labels, graph, probs = agent.final_graph()
    assert np.array_equal(labels, graph.labels)
    assert set(graph.room_ids.tolist()) <= {1, 2}
    true_type = {1: room_index("living room"), 2: room_index("bedroom")}
    assert probs.argmax(axis=1).tolist() == [true_type[int(i)] for i in graph.room_ids]
    save_agent_map_png(agent, str(tmp_path / "oracle.png"), "oracle-graph")
    assert (tmp_path / "oracle.png").stat().st_size > 0
    ssag = make_agent("ssag", cfg)
    run_episode(make(QUIET), ssag, episode(env, 1.5, 1.0, 3.0, goal="bed"))
    labels, graph, probs = ssag.final_graph()
    assert labels is ssag.perception.rooms and graph.num_nodes >= 1
    assert probs.shape == (graph.num_nodes, 7) and np.allclose(probs.sum(axis=1), 1.0)


@pytest.mark.parametrize("expiry", [0, 10])
def test_rejected_blobs_are_forgotten_after_reject_expiry_steps(expiry):
    cfg = load_config(overrides=[*QUIET, f"goals.reject_expiry_steps={expiry}"])
    agent = make_agent("frontier", cfg)
    agent.rejected = np.zeros((4, 4), dtype=bool)
    agent.rejected[1, 1] = True
    agent.rejected_at = 5
    agent.steps = 15  # 10 steps after: kept
    agent._forget_rejections()
    assert agent.rejected is not None
    agent.steps = 16
    agent._forget_rejections()
    assert (agent.rejected is None) == (expiry == 10)


def test_oracle_decision_needs_truth_and_heads_for_the_goal():
    """Two-room house, bed in the far room, start facing the open door: oracle-decision's
    first decision is a block whose goal cell is truly nearer the success region than the
    start (progress through the door), and the episode succeeds."""
    from common.agents.agent import Truth

    cfg, env, ep, agent, obs, info = _privileged_in_the_living_room("oracle-decision")
    agent.reset(obs, None)
    with pytest.raises(ValueError, match="privileged"):
        agent.decision(None)
    truth = Truth(env.scene, env.goal_field, info["pose"])
    agent.reset(obs, truth)
    block, cells = agent.decision(truth)
    assert block is not None and cells[block, 0] >= 0
    from common.mapping.frames import map_from_world
    from common.world.sim.noise import Pose

    frame = map_from_world(Pose(*info["pose"]), agent.perception.map.size, 0.05)
    r, c = cells[block]
    wx, wy = frame.map_to_world((c + 0.5) * 0.05, (r + 0.5) * 0.05)
    assert env.goal_field.at(float(wx), float(wy)) < env.goal_field.at(2.0, 2.5) - 1.0
    res = run_episode(make(QUIET), make_agent("oracle-decision", cfg), ep)
    assert res.agent == "oracle-decision"
    assert res.stopped and res.metrics["success"] == 1.0, res.metrics


def test_policy_agents_pool_their_experts_as_they_were_trained():
    """``goals.pooling`` (mean by default) drives the heuristic PoE agents; the policy agents
    replace it by ``policy.expert_pooling`` (max: the packaged policies' training), leaving the
    rest of the goal settings as given."""
    from common.config import ConfigError

    cfg = load_config(overrides=QUIET)
    assert cfg.goals.pooling == "mean" and cfg.policy.expert_pooling == "max"
    assert make_agent("ssag", cfg).config.goals.pooling == "mean"
    for name in ("ssag-ppo", "semexp"):
        agent = make_agent(name, cfg)
        assert agent.config.goals.pooling == "max"
        assert agent.config.goals.model_copy(update={"pooling": "mean"}) == cfg.goals
    other = load_config(overrides=[*QUIET, "policy.expert_pooling=mean"])
    assert make_agent("ssag-ppo", other).config.goals.pooling == "mean"
    with pytest.raises(ConfigError, match="expert_pooling"):
        load_config(overrides=["policy.expert_pooling=median"])
