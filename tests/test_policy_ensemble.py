"""The acting ensemble (``policy.ensemble``, :mod:`common.policy.ensemble`): the geometric mean
of the members' π_θ against hand-combined distributions, each member's own GRU state, and the
refusals (one file, both fields, training)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from common.agents.policy_agent import PolicyAgent
from common.agents.registry import make_agent
from common.config import load_config
from common.policy.ensemble import PolicyEnsemble
from common.policy.network import PolicyNetwork
from common.policy.observation import collate
from common.policy.ppo import save_policy
from common.ssag.cooccurrence import load_cooccurrence
from services.learner.learner import LearnerCore
from tests.test_privileged_critic import _observations
from tests.test_services import tiny


def _members(cfg, seeds=(1, 2)):
    nets = []
    for s in seeds:
        torch.manual_seed(s)
        net = PolicyNetwork(cfg.policy, cfg.reasoning, cfg.goals.goal_grid_size).eval()
        with torch.no_grad():  # a non-uniform actor: the zero-ish init would hide the mean
            net.actor.weight.normal_(0, 1.0)
        nets.append(net)
    return nets


def test_the_ensemble_acts_with_the_geometric_mean_of_its_members(tmp_path):
    cfg = tiny(tmp_path)
    obs = _observations(tmp_path, cfg)
    batch = collate(obs[:1])
    a, b = _members(cfg)
    ens = PolicyEnsemble([a, b]).eval()
    starts = torch.ones(1)
    with torch.no_grad():
        oa, ob = a(batch, a.initial_hidden(1), starts), b(batch, b.initial_hidden(1), starts)
        oe = ens(batch, ens.initial_hidden(1), starts)
    pa, pb = torch.softmax(oa.logits, -1)[0].numpy(), torch.softmax(ob.logits, -1)[0].numpy()
    want = np.sqrt(pa * pb) / np.sqrt(pa * pb).sum()
    np.testing.assert_allclose(torch.softmax(oe.logits, -1)[0].numpy(), want, rtol=1e-5)
    assert not np.allclose(want, pa, atol=1e-3)  # the members really differ
    assert float(oe.value[0]) == pytest.approx((float(oa.value[0]) + float(ob.value[0])) / 2,
                                               abs=1e-6)
    torch.testing.assert_close(oe.hidden, torch.cat([oa.hidden, ob.hidden], dim=1))
    # two copies of one network act exactly as that network
    with torch.no_grad():
        same = PolicyEnsemble([a, a])(batch, torch.zeros(1, 2 * a.hidden_size), starts)
    np.testing.assert_allclose(torch.softmax(same.logits, -1).numpy(),
                               torch.softmax(oa.logits, -1).numpy(), rtol=1e-5)


def test_each_member_carries_its_own_recurrent_state(tmp_path):
    cfg = tiny(tmp_path)
    obs = _observations(tmp_path, cfg)
    a, b = _members(cfg)
    ens = PolicyEnsemble([a, b]).eval()
    ha, hb, he = a.initial_hidden(1), b.initial_hidden(1), ens.initial_hidden(1)
    with torch.no_grad():
        for t, o in enumerate(obs):
            start = torch.tensor([1.0 if t == 0 else 0.0])
            oa, ob = a(collate([o]), ha, start), b(collate([o]), hb, start)
            oe = ens(collate([o]), he, start)
            ha, hb, he = oa.hidden, ob.hidden, oe.hidden
    torch.testing.assert_close(he, torch.cat([ha, hb], dim=1))
    with pytest.raises(ValueError, match="hidden"):
        ens(collate(obs[:1]), ha, torch.ones(1))  # one member's state is not the ensemble's


def test_ssag_ppo_acts_with_an_ensemble_of_policy_files(tmp_path):
    cfg = tiny(tmp_path)
    paths = []
    for i, net in enumerate(_members(cfg)):
        paths.append(str(tmp_path / f"m{i}.pt"))
        save_policy(paths[-1], net)
    ens_cfg = tiny(tmp_path, f"policy.ensemble={json.dumps(paths)}")
    agent = make_agent("ssag-ppo", ens_cfg)
    assert isinstance(agent.network, PolicyEnsemble) and len(agent.network.members) == 2
    torch.testing.assert_close(agent.network.members[1].actor.weight,
                               _members(cfg)[1].actor.weight)
    bad = tiny(tmp_path, "policy.ensemble=" + json.dumps([paths[0], str(tmp_path / "missing.pt")]))
    with pytest.raises(ValueError, match="missing.pt"):
        make_agent("ssag-ppo", bad)


def test_an_ensemble_is_refused_where_it_would_be_trained_or_is_ambiguous(tmp_path):
    with pytest.raises(ValueError, match="ensemble needs >= 2"):
        load_config(overrides=['policy.ensemble=["a.pt"]'])
    with pytest.raises(ValueError, match="not both"):
        load_config(overrides=['policy.ensemble=["a.pt","b.pt"]', "policy.checkpoint=c.pt"])
    cfg = tiny(tmp_path, 'policy.ensemble=["a.pt","b.pt"]')
    with pytest.raises(ValueError, match="acting only"):
        LearnerCore(cfg, tmp_path / "run")
    with pytest.raises(ValueError, match="acting only"):
        PolicyAgent(cfg, load_cooccurrence(), record=True)
    with pytest.raises(ValueError, match="at least 2"):
        PolicyEnsemble(_members(tiny(tmp_path), seeds=(1,)))
