"""The convex SA regulariser in numpy (samdp.deep.methods.numpy_convex) against the torch reference.

The reference is :func:`samdp.deep.methods.sa_reg.sa_regularizer_convex` with autograd; the numpy path
evaluates the same float32 expressions in another order, so values and gradients agree to
rounding: the tolerance, 1e-4 of the largest gradient entry, is far below what a wrong sign or a
missing term would give (1e-2 of it or more).
"""

import copy

import numpy as np
import pytest
import torch
from flat_layers import assert_grads_match, flat_layers

from samdp.deep.engine.networks import MLPPolicyNet
from samdp.deep.methods.numpy_convex import convex_regularizer
from samdp.deep.methods.sa_ppo import SAPPOConfig, SAPPOTrainer
from samdp.deep.methods.sa_reg import sa_regularizer_convex

CASES = [("crown-ibp", 0.0), ("crown-ibp", 0.37), ("crown-ibp", 1.0), ("ibp", 0.2)]


@pytest.mark.parametrize("method,weight", CASES)
@pytest.mark.parametrize("seed", range(4))
def test_numpy_convex_regulariser_equals_autograd(seed, method, weight):
    rng = np.random.default_rng(seed)
    d, a, b = int(rng.integers(2, 12)), int(rng.integers(1, 5)), int(rng.integers(1, 40))
    hidden = [(16, 8), (64, 64), (7,), (5, 6, 4)][seed]
    eps = float(rng.uniform(0.01, 0.5))
    torch.manual_seed(seed)
    net = MLPPolicyNet(d, a, hidden)
    with torch.no_grad():
        net.log_std.uniform_(-1.0, 0.5)
        net.mean_net[-1].weight.mul_(30)  # wide output boxes: every relaxation case occurs
    obs = torch.randn(b, d)
    mean = net(obs).detach().requires_grad_(True)
    reg = sa_regularizer_convex(net, None, obs, eps, method=method, ibp_weight=weight, mean=mean)
    params = list(net.parameters())
    grads = torch.autograd.grad(reg, [mean, *params])
    by_id = dict(zip(map(id, params), grads[1:], strict=True))
    linears, layers = flat_layers(net)
    g_log_std = np.full(a, np.nan, np.float32)
    value, d_mu, parts = convex_regularizer(layers, net.log_std.detach().numpy(), obs.numpy(),
                                            mean.detach().numpy(), eps, ibp_weight=weight,
                                            method=method, g_log_std=g_log_std)
    assert value == pytest.approx(float(reg.detach()), rel=1e-5)
    ibp = float(sa_regularizer_convex(net, None, obs, eps, method="ibp",
                                      mean=mean.detach()).detach())
    assert parts.ibp == pytest.approx(ibp, rel=1e-5)
    if method == "ibp" or weight == 1.0:
        assert np.isnan(parts.crown)
    else:
        crown = float(sa_regularizer_convex(net, None, obs, eps, method=method,
                                            mean=mean.detach()).detach())
        assert parts.crown == pytest.approx(crown, rel=1e-5)
        assert parts.crown < parts.ibp  # CROWN-IBP is the tighter bound here
    assert_grads_match([(grads[0], d_mu), (by_id[id(net.log_std)], g_log_std)], linears, layers,
                       by_id)


def test_numpy_convex_regulariser_is_zero_at_radius_zero_and_rejects_bad_input():
    torch.manual_seed(0)
    net = MLPPolicyNet(3, 2, (8, 8))
    _, layers = flat_layers(net)
    obs = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    mu = net(torch.from_numpy(obs)).detach().numpy()
    value, d_mu, _ = convex_regularizer(layers, net.log_std.detach().numpy(), obs, mu, 0.0,
                                        ibp_weight=0.5)
    assert value == pytest.approx(0.0, abs=1e-10)
    assert np.abs(d_mu).max() < 1e-6
    with pytest.raises(ValueError, match="method"):
        convex_regularizer(layers, net.log_std.detach().numpy(), obs, mu, 0.1, ibp_weight=0.5,
                           method="crown")
    with pytest.raises(ValueError, match="ibp_weight"):
        convex_regularizer(layers, net.log_std.detach().numpy(), obs, mu, 0.1, ibp_weight=1.5)


