"""Room-type reasoning (§3.2.4): the GATv2 of Eq. (7), the fusion of Eq. (8), label transfer,
graph sets, training and checkpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from common.categories import ROOM_CLASSES, goal_index, room_index
from common.config import ConfigError, ReasoningConfig, load_config
from common.mapping.channels import EXPLORED
from common.mapping.frames import map_from_world
from common.reasoning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from common.reasoning.dataset import DatasetError, GraphSet
from common.reasoning.labels import node_truth
from common.reasoning.model import GATLayer, RoomTypeGAT, fuse
from common.reasoning.train import predict, train_model
from common.ssag.edge_features import EDGE_DIM
from common.ssag.node_features import NODE_DIM, PRIOR
from common.ssag.room_graph import build_room_graph
from common.world.sim.noise import Pose
from tests.scenes import two_room_house

SMALL = ReasoningConfig(hidden_size=16, heads=2, dropout=0.0)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny graphs: one intra-op thread is fastest, and the machine's cores are shared."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def random_graph(n: int, e: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, NODE_DIM, generator=g)
    if n and e:
        ei = torch.randint(0, n, (2, e), generator=g)
    else:
        ei = torch.zeros(2, 0, dtype=torch.long)
    ea = torch.rand(ei.shape[1], EDGE_DIM, generator=g)
    return x, ei, ea


# ---- model ----------------------------------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(n=st.integers(0, 12), e=st.integers(0, 30), layers=st.integers(1, 3))
def test_output_shapes_on_random_graphs(n, e, layers):
    model = RoomTypeGAT(SMALL.model_copy(update={"num_layers": layers})).eval()
    x, ei, ea = random_graph(n, e)
    out = model(x, ei, ea)
    assert out.embeddings.shape == (n, 16)
    assert out.logits.shape == (n, len(ROOM_CLASSES))
    assert torch.allclose(out.probs.sum(1), torch.ones(n), atol=1e-5)
    pooled = model.graph_embedding(out.embeddings)
    assert pooled.shape == (1, model.embedding_size) == (1, 32)
    assert torch.isfinite(pooled).all()


def test_layer_is_residual_plus_layernorm_of_eq7():
    layer = GATLayer(16, 2, EDGE_DIM, dropout=0.0, self_loops=False).eval()
    x, ei, ea = random_graph(6, 14, seed=1)
    h = torch.randn(6, 16)
    with torch.no_grad():
        for p in layer.conv.parameters():
            p.zero_()
    # zero message: h^(l+1) = LN(h^(l) + 0), and LN here is a plain LayerNorm of the input
    expect = torch.nn.functional.layer_norm(h, (16,))
    assert torch.allclose(layer(h, ei, ea), expect, atol=1e-5)
    # a non-zero message is added before the norm: LN(h + m) with m = conv(h)
    torch.manual_seed(0)
    layer2 = GATLayer(16, 2, EDGE_DIM, dropout=0.0, self_loops=False).eval()
    m = layer2.conv(h, ei, ea)
    assert torch.allclose(layer2(h, ei, ea), layer2.norm(h + m), atol=1e-5)


def test_isolated_node_gets_only_the_bias_without_self_loops():
    layer = GATLayer(8, 2, EDGE_DIM, dropout=0.0, self_loops=False).eval()
    h = torch.randn(3, 8)
    ei = torch.tensor([[0], [1]])  # 0 -> 1; node 2 isolated, node 0 receives nothing
    out = layer(h, ei, torch.rand(1, EDGE_DIM))
    bias = layer.conv.bias
    assert torch.allclose(out[2], layer.norm(h[2] + bias), atol=1e-5)
    assert torch.allclose(out[0], layer.norm(h[0] + bias), atol=1e-5)
    assert not torch.allclose(out[1], layer.norm(h[1] + bias), atol=1e-4)


def test_edge_features_change_the_output():
    torch.manual_seed(0)
    model = RoomTypeGAT(SMALL).eval()
    x, ei, ea = random_graph(5, 12, seed=2)
    a = model(x, ei, ea).logits
    b = model(x, ei, ea + 1.0).logits
    assert not torch.allclose(a, b, atol=1e-4)
    # ... and an ablated model ("w/o Edge Features") ignores them
    torch.manual_seed(0)
    ablated = RoomTypeGAT(SMALL.model_copy(update={"use_edge_features": False})).eval()
    assert torch.allclose(ablated(x, ei, ea).logits, ablated(x, ei, ea + 1.0).logits)
    assert torch.allclose(ablated(x, ei, None).logits, ablated(x, ei, ea).logits)


def test_fusion_is_eq8_lambda_weights_the_gnn():
    p_gat = torch.tensor([[1.0, 0, 0, 0, 0, 0, 0], [0.5, 0.5, 0, 0, 0, 0, 0]])
    p_h = torch.tensor([[0, 1.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 1.0]])
    out = fuse(p_gat, p_h, 0.6)
    expect = torch.tensor([[0.6, 0.4, 0, 0, 0, 0, 0], [0.3, 0.3, 0, 0, 0, 0, 0.4]])
    assert torch.allclose(out, expect)
    assert torch.equal(fuse(p_gat, p_h, 1.0), p_gat) and torch.equal(fuse(p_gat, p_h, 0.0), p_h)
    with pytest.raises(ValueError, match="λ"):
        fuse(p_gat, p_h, 1.5)
    with pytest.raises(ValueError, match="shape"):
        fuse(p_gat, p_h[:1], 0.6)


def test_model_fused_uses_the_prior_columns_and_config_lambda():
    torch.manual_seed(0)
    model = RoomTypeGAT(SMALL).eval()
    x, ei, ea = random_graph(4, 6)
    x[:, PRIOR] = torch.softmax(torch.randn(4, 7), 1)
    from torch_geometric.data import Data

    d = Data(x=x, edge_index=ei, edge_attr=ea)
    p = model(x, ei, ea).probs
    assert torch.allclose(model.fused(d), 0.6 * p + 0.4 * x[:, PRIOR], atol=1e-6)


def test_empty_and_single_node_graphs():
    model = RoomTypeGAT(SMALL).eval()
    out = model(*random_graph(0, 0))
    assert out.logits.shape == (0, 7) and out.embeddings.shape == (0, 16)
    assert torch.equal(model.graph_embedding(out.embeddings), torch.zeros(1, 32))
    batch = torch.zeros(0, dtype=torch.long)
    assert model.graph_embedding(out.embeddings, batch, num_graphs=3).shape == (3, 32)
    one = model(*random_graph(1, 0))
    assert one.probs.shape == (1, 7) and torch.isfinite(one.probs).all()
    emb = model.graph_embedding(one.embeddings)
    assert torch.allclose(emb, torch.cat([one.embeddings, one.embeddings], 1))


def test_bad_inputs_name_the_argument():
    model = RoomTypeGAT(SMALL)
    x, ei, ea = random_graph(3, 4)
    with pytest.raises(ValueError, match="x:"):
        model(x[:, :30], ei, ea)
    with pytest.raises(ValueError, match="edge_attr"):
        model(x, ei, None)
    with pytest.raises(ValueError, match="edge_index"):
        model(x, ei + 5, ea)


def test_config_rejects_bad_values_naming_the_field():
    with pytest.raises(ConfigError, match="reasoning.fusion_lambda"):
        load_config(overrides=["reasoning.fusion_lambda=1.5"])
    with pytest.raises(ConfigError, match="multiple of heads"):
        load_config(overrides=["reasoning.hidden_size=30", "reasoning.heads=4"])
    assert load_config().reasoning.fusion_lambda == 0.6
    assert load_config().reasoning.num_layers == 2


# ---- label transfer ---------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, 2.0])
def test_label_transfer_on_the_two_room_house(yaw):
    """Map-frame rooms built from the true room map of a start pose get the true types back."""
    scene = two_room_house()
    start = Pose(5.0, 2.5, yaw)  # in the living room, near the door
    frame = map_from_world(start, 240, 0.05)
    true_rooms = frame.world_grid_to_map(scene.room_map.astype(np.int32), scene.resolution,
                                         fill=-1)
    rooms = np.where(true_rooms >= 0, true_rooms + 1, 0).astype(np.int32)  # ids 1, 2
    sem = np.zeros((19, 240, 240), np.float32)
    # explored: the whole living room, and the bedroom's west 1 m only (x < 6.65)
    xs = (np.arange(240) + 0.5) * 0.05
    xm, ym = np.meshgrid(xs, xs)
    xw, _ = frame.map_to_world(xm, ym)
    sem[EXPLORED] = ((true_rooms == 0) | ((true_rooms == 1) & (xw < 6.65))).astype(np.float32)
    graph = build_room_graph(sem, rooms, np.full((15, 7), 1 / 7), load_config().perception.graph,
                             0.05)
    truth = node_truth(graph, sem, scene, frame)
    by_id = dict(zip(graph.room_ids.tolist(), range(graph.num_nodes), strict=True))
    assert truth.label[by_id[1]] == room_index("living room")
    assert truth.label[by_id[2]] == room_index("bedroom")
    assert truth.room[by_id[2]] == 1
    assert truth.observed[by_id[1]] == pytest.approx(1.0, abs=0.02)
    # bedroom: 1.0 of its 3.85 m width explored
    assert truth.observed[by_id[2]] == pytest.approx(1.0 / 3.85, abs=0.03)


def test_node_mostly_outside_rooms_is_ignored():
    scene = two_room_house()
    frame = map_from_world(Pose(5.0, 2.5, 0.0), 240, 0.05)
    rooms = np.zeros((240, 240), np.int32)
    rooms[0:20, 0:20] = 1  # far outside the house
    sem = np.zeros((19, 240, 240), np.float32)
    graph = build_room_graph(sem, rooms, np.full((15, 7), 1 / 7), load_config().perception.graph,
                             0.05)
    truth = node_truth(graph, sem, scene, frame)
    assert truth.label.tolist() == [-1] and np.isnan(truth.observed[0])


def test_episode_snapshots_label_bedroom_nodes_with_noise_off():
    """The whole pipeline (env, driver, perception, labels) on the two-room house."""
    from common.reasoning.dataset import run_episode
    from common.ssag.cooccurrence import load_cooccurrence
    from common.ssag.perception import SSAGPerception
    from common.world.sim.env import ObjectNavEnv
    from common.world.task.episodes import Episode

    cfg = load_config(overrides=["env.noise.preset=off", "env.detector.preset=off",
                                 "env.render_rgb=false", "reasoning.dataset.episode_steps=100",
                                 "perception.mapping.map_size_cells=320"])
    scene = two_room_house()
    env = ObjectNavEnv(cfg, scenes=[scene], split="test")
    from common.world.task.geodesic import goal_field

    start = (6.4, 3.9, 0.0)  # in the bedroom, beside the bed
    field = goal_field(scene, goal_index("couch"), cfg.env.agent, cfg.env.task)
    ep = Episode("two_room:t", scene.name, "test", "test", goal_index("couch"), start,
                 field.at(6.4, 3.9), 0)
    per = SSAGPerception(cfg.perception, cfg.env.sensor, load_cooccurrence().matrix)
    snaps = run_episode(env, per, cfg, 0, 0, episode=ep)
    assert len(snaps) >= 3
    frame = map_from_world(Pose(*start), 320, 0.05)
    last = snaps[-1]
    graph = per.graph
    assert np.array_equal(graph.node_features, last["x"])
    seen_bedroom = False
    for i in range(graph.num_nodes):
        cx, cy = graph.centroids[i]
        wx, _ = frame.map_to_world(cx, cy)
        if last["y"][i] >= 0 and 5.8 < wx < 9.4:
            assert last["y"][i] == room_index("bedroom")
            seen_bedroom = True
    assert seen_bedroom
    assert np.all((last["observed"][last["y"] >= 0] > 0) & (last["observed"][last["y"] >= 0]
                                                            <= 1))


# ---- graph sets -------------------------------------------------------------------------------


def synthetic_parts(num: int, seed: int = 0) -> list[dict]:
    """Graphs whose node label is the argmax of the prior columns, except that a node with a
    flat prior takes the label of its neighbours' prior argmax (learnable only by message
    passing)."""
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(num):
        n = int(rng.integers(2, 7))
        x = rng.random((n, NODE_DIM)).astype(np.float32)
        cls = rng.integers(0, 7)
        prior = np.full((n, 7), 0.02, np.float32)
        prior[:, cls] = 0.88
        flat = rng.random(n) < 0.3
        prior[flat] = 1 / 7
        x[:, PRIOR] = prior
        src = np.arange(n - 1)
        ei = np.concatenate([np.stack([src, src + 1]), np.stack([src + 1, src])], axis=1)
        parts.append({"x": x, "edge_index": ei, "edge_attr": rng.random((ei.shape[1], EDGE_DIM)),
                      "y": np.full(n, cls), "observed": rng.random(n), "room": np.arange(n),
                      "scene": f"s{k}", "episode": k, "step": 25})
    return parts


def test_graph_set_npz_round_trip(tmp_path):
    gs = GraphSet.concat(synthetic_parts(5), meta='{"split": "train"}')
    path = tmp_path / "set.npz"
    gs.save(path)
    back = GraphSet.load(path)
    for name in ("x", "y", "observed", "room", "edge_index", "edge_attr", "node_ptr",
                 "edge_ptr", "scene", "episode", "step"):
        np.testing.assert_array_equal(getattr(back, name), getattr(gs, name))
    assert back.meta == gs.meta and back.num_graphs == 5
    data = back.to_pyg()
    assert len(data) == 5 and data[2].x.shape[1] == NODE_DIM
    assert torch.equal(data[2].y, torch.as_tensor(gs.graph(2)["y"]))
    empty = GraphSet.concat([])
    empty.save(tmp_path / "empty.npz")
    assert GraphSet.load(tmp_path / "empty.npz").num_graphs == 0


def test_graph_set_bad_files_give_clear_errors(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(DatasetError, match="cannot be read"):
        GraphSet.load(bad)
    np.savez(tmp_path / "partial.npz", x=np.zeros((0, NODE_DIM)))
    with pytest.raises(DatasetError, match="missing arrays"):
        GraphSet.load(tmp_path / "partial.npz")
    parts = synthetic_parts(2)
    parts[0]["edge_index"] = parts[0]["edge_index"] + 10
    with pytest.raises(DatasetError, match="outside it"):
        GraphSet.concat(parts)


# ---- training and checkpoints ----------------------------------------------------------------


def test_tiny_training_run_decreases_the_loss():
    graphs = GraphSet.concat(synthetic_parts(32)).to_pyg()
    # plain cross-entropy: label smoothing puts the loss floor at the smoothed target's
    # entropy (about 0.8 nats for 0.2 over 7 classes), not near 0
    cfg = SMALL.model_copy(update={"training": SMALL.training.model_copy(
        update={"batch_size": 16, "lr": 2e-2, "label_smoothing": 0.0})})
    result = train_model(graphs, cfg, graphs[:4], epochs=15, progress=False)
    first, last = result.history[0].train_loss, result.history[-1].train_loss
    assert last < 0.5 * first
    assert result.history[-1].val_accuracy["gat"] > 0.9
    p = predict(result.model, graphs)
    assert p["gat"].shape == (sum(g.num_nodes for g in graphs), 7)


def test_training_refuses_unlabelled_data():
    parts = synthetic_parts(3)
    for p in parts:
        p["y"] = np.full_like(p["y"], -1)
    with pytest.raises(ValueError, match="no labelled node"):
        train_model(GraphSet.concat(parts).to_pyg(), SMALL, epochs=1, progress=False)


def test_node_weights_balance_observation_bins_and_classes():
    from torch_geometric.data import Data

    from common.reasoning.train import NodeWeights

    # 6 labelled nodes: observed bins 0,0,0,0,3,3 and classes 0,0,0,1,1,2; one unlabelled
    y = torch.tensor([0, 0, 0, 1, 1, 2, -1])
    obs = torch.tensor([0.1, 0.0, 0.2, 0.24, 0.8, 1.0, float("nan")])
    graphs = [Data(x=torch.zeros(7, NODE_DIM), y=y, observed=obs, num_nodes=7)]
    tcfg = SMALL.training

    w = NodeWeights.fit(graphs, tcfg.model_copy(update={"observed_balance": 1.0}))(y, obs)
    # power 1: both occupied bins carry the same total weight (3 each), mean 1, label -1 is 0
    assert torch.allclose(w, torch.tensor([0.75, 0.75, 0.75, 0.75, 1.5, 1.5, 0.0]))
    w = NodeWeights.fit(graphs, tcfg.model_copy(update={"class_balance": 1.0}))(y, obs)
    # classes of 3, 2 and 1 nodes: each carries 2 (= 6 nodes / 3 classes)
    assert torch.allclose(w, torch.tensor([2 / 3, 2 / 3, 2 / 3, 1.0, 1.0, 2.0, 0.0]))
    w = NodeWeights.fit(graphs, tcfg.model_copy(update={"observed_balance": 0.5}))(y, obs)
    # power 1/2: weights ∝ (4/6)^-1/2 and (2/6)^-1/2, ratio √2
    assert torch.isclose(w[4] / w[0], torch.tensor(2.0).sqrt()) and torch.isclose(
        w[:6].mean(), torch.tensor(1.0))
    w = NodeWeights.fit(graphs, tcfg)(y, obs)  # powers 0: plain cross-entropy
    assert torch.equal(w, torch.tensor([1.0, 1, 1, 1, 1, 1, 0]))


def test_training_loss_smooths_labels_and_skips_unlabelled_nodes():
    from common.reasoning.train import _masked_ce

    logits = torch.tensor([[2.0, 0.0, -1.0, 0, 0, 0, 0], [0.0, 3.0, 0, 0, 0, 0, 1.0],
                           [5.0, 0, 0, 0, 0, 0, 0]])
    y = torch.tensor([0, 6, -1])
    logp = torch.log_softmax(logits[:2], dim=1)
    nll = -logp[[0, 1], [0, 6]]
    eps = 0.2
    # smoothed target: (1 - eps) on the label + eps / 7 on every class
    expect = ((1 - eps) * nll + eps * (-logp).mean(dim=1)).sum()
    loss, n = _masked_ce(logits, y, label_smoothing=eps)
    assert n == 2 and torch.isclose(loss, expect)
    plain, _ = _masked_ce(logits, y, weight=torch.tensor([2.0, 0.5, 9.0]))
    assert torch.isclose(plain, 2.0 * nll[0] + 0.5 * nll[1])


def test_checkpoint_round_trip_with_weights_only(tmp_path):
    torch.manual_seed(3)
    model = RoomTypeGAT(SMALL.model_copy(update={"num_layers": 3})).eval()
    path = tmp_path / "m.pt"
    save_checkpoint(path, model, {"val": {"overall": 0.5}})
    raw = torch.load(path, weights_only=True)  # plain tensors and strings only
    assert raw["format"] == "ssag.reasoning/1"
    loaded = load_checkpoint(path)
    assert loaded.config == model.config and loaded.metrics == {"val": {"overall": 0.5}}
    x, ei, ea = random_graph(5, 8)
    assert torch.equal(loaded.model(x, ei, ea).logits, model(x, ei, ea).logits)


def test_corrupt_or_foreign_checkpoints_give_clear_errors(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(bad)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="not a reasoner checkpoint"):
        load_checkpoint(foreign)
    model = RoomTypeGAT(SMALL)
    good = tmp_path / "good.pt"
    save_checkpoint(good, model)
    blob = torch.load(good, weights_only=True)
    blob["config"] = ReasoningConfig(hidden_size=32, heads=2).model_dump_json()
    torch.save(blob, tmp_path / "mismatch.pt")
    with pytest.raises(CheckpointError, match="weights do not fit"):
        load_checkpoint(tmp_path / "mismatch.pt")
    truncated = tmp_path / "trunc.pt"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(truncated)


def test_graph_set_cache_is_chunked_and_reused(tmp_path, monkeypatch):
    import common.reasoning.dataset as ds

    calls = []

    def fake(config, split, episodes, seed, workers, progress, first=0):
        calls.append((first, episodes))
        parts = synthetic_parts(episodes, seed=first)
        for k, p in enumerate(parts):
            p["episode"] = first + k
        return GraphSet.concat(parts)

    monkeypatch.setattr(ds, "generate_graph_set", fake)
    cfg = load_config()
    a = ds.cached_graph_set(cfg, "train", 50, cache_dir=tmp_path, progress=False)
    assert calls == [(0, 40), (40, 10)]
    assert a.episode.tolist() == list(range(50))
    b = ds.cached_graph_set(cfg, "train", 40, cache_dir=tmp_path, progress=False)
    assert calls == [(0, 40), (40, 10)]  # first chunk reused
    np.testing.assert_array_equal(b.x, a.x[:a.node_ptr[40]])
    files = sorted(p.name for p in (tmp_path / "reasoning").iterdir())
    assert len(files) == 2 and files[0].startswith("train-s0-e0-39-")


def test_packaged_default_reasoner_loads_with_weights_only():
    from common.reasoning.checkpoint import DEFAULT_CHECKPOINT, load_default_reasoner

    assert DEFAULT_CHECKPOINT.stat().st_size < 1_000_000
    torch.load(DEFAULT_CHECKPOINT, weights_only=True)
    model = load_default_reasoner()
    assert not model.training and model.metrics["train"]["split"] == "train"
    out = model(*random_graph(4, 6))
    assert out.probs.shape == (4, 7)
    # on an empty perception graph (the first steps of an episode) the fusion is empty
    from torch_geometric.data import Data

    x, ei, ea = random_graph(0, 0)
    assert model.fused(Data(x=x, edge_index=ei, edge_attr=ea)).shape == (0, 7)


def test_accuracy_table_bins_by_observed_fraction():
    from common.reasoning.evaluate import accuracy_table, markdown_table

    eye = np.eye(7)
    flat = np.full(7, 1 / 7)
    pred = {
        "y": np.array([0, 1, 2, 3, -1]),
        "observed": np.array([0.1, 0.2, 0.6, 0.9, np.nan]),
        "prior": np.stack([flat, eye[0], eye[2], eye[0], eye[0]]),
        "gat": np.stack([eye[1], eye[1], eye[2], eye[3], eye[0]]),
        "fused": np.stack([eye[0], eye[1], eye[2], eye[3], eye[0]]),
    }
    t = accuracy_table(pred)
    low = t["bins"]["<0.25"]
    assert low == {"n": 2, "flat_prior": 1, "prior": 0.5, "gat": 0.5, "fused": 1.0}
    assert t["bins"]["0.25-0.5"]["n"] == 0 and t["bins"]["0.25-0.5"]["gat"] is None
    assert t["bins"][">=0.75"] == {"n": 1, "flat_prior": 0, "prior": 0.0, "gat": 1.0,
                                   "fused": 1.0}
    assert t["overall"]["n"] == 4 and t["overall"]["prior"] == 0.5
    assert t["per_class"]["bathroom"]["gat"] == 1.0
    md = markdown_table(t)
    assert "| <0.25 | 2 | 1 | 50.0 | 50.0 | 100.0 | +50.0 |" in md


def test_accuracy_table_counts_rooms_and_resamples_them():
    from common.reasoning.evaluate import accuracy_table, markdown_table, room_groups

    eye = np.eye(7)
    # room A (episode 0, room 5): 8 snapshots, the fusion right and the prior wrong on all;
    # room B (episode 1, room 5): 2 snapshots, both right. Nodes say 80 % gain, rooms 50 %.
    y = np.zeros(10, np.int64)
    pred = {"y": y, "observed": np.full(10, 0.1),
            "prior": np.stack([eye[1]] * 8 + [eye[0]] * 2),
            "gat": np.stack([eye[0]] * 10), "fused": np.stack([eye[0]] * 10)}
    groups = room_groups(np.array([0] * 8 + [1] * 2), np.full(10, 5))
    assert len(np.unique(groups)) == 2
    t = accuracy_table(pred, groups=groups)
    low = t["bins"]["<0.25"]
    assert low["rooms"] == 2 and low["fused"] - low["prior"] == pytest.approx(0.8)
    lo, hi = low["ci_fused_minus_prior"]
    # resampling 2 rooms: the mean is 0 (B, B), 0.8 (A, B) or 1 (A, A), never outside
    assert lo == pytest.approx(0.0) and hi == pytest.approx(1.0)
    assert t["bins"]["0.25-0.5"]["rooms"] == 0
    assert t["bins"]["0.25-0.5"]["ci_fused_minus_prior"] is None
    assert "| <0.25 | 10 | 0 | 20.0 | 100.0 | 100.0 | +80.0 | 2 | +0.0 … +100.0 |" in (
        markdown_table(t))
    with pytest.raises(ValueError, match="groups"):
        accuracy_table(pred, groups=groups[:3])
