"""Networks: shapes, dtypes, initialisation, numpy snapshots, LSTM chunking."""

import math

import numpy as np
import pytest
import torch

from samdp.deep.engine.networks import (
    LSTMPolicyNet,
    LSTMValueNet,
    MLPPolicyNet,
    MLPValueNet,
    gaussian_entropy,
    gaussian_log_prob,
    make_networks,
)
from samdp.deep.engine.numpy_nets import lstm_snapshot, mlp_snapshot


def test_mlp_shapes_and_dtypes():
    torch.manual_seed(0)
    pol, val = MLPPolicyNet(11, 3), MLPValueNet(11)
    x = torch.randn(5, 11)
    assert pol(x).shape == (5, 3) and pol(x).dtype == torch.float32
    assert val(x).shape == (5,) and val(x).dtype == torch.float32
    assert pol(torch.randn(2, 4, 11)).shape == (2, 4, 3)
    assert pol.log_std.shape == (3,)


def test_lstm_shapes_and_dtypes():
    torch.manual_seed(0)
    pol, val = LSTMPolicyNet(11, 3), LSTMValueNet(11)
    x = torch.randn(4, 7, 11)
    m, st = pol(x)
    v, sv = val(x)
    assert m.shape == (4, 7, 3) and v.shape == (4, 7)
    assert st.h.shape == (1, 4, 64) and st.c.shape == (1, 4, 64)
    assert m.dtype == torch.float32 and st.h.dtype == torch.float32
    with pytest.raises(ValueError, match="sequences"):
        pol(torch.randn(4, 11))


def test_orthogonal_init_gains():
    """Reference init: orthogonal, gain sqrt(2) hidden, 0.01 policy output, 1.0 value output."""
    torch.manual_seed(0)
    pol, val = MLPPolicyNet(11, 3), MLPValueNet(11)
    lin = [m for m in pol.mean_net if isinstance(m, torch.nn.Linear)]
    w = lin[1].weight.detach()  # 64 x 64 hidden layer: W W^T = gain^2 I
    assert torch.allclose(w @ w.T, 2.0 * torch.eye(64), atol=1e-4)
    wo = lin[2].weight.detach()  # 3 x 64: rows orthonormal times 0.01
    assert torch.allclose(wo @ wo.T, 1e-4 * torch.eye(3), atol=1e-8)
    wv = [m for m in val.net if isinstance(m, torch.nn.Linear)][2].weight.detach()
    assert torch.allclose((wv * wv).sum(), torch.tensor(1.0), atol=1e-5)
    assert all(float(m.bias.detach().abs().max()) == 0.0 for m in lin)
    assert torch.all(pol.log_std == 0.0)
    assert torch.allclose(MLPPolicyNet(3, 2, init_log_std=math.log(0.5)).log_std.exp(),
                          torch.full((2,), 0.5))


def test_gaussian_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    mean, log_std, a = torch.randn(6, 3), torch.randn(3) * 0.3, torch.randn(6, 3)
    ref = torch.distributions.Normal(mean, log_std.exp()).log_prob(a).sum(-1)
    assert torch.allclose(gaussian_log_prob(a, mean, log_std), ref, atol=1e-5)
    ent = torch.distributions.Normal(mean[0], log_std.exp()).entropy().sum()
    assert torch.allclose(gaussian_entropy(log_std), ent, atol=1e-5)


def test_mlp_snapshot_equals_torch():
    torch.manual_seed(1)
    pol, val = MLPPolicyNet(11, 3), MLPValueNet(11)
    with torch.no_grad():  # make the output layer non-trivial
        pol.mean_net[-1].weight.mul_(100)
    x = np.random.default_rng(0).normal(size=(9, 11)).astype(np.float32)
    with torch.no_grad():
        np.testing.assert_allclose(mlp_snapshot(pol)(x), pol(torch.from_numpy(x)).numpy(),
                                   atol=1e-5)
        np.testing.assert_allclose(mlp_snapshot(val)(x)[:, 0], val(torch.from_numpy(x)).numpy(),
                                   atol=1e-5)


def test_lstm_snapshot_equals_torch_sequence():
    """The numpy per-step cell used in rollouts computes what nn.LSTM computes on the sequence."""
    torch.manual_seed(2)
    pol = LSTMPolicyNet(5, 2)
    with torch.no_grad():
        pol.head.weight.mul_(100)
    x = np.random.default_rng(0).normal(size=(3, 40, 5)).astype(np.float32)
    step = lstm_snapshot(pol)
    h = np.zeros((3, 64), np.float32)
    c = np.zeros((3, 64), np.float32)
    outs = []
    for t in range(40):
        o, h, c = step(x[:, t], h, c)
        outs.append(o)
    with torch.no_grad():
        m, st = pol(torch.from_numpy(x))
    np.testing.assert_allclose(np.stack(outs, 1), m.numpy(), atol=1e-5)
    np.testing.assert_allclose(h, st.h[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(c, st.c[0].numpy(), atol=1e-5)


def test_lstm_chunk_boundary_state_equals_full_run():
    """State entering chunk k (truncated BPTT) == state after k*100 steps of one full pass."""
    torch.manual_seed(3)
    for net in (LSTMPolicyNet(4, 2), LSTMValueNet(4)):
        x = torch.randn(2, 250, 4)
        states = net.chunk_states(x, 100)
        assert len(states) == 3
        assert float(states[0].h.abs().max()) == 0.0
        for k in (1, 2):
            with torch.no_grad():
                _, st = net(x[:, :100 * k])
            assert torch.allclose(states[k].h, st.h, atol=1e-6)
            assert torch.allclose(states[k].c, st.c, atol=1e-6)
        # outputs of the chunk run from the carried state == the full-episode outputs
        with torch.no_grad():
            full, _ = net(x)
            piece, _ = net(x[:, 100:200], states[1])
        assert torch.allclose(piece, full[:, 100:200], atol=1e-5)


def test_chunk_gradient_is_truncated():
    """Gradients do not flow into earlier chunks through the carried (detached) state."""
    torch.manual_seed(4)
    net = LSTMPolicyNet(3, 1)
    x = torch.randn(1, 200, 3, requires_grad=True)
    st = net.chunk_states(x, 100)[1]
    m, _ = net(x[:, 100:], st)
    m.sum().backward()
    assert float(x.grad[:, :100].abs().max()) == 0.0
    assert float(x.grad[:, 100:].abs().max()) > 0.0


def test_make_networks_rejects_unknown_kind():
    with pytest.raises(ValueError, match="unknown network kind"):
        make_networks({"kind": "gru", "obs_dim": 3, "act_dim": 1, "hidden": [8],
                       "init_log_std": 0.0})
