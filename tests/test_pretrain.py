"""The warm start of π_θ: privileged block labels, the decision-set cache, the training loop,
the packaged policies."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from common.config import GoalConfig, load_config
from common.goals.poe import poe_goal
from common.mapping.channels import EXPLORED, OBSTACLE
from common.mapping.frames import MapFrame
from common.policy.actions import block_goal_cell, greedy_block
from common.policy.labels import (
    block_cells,
    block_distances,
    detour_target,
    horizon_target,
    potential_target,
    regret,
)
from common.policy.pretrain_data import DATA_VERSION, DecisionSet, PretrainDataError
from common.world.sim.noise import Pose
from common.world.task.geodesic import GoalField, geodesic_distance

RES = 0.05


# ---- labels -----------------------------------------------------------------------------------


def corridor_field(wall: bool = False) -> GoalField:
    """A 2 m × 3 m open floor (40 × 60 cells of 5 cm), the success region its east column
    (c = 59); with ``wall`` a wall at c = 30 over rows 0..29 (a 0.5 m gap at rows 30..39)."""
    nav = np.ones((40, 60), dtype=bool)
    if wall:
        nav[:30, 30] = False
    success = np.zeros_like(nav)
    success[:, 59] = True
    d = geodesic_distance(nav, success, RES)
    return GoalField("corridor", 0, RES, d, nav, success, d)


def test_block_distances_are_the_true_geodesics_of_the_chosen_cells():
    # the map's start corner (12, 12) m is the world point (0.25, 1.0): map cell (240+dr, 240+dc)
    # is world cell (20+dr, 5+dc)
    frame = MapFrame(Pose(0.25, 1.0, 0.0), 480, RES)
    field = corridor_field()
    agent = (5.5 * RES, 20.5 * RES)  # centre of world cell (20, 5)
    cells = np.array([[240, 250], [230, 240], [-1, -1], [240 + 25, 240]])  # last: off the floor
    d_agent, d_goal = block_distances(cells, frame, field, agent, snap=0.0)
    # flat front: distance to the east column is exact, (59 - c) cells
    assert d_goal[0] == pytest.approx((59 - 15) * RES, abs=1e-4)
    assert d_goal[1] == pytest.approx((59 - 5) * RES, abs=1e-4)
    # point source: within a third of a cell of the straight line
    assert d_agent[0] == pytest.approx(10 * RES, abs=0.34 * RES)
    assert d_agent[1] == pytest.approx(10 * RES, abs=0.34 * RES)
    assert math.isinf(d_agent[2]) and math.isinf(d_goal[2])
    assert math.isinf(d_agent[3]) and math.isinf(d_goal[3])


def test_block_distances_go_round_walls_and_snap_onto_navigable_cells():
    frame = MapFrame(Pose(0.25, 1.0, 0.0), 480, RES)
    field = corridor_field(wall=True)
    agent = (5.5 * RES, 5.5 * RES)  # world cell (5, 5), north of the wall's west side
    # world cell (5, 40): behind the wall; on the wall itself (5, 30)
    cells = np.array([[240 - 15, 240 + 35], [240 - 15, 240 + 25]])
    d_agent, _ = block_distances(cells, frame, field, agent, snap=0.0)
    # round the wall's end at (30, 30): two straight legs from (5, 5) and to (5, 40)
    around = (math.hypot(25, 25) + math.hypot(25, 10)) * RES
    assert d_agent[0] >= around - 0.5 * RES
    assert d_agent[0] <= around + 3 * RES
    assert math.isinf(d_agent[1])  # a wall cell, no snapping
    snapped, _ = block_distances(cells, frame, field, agent, snap=0.1)
    assert math.isfinite(snapped[1])  # its west neighbour (5, 29), 1 cell away, is on the floor
    assert snapped[1] <= 24 * RES + 0.5 * RES


def test_targets_and_regret_by_hand():
    d_agent = np.array([1.0, 2.0, 0.5, np.inf], np.float32)
    d_goal = np.array([1.0, 1.0, 4.0, 0.0], np.float32)
    q = detour_target(d_agent, d_goal, tau=1.0)  # costs 2, 3, 4.5, inf
    z = 1 + math.exp(-1) + math.exp(-2.5)
    assert q == pytest.approx([1 / z, math.exp(-1) / z, math.exp(-2.5) / z, 0.0], rel=1e-5)
    p = potential_target(d_agent, np.array([0.0, 5.0, 12.0, 0.0]), horizon=10.0, tau=0.1)
    # potentials 1, 0.5, 0 on the finite blocks: q ∝ e^10, e^5, e^0
    z = math.exp(10) + math.exp(5) + 1
    assert p == pytest.approx([math.exp(10) / z, math.exp(5) / z, 1 / z, 0.0], rel=1e-5)
    # horizon L = 1.5 m: D = d_goal + max(d_agent - L, 0) = 1, 1.5, 4, inf
    h = horizon_target(d_agent, d_goal, horizon=1.5, tau=1.0)
    z = 1 + math.exp(-0.5) + math.exp(-3)
    assert h == pytest.approx([1 / z, math.exp(-0.5) / z, math.exp(-3) / z, 0.0], rel=1e-5)
    assert regret(1, d_agent, d_goal, horizon=1.5) == pytest.approx(0.5)
    assert regret(1, d_agent, d_goal) == pytest.approx(1.0)
    assert regret(0, d_agent, d_goal) == 0.0
    assert math.isinf(regret(3, d_agent, d_goal))
    assert detour_target(np.full(2, np.inf), np.zeros(2), 1.0) is None
    with pytest.raises(ValueError, match="tau"):
        detour_target(d_agent, d_goal, tau=0.0)


def partial_map(size: int = 48) -> np.ndarray:
    """A map with an explored room (rows 8..30, cols 6..40), walls round part of it and an
    obstacle block: frontier on the open sides."""
    grid = np.zeros((19, size, size), np.float32)
    grid[EXPLORED, 8:31, 6:41] = 1.0
    grid[OBSTACLE, 8, 6:41] = 1.0
    grid[OBSTACLE, 8:31, 6] = 1.0
    grid[OBSTACLE, 15:20, 20:26] = 1.0
    grid[EXPLORED, 8, 6:41] = 1.0
    return grid


def test_block_cells_match_the_agent_rule_for_every_block():
    grid = partial_map()
    cfg = GoalConfig(goal_grid_size=6)
    agent = (12.5 * RES, 24.5 * RES)
    labels = np.zeros(grid.shape[1:], np.int32)
    sel = poe_goal(grid, labels, np.zeros((0, 7)), np.full((15, 7), 0.5), 0, agent, RES, cfg)
    cells = block_cells(grid, sel, agent, RES, cfg)
    assert (cells[:, 0] >= 0).sum() == int(sel.selectable.sum()) > 4
    for b in range(36):
        want, _ = block_goal_cell(grid, sel, b, agent, RES, cfg)
        assert (tuple(cells[b]) if cells[b, 0] >= 0 else None) == want


def test_greedy_ties_go_to_the_block_nearest_the_agent():
    edges = np.array([0, 10, 20, 30])
    p = np.array([0.2, 0.0, 0.2, 0.0, 0.1, 0.0, 0.2, 0.1, 0.2])
    assert greedy_block(p, edges, (29, 1)) == 6  # block (2, 0)
    assert greedy_block(p, edges, (0, 29)) == 2
    assert greedy_block(p, edges, (15, 15)) == 8  # centre (24.5, 24.5) is 9.5 cells away
    assert greedy_block(np.full(9, 1 / 9), edges, (14, 14)) == 4  # the agent's own block


# ---- decision sets ----------------------------------------------------------------------------


def synthetic_rows(n: int, g: int = 4, k: int = 16, channels: int = 38, seed: int = 0,
                   episodes: int = 2) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        nodes = int(rng.integers(0, 4))
        edges = np.array([[0, 1], [1, 0]]).T if nodes >= 2 else np.zeros((2, 0), np.int64)
        rows.append({
            "maps": (rng.random((channels, k, k)) < 0.1).astype(np.uint8) * 255,
            "goal": int(rng.integers(6)), "pose": rng.random(4).astype(np.float32),
            "cell": (int(rng.integers(480)), int(rng.integers(480))),
            "selectable": rng.random(g * g) < 0.7,
            "log_w": -rng.random(g * g) * 5, "d_agent": rng.random(g * g) * 5,
            "d_goal": rng.random(g * g) * 8, "episode": i % episodes, "step": 25 * i,
            "scene": f"scene{i % episodes}", "decision": i % 3 != 1,
            "x": rng.random((nodes, 31)),
            "edge_index": edges, "edge_attr": rng.random((edges.shape[1], 8)),
        })
    return rows


def meta(**kw) -> str:
    return json.dumps({"version": DATA_VERSION, "grid": 4, **kw})


def test_decision_set_round_trip_and_refusals(tmp_path):
    ds = DecisionSet.concat(synthetic_rows(5), meta=meta())
    path = tmp_path / "set.npz"
    ds.save(path)
    back = DecisionSet.load(path, grid_size=4, map_shape=(38, 16, 16))
    for name in ("maps", "goal", "selectable", "log_w", "d_agent", "x", "edge_index",
                 "node_ptr", "scene"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
    assert [s.tolist() for s in back.sequences()] == [[0, 2, 4], [1, 3]]
    with pytest.raises(PretrainDataError, match=f"{path}.*goal grid 4, expected 6"):
        DecisionSet.load(path, grid_size=6)
    with pytest.raises(PretrainDataError, match=f"{path}.*maps"):
        DecisionSet.load(path, map_shape=(19, 16, 16))
    old = tmp_path / "old.npz"
    DecisionSet.concat(synthetic_rows(2), meta=json.dumps({"version": DATA_VERSION + 1})
                       ).save(old)
    with pytest.raises(PretrainDataError, match=f"{old}.*another code version"):
        DecisionSet.load(old)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(PretrainDataError, match=f"{cut}.*truncated"):
        DecisionSet.load(cut)
    joined = DecisionSet.join([ds, back])
    assert joined.size == 10 and joined.graph(7)["x"].shape == ds.graph(2)["x"].shape
    np.testing.assert_array_equal(joined.graph(9)["edge_index"], ds.graph(4)["edge_index"])


def test_join_with_maps_on_disk_equals_the_join_in_memory(tmp_path):
    """``maps_file``: the joined maps are the same bytes, memory-mapped read-only from that
    file, the other arrays as in memory; a second join replaces the file; maps of another
    shape are refused."""
    a = DecisionSet.concat(synthetic_rows(3, seed=1), meta=meta())
    b = DecisionSet.concat(synthetic_rows(4, seed=2), meta=meta())
    path = tmp_path / "m" / "maps.npy"
    mem = DecisionSet.join([a, b], meta=meta())
    disk = DecisionSet.join([a, b], meta=meta(), maps_file=path)
    assert isinstance(disk.maps, np.memmap) and not disk.maps.flags.writeable
    np.testing.assert_array_equal(disk.maps, mem.maps)
    for name in ("goal", "d_goal", "x", "edge_index", "node_ptr", "scene"):
        np.testing.assert_array_equal(getattr(disk, name), getattr(mem, name))
    again = DecisionSet.join([b, a], meta=meta(), maps_file=path)
    np.testing.assert_array_equal(again.maps, DecisionSet.join([b, a]).maps)
    assert not list(path.parent.glob("*.tmp"))
    small = DecisionSet.concat(synthetic_rows(2, k=8), meta=meta())
    with pytest.raises(PretrainDataError, match="one shape"):
        DecisionSet.join([a, small], maps_file=tmp_path / "bad.npy")


def test_cached_decision_set_resumes_and_regenerates_bad_chunks(tmp_path, monkeypatch):
    from common.policy import pretrain_data

    calls: list[int] = []

    def fake_episode(env, agent, config, seed, k):
        calls.append(k)
        rows = synthetic_rows(2, g=24, k=120, seed=k, episodes=1)
        for r in rows:
            r["episode"] = k
        return rows

    monkeypatch.setattr(pretrain_data, "collect_episode", fake_episode)
    monkeypatch.setattr(pretrain_data, "_make_runner",
                        lambda config, weights, driver="policy": {"config": config, "env": None,
                                                 "agent": type("A", (), {"seed": 0})()})
    cfg = load_config(overrides=["policy.pretrain.chunk_episodes=2"])
    ds = pretrain_data.cached_decision_set(cfg, 5, cache_dir=tmp_path, workers=1,
                                           progress=False)
    assert calls == [0, 1, 2, 3, 4] and ds.size == 10
    files = sorted((tmp_path / "policy").glob("*.npz"))
    assert len(files) == 3
    files[1].write_bytes(b"not a zip")  # a damaged chunk (episodes 2-3)
    calls.clear()
    again = pretrain_data.cached_decision_set(cfg, 5, cache_dir=tmp_path, workers=1,
                                              progress=False)
    assert calls == [2, 3]  # only the damaged chunk is collected again
    np.testing.assert_array_equal(again.maps, ds.maps)
    assert sorted(set(again.episode.tolist())) == [0, 1, 2, 3, 4]


def test_round0_of_several_data_seeds_joins_their_own_episodes_apart(tmp_path, monkeypatch):
    """data_seeds=[3, 5]: each seed collects its own episodes 0..n-1 (the collector is called
    with that seed), and the joined set keeps the two seeds' episodes as separate sequences."""
    from common.policy import pretrain_data
    from common.policy.__main__ import _round0

    calls: list[tuple[int, int]] = []

    def fake_episode(env, agent, config, seed, k):
        calls.append((seed, k))
        rows = synthetic_rows(2, g=24, k=120, seed=100 * seed + k, episodes=1)
        for r in rows:
            r["scene"] = f"s{seed}-{k}"
        return rows

    monkeypatch.setattr(pretrain_data, "collect_episode", fake_episode)
    monkeypatch.setattr(pretrain_data, "_make_runner",
                        lambda config, weights, driver="policy": {"config": config, "env": None,
                                                 "agent": type("A", (), {"seed": 0})()})
    over = ["policy.pretrain.chunk_episodes=2", "policy.pretrain.workers=1",
            "policy.pretrain.episodes=3"]
    ds = _round0(load_config(overrides=over + ["policy.pretrain.data_seeds=[3,5]"]), tmp_path,
                 False)
    assert sorted(calls) == [(3, 0), (3, 1), (3, 2), (5, 0), (5, 1), (5, 2)]
    assert ds.size == 12 and sorted(set(ds.episode.tolist())) == [0, 1, 2, 3, 4, 5]
    for seq in ds.sequences():  # a sequence is one episode of one seed
        assert len(seq) == 2 and len({str(ds.scene[i]) for i in seq}) == 1
    alone = _round0(load_config(overrides=over + ["policy.pretrain.seed=5"]), tmp_path, False)
    assert len(calls) == 6  # seed 5 alone is read back from the cache
    np.testing.assert_array_equal(alone.maps, ds.maps[6:])


