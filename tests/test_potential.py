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