@pytest.mark.parametrize("iteration", [1, 2, 3])
def test_numpy_update_with_convex_regulariser_equals_torch_mid_ramp(iteration):
    """A whole SA-PPO update on the same rollout from the same state, numpy path against the
    autograd path, at IBP weights 1/3, 2/3 and 1 (the mix, and IBP alone after the ramp)."""
    cfg = SAPPOConfig(env_id="Pendulum-v1", total_steps=4 * 128, num_steps=128, num_minibatches=4,
                      epochs=2, kappa=0.5, eps=0.2, tensorboard=False, checkpoint_every=0)
    tr = SAPPOTrainer(cfg)
    with torch.no_grad():
        tr.policy_net.mean_net[-1].weight.mul_(30.0)
    tr.iteration = iteration
    assert tr.sa_schedule().ibp_weight == pytest.approx(min(1.0, iteration / 3))
    buf, _ = tr.collect()
    start = copy.deepcopy(tr.state_dict())
    before = torch.cat([p.flatten() for p in start["policy"].values()])
    out = {}
    for backend in ("torch", "numpy"):
        tr.load_state_dict(copy.deepcopy(start))
        tr.update_backend = backend
        tr._update_mlp(buf)
        stats = tr._sa_stats(*tr._sa_active()[1:])
        out[backend] = (torch.cat([p.detach().flatten().clone()
                                   for p in tr.policy_net.parameters()]), stats)
    tr.close()
    (pt, st_t), (pn, st_n) = out["torch"], out["numpy"]
    assert (pt - before).abs().max() > 1e-3
    torch.testing.assert_close(pn, pt, rtol=0, atol=2e-6)
    for k in ("sa_reg", "sa_reg_ibp"):
        assert st_n[k] > 0 and st_n[k] == pytest.approx(st_t[k], rel=1e-4)
    if iteration < 3:
        assert st_n["sa_reg_crown"] == pytest.approx(st_t["sa_reg_crown"], rel=1e-4)
        assert st_n["sa_reg_crown"] < st_n["sa_reg"] < st_n["sa_reg_ibp"]
    else:
        assert np.isnan(st_n["sa_reg_crown"]) and np.isnan(st_t["sa_reg_crown"])
        assert st_n["sa_reg"] == pytest.approx(st_n["sa_reg_ibp"], rel=1e-6)


def test_seeded_sa_ppo_run_on_the_numpy_path_is_deterministic_and_logs_its_schedule():
    """Two seeded runs agree bit for bit; each iteration logs the applied eps, IBP weight and
    kappa, the regulariser by the mix and by each bound, and the policy std's spread."""
    cfg = SAPPOConfig(env_id="Pendulum-v1", total_steps=4 * 128, num_steps=128, num_minibatches=4,
                      epochs=2, kappa=0.5, eps=0.2, seed=3, tensorboard=False, checkpoint_every=0)
    runs = []
    for _ in range(2):
        tr = SAPPOTrainer(cfg)
        rows = []
        while not tr.done:
            rows.append(tr.iterate())
        runs.append((torch.cat([p.detach().flatten() for p in tr.policy_net.parameters()]), rows))
        tr.close()
    (p0, rows), (p1, rows1) = runs
    assert torch.equal(p0, p1)
    assert [r["sa_reg"] for r in rows] == [r["sa_reg"] for r in rows1]
    for i, r in enumerate(rows):
        sch = min(1.0, i / 3)  # eps and IBP weight ramp over 75% of the 4 iterations
        assert r["sa_eps"] == pytest.approx(0.2 * sch) and r["sa_beta"] == pytest.approx(sch)
        assert r["sa_kappa"] == 0.5
        assert r["std_min"] <= r["std"] <= r["std_max"]
        if i == 0:  # radius 0: the regulariser is off
            assert np.isnan(r["sa_reg"]) and np.isnan(r["sa_reg_ibp"])
        else:
            assert r["sa_reg"] > 0 and r["sa_reg_ibp"] >= r["sa_reg"]


def test_numpy_regulariser_equals_the_torch_hook_in_the_numpy_step():
    """``numpy_regularizer=False`` (the convex regulariser through autograd inside the numpy
    PPO step) and the numpy regulariser take the same update."""
    cfg = SAPPOConfig(env_id="Pendulum-v1", total_steps=4 * 128, num_steps=128, num_minibatches=4,
                      epochs=2, kappa=0.5, eps=0.2, tensorboard=False, checkpoint_every=0)
    tr = SAPPOTrainer(cfg)
    tr.iteration = 2
    buf, _ = tr.collect()
    start = copy.deepcopy(tr.state_dict())
    out = []
    for flag in (False, True):
        tr.load_state_dict(copy.deepcopy(start))
        tr.numpy_regularizer = flag
        tr._update_mlp(buf)
        out.append((torch.cat([p.detach().flatten().clone() for p in tr.policy_net.parameters()]),
                    tr._sa_stats(*tr._sa_active()[1:])))
    tr.close()
    torch.testing.assert_close(out[1][0], out[0][0], rtol=0, atol=2e-6)
    for k in ("sa_reg", "sa_reg_ibp", "sa_reg_crown"):
        assert out[1][1][k] == pytest.approx(out[0][1][k], rel=1e-4)