# ---- training ---------------------------------------------------------------------------------


def tiny_config(**pretrain):
    over = ["goals.goal_grid_size=4", "policy.map_input_size=16", "policy.local_crop=16",
            "policy.cnn_channels=[8,8]", "policy.hidden_size=16", "policy.cnn_features=16"]
    over += [f"policy.pretrain.{k}={v}" for k, v in pretrain.items()]
    return load_config(overrides=over)


def test_pretrain_steps_lower_the_loss_on_a_fixed_batch():
    from common.policy.network import PolicyNetwork
    from common.policy.pretrain import sequence_loss, targets

    torch.manual_seed(0)
    cfg = tiny_config()
    ds = DecisionSet.concat(synthetic_rows(12, episodes=3), meta=meta())
    q, valid = targets(ds, cfg.policy.pretrain)
    assert valid.all() and np.allclose(q.sum(1), 1.0) and not (q[~ds.selectable] > 0).any()
    net = PolicyNetwork(cfg.policy, cfg.reasoning, 4)
    net.eval()
    seqs = ds.sequences()
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    first = float(sequence_loss(net, ds, seqs, q, valid, True, True).detach())
    for _ in range(30):
        loss = sequence_loss(net, ds, seqs, q, valid, True, True)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(sequence_loss(net, ds, seqs, q, valid, True, True).detach()) < 0.8 * first


