"""The §3.4 policy network, Eq. (9-10) reward, GAE rollouts and PPO (§4.2), on CPU-small sizes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st
from torch.distributions import Categorical

from common.categories import NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES, goal_index, room_index
from common.config import (
    ConfigError,
    GoalConfig,
    GraphConfig,
    PolicyConfig,
    PPOConfig,
    ReasoningConfig,
    RewardConfig,
    load_config,
)
from common.goals.poe import poe_goal
from common.mapping.channels import EXPLORED, NUM_CHANNELS, OBSTACLE, SEMANTIC_START
from common.policy.actions import (
    MASKED_LOGIT,
    action_distribution,
    block_goal_cell,
    expert_log_prior,
)
from common.policy.network import PolicyNetwork, count_parameters
from common.policy.observation import PolicyBatch, build_observation, collate, max_pool_map
from common.policy.ppo import (
    PPOTrainer,
    explained_variance,
    load_policy,
    ppo_loss,
    room_type_loss,
    save_policy,
)
from common.policy.reward import (
    DecisionReward,
    PerceptionReward,
    explored_area,
    room_reward,
)
from common.policy.rollout import RolloutBuffer, compute_gae
from common.ssag.room_graph import RoomGraph, build_room_graph

RES = 0.05
S = 32  # map side (cells) of the small test maps
G = 4  # goal grid
UNIFORM_M = np.full((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), 1.0 / NUM_ROOM_CLASSES)
PCFG = PolicyConfig(map_input_size=16, local_crop=16, cnn_channels=(8, 8), hidden_size=32,
                    cnn_features=32, goal_embedding=4, pose_embedding=4)
RCFG = ReasoningConfig(hidden_size=16, heads=2, dropout=0.3)


def grid_with_rooms(n_rooms: int) -> tuple[np.ndarray, np.ndarray]:
    """32×32 explored map; ``n_rooms`` (0..3) vertical strip rooms of 8 columns split by wall
    columns."""
    sem = np.zeros((NUM_CHANNELS, S, S), np.float32)
    sem[EXPLORED, 2:30, 2:30] = 1.0
    lab = np.zeros((S, S), np.int32)
    for k in range(n_rooms):
        lab[4:28, 3 + 9 * k:11 + 9 * k] = k + 1
    sem[OBSTACLE, 2:30, 2:30] = 1.0
    sem[OBSTACLE][lab > 0] = 0.0
    for k in range(n_rooms - 1):  # doors between neighbouring rooms
        sem[OBSTACLE, 14:18, 11 + 9 * k] = 0.0
        lab[14:18, 11 + 9 * k] = k + 1
    return sem, lab


def graph_of(n_rooms: int) -> tuple[np.ndarray, RoomGraph]:
    sem, lab = grid_with_rooms(n_rooms)
    return sem, build_room_graph(sem, lab, UNIFORM_M, GraphConfig(), RES)


GRAPHS = {n: graph_of(n) for n in (0, 1, 3)}


def obs(n_rooms: int, goal: int = 0, pose: tuple[float, float, float] = (0.8, 0.8, 0.0),
        labels: np.ndarray | None = None, config: PolicyConfig = PCFG,
        map_of: int | None = None):
    """Observation of the ``n_rooms`` test map (or of map ``map_of`` with that graph)."""
    sem, graph = GRAPHS[n_rooms]
    if map_of is not None:
        sem = GRAPHS[map_of][0]
    return build_observation(sem, pose, goal, graph, RES, config, labels)


def net(config: PolicyConfig = PCFG, seed: int = 0) -> PolicyNetwork:
    torch.manual_seed(seed)
    return PolicyNetwork(config, RCFG, G).eval()


# ---- observation ------------------------------------------------------------------------


def test_max_pool_by_hand_and_uneven_blocks() -> None:
    a = np.arange(2 * 6 * 6, dtype=np.float32).reshape(2, 6, 6)
    p = max_pool_map(a, 3)
    assert p.shape == (2, 3, 3)
    assert p[0, 0, 0] == a[0, 1, 1] and p[1, 2, 2] == a[1, 5, 5]
    q = max_pool_map(a, 4)  # edges 0, 2, 3, 4, 6 (round half to even)
    assert q.shape == (2, 4, 4) and q[0, 1, 1] == a[0, 2, 2] and q[0, 3, 3] == a[0, 5, 5]
    with pytest.raises(ValueError, match="map_input_size"):
        max_pool_map(a, 7)
    r = np.random.default_rng(0).random((3, 24, 24)).astype(np.float32)
    ref = torch.nn.functional.max_pool2d(torch.from_numpy(r), 4).numpy()
    np.testing.assert_array_equal(max_pool_map(r, 6), ref)


def test_observation_views_pose_and_quantisation() -> None:
    sem = np.zeros((NUM_CHANNELS, S, S), np.float32)
    sem[OBSTACLE, 10, 20] = 1.0  # one obstacle cell (row 10, col 20)
    sem[EXPLORED, 0, 0] = 0.5
    _, graph = GRAPHS[0]
    x, y = (20 + 0.5) * RES, (10 + 0.5) * RES  # the agent on that cell
    o = build_observation(sem, (x, y, math.pi / 2), 3, graph, RES, PCFG)
    assert o.maps.dtype == np.uint8 and o.maps.shape == (2 * NUM_CHANNELS, 16, 16)
    assert o.maps[OBSTACLE, 5, 10] == 255 and o.maps[OBSTACLE].sum() == 255  # global 2×2
    assert o.maps[EXPLORED, 0, 0] == 128  # round(0.5 · 255)
    # local view: 16-cell window centred on the agent (index 8) pooled 1:1
    local = o.maps[NUM_CHANNELS + OBSTACLE]
    assert local[8, 8] == 255 and local.sum() == 255
    np.testing.assert_allclose(o.pose, [x / (S * RES), y / (S * RES), 1.0, 0.0], atol=1e-6)
    assert o.goal == 3 and o.graph.y.shape == (0,)
    with pytest.raises(ValueError, match="goal"):
        build_observation(sem, (x, y, 0.0), 6, graph, RES, PCFG)
    with pytest.raises(ValueError, match="room_labels"):
        build_observation(sem, (x, y, 0.0), 0, graph, RES, PCFG, np.zeros(2))


# ---- network ----------------------------------------------------------------------------


def test_batched_variable_graphs_incl_empty() -> None:
    model = net()
    batch = collate([obs(0), obs(3), obs(1), obs(0)])
    assert batch.graph.num_graphs == 4 and batch.graph.x.shape == (4, 31)
    out = model(batch, model.initial_hidden(4), torch.ones(4))
    assert out.logits.shape == (4, G * G) and out.value.shape == (4,)
    assert out.hidden.shape == (4, 32) and out.room_logits.shape == (4, NUM_ROOM_CLASSES)
    assert torch.isfinite(out.logits).all() and torch.isfinite(out.value).all()
    pi = model.goal_grid(out.logits)
    assert pi.shape == (4, G, G) and (pi >= 0).all()
    torch.testing.assert_close(pi.sum(dim=(1, 2)), torch.ones(4))
    # only empty graphs
    out0 = model(collate([obs(0), obs(0)]), model.initial_hidden(2), torch.ones(2))
    assert out0.room_logits.shape == (0, NUM_ROOM_CLASSES) and torch.isfinite(out0.logits).all()


def test_graph_stream_changes_the_output_and_semexp_has_no_gat() -> None:
    model = net()
    h, s = model.initial_hidden(2), torch.ones(2)
    same_map = collate([obs(0, map_of=3), obs(3)])
    out = model(same_map, h, s)
    assert not torch.allclose(out.logits[0], out.logits[1])  # same map, different graph
    base = net(PCFG.model_copy(update={"use_graph_stream": False}))
    assert base.gat is None
    assert not any(n.startswith("gat.") for n, _ in base.named_parameters())
    assert count_parameters(model) - count_parameters(base) \
        == count_parameters(model.gat) + model.gat.embedding_size * 3 * 32  # GRU input rows
    out_b = base(same_map, h, s)
    assert out_b.room_logits is None
    torch.testing.assert_close(out_b.logits[0], out_b.logits[1])  # graph ignored


def test_gru_carries_state_and_starts_reset_it() -> None:
    model = net()
    a, b, final = obs(1, goal=0), obs(3, goal=4, pose=(1.2, 0.4, 2.0)), obs(1, goal=2)
    zero = torch.zeros(1)
    h0 = model.initial_hidden(1)
    ha = model(collate([a]), h0, torch.ones(1)).hidden
    hb = model(collate([b]), h0, torch.ones(1)).hidden
    out_a = model(collate([final]), ha, zero)
    out_b = model(collate([final]), hb, zero)
    assert not torch.allclose(out_a.logits, out_b.logits)
    assert not torch.allclose(out_a.value, out_b.value)
    # a start flag zeroes the state: both histories give the fresh-episode output
    fresh = model(collate([final]), h0, torch.ones(1))
    torch.testing.assert_close(model(collate([final]), ha, torch.ones(1)).logits, fresh.logits)
    torch.testing.assert_close(model(collate([final]), hb, torch.ones(1)).logits, fresh.logits)


def test_sequence_forward_equals_step_by_step() -> None:
    model = net()
    seq = [[obs(0), obs(3)], [obs(1), obs(0, goal=5)], [obs(3, goal=1), obs(1)]]
    starts = torch.tensor([[1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
    h = torch.randn(2, 32)
    flat = collate([o for row in seq for o in row])
    whole = model.forward_sequence(flat, h, starts)
    logits, hid = [], h
    for t, row in enumerate(seq):
        out = model(collate(row), hid, starts[t])
        logits.append(out.logits)
        hid = out.hidden
    torch.testing.assert_close(whole.logits, torch.cat(logits))
    torch.testing.assert_close(whole.hidden, hid)
    with pytest.raises(ValueError, match="T·B"):
        model.forward_sequence(flat, h, starts[:2])


# ---- PoE action distribution --------------------------------------------------------------


def poe_house() -> tuple[np.ndarray, np.ndarray]:
    """40×40: explored rows 10..28 × cols 5..34, walled top/left; the rest unknown."""
    g = np.zeros((NUM_CHANNELS, 40, 40), np.float32)
    g[EXPLORED, 10:29, 5:35] = 1
    g[OBSTACLE, 10, 5:35] = 1
    g[OBSTACLE, 10:29, 5] = 1
    lab = np.zeros((40, 40), np.int32)
    lab[11:29, 6:20] = 1
    lab[11:29, 20:35] = 2
    return g, lab


def test_poe_prior_reproduces_eq11_and_goal_cell() -> None:
    g, lab = poe_house()
    cfg = GoalConfig(goal_grid_size=4, clearance=RES, frontier_min_length=0.0, eps=0.01)
    table = np.full((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES), 0.1)
    bed, bedroom = goal_index("bed"), room_index("bedroom")
    table[bed, bedroom] = 0.9
    probs = np.zeros((2, NUM_ROOM_CLASSES))
    probs[0, bedroom] = 1.0
    probs[1, room_index("kitchen")] = 1.0
    agent = (10.5 * RES, 20.5 * RES)
    sel = poe_goal(g, lab, probs, table, bed, agent, RES, cfg)
    pol = PolicyConfig(mask_unselectable=False)
    log_w = torch.from_numpy(expert_log_prior(sel, cfg.eps, pol))
    # uniform π_θ: the behaviour distribution is Eq. (11) itself
    dist = action_distribution(torch.zeros(16), log_w)
    np.testing.assert_allclose(dist.probs.numpy(), sel.distribution.ravel(), rtol=1e-5)
    masked = expert_log_prior(sel, cfg.eps, PolicyConfig())
    assert ((masked == MASKED_LOGIT) == ~sel.selectable.ravel()).all()
    no_poe = expert_log_prior(sel, cfg.eps, PolicyConfig(use_poe=False, mask_unselectable=False))
    assert (no_poe == 0).all()
    # the goal cell of the argmax block is poe_goal's
    k = sel.block[0] * 4 + sel.block[1]
    cell, source = block_goal_cell(g, sel, k, agent, RES, cfg)
    assert cell == sel.goal_cell and source == sel.source
    # an unexplored block has no cell
    assert block_goal_cell(g, sel, 15, agent, RES, cfg) == (None, "none")


# ---- reward (Eq. 9-10) ------------------------------------------------------------------


def test_reward_terms_by_hand() -> None:
    cfg = RewardConfig()
    r = DecisionReward(cfg)
    r.reset(distance=5.0, area_m2=2.0)
    t1 = r.step(4.5, 3.0)  # 0.5 m closer, +1 m² explored
    assert t1.distance == pytest.approx(0.05) and t1.coverage == pytest.approx(0.02)
    assert t1.time == pytest.approx(-0.01) and t1.room == 0.0
    t2 = r.step(4.7, 3.0, room_scores=[0.25])  # 0.2 m further away, a first visit
    assert t2.distance == pytest.approx(-0.02) and t2.coverage == 0.0 and t2.room == 0.25
    total = r.take()  # the global step's reward: sum of the two env steps
    assert total.total == pytest.approx(t1.total + t2.total)
    assert total.total == pytest.approx(0.05 + 0.02 - 0.02 + 0.25 - 0.02)
    assert r.take().total == 0.0
    t3 = r.step(math.inf, 3.0)  # unreachable distance: no distance term
    assert t3.distance == 0.0
    no_room = DecisionReward(RewardConfig(use_room_reward=False))
    no_room.reset(1.0, 0.0)
    assert no_room.step(1.0, 0.0, room_scores=[0.4]).room == 0.0


def test_explored_area_and_eq9_room_reward() -> None:
    g = np.zeros((NUM_CHANNELS, S, S), np.float32)
    g[EXPLORED, :10, :20] = 1.0  # 200 cells · 0.0025 m² = 0.5 m²
    g[EXPLORED, 20, 0] = 0.4  # below 0.5: unexplored
    assert explored_area(g, RES) == pytest.approx(0.5)
    m = np.zeros((NUM_OBJECT_CLASSES, NUM_ROOM_CLASSES))
    m[3] = [0.6, 0.1, 0.0, 0.0, 0.2, 0.1, 0.0]  # bed row
    p = np.array([0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    assert room_reward(m, 3, p, RewardConfig()) == pytest.approx(0.5 * (0.3 + 0.1))
    assert room_reward(m, 3, p, RewardConfig(room_semantic=False)) == 0.5
    assert room_reward(m, 3, p, RewardConfig(use_room_reward=False)) == 0.0
    with pytest.raises(ValueError, match="room_probs"):
        room_reward(m, 3, p[:6], RewardConfig())


class _Map:
    def __init__(self, grid: np.ndarray) -> None:
        self.grid = grid


class _Perception:
    """The attributes of SSAGPerception that PerceptionReward reads."""

    def __init__(self, grid: np.ndarray, graph: RoomGraph, cooccurrence: np.ndarray) -> None:
        self.map, self.graph, self.cooccurrence = _Map(grid), graph, cooccurrence
        self.resolution = RES
        self.new_room_visits = 0
        self.room = 0

    def current_room(self) -> int:
        return self.room


def test_first_room_visit_rewarded_once_with_the_prior() -> None:
    sem, graph = GRAPHS[3]
    grid = np.zeros_like(sem)
    m = np.random.default_rng(0).dirichlet(np.ones(NUM_ROOM_CLASSES), NUM_OBJECT_CLASSES)
    p = _Perception(grid, graph, m)
    rew = PerceptionReward(RewardConfig(), p, goal=1)
    rew.reset({"distance_to_success": 3.0})
    grid[EXPLORED, 0, :40 // 2] = 1.0  # 20 new cells = 0.05 m²
    p.room, p.new_room_visits = 2, 1  # the perception marked room 2 visited
    t = rew.step({"distance_to_success": 3.0})
    i = graph.node_of_room(2)
    assert t.room == pytest.approx(0.5 * float(m[1] @ graph.prior[i]))
    assert t.coverage == pytest.approx(0.02 * 0.05)
    t2 = rew.step({"distance_to_success": 3.0})  # still in room 2, no new visit
    assert t2.room == 0.0 and t2.coverage == 0.0
    fused = np.tile(np.eye(NUM_ROOM_CLASSES)[0], (graph.num_nodes, 1))
    p.room, p.new_room_visits = 3, 2
    t3 = rew.step({"distance_to_success": 3.0}, fused=fused)  # p* from the fused output
    assert t3.room == pytest.approx(0.5 * m[1, 0])


# ---- GAE --------------------------------------------------------------------------------


def test_gae_three_steps_by_hand() -> None:
    gamma, lam = 0.9, 0.5
    r = torch.tensor([[1.0], [0.0], [2.0]])
    v = torch.tensor([[0.5], [1.0], [0.2]])
    starts = torch.tensor([[1.0], [0.0], [1.0]])  # step 2 starts a new episode
    adv, ret = compute_gae(r, v, starts, torch.tensor([0.4]), torch.tensor([0.0]), gamma, lam)
    d2 = 2.0 + 0.9 * 0.4 - 0.2  # bootstrapped from V(s_3)
    d1 = 0.0 + 0.0 - 1.0  # s_2 starts a new episode: no bootstrap
    d0 = 1.0 + 0.9 * 1.0 - 0.5
    a2, a1 = d2, d1
    a0 = d0 + 0.9 * 0.5 * a1
    torch.testing.assert_close(adv[:, 0], torch.tensor([a0, a1, a2]))
    torch.testing.assert_close(ret, adv + v)


# ---- PPO --------------------------------------------------------------------------------


def test_clipped_objective_by_hand_and_zero_gradient_outside_clip() -> None:
    cfg = PPOConfig(normalize_advantages=False, clip_value=False, entropy_coef=0.0,
                    value_coef=0.0, aux_coef=0.0)
    old = torch.log(torch.tensor([0.2, 0.2, 0.2, 0.2]))
    ratios = torch.tensor([1.5, 1.1, 0.5, 0.9])
    new = (old + torch.log(ratios)).requires_grad_(True)
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    zeros = torch.zeros(4)
    out = ppo_loss(new, old, adv, zeros, zeros, zeros, zeros, cfg)
    # A>0: −A·min(ρ, 1.2); A<0: −A·max(ρ, 0.8)
    expect = -(1.2 + 1.1) / 4 + (0.8 + 0.9) / 4
    assert float(out["policy"].detach()) == pytest.approx(expect, abs=1e-6)
    out["loss"].backward()
    g = new.grad
    assert g[0] == 0.0 and g[2] == 0.0  # ratio outside the clip in the advantage's direction
    assert g[1] == pytest.approx(-1.1 / 4) and g[3] == pytest.approx(0.9 / 4)
    assert float(out["clipfrac"]) == 0.5


def test_value_loss_clipping_by_hand() -> None:
    cfg = PPOConfig(clip_coef=0.2)
    z = torch.zeros(1)
    out = ppo_loss(z, z, z, torch.tensor([1.0]), torch.tensor([0.0]), torch.tensor([2.0]), z,
                   cfg)
    # unclipped (1−2)² = 1; clipped (0.2−2)² = 3.24; ½ max = 1.62
    assert float(out["value"]) == pytest.approx(1.62)


def test_aux_loss_ignores_unlabelled_nodes() -> None:
    torch.manual_seed(0)
    logits = torch.randn(5, NUM_ROOM_CLASSES)
    labels = torch.tensor([2, -1, 0, -1, 6])
    keep = labels >= 0
    ref = torch.nn.functional.cross_entropy(logits[keep], labels[keep])
    torch.testing.assert_close(room_type_loss(logits, labels), ref)
    changed = logits.clone()
    changed[1] += 10.0 * torch.randn(NUM_ROOM_CLASSES)
    torch.testing.assert_close(room_type_loss(changed, labels), ref)
    assert float(room_type_loss(logits, torch.full((5,), -1))) == 0.0
    assert float(room_type_loss(None, labels)) == 0.0


def synthetic_buffer(model: PolicyNetwork, good: int) -> RolloutBuffer:
    """3 steps × 4 envs, one episode each; reward +1 for action ``good``, −1 for others."""
    rng = torch.Generator().manual_seed(1)
    t_len, b = 3, 4
    buf = RolloutBuffer(t_len, b, G * G, model.hidden_size)
    buf.reset(model.initial_hidden(b))
    h = model.initial_hidden(b)
    labels = np.array([0, -1, 4])  # room labels of the 3-room graph (aux loss)
    for t in range(t_len):
        row = [obs(3 if e % 2 else 0, goal=e % 6, pose=(0.2 + 0.3 * e, 0.5 + 0.1 * t, t),
                   labels=labels if e % 2 else None) for e in range(b)]
        starts = torch.full((b,), 1.0 if t == 0 else 0.0)
        with torch.no_grad():
            out = model(collate(row), h, starts)
        h = out.hidden
        dist = action_distribution(out.logits)
        action = torch.where(torch.rand(b, generator=rng) < 0.5, torch.full((b,), good),
                             torch.randint(0, G * G, (b,), generator=rng))
        reward = torch.where(action == good, 1.0, -1.0)
        buf.add(row, starts, action, dist.log_prob(action), out.value, reward)
    buf.finish(torch.zeros(b), torch.ones(b), 0.99, 0.95)
    return buf


def test_ppo_update_moves_policy_toward_positive_advantage() -> None:
    model = net()
    good = 5
    buf = synthetic_buffer(model, good)
    mb = buf.minibatch(range(4))

    def prob_good() -> float:
        with torch.no_grad():
            out = model.forward_sequence(mb.obs, mb.hidden0, mb.starts)
        return float(torch.softmax(out.logits, -1)[:, good].mean())

    def losses() -> tuple[float, float]:
        with torch.no_grad():
            out = model.forward_sequence(mb.obs, mb.hidden0, mb.starts)
            d = action_distribution(out.logits, mb.log_priors)
            s = ppo_loss(d.log_prob(mb.actions), mb.logprobs, mb.advantages, out.value,
                         mb.values, mb.returns, d.entropy(), cfg)
        return float(s["policy"]), float(s["aux"])

    cfg = PPOConfig(lr=1e-3, num_minibatches=2, aux_coef=1.0)
    p0 = prob_good()
    pg0, _ = losses()
    assert pg0 == pytest.approx(0.0, abs=1e-6)  # ρ = 1: −mean of normalised advantages
    with torch.no_grad():
        before = model.forward_sequence(mb.obs, mb.hidden0, mb.starts)
    aux_before = float(room_type_loss(before.room_logits, mb.obs.graph.y))
    trainer = PPOTrainer(model, cfg, seed=0)
    stats = trainer.update(buf)
    for key in ("loss", "policy", "value", "entropy", "aux", "approx_kl", "clipfrac",
                "explained_variance", "grad_norm"):
        assert key in stats and math.isfinite(stats[key]), key
    assert prob_good() > p0 * 1.02  # the clip bounds one update's move (ρ ≤ 1.2)
    pg1, aux1 = losses()
    assert pg1 < pg0 and aux1 < aux_before
    assert trainer.updates == 1 and stats["epochs"] == 4


def test_channels_last_is_only_a_layout() -> None:
    """NHWC convolutions (the learner's CPU layout) give the plain network's outputs and,
    after one PPO update from the same weights and minibatch order, its weights (float
    rounding apart); the state dict keeps its names, shapes and values."""
    plain, fast = net(), net().to_channels_last()
    conv = next(m for m in fast.cnn.trunk if isinstance(m, torch.nn.Conv2d))
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    assert not conv.weight.is_contiguous()
    a, b = plain.state_dict(), fast.state_dict()
    assert list(a) == list(b)
    for k in a:
        assert a[k].shape == b[k].shape and torch.equal(a[k], b[k]), k
    batch = collate([obs(3), obs(0, goal=2), obs(1, pose=(1.2, 0.4, 1.0))])
    h = plain.initial_hidden(3)
    starts = torch.ones(3)
    with torch.no_grad():
        pa, fa = plain(batch, h, starts), fast(batch, h, starts)
    torch.testing.assert_close(pa.logits, fa.logits, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(pa.value, fa.value, rtol=1e-5, atol=1e-6)
    cfg = PPOConfig(lr=1e-3, num_minibatches=2)
    for model in (plain, fast):
        PPOTrainer(model, cfg, seed=0).update(synthetic_buffer(model, good=5))
    a, b, start = plain.state_dict(), fast.state_dict(), net().state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-6)
    assert any(not torch.equal(a[k], start[k]) for k in a)  # the update moved the weights


def test_minibatches_keep_whole_sequences() -> None:
    model = net()
    buf = synthetic_buffer(model, 0)
    seen = []
    for mb in buf.minibatches(2, torch.Generator().manual_seed(0)):
        assert mb.starts.shape == (3, 2) and mb.actions.shape == (6,)
        assert mb.hidden0.shape == (2, 32) and mb.obs.size == 6
        seen.append(mb)
    # both minibatches together hold every (step, env) action once
    both = torch.cat([m.actions for m in seen]).sort().values
    torch.testing.assert_close(both, buf.actions.flatten().sort().values)
    with pytest.raises(ValueError, match="divide"):
        next(buf.minibatches(3))


def test_explained_variance() -> None:
    r = torch.tensor([1.0, 2.0, 3.0])
    assert explained_variance(r, r) == 1.0
    assert explained_variance(r + 5.0, r) == 1.0  # a constant offset is explained
    assert explained_variance(torch.zeros(3), r) == 0.0
    # Var(R − V) = Var([0, 0, 3]) = 2, Var(R) = 2/3
    assert explained_variance(torch.tensor([1.0, 2.0, 0.0]), r) == pytest.approx(1 - 3.0)
    assert math.isnan(explained_variance(r, torch.ones(3)))


def test_state_dict_round_trip_weights_only(tmp_path) -> None:
    model = net(seed=0)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    batch = collate([obs(3), obs(0)])
    loss = model(batch, model.initial_hidden(2), torch.ones(2)).value.sum()
    loss.backward()
    opt.step()
    path = tmp_path / "policy.pt"
    save_policy(path, model, opt, {"updates": 7, "env_steps": 1234}, expert_pooling="mean")
    raw = torch.load(path, weights_only=True)
    assert set(raw) == {"format", "model", "optimizer", "counters", "expert_pooling"}
    assert raw["expert_pooling"] == "mean"
    with pytest.raises(ValueError, match="pooled by 'mean'.*pools by 'max'"):
        load_policy(path, net(seed=1), expert_pooling="max")
    load_policy(path, net(seed=1), expert_pooling="mean")
    other = net(seed=1)
    opt2 = torch.optim.Adam(other.parameters(), lr=1e-3)
    counters = load_policy(path, other, opt2)
    assert counters == {"updates": 7, "env_steps": 1234}
    h, s = model.initial_hidden(2), torch.ones(2)
    torch.testing.assert_close(other(batch, h, s).logits, model(batch, h, s).logits)
    assert opt2.state_dict()["state"].keys() == opt.state_dict()["state"].keys()
    with pytest.raises(ValueError, match="do not fit"):
        load_policy(path, net(PCFG.model_copy(update={"use_graph_stream": False})))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="bad.pt"):
        load_policy(tmp_path / "bad.pt", other)


def test_sampling_respects_the_mask() -> None:
    logits = torch.zeros(2, 4)
    log_prior = torch.tensor([[0.0, MASKED_LOGIT, 0.0, MASKED_LOGIT]] * 2)
    d = action_distribution(logits, log_prior)
    draws = d.sample((200,))
    assert set(draws.flatten().tolist()) <= {0, 2}
    assert torch.isfinite(d.entropy()).all()
    torch.testing.assert_close(d.entropy(), Categorical(probs=torch.tensor([0.5, 0.5])).entropy()
                               .expand(2))


def test_config_sections_validate_with_field_names() -> None:
    cfg = load_config()
    assert cfg.ppo.lr == 2.5e-5 and cfg.ppo.gamma == 0.99 and cfg.ppo.epochs == 4
    assert cfg.ppo.clip_coef == 0.2 and cfg.ppo.entropy_coef == 1e-4
    assert cfg.policy.hidden_size == 256
    assert (cfg.reward.distance_coef, cfg.reward.coverage_coef, cfg.reward.room_coef,
            cfg.reward.time_penalty) == (0.1, 0.02, 0.5, 0.01)
    with pytest.raises(ConfigError, match="ppo.gamma"):
        load_config(overrides=["ppo.gamma=1.5"])
    with pytest.raises(ConfigError, match="policy: .*local_crop"):
        load_config(overrides=["policy.local_crop=60"])
    with pytest.raises(ConfigError, match="reward.room_coef"):
        load_config(overrides=["reward.room_coef=-1"])


def test_map_encoder_pools_the_uint8_codes_to_the_same_numbers():
    """MapEncoder max-pools the uint8 maps before scaling them by 1/255 (cheaper): max commutes
    with an increasing map, so the features equal those of the plain trunk on x / 255."""
    from common.config import PolicyConfig
    from common.policy.network import MapEncoder

    cfg = PolicyConfig()
    torch.manual_seed(0)
    enc = MapEncoder(7, 48, cfg.cnn_channels, 16)
    x = torch.randint(0, 256, (3, 7, 48, 48), dtype=torch.uint8)
    assert torch.equal(enc(x), enc.fc(enc.trunk(x.float() / 255.0)))
    assert torch.equal(enc(x.float()), enc(x))


@settings(max_examples=40, deadline=None)
@given(k=st.integers(1, 6), h=st.integers(1, 23), w=st.integers(1, 23), seed=st.integers(0, 99),
       dtype=st.sampled_from([torch.uint8, torch.float32]))
def test_block_max_is_max_pool(k, h, w, seed, dtype):
    """block_max (strided maxima) equals torch's max_pool2d with stride k, trailing partial
    blocks dropped, on uint8 codes and on floats, for every block and map size."""
    from common.policy.network import block_max

    g = torch.Generator().manual_seed(seed)
    x = torch.randint(0, 256, (2, 3, h, w), generator=g).to(dtype)
    if h < k or w < k:
        assert block_max(x, k).numel() == 0
        return
    assert torch.equal(block_max(x, k), F.max_pool2d(x.float(), k).to(dtype))


def test_block_head_view_pooled_as_codes_equals_adaptive_pooling_of_the_scaled_map():
    """The block head pools the uint8 codes onto the G×G grid when G divides the map side: the
    same view (hence logits) as adaptive max-pooling the map scaled to [0, 1]."""
    model = net()
    base = collate([obs(0), obs(3), obs(1)])
    codes = torch.randint(0, 256, tuple(base.maps.shape), dtype=torch.uint8,
                          generator=torch.Generator().manual_seed(0))
    batch = PolicyBatch(codes, base.goal, base.pose, base.graph)
    assert PCFG.map_input_size % G == 0
    view = F.adaptive_max_pool2d(codes[:, :NUM_CHANNELS].float() / 255.0, G)
    parts = [view, view[torch.arange(3), SEMANTIC_START + batch.goal].unsqueeze(1),
             model.block_distance(batch.pose).unsqueeze(1)]
    want = model.block_head(torch.cat(parts, dim=1)).reshape(-1, G * G)
    assert torch.equal(model.block_logits(batch), want)


def test_critic_warmup_moves_only_the_critic_then_the_actor_learns() -> None:
    model = net()
    buf = synthetic_buffer(model, 5)
    cfg = PPOConfig(lr=1e-3, num_minibatches=2, critic_warmup_updates=1)
    trainer = PPOTrainer(model, cfg, seed=0)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    stats = trainer.update(buf)
    assert stats["warmup"] == 1.0
    after = model.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved and all(k.startswith("critic.") for k in moved), moved
    mid = {k: v.clone() for k, v in after.items()}
    stats = trainer.update(buf)
    assert stats["warmup"] == 0.0
    assert not torch.equal(mid["actor.weight"], model.state_dict()["actor.weight"])


def test_learning_rate_is_constant_by_default_and_annealed_linearly_to_zero() -> None:
    """§4.2's constant rate; with anneal_updates N, update u (0-based) steps at lr·(1 − u/N)
    (cleanrl's anneal_lr), 0 from the N-th on, and the rate is the one Adam used."""
    model = net()
    buf = synthetic_buffer(model, 5)
    constant = PPOTrainer(model, PPOConfig(lr=1e-3, num_minibatches=2), seed=0)
    assert [constant.update(buf)["lr"] for _ in range(2)] == [1e-3, 1e-3]
    trainer = PPOTrainer(net(), PPOConfig(lr=1e-3, num_minibatches=2, anneal_updates=4), seed=0)
    seen = []
    for _ in range(6):
        seen.append(trainer.update(buf)["lr"])
        assert trainer.optimizer.param_groups[0]["lr"] == seen[-1]
    assert seen == pytest.approx([1e-3, 7.5e-4, 5e-4, 2.5e-4, 0.0, 0.0])
    trainer.updates = 2  # a resumed run goes on from its counter
    assert trainer.learning_rate() == pytest.approx(5e-4)
    frozen = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.updates = 4
    trainer.update(buf)  # lr 0: Adam moves nothing
    assert all(torch.equal(frozen[k], v) for k, v in trainer.model.state_dict().items())


def test_anneal_updates_must_not_be_negative() -> None:
    with pytest.raises(ValueError, match="anneal_updates"):
        PPOConfig(anneal_updates=-1)
