"""The goal-distance potential: the decision rule by hand, map distances against analytic
geometry, the network's shape, range and translation equivariance, the training targets, the
file format's refusals, a fit that learns a rule it can see, and both agents in the
two-room house."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from common.config import PotentialConfig, load_config
from common.mapping.channels import NUM_CHANNELS, SEMANTIC_START
from common.policy.pretrain_data import DecisionSet
from common.potential.checkpoint import PotentialFileError, load_potential, save_potential
from common.potential.decision import choose_block, map_distances, remaining_scores
from common.potential.model import GoalDistanceNet
from common.potential.train import block_targets, evaluate_states, fit
from tests.test_pretrain import meta, synthetic_rows

# ---- the decision ------------------------------------------------------------------------------


def test_choose_block_by_hand():
    d_goal = np.array([3.0, 1.0, 8.0, 0.5])
    d_agent = np.array([1.0, 9.0, 2.0, np.inf])  # block 3: not reachable on the map
    # D = d_goal + max(d_agent - 5, 0) = 3, 5, 8, inf
    assert remaining_scores(d_goal, d_agent, 5.0).tolist() == [3.0, 5.0, 8.0, math.inf]
    assert choose_block(d_goal, d_agent, np.ones(4, bool), 5.0) == 0
    assert choose_block(d_goal, d_agent, np.array([False, True, True, True]), 5.0) == 1
    # with L = 0 the whole path counts: 4, 10, 10, inf
    assert choose_block(d_goal, d_agent, np.array([False, True, True, True]), 0.0) in (1, 2)
    assert choose_block(d_goal, d_agent, np.array([False, False, False, True]), 5.0) is None
    # the PoE experts' log weight, λ = 1 m per nat: 3 + 10, 5 + 0, 8 + 0 -> block 1
    log_w = np.array([-10.0, 0.0, 0.0, 0.0])
    assert choose_block(d_goal, d_agent, np.ones(4, bool), 5.0, log_w, 1.0) == 1
    assert choose_block(d_goal, d_agent, np.ones(4, bool), 5.0, log_w, 0.1) == 0
    with pytest.raises(ValueError, match="log_prior"):
        choose_block(d_goal, d_agent, np.ones(4, bool), 5.0, None, 1.0)


def test_commitment_keeps_the_previous_block_unless_another_is_clearly_better():
    d_goal = np.array([4.0, 3.0, 1.0])
    d_agent = np.ones(3)
    ok = np.ones(3, bool)
    assert choose_block(d_goal, d_agent, ok, 5.0) == 2
    assert choose_block(d_goal, d_agent, ok, 5.0, previous=1, commitment=1.5) == 2  # 1.5 < 2
    assert choose_block(d_goal, d_agent, ok, 5.0, previous=1, commitment=2.5) == 1
    assert choose_block(d_goal, d_agent, ok, 5.0, previous=0, commitment=2.5) == 2
    with pytest.raises(ValueError, match="commitment"):
        choose_block(d_goal, d_agent, ok, 5.0, previous=0, commitment=-1.0)


def test_frontier_blocks_are_the_candidates_when_there_are_any():
    from common.agents.potential_agent import frontier_blocks
    from common.goals.poe import GoalSelection, block_edges

    frontier = np.zeros((8, 8), bool)
    selectable = np.array([[True, True], [False, True]])
    sel = GoalSelection(np.full((2, 2), 0.25), None, None, np.zeros((8, 8), bool), "none",
                        block_edges(8, 2), frontier=frontier, selectable=selectable)
    assert frontier_blocks(sel).tolist() == [True, True, False, True]  # none: all selectable
    frontier[6, 1] = True  # block (1, 0): not selectable
    frontier[1, 6] = True  # block (0, 1)
    assert frontier_blocks(sel).tolist() == [False, True, False, False]


def test_choose_block_ties_go_to_the_nearer_block_then_the_smaller_index():
    d_goal = np.array([2.0, 2.0, 2.0])
    assert choose_block(d_goal, np.array([3.0, 1.0, 1.0]), np.ones(3, bool), 5.0) == 1
    with pytest.raises(ValueError, match="interval"):
        remaining_scores(d_goal, d_goal, -1.0)
    with pytest.raises(ValueError, match="one shape"):
        remaining_scores(d_goal, d_goal[:2], 1.0)


def test_map_distances_along_a_corridor_and_around_a_wall():
    res = 0.05
    trav = np.zeros((20, 60), bool)
    trav[5:8, 2:58] = True  # a corridor 3 cells wide
    cells = np.array([[6, 2], [6, 42], [15, 30], [-1, -1]])
    d = map_distances(trav, (6, 2), cells, res)
    assert d[0] == 0.0
    assert d[1] == pytest.approx(40 * res, abs=0.02)  # straight along it
    assert math.isinf(d[2]) and math.isinf(d[3])  # off the corridor; no cell
    # a wall across the corridor with a gap: the path goes round it
    trav2 = np.zeros((20, 60), bool)
    trav2[2:15, 2:58] = True
    trav2[2:12, 30] = False
    d2 = map_distances(trav2, (6, 20), np.array([[6, 40]]), res)
    straight, detour = 20 * res, 2 * math.hypot(10, 6) * res
    assert d2[0] > straight + 0.1 and d2[0] == pytest.approx(detour, rel=0.1)
    assert np.isinf(map_distances(trav, (50, 50), cells, res)).all()  # agent off the map


# ---- the network -------------------------------------------------------------------------------


def small_config(**kw) -> PotentialConfig:
    return PotentialConfig(width=8, dilations=(1, 2), **kw)


def test_network_shape_range_and_refusals():
    net = GoalDistanceNet(small_config(distance_cap=7.0), 40, 8)
    maps = torch.randint(0, 256, (3, NUM_CHANNELS, 40, 40), dtype=torch.uint8)
    out = net(maps)
    assert out.shape == (3, 6, 8, 8) and float(out.min()) > 0 and float(out.max()) < 7.0
    own = net.for_goals(maps, torch.tensor([0, 5, 2]))
    assert torch.equal(own[1], out[1, 5])
    with pytest.raises(ValueError, match="maps"):
        net(maps[:, :5])
    with pytest.raises(ValueError, match="multiple"):
        GoalDistanceNet(small_config(), 42, 8)


def test_network_is_translation_equivariant_by_whole_blocks():
    """Shifting the map by one block (5 cells) shifts every prediction by one block, away from
    the border the zero padding reaches."""
    torch.manual_seed(0)
    cfg = PotentialConfig(width=8, dilations=(1,))
    net = GoalDistanceNet(cfg, 80, 16).eval()
    maps = torch.zeros((1, NUM_CHANNELS, 80, 80), dtype=torch.uint8)
    maps[0, :, 20:45, 20:45] = torch.randint(0, 256, (NUM_CHANNELS, 25, 25), dtype=torch.uint8)
    shifted = torch.roll(maps, shifts=(5, 5), dims=(2, 3))
    a, b = net(maps)[0], net(shifted)[0]
    # receptive field of 2 convs of 3×3 around the stem: 2 blocks; compare the interior
    assert torch.allclose(a[:, 3:11, 3:11], b[:, 4:12, 4:12], atol=1e-5)
    assert not torch.allclose(a[:, 3:11, 3:11], b[:, 3:11, 3:11], atol=1e-3)


def test_test_time_symmetries_make_the_prediction_equivariant():
    """Averaged over all 8 symmetries of the square, the prediction of a transformed map is
    the transformed prediction (for every symmetry; 4 holds for its own group of 4), while
    the plain network is not; 1 is the plain forward pass; 3 is refused."""
    from common.policy.square_symmetries import SYMMETRIES, dihedral

    torch.manual_seed(0)
    net = GoalDistanceNet(small_config(), 40, 8).eval()
    maps = torch.randint(0, 256, (2, NUM_CHANNELS, 40, 40), dtype=torch.uint8)
    goal = torch.tensor([1, 4])
    with torch.no_grad():
        assert torch.equal(net.for_goals(maps, goal, 1), net.for_goals(maps, goal))
        for k, group in ((8, SYMMETRIES), (4, SYMMETRIES[:4])):
            base = net.for_goals(maps, goal, k)
            for t in group:
                moved = net.for_goals(dihedral(maps, t).contiguous(), goal, k)
                torch.testing.assert_close(moved, dihedral(base, t), rtol=1e-5, atol=1e-5)
        t = SYMMETRIES[2]
        plain = net.for_goals(dihedral(maps, t).contiguous(), goal)
        assert not torch.allclose(plain, dihedral(net.for_goals(maps, goal), t), atol=1e-4)
    with pytest.raises(ValueError, match="symmetries"):
        net.for_goals(maps, goal, 3)
    with pytest.raises(ValueError, match="symmetries"):
        load_config(overrides=["potential.symmetries=3"])


def test_block_targets_by_hand():
    rows = synthetic_rows(1, g=2)
    rows[0]["d_goal"] = np.array([np.inf, 2.0, 30.0, np.inf])
    rows[0]["selectable"] = np.array([True, False, False, False])
    ds = DecisionSet.concat(rows, meta=meta(), map_shape=(38, 16, 16), grid=2)
    y, mask = block_targets(ds, 20.0)
    assert mask[0].tolist() == [True, True, True, False]
    assert y[0].tolist() == [20.0, 2.0, 20.0, 0.0]


def test_potential_file_round_trip_and_refusals(tmp_path):
    net = GoalDistanceNet(small_config(), 40, 8)
    path = tmp_path / "p.pt"
    save_potential(path, net, {"note": 1})
    back = load_potential(path, grid=8)
    maps = torch.randint(0, 256, (2, NUM_CHANNELS, 40, 40), dtype=torch.uint8)
    assert torch.equal(net.eval()(maps), back(maps)) and back.metrics == {"note": 1}
    assert (tmp_path / "p.metrics.json").is_file()
    with pytest.raises(PotentialFileError, match="goal grid"):
        load_potential(path, grid=24)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(PotentialFileError, match="bad.pt"):
        load_potential(bad)
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(PotentialFileError, match="format"):
        load_potential(tmp_path / "other.pt")
    with pytest.raises(PotentialFileError, match="does not exist"):
        load_potential(tmp_path / "missing.pt")


# ---- training ----------------------------------------------------------------------------------


def beacon_rows(n: int, g: int = 4, k: int = 20, seed: int = 0) -> list[dict]:
    """States whose goal distance a network can read off the map: one object of the goal's
    semantic channel in one block; every block's distance is the block distance to it (m)."""
    rng = np.random.default_rng(seed)
    rows = synthetic_rows(n, g=g, k=k, channels=38, seed=seed, episodes=n // 2)
    s = k // g
    for row in rows:
        row["maps"][:] = 0
        bi, bj = (int(v) for v in rng.integers(0, g, 2))
        row["maps"][SEMANTIC_START + row["goal"], bi * s + 1, bj * s + 1] = 255
        ii, jj = np.meshgrid(np.arange(g), np.arange(g), indexing="ij")
        row["d_goal"] = (np.abs(ii - bi) + np.abs(jj - bj)).ravel().astype(np.float32) * 2.0
        row["selectable"] = np.ones(g * g, bool)
        row["d_agent"] = np.full(g * g, 1.0, np.float32)
        row["log_w"] = np.zeros(g * g)
    return rows


def test_fit_learns_a_goal_distance_the_map_shows_and_beats_the_poe_regret():
    ds = DecisionSet.concat(beacon_rows(96), meta=meta(), map_shape=(38, 20, 20), grid=4)
    cfg = load_config(overrides=[
        "potential.width=16", "potential.dilations=[1,2]", "potential.distance_cap=20",
        "potential.training.epochs=40", "potential.training.batch_size=16",
        "potential.training.lr=3e-3", "potential.training.holdout=0.3",
        "perception.mapping.map_size_cells=480"])
    torch.manual_seed(0)
    net = GoalDistanceNet(cfg.potential, 20, 4)
    idx = np.arange(ds.size)
    before = evaluate_states(net, ds, idx, 5.0, 480, 0.05)
    hist = fit(net, ds, cfg, progress=False)
    after = evaluate_states(net, ds, idx, 5.0, 480, 0.05)
    assert after["mae_m"] < 0.5 * before["mae_m"], (before, after)
    assert after["regret_m"] < before["regret_m"]
    assert hist.best_epoch >= 0 and hist.states["held_out"] > 0
    assert hist.epochs[hist.best_epoch]["holdout_regret_m"] <= hist.epochs[0]["holdout_regret_m"]
    best = hist.epochs[hist.best_epoch]
    assert best["holdout_mae_m"] < hist.baseline["constant_mae_m"]


# ---- the agents --------------------------------------------------------------------------------


def test_oracle_potential_needs_truth_and_finds_the_bed():
    from common.agents.harness import run_episode
    from common.agents.registry import make_agent
    from tests.test_env import QUIET, episode, make

    cfg = load_config(overrides=QUIET)
    env = make(QUIET)
    ep = episode(env, 2.0, 2.5, 0.0, goal="bed")
    agent = make_agent("oracle-potential", cfg)
    assert agent.privileged
    res = run_episode(make(QUIET), agent, ep)
    assert res.stopped and res.metrics["success"] == 1.0, res.metrics
    d = agent.last_goal_distances
    assert d is not None and d.shape == (cfg.goals.goal_grid_size ** 2,)
    # a goal retired where the agent stands was reached: its block keeps the commitment; one
    # retired 2 m away was unreachable: no commitment left
    agent.last_block = 7
    r, c = agent.perception.map.agent_cell
    agent._retire((r, c))
    assert agent.last_block == 7
    agent._retire((r + 40, c))
    assert agent.last_block is None


def test_oracle_error_share_scales_the_networks_own_errors(tmp_path):
    """oracle-potential with ``oracle_error_share`` β takes ``true + β (network − true)``: at
    β = 1 the network's prediction, at 0 the truth, at 0.5 their mean, on the same map; its
    factory loads the network only for β > 0."""
    from common.agents.agent import Truth
    from common.agents.harness import run_episode
    from common.agents.potential_agent import PotentialAgent
    from common.agents.registry import make_agent
    from common.policy.labels import block_cells
    from tests.test_env import QUIET, episode, make

    torch.manual_seed(0)
    path = tmp_path / "p.pt"
    save_potential(path, GoalDistanceNet(small_config(), 120, 24))
    over = [*QUIET, f"potential.checkpoint={path}"]
    assert make_agent("oracle-potential", load_config(overrides=over)).network is None
    cfg = load_config(overrides=over + ["potential.oracle_error_share=0.5"])
    agent = make_agent("oracle-potential", cfg)
    assert agent.network is not None
    env = make(QUIET)
    run_episode(env, agent, episode(make(QUIET), 2.0, 2.5, 0.0, goal="bed"))
    per = agent.perception
    cells = block_cells(per.map.grid, agent.selection, per.map.pose, per.resolution,
                        cfg.goals, None)
    truth = Truth(env.scene, env.goal_field, (env.pose.x, env.pose.y, env.pose.yaw))
    d = {}
    for share in (0.0, 0.5, 1.0):
        agent.config = cfg.model_copy(update={"potential": cfg.potential.model_copy(
            update={"oracle_error_share": share})})
        d[share] = agent.goal_distances(cells, truth)
    predicted = PotentialAgent.goal_distances(agent, cells, truth)
    np.testing.assert_allclose(d[1.0], predicted, rtol=1e-6)
    np.testing.assert_allclose(d[0.5], (d[0.0] + predicted) / 2, rtol=1e-5, atol=1e-5)
    assert not np.allclose(d[0.0], predicted)


def test_ssag_potential_acts_on_its_network(tmp_path):
    """A network file of the right grid drives the agent through an episode; its decision
    distances are the network's predictions for the episode's goal."""
    from common.agents.harness import run_episode
    from common.agents.registry import make_agent
    from tests.test_env import QUIET, episode, make

    cfg = load_config(overrides=QUIET)
    torch.manual_seed(0)
    net = GoalDistanceNet(small_config(), cfg.policy.map_input_size, cfg.goals.goal_grid_size)
    path = tmp_path / "p.pt"
    save_potential(path, net)
    cfg = load_config(overrides=QUIET + [f"potential.checkpoint={path}"])
    agent = make_agent("ssag-potential", cfg)
    assert not agent.privileged
    res = run_episode(make(QUIET), agent, episode(make(QUIET), 2.0, 2.5, 0.0, goal="bed"))
    assert res.agent == "ssag-potential" and len(res.trajectory) > 1
    d = agent.last_goal_distances
    assert d is not None and ((d > 0) & (d < cfg.potential.distance_cap)).all()
    bad = load_config(overrides=QUIET + ["goals.goal_grid_size=12",
                                         f"potential.checkpoint={path}"])
    with pytest.raises(PotentialFileError, match="goal grid"):
        make_agent("ssag-potential", bad)


def test_packaged_network_loads_with_weights_only_and_fits_the_default_agent():
    cfg = load_config()
    net = load_potential(None, grid=cfg.goals.goal_grid_size)
    assert net.map_size == cfg.policy.map_input_size and net.grid == cfg.goals.goal_grid_size
    assert "common.potential train" in net.metrics["command"]
    assert net.metrics["data_seeds"] == [0, 1]  # TRAIN episodes of both collection seeds
    maps = torch.zeros((1, NUM_CHANNELS, net.map_size, net.map_size), dtype=torch.uint8)
    assert net(maps).shape == (1, 6, net.grid, net.grid)


def test_train_command_refuses_zero_threads(capsys):
    from common.potential.__main__ import main

    with pytest.raises(SystemExit):
        main(["train", "--out", "unused", "--threads", "0"])
    assert "--threads" in capsys.readouterr().err


# ---- DAgger: states the ssag-potential agent drives to ------------------------------------------


def test_potential_driven_collection_records_its_decisions_without_changing_them(tmp_path):
    """Two-room house: the DAgger collector's ssag-potential (recording its decisions) plays
    the same trajectory as the benchmark's agent on the same network, and keeps one decision
    state per decision it took, each with the PoE experts and the true distances."""
    from common.agents.harness import run_episode
    from common.agents.registry import make_agent
    from common.policy.pretrain_data import collect_episode, driving_agent
    from tests.test_env import QUIET, make

    over = [*QUIET, "env.task.max_steps=60", "policy.pretrain.state_every=0"]
    torch.manual_seed(0)
    path = tmp_path / "p.pt"
    save_potential(path, GoalDistanceNet(small_config(), 120, 24))
    cfg = load_config(overrides=over + [f"potential.checkpoint={path}"])
    agent = driving_agent(cfg, str(path), "potential")
    assert agent.name == "ssag-potential" and agent.record_decisions
    states = collect_episode(make(over), agent, cfg, seed=0, k=0)
    assert states and all(s["decision"] for s in states)
    assert all(np.isfinite(s["log_w"]).any() for s in states)
    assert all(np.isfinite(s["d_goal"][s["selectable"]]).any() for s in states)
    steps = [s["step"] for s in states]
    assert steps == sorted(steps) and steps[0] == 0  # the first decision is at the start
    # the same episode through the benchmark's loop, an agent that records nothing
    env = make(over)
    env.reset(seed=int(np.random.SeedSequence([0, 0]).generate_state(1)[0]))
    plain = make_agent("ssag-potential", cfg)
    res = run_episode(make(over), plain, env.episode)
    assert not plain.record_decisions and plain.last_decision is None
    assert len(res.trajectory) == agent.steps + 1
    np.testing.assert_array_equal(plain.perception.map.grid, agent.perception.map.grid)


def test_driver_keys_and_refusals():
    """Another driver, another network rule or another potential file give another cache
    key; the ssag-ppo driver's key does not read the potential settings (its cached files stay
    valid), nor does the potential driver's read settings that do not change its driving."""
    from common.policy.pretrain_data import cached_decision_set, data_key, driving_agent

    base = load_config()
    other = load_config(overrides=["potential.expert_weight=0.5"])
    path = "common/potential/data/potential_default.pt"
    assert data_key(base, 0, None) == data_key(other, 0, None)
    pot = data_key(base, 0, path, "potential")
    assert pot != data_key(base, 0, path) and pot != data_key(other, 0, path, "potential")
    # what the driver does is keyed (test-time symmetries), an oracle-only setting is not
    sym = load_config(overrides=["potential.symmetries=4"])
    share = load_config(overrides=["potential.oracle_error_share=0.5"])
    assert data_key(sym, 0, path, "potential") != pot
    assert data_key(share, 0, path, "potential") == pot
    with pytest.raises(ValueError, match="driver 'potential' needs"):
        driving_agent(base, None, "potential")
    with pytest.raises(ValueError, match="driver: unknown 'random'"):
        cached_decision_set(base, 1, driver="random")


def test_dagger_round_is_driven_by_the_last_rounds_network(tmp_path, monkeypatch):
    """``train`` with one DAgger round: round 1's episodes are collected by the ssag-potential
    driver on round 0's network file, with the DAgger seeds, and the fit runs on both rounds'
    states; the metrics record both rounds and the driver's figures on its own states."""
    import json as json_

    from common.policy import pretrain_data
    from common.potential.__main__ import main

    calls: list[tuple[str, str | None, int]] = []

    class FakeAgent:
        seed = 0

    def make_runner(config, weights, driver="policy"):
        agent = FakeAgent()
        agent.driven_by = (driver, weights)
        return {"config": config, "env": None, "agent": agent}

    def fake_episode(env, agent, config, seed, k):
        calls.append((*agent.driven_by, seed))
        rows = beacon_rows(3, seed=100 * seed + k)
        for r in rows:
            r["scene"] = f"s{seed}-{k}"
        return rows

    monkeypatch.setattr(pretrain_data, "collect_episode", fake_episode)
    monkeypatch.setattr(pretrain_data, "_make_runner", make_runner)
    out = tmp_path / "out"
    sets = ["policy.pretrain.chunk_episodes=2", "potential.width=8",
            "potential.dilations=[1]", "potential.training.episodes=3",
            "potential.training.epochs=1", "potential.training.dagger_rounds=1",
            "potential.training.dagger_epochs=1", "potential.training.dagger_seeds=[4]",
            "potential.training.holdout=0.5", "perception.mapping.map_size_cells=480",
            "policy.map_input_size=20", "goals.goal_grid_size=4"]
    args = ["train", "--out", str(out), "--workers", "1", "--cache-dir", str(tmp_path / "c"),
            "--no-progress", "--threads", "1"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 0
    driver = str(out / "potential_round0.pt")
    assert calls == [("policy", None, 0)] * 3 + [("potential", driver, 4)] * 3
    metrics = json_.loads((out / "potential_default.metrics.json").read_text())
    net = load_potential(out / "potential_default.pt", grid=4)
    rounds = net.metrics["dagger_rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and rounds[1]["states"] == 18
    own = rounds[1]["driver_on_own_states"]
    assert set(own) == {"network", "ssag_poe", "constant"}
    assert math.isfinite(own["network"]["regret_m"])
    assert metrics["dagger_rounds"] == rounds
    assert (out / ".states-round1.maps.npy").exists()  # round 1's maps, memory-mapped


# ---- every goal's labels (PONI's all-category supervision) --------------------------------------


def test_all_goal_labels_keep_the_own_goal_and_label_the_categories_the_scene_has():
    """Two-room house: with ``policy.pretrain.all_goal_labels`` every state also stores each
    goal category's distances; the episode's own goal's row is exactly ``d_goal``, a category
    the scene lacks is NaN, and a present one's values are the min of its success distance
    around the block's goal cell (never above the distance at the cell itself)."""
    from common.categories import NUM_GOAL_CLASSES
    from common.policy.pretrain_data import collect_episode, data_key, driving_agent
    from common.world.task.geodesic import goal_field
    from tests.test_env import QUIET, make

    over = [*QUIET, "env.task.max_steps=40", "policy.pretrain.state_every=5",
            "policy.pretrain.all_goal_labels=true"]
    cfg = load_config(overrides=over)
    assert data_key(cfg, 0, None) != data_key(load_config(overrides=over[:-1]), 0, None)
    env = make(over)
    states = collect_episode(env, driving_agent(cfg, None), cfg, seed=0, k=0)
    assert states
    scene, a = env.scene, env.env_config
    present = [goal_field(scene, c, a.agent, a.task).success_region.any()
               for c in range(NUM_GOAL_CLASSES)]
    assert any(present) and not all(present)
    ds = DecisionSet.concat(states)
    assert ds.d_goal_all.shape == (ds.size, NUM_GOAL_CLASSES, ds.selectable.shape[1])
    own = ds.d_goal_all[np.arange(ds.size), ds.goal]
    np.testing.assert_array_equal(own, ds.d_goal)
    for c in range(NUM_GOAL_CLASSES):
        d = ds.d_goal_all[:, c].astype(np.float32)
        assert np.isnan(d).all() != present[c]
        if present[c]:
            assert (d[ds.selectable] >= 0).all() and np.isfinite(d[ds.selectable]).any()


def test_decision_sets_keep_join_and_refuse_every_goal_labels(tmp_path):
    from common.categories import NUM_GOAL_CLASSES
    from common.policy.pretrain_data import PretrainDataError

    rows = synthetic_rows(4)
    labelled = [dict(r, d_goal_all=np.full((NUM_GOAL_CLASSES, 16), 3.0)) for r in rows]
    ds = DecisionSet.concat(labelled, meta=meta())
    ds.save(tmp_path / "a.npz")
    back = DecisionSet.load(tmp_path / "a.npz")
    np.testing.assert_array_equal(back.d_goal_all, ds.d_goal_all)
    plain = DecisionSet.concat(synthetic_rows(3), meta=meta())
    assert plain.d_goal_all is None
    plain.save(tmp_path / "b.npz")
    assert DecisionSet.load(tmp_path / "b.npz").d_goal_all is None
    joined = DecisionSet.join([plain, ds])
    assert np.isnan(joined.d_goal_all[:3]).all() and (joined.d_goal_all[3:] == 3.0).all()
    with pytest.raises(PretrainDataError, match="some decision states have it"):
        DecisionSet.concat([labelled[0], rows[1]], meta=meta())
    with pytest.raises(PretrainDataError, match="d_goal_all has shape"):
        DecisionSet.concat([dict(r, d_goal_all=np.zeros((2, 16))) for r in rows], meta=meta())


def test_other_goal_targets_by_hand():
    from common.potential.train import other_goal_targets

    rows = synthetic_rows(1, g=2)
    rows[0]["goal"] = 0
    rows[0]["selectable"] = np.array([True, True, False, False])
    d = np.full((6, 4), np.nan)
    d[0] = [1.0, 1.0, 1.0, 1.0]  # the own goal: block_targets', not these
    d[1] = [1.0, np.inf, 30.0, np.inf]
    rows[0]["d_goal_all"] = d
    ds = DecisionSet.concat(rows, meta=meta(), map_shape=(38, 16, 16), grid=2)
    y, mask = other_goal_targets(ds, 20.0)
    assert not mask[0, 0].any() and not mask[0, 2:].any()
    assert mask[0, 1].tolist() == [True, True, True, False]
    assert y[0, 1].tolist() == [1.0, 20.0, 20.0, 0.0]


def test_other_goal_labels_teach_a_category_no_episode_searched_for():
    """Beacon maps whose episodes all search category 0 while the map also shows an object of
    category 1 elsewhere: with ``other_goals_weight`` the network learns category 1's
    distances (its error falls well below the untrained one's); without it that head gets no
    gradient at all. A weight without the labels is refused, naming the setting."""
    rows = beacon_rows(64, seed=1)
    other = beacon_rows(64, seed=2)
    for row, o in zip(rows, other, strict=True):
        own = row["maps"][SEMANTIC_START + row["goal"]].copy()
        row["maps"][SEMANTIC_START:] = 0
        row["maps"][SEMANTIC_START] = own
        row["maps"][SEMANTIC_START + 1] = o["maps"][SEMANTIC_START + o["goal"]]
        row["goal"] = 0
        row["d_goal_all"] = np.stack([row["d_goal"], o["d_goal"],
                                      *[np.full_like(o["d_goal"], np.nan)] * 4])
    ds = DecisionSet.concat(rows, meta=meta(), map_shape=(38, 20, 20), grid=4)
    base = ["potential.width=16", "potential.dilations=[1,2]", "potential.distance_cap=20",
            "potential.training.batch_size=16", "potential.training.lr=3e-3",
            "potential.training.weight_decay=0", "potential.training.holdout=0.3",
            "perception.mapping.map_size_cells=480"]
    truth = ds.d_goal_all[:, 1].astype(np.float32).reshape(-1, 4, 4)
    maps = torch.from_numpy(np.ascontiguousarray(ds.maps[:, :NUM_CHANNELS]))

    def trained(weight: float, epochs: int) -> tuple[GoalDistanceNet, float, float]:
        cfg = load_config(overrides=[*base, f"potential.training.epochs={epochs}",
                                     f"potential.training.other_goals_weight={weight}"])
        torch.manual_seed(0)
        net = GoalDistanceNet(cfg.potential, 20, 4)
        with torch.no_grad():
            before = float(np.abs(net(maps)[:, 1].numpy() - truth).mean())
        fit(net, ds, cfg, progress=False)
        with torch.no_grad():
            return net, before, float(np.abs(net(maps)[:, 1].numpy() - truth).mean())

    torch.manual_seed(0)
    head = GoalDistanceNet(load_config(overrides=base).potential, 20, 4).head.weight[1].clone()
    net, _, _ = trained(0.0, 1)
    assert torch.equal(net.head.weight[1], head)
    _, before, after = trained(1.0, 25)
    assert after < 0.5 * before, (before, after)
    cfg = load_config(overrides=[*base, "potential.training.other_goals_weight=1"])
    plain = DecisionSet.concat(beacon_rows(8), meta=meta(), map_shape=(38, 20, 20), grid=4)
    with pytest.raises(ValueError, match="other_goals_weight"):
        fit(GoalDistanceNet(cfg.potential, 20, 4), plain, cfg, progress=False)