def test_behaviour_loss_is_the_cross_entropy_of_the_poe_distribution():
    from common.policy.network import PolicyNetwork
    from common.policy.pretrain import log_priors, sequence_logits, sequence_loss, targets

    cfg = tiny_config()
    ds = DecisionSet.concat(synthetic_rows(4, episodes=1), meta=meta())
    q, valid = targets(ds, cfg.policy.pretrain)
    net = PolicyNetwork(cfg.policy, cfg.reasoning, 4).eval()
    seqs = ds.sequences()
    with torch.no_grad():
        logits, flat = sequence_logits(net, ds, seqs)
        for poe in (True, False):
            p = torch.softmax(logits + log_priors(ds, flat, poe), 1).numpy().astype(np.float64)
            want = -np.mean([(q[i] * np.log(np.where(q[i] > 0, p[r], 1.0))).sum()
                             for r, i in enumerate(flat)])
            got = float(sequence_loss(net, ds, seqs, q, valid, True, poe))
            assert got == pytest.approx(want, rel=1e-4)
    # the GRU runs along the episode: a state's logits depend on the states before it
    with torch.no_grad():
        alone, _ = sequence_logits(net, ds, [seqs[0][2:]])
    assert not torch.allclose(alone[0], logits[2])


def test_cross_entropy_and_its_bounds_by_hand():
    """Uniform π_θ without PoE: the cross-entropy is log(#selectable) per state, its lower
    bound the target's own entropy; with a network it is the (unaugmented) training loss."""
    from common.policy.network import PolicyNetwork
    from common.policy.pretrain import cross_entropy, sequence_loss, targets

    cfg = tiny_config()
    ds = DecisionSet.concat(synthetic_rows(9, episodes=3), meta=meta())
    q, valid = targets(ds, cfg.policy.pretrain)
    seqs = ds.sequences()
    got = cross_entropy(None, ds, seqs, q, valid, use_poe=False)
    idx = np.flatnonzero(valid)
    want_uniform = np.mean([math.log(ds.selectable[i].sum()) for i in idx])
    want_entropy = np.mean([-sum(p * math.log(p) for p in q[i] if p > 0) for i in idx])
    assert got["ce_uniform_selectable_nats"] == pytest.approx(want_uniform, rel=1e-5)
    assert got["ce_nats"] == pytest.approx(want_uniform, rel=1e-5)
    assert got["target_entropy_nats"] == pytest.approx(want_entropy, rel=1e-5)
    assert got["target_entropy_nats"] <= got["ce_uniform_selectable_nats"]
    # the PoE's log weights move the uniform π_θ's distribution away from uniform
    poe = cross_entropy(None, ds, seqs, q, valid, use_poe=True)["ce_nats"]
    assert poe != pytest.approx(want_uniform, rel=1e-3)
    torch.manual_seed(1)
    net = PolicyNetwork(cfg.policy, cfg.reasoning, 4).eval()
    with torch.no_grad():
        loss = float(sequence_loss(net, ds, seqs, q, valid, True, True))
    assert cross_entropy(net, ds, seqs, q, valid, use_poe=True)["ce_nats"] == pytest.approx(
        loss, rel=1e-5)


