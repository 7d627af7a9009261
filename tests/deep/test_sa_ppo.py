"""SA-PPO and the SA regulariser hook of PPO: schedule, nonzero and differentiable regulariser,
PPO unchanged at kappa 0, the LSTM (chunk) form. Soundness of the convex bound and SGLD >= random
are tested with the bounds themselves (tests/deep/test_bounds.py, test_sa_reg.py)."""

import math

import numpy as np
import pytest
import torch
from conftest import tiny_config

from samdp.deep.engine.networks import LSTMState
from samdp.deep.engine.ppo import PPOTrainer
from samdp.deep.methods import get_method
from samdp.deep.methods.atla_ppo import ATLAConfig, ATLATrainer
from samdp.deep.methods.sa_ppo import SAPPOConfig, SAPPOTrainer
from samdp.deep.methods.sa_reg import linear_ramp, sa_regularizer_convex

EPS = 0.1


def sa_config(**kw):
    base = dict(env_id="Pendulum-v1", total_steps=4 * 64, num_steps=64, num_minibatches=2,
                epochs=2, hidden=(16, 16), eps=EPS, tensorboard=False, checkpoint_every=0)
    base.update(kw)
    return SAPPOConfig(**base)


def params(net):
    return torch.cat([p.detach().flatten().clone() for p in net.parameters()])


def test_eps_ramp_follows_linear_ramp_and_regulariser_is_nonzero():
    """4 iterations, ramp over the first 75% (3 iterations): eps = 0, eps/3, 2eps/3, eps and the
    IBP weight the same fractions of 1; the regulariser is positive whenever eps > 0."""
    tr = SAPPOTrainer(sa_config())
    rows = []
    while not tr.done:
        rows.append(tr.iterate())
    assert len(rows) == 4
    for i, st in enumerate(rows):
        assert st["sa_eps"] == pytest.approx(linear_ramp(i, 4, EPS, 0.75))
        assert st["sa_beta"] == pytest.approx(linear_ramp(i, 4, 1.0, 0.75))
    assert rows[-1]["sa_eps"] == pytest.approx(EPS)
    assert math.isnan(rows[0]["sa_reg"])  # eps = 0: no regulariser at all
    assert all(st["sa_reg"] > 0 for st in rows[1:])
    tr.close()


def test_regulariser_term_enters_the_loss_with_its_gradient():
    tr = SAPPOTrainer(sa_config(kappa=0.5))
    tr.iteration = 3  # past the ramp: full eps, IBP weight 1
    obs = torch.from_numpy(np.random.default_rng(0).normal(size=(32, tr.obs_dim))
                           .astype(np.float32))
    mean = tr.policy_net(obs)
    loss = tr.extra_policy_loss(obs, mean)
    ref = sa_regularizer_convex(tr.policy_net, None, obs, EPS, method="crown-ibp",
                                ibp_weight=1.0, mean=mean)
    assert loss.item() == pytest.approx(0.5 * ref.item(), rel=1e-6) and loss.item() > 0
    tr.optimizer.zero_grad()
    loss.backward()
    g = [p.grad for p in tr.policy_net.parameters() if p.grad is not None]
    assert g and sum(float(x.abs().sum()) for x in g) > 0
    tr.iteration = 0  # eps ramped to 0: no term
    assert tr.extra_policy_loss(obs, tr.policy_net(obs)) is None
    tr.close()


def test_kappa_zero_is_plain_ppo_and_kappa_changes_training():
    def run(cls, cfg):
        tr = cls(cfg)
        for _ in range(2):
            tr.iterate()
        out = params(tr.policy_net)
        tr.close()
        return out

    ppo = run(PPOTrainer, tiny_config(total_steps=4 * 64, num_minibatches=2, hidden=(16, 16)))
    sa0 = run(SAPPOTrainer, sa_config(kappa=0.0))
    sa = run(SAPPOTrainer, sa_config(kappa=10.0))
    assert torch.equal(ppo, sa0)
    assert not torch.equal(ppo, sa)


def test_lstm_regulariser_on_chunks():
    """The LSTM form (extra_policy_loss_seq): positive at eps > 0, differentiable to the LSTM's
    parameters, zero at eps = 0 (up to float32 rounding: the centre ``mean`` comes from the
    caller's forward of the whole chunks, the perturbed means from forwards of chunks cut to their
    real length), and independent of the padded slots after the last real step (bit for bit; see
    also tests/deep/test_sa_lstm.py)."""
    tr = ATLATrainer(ATLAConfig(env_id="Pendulum-v1", network="lstm", kappa=0.3,
                                sa_method="sgld", sa_sgld_steps=2, eps=EPS, hidden=(16,),
                                num_steps=64, total_steps=256, tensorboard=False))
    g = torch.Generator().manual_seed(0)
    M, C, D = 3, 8, tr.obs_dim
    x = torch.randn(M, C, D, generator=g)
    mask = torch.ones(M, C, dtype=torch.bool)
    mask[1, 5:] = False
    x[1, 5:] = 0.0
    x[1, 5] = 1.0  # PPO puts the successor observation in the first padded slot
    st = LSTMState(torch.zeros(1, M, 16), torch.zeros(1, M, 16))
    mean, _ = tr.policy_net(x, st)
    tr._sa_gen.manual_seed(1)
    reg = tr.sa_regularizer_seq(x, st, mean, mask, eps=EPS)
    assert reg.item() > 0
    reg.backward()
    assert float(tr.policy_net.lstm.weight_ih_l0.grad.abs().sum()) > 0
    x2 = x.clone()
    x2[1, 6:] = 5.0  # change padding only
    tr._sa_gen.manual_seed(1)
    reg2 = tr.sa_regularizer_seq(x2, st, tr.policy_net(x2, st)[0], mask, eps=EPS)
    assert reg2.item() == reg.item()
    # float32 forwards agree to ~1e-6 of the mean's size, so the deviation is below its square
    bound = mean.shape[-1] * (1e-6 * float(mean.detach().abs().max())) ** 2
    assert 0 <= tr.sa_regularizer_seq(x, st, mean, mask, eps=0.0).item() <= bound < 1e-6 * reg.item()
    tr.close()


def test_registry_presets_and_validation():
    from samdp.deep import resolve_config

    assert get_method("sa-ppo").load_trainer() is SAPPOTrainer
    c = resolve_config("Hopper-v5", "sa-ppo")
    assert (c.kappa, c.sa_method, c.attack_eps, c.reg_eps, c.sa_ramp_fraction) == (
        0.1, "convex", 0.075, 0.075, 0.75)
    assert resolve_config("Ant-v5", "sa-ppo").kappa == 0.003
    with pytest.raises(ValueError, match="MLP"):
        SAPPOConfig(env_id="Hopper-v5", network="lstm")
    with pytest.raises(ValueError, match="kappa"):
        SAPPOConfig(env_id="Hopper-v5", kappa=-1.0)
    with pytest.raises(ValueError, match="sa_method"):
        SAPPOConfig(env_id="Hopper-v5", sa_method="pgd")
    with pytest.raises(ValueError, match="eps"):
        SAPPOConfig(env_id="Pendulum-v1")