def test_fit_keeps_the_best_epoch_and_reports_the_uniform_baseline():
    from common.policy.network import PolicyNetwork
    from common.policy.pretrain import fit

    cfg = tiny_config(holdout=0.5, epochs=2, batch_episodes=2)
    ds = DecisionSet.concat(synthetic_rows(16, episodes=4), meta=meta())
    net = PolicyNetwork(cfg.policy, cfg.reasoning, 4)
    hist = fit(net, ds, cfg, progress=False)
    assert len(hist.epochs) == 2 and hist.best_epoch in (0, 1)
    assert {"regret_m", "hit", "off_path", "states", "ce_nats", "target_entropy_nats",
            "ce_uniform_selectable_nats"} <= set(hist.baseline)
    assert all(math.isfinite(r["holdout_ce_nats"]) for r in hist.epochs)
    best = min(r["holdout_regret_m"] for r in hist.epochs)
    assert hist.epochs[hist.best_epoch]["holdout_regret_m"] == best


def test_the_same_pretrain_command_trains_the_same_weights():
    """The warm-start network is initialised from policy.pretrain.seed, not from whatever the
    process's global torch RNG holds (before: two runs of the same command on the same cached
    states gave different weights), so training on the same states is bit-reproducible."""
    from common.policy.__main__ import _network
    from common.policy.pretrain import fit

    cfg = tiny_config(holdout=0.5, epochs=1, batch_episodes=2)
    ds = DecisionSet.concat(synthetic_rows(16, episodes=4), meta=meta())
    runs = []
    for k in range(2):
        torch.rand(3 + k)  # the global RNG has moved differently in each "process"
        net = _network(cfg)
        fit(net, ds, cfg, progress=False)
        runs.append(net.state_dict())
    assert all(torch.equal(runs[0][name], runs[1][name]) for name in runs[0])
    other = _network(tiny_config(seed=1, holdout=0.5, epochs=1, batch_episodes=2))
    assert not torch.equal(other.actor.weight, _network(cfg).actor.weight)


# ---- policy files -----------------------------------------------------------------------------


def test_policy_files_of_another_version_or_grid_are_refused(tmp_path):
    from common.policy.network import PolicyNetwork
    from common.policy.ppo import load_policy, save_policy

    cfg = tiny_config()
    net = PolicyNetwork(cfg.policy, cfg.reasoning, 4)
    path = tmp_path / "p.pt"
    save_policy(path, net, half=True)
    other = PolicyNetwork(cfg.policy, cfg.reasoning, 4)
    load_policy(path, other)
    for k, v in net.state_dict().items():
        assert torch.allclose(other.state_dict()[k], v.half().float())
        assert other.state_dict()[k].dtype == v.dtype
    with pytest.raises(ValueError, match=f"{path}.*16 goal blocks, the model has 9"):
        load_policy(path, PolicyNetwork(cfg.policy, cfg.reasoning, 3))
    payload = torch.load(path, weights_only=True)
    payload["format"] = "ssag.policy/0"
    torch.save(payload, tmp_path / "old.pt")
    with pytest.raises(ValueError, match="old.pt.*another code version"):
        load_policy(tmp_path / "old.pt", other)
    (tmp_path / "cut.pt").write_bytes(path.read_bytes()[:1000])
    with pytest.raises(ValueError, match="cut.pt.*cannot load"):
        load_policy(tmp_path / "cut.pt", other)


@pytest.mark.parametrize("name", ["ssag-ppo", "semexp"])
def test_packaged_policies_load_with_weights_only_and_fit_the_network(name):
    from common.policy.defaults import default_policy
    from common.policy.network import PolicyNetwork
    from common.policy.ppo import POLICY_FORMAT, load_policy

    path = default_policy(name)
    payload = torch.load(path, map_location="cpu", weights_only=True)
    assert payload["format"] == POLICY_FORMAT
    # float16 warm starts ≈ 2.5 MB; the PPO-fine-tuned ssag-ppo is float32 (5.3 MB), so that
    # it plays exactly the episodes it was evaluated on
    assert path.stat().st_size < 6_000_000
    cfg = load_config()
    pol = cfg.policy.model_copy(update={"use_graph_stream": name == "ssag-ppo",
                                        "use_poe": name == "ssag-ppo"})
    net = PolicyNetwork(pol, cfg.reasoning, cfg.goals.goal_grid_size)
    shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert {k: tuple(v.shape) for k, v in payload["model"].items()} == shapes
    load_policy(path, net)
    metrics = json.loads(path.with_suffix(".metrics.json").read_text())
    assert metrics["states"] > 0 and "command" in metrics


def test_learner_starts_from_init_from_and_refuses_wrong_shapes(tmp_path):
    from common.policy.network import PolicyNetwork
    from common.policy.ppo import save_policy
    from services.learner.learner import LearnerCore

    cfg = tiny_config()
    warm = PolicyNetwork(cfg.policy, cfg.reasoning, 4)
    torch.nn.init.constant_(warm.actor.bias, 0.25)
    path = tmp_path / "warm.pt"
    save_policy(path, warm)
    good = cfg.model_copy(update={"ppo": cfg.ppo.model_copy(update={"init_from": str(path)})})
    core = LearnerCore(good, tmp_path / "run")
    assert torch.allclose(core.model.actor.bias, torch.full((16,), 0.25))
    wide = load_config(overrides=["policy.hidden_size=32", f"ppo.init_from={path}"])
    with pytest.raises(ValueError, match=f"policy checkpoint {path}: trained for 16"):
        LearnerCore(wide, tmp_path / "run2")


def test_local_all_refuses_a_wrong_init_from_before_starting_anything(tmp_path, capsys):
    from common.policy.network import PolicyNetwork
    from common.policy.ppo import save_policy
    from deploy.local_all import main

    cfg = tiny_config()
    path = tmp_path / "small.pt"
    save_policy(path, PolicyNetwork(cfg.policy, cfg.reasoning, 4))
    assert main(["--init-from", str(path), "--run-id", "x", "--no-evaluator"]) == 2
    assert f"--init-from: policy checkpoint {path}" in capsys.readouterr().err


def test_dihedral_augmentation_moves_map_pose_and_grid_together():
    from common.policy.square_symmetries import dihedral, dihedral_pose

    k = 8
    agent, ahead = (1, 2), (1, 3)  # facing +x (yaw 0): the cell ahead is one column east
    maps = torch.zeros(1, 2, k, k)
    maps[0, 0][agent] = 1
    maps[0, 1][ahead] = 1
    pose = torch.tensor([[(agent[1] + 0.5) / k, (agent[0] + 0.5) / k, 0.0, 1.0]])
    for code in range(8):
        tf = (bool(code & 1), bool(code & 2), bool(code & 4))
        m = dihedral(maps, tf)
        x, y, s, c = dihedral_pose(pose, tf)[0].tolist()
        rc = tuple(int(v) for v in torch.nonzero(m[0, 0])[0])
        assert rc == (math.floor(y * k), math.floor(x * k))
        a = tuple(int(v) for v in torch.nonzero(m[0, 1])[0])
        assert (a[0] - rc[0], a[1] - rc[1]) == (round(s), round(c))  # heading (sin, cos)


def test_an_extra_state_is_one_gru_step_after_the_decisions_before_it():
    """Sequence [decision, extra, decision]: the extra state's logits are those of a decision
    taken there after the first one; the second decision's are those of the sequence without
    the extra state (an extra never enters the GRU chain)."""
    from dataclasses import replace

    from common.policy.network import PolicyNetwork
    from common.policy.pretrain import sequence_logits

    rows = synthetic_rows(3, episodes=1)
    for r, d in zip(rows, (True, False, True), strict=True):
        r["decision"] = d
    ds = DecisionSet.concat(rows, meta=meta())
    cfg = tiny_config()
    torch.manual_seed(0)
    net = PolicyNetwork(cfg.policy, cfg.reasoning, 4)
    net.eval()  # no dropout: the function that acts
    with torch.no_grad():
        net.actor.weight.normal_()  # non-uniform, so the GRU state shows in the logits
        logits, flat = sequence_logits(net, ds, [np.array([0, 1, 2])])
        as_decision = replace(ds, decision=np.array([True, True, True]))
        a, _ = sequence_logits(net, as_decision, [np.array([0, 1])])
        b, _ = sequence_logits(net, as_decision, [np.array([0, 2])])
    assert flat.tolist() == [0, 1, 2]
    torch.testing.assert_close(logits[1], a[1])
    torch.testing.assert_close(logits[2], b[1])
    torch.testing.assert_close(logits[0], a[0])
    assert not torch.allclose(logits[1], logits[2])


def test_extra_states_leave_the_collecting_agent_unchanged():
    """Two-room house: collecting with extra states every 3 steps keeps exactly the
    decision states of a collection without them, and adds states only while no goal is
    on the map, at multiples of 3 steps, with true distances like the decisions'."""
    from common.agents.policy_agent import PolicyAgent
    from common.policy.pretrain_data import collect_episode, driver_network
    from common.ssag.cooccurrence import load_cooccurrence
    from tests.test_env import QUIET, make

    out = {}
    for every in (0, 3):
        over = [*QUIET, "perception.graph_interval=5", "env.task.max_steps=60",
                f"policy.pretrain.state_every={every}"]
        cfg = load_config(overrides=over)
        agent = PolicyAgent(cfg, load_cooccurrence(), network=driver_network(cfg, None),
                            sample=False)
        out[every] = collect_episode(make(over), agent, cfg, seed=0, k=0)
    plain, extra = out[0], out[3]
    decisions = [r for r in extra if r["decision"]]
    assert len(decisions) == len(plain) >= 2 and all(r["decision"] for r in plain)
    for a, b in zip(plain, decisions, strict=True):
        assert a["step"] == b["step"]
        np.testing.assert_array_equal(a["maps"], b["maps"])
        np.testing.assert_array_equal(a["d_goal"], b["d_goal"])
    extras = [r for r in extra if not r["decision"]]
    assert extras and all(r["step"] % 3 == 0 for r in extras)
    assert all(np.isfinite(r["d_goal"][r["selectable"]]).any() for r in extras)


def test_table2_ablations_collect_with_their_own_room_types_and_reasoner(tmp_path):
    """Table 2's "w/o GAT" warm start is collected by the PoE on the heuristic prior (a driver
    network without graph stream), "w/o Edge Features" by its own reasoner file; both give
    other cache keys, and so does the same reasoner path with other weights."""
    from common.agents.policy_agent import PolicyAgent
    from common.policy.pretrain_data import collect_episode, data_key, driver_network
    from common.reasoning import load_default_reasoner, load_reasoner
    from common.reasoning.checkpoint import save_checkpoint
    from common.ssag.cooccurrence import load_cooccurrence
    from tests.test_env import QUIET, make

    over = [*QUIET, "perception.graph_interval=5", "env.task.max_steps=40"]
    base = load_config(overrides=over)
    prior = load_config(overrides=[*over, "policy.use_graph_stream=false"])
    net = driver_network(prior, None)
    assert net.gat is None
    agent = PolicyAgent(prior, load_cooccurrence(), network=net, sample=False)
    states = collect_episode(make(over), agent, prior, seed=0, k=0)
    assert states and all(np.isfinite(s["log_w"]).any() for s in states)
    graph = agent.perception.graph
    np.testing.assert_array_equal(agent.room_types.probs(graph), graph.prior)

    model = load_default_reasoner()
    path = tmp_path / "gat.pt"
    save_checkpoint(path, model)
    custom = load_config(overrides=[*over, f"reasoning.checkpoint={path}"])
    torch.testing.assert_close(driver_network(custom, None).gat.state_dict(),
                               load_reasoner(str(path)).state_dict())
    k_custom = data_key(custom, 0, None)
    with torch.no_grad():
        next(model.parameters()).add_(1.0)
    save_checkpoint(path, model)
    # the driver's PoE pooling shapes its states too (policy.expert_pooling drives, not goals')
    pooled = load_config(overrides=[*over, "policy.expert_pooling=mean"])
    keys = {data_key(base, 0, None), data_key(prior, 0, None), k_custom,
            data_key(custom, 0, None), data_key(pooled, 0, None)}
    assert len(keys) == 5
    from common.reasoning import CheckpointError

    missing = load_config(overrides=[*over, f"reasoning.checkpoint={tmp_path / 'none.pt'}"])
    with pytest.raises(CheckpointError, match="reasoning.checkpoint .*none.pt"):
        data_key(missing, 0, None)
