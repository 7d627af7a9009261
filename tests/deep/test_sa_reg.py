"""The SA regulariser (samdp.deep.methods.sa_reg): the convex bound is an upper bound, SGLD a lower
estimate that beats random perturbations and stays in the ball, gradients flow, the eps ramp."""

from __future__ import annotations

import itertools

import pytest

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402

from samdp.deep.attacks.projection import project_linf  # noqa: E402
from samdp.deep.methods.crown import BOUND_METHODS  # noqa: E402
from samdp.deep.methods.sa_reg import (  # noqa: E402
    deviation,
    linear_ramp,
    sa_regularizer_convex,
    sa_regularizer_sgld,
    sgld_max_deviation,
)


def policy_mean(seed: int, act=nn.Tanh, d: int = 4, k: int = 2, width: int = 16,
                dtype=torch.float32) -> nn.Sequential:
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(d, width), act(), nn.Linear(width, width), act(),
                        nn.Linear(width, k)).to(dtype)
    for m in net:
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight, gain=2 ** 0.5)
    return net


def sampled_max(net, log_std, x0, eps, n=1000, seed=0):
    """Per-sample max of the objective over n points of each ball (all 2^d corners + uniform)."""
    B, d = x0.shape
    g = torch.Generator().manual_seed(seed)
    corners = torch.tensor(list(itertools.product([-1.0, 1.0], repeat=d)), dtype=x0.dtype)
    u = torch.rand(B, n - len(corners), d, generator=g, dtype=x0.dtype) * 2 - 1
    pts = x0[:, None] + eps * torch.cat([corners.expand(B, -1, -1), u], 1)
    with torch.no_grad():
        return deviation(net(pts), net(x0)[:, None], torch.exp(log_std)).max(1).values


@pytest.mark.parametrize("method", BOUND_METHODS)
@pytest.mark.parametrize("act", [nn.Tanh, nn.ReLU])
def test_convex_regulariser_upper_bounds_the_sampled_max(method, act):
    net = policy_mean(1, act, dtype=torch.float64)
    log_std = torch.tensor([0.0, -0.5], dtype=torch.float64)
    x0 = torch.randn(16, 4, dtype=torch.float64)
    for eps in (0.01, 0.1, 0.5):
        ub = sa_regularizer_convex(net, log_std, x0, eps, method=method, reduction="none")
        assert ub.shape == (16,)
        assert bool((ub >= sampled_max(net, log_std, x0, eps) - 1e-10).all())
    zero = sa_regularizer_convex(net, log_std, x0, 0.0, method=method)
    assert float(zero.detach()) == pytest.approx(0.0, abs=1e-12)


def test_sgld_sandwiched_between_random_points_and_convex_bound():
    """Default (small random start): SGLD beats the best of 8 random points of the ball on average
    and on >= 95% of states (it is a local search: not on every state, see sgld_max_deviation),
    and never exceeds the sound upper bound of the convex relaxation."""
    net = policy_mean(2)
    log_std = torch.zeros(2)
    x0 = torch.randn(256, 4, generator=torch.Generator().manual_seed(0))
    eps = 0.1
    res = sgld_max_deviation(net, log_std, x0, eps, steps=10,
                             generator=torch.Generator().manual_seed(3))
    rand = x0[:, None] + eps * (2 * torch.rand(256, 8, 4, generator=torch.Generator()
                                               .manual_seed(3)) - 1)
    with torch.no_grad():
        rand_val = deviation(net(rand), net(x0)[:, None], torch.ones(2))
    assert float(res.value.mean()) > 1.5 * float(rand_val.max(1).values.mean())
    assert float((res.value >= rand_val[:, 0]).float().mean()) >= 0.95
    ub = sa_regularizer_convex(net, log_std, x0, eps, method="crown", reduction="none")
    assert bool((res.value <= ub.detach() * (1 + 1e-4) + 1e-7).all())
    # the returned value is the objective at the returned point
    with torch.no_grad():
        torch.testing.assert_close(res.value, deviation(net(res.obs_adv), net(x0), torch.ones(2)))


@pytest.mark.parametrize("steps", [0, 1, 10])
def test_sgld_uniform_start_never_below_the_random_perturbation(steps):
    """init="uniform" starts at the random attack's draw (same generator seed) and keeps the best
    iterate, so it is never below the value at that random perturbation, on every state."""
    net = policy_mean(2)
    x0 = torch.randn(256, 4, generator=torch.Generator().manual_seed(0))
    eps = torch.rand(256, generator=torch.Generator().manual_seed(1)) * 0.3
    res = sgld_max_deviation(net, torch.zeros(2), x0, eps, steps=steps, init="uniform",
                             generator=torch.Generator().manual_seed(11))
    u = torch.rand(x0.shape, generator=torch.Generator().manual_seed(11))
    x_rand = x0 + eps[:, None] * (2 * u - 1)
    with torch.no_grad():
        v_rand = deviation(net(x_rand), net(x0), torch.ones(2))
    assert bool((res.value >= v_rand).all())
    assert bool(((res.obs_adv - x0).abs() <= eps[:, None] + 1e-6).all())


def test_sgld_reaches_the_exact_max_of_a_linear_one_output_policy():
    """mu(s) = w.s + b, one action: max over the ball is (|w|.eps / sigma)^2 at a corner, and the
    convex bound is exact there (a linear layer's bound is exact)."""
    lin = nn.Linear(5, 1).double()
    log_std = torch.tensor([0.3], dtype=torch.float64)
    x0 = torch.randn(6, 5, dtype=torch.float64)
    eps = 0.2
    exact = (eps * lin.weight.abs().sum() / torch.exp(log_std)) ** 2
    res = sgld_max_deviation(lin, log_std, x0, eps, steps=20, step_size=eps / 10,
                             generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(res.value, exact.expand(6).detach())
    conv = sa_regularizer_convex(lin, log_std, x0, eps, reduction="none")
    torch.testing.assert_close(conv.detach(), exact.expand(6).detach())


@pytest.mark.parametrize("eps", [0.05, "per-sample", "per-dim"])
def test_sgld_stays_in_the_ball(eps):
    net = policy_mean(3)
    x0 = torch.randn(10, 4) * 3
    e = {"per-sample": torch.linspace(0.0, 0.3, 10), "per-dim": torch.tensor([[0.1, 0.0, 0.2,
                                                                               0.05]])}.get(eps, eps)
    # a step larger than the ball forces the projection to act
    for step_size in (None, 0.5):
        res = sgld_max_deviation(net, torch.zeros(2), x0, e, steps=7, step_size=step_size,
                                 generator=torch.Generator().manual_seed(1))
        radius = torch.as_tensor(e).reshape(-1, 1) if eps == "per-sample" else torch.as_tensor(e)
        assert bool(((res.obs_adv - x0).abs() <= radius + 1e-6).all())


def test_sgld_best_iterate_never_below_its_start_and_is_deterministic():
    net = policy_mean(4)
    x0 = torch.randn(20, 4)
    a = sgld_max_deviation(net, torch.zeros(2), x0, 0.1, steps=0,
                           generator=torch.Generator().manual_seed(5))
    b = sgld_max_deviation(net, torch.zeros(2), x0, 0.1, steps=10,
                           generator=torch.Generator().manual_seed(5))
    c = sgld_max_deviation(net, torch.zeros(2), x0, 0.1, steps=10,
                           generator=torch.Generator().manual_seed(5))
    assert bool((b.value >= a.value).all())
    torch.testing.assert_close(b.obs_adv, c.obs_adv)


@pytest.mark.parametrize("kind", ["convex", "sgld"])
def test_gradients_flow_to_the_policy(kind):
    net = policy_mean(5)
    log_std = nn.Parameter(torch.full((2,), -0.3))
    x0 = torch.randn(16, 4)
    if kind == "convex":
        loss = sa_regularizer_convex(net, log_std, x0, 0.1)
    else:
        loss = sa_regularizer_sgld(net, log_std, x0, 0.1, steps=3)
    loss.backward()
    grads = [p.grad for p in net.parameters()] + [log_std.grad]
    assert all(g is not None and bool(torch.isfinite(g).all()) for g in grads)
    weights = [m.weight.grad for m in net if isinstance(m, nn.Linear)]
    assert all(float(g.abs().sum()) > 0 for g in weights)
    # a larger std shrinks the objective: d loss / d log_std < 0
    assert bool((log_std.grad < 0).all())


def test_detach_options_and_log_std_from_module():
    from samdp.deep.engine.networks import MLPPolicyNet

    torch.manual_seed(6)
    pol = MLPPolicyNet(4, 2, (16, 16))
    x0 = torch.randn(8, 4)
    sa_regularizer_convex(pol, None, x0, 0.1, detach_std=True).backward()
    assert pol.log_std.grad is None
    r1 = sa_regularizer_sgld(pol, None, x0, 0.1, generator=torch.Generator().manual_seed(0))
    r2 = sa_regularizer_sgld(pol.mean_net, pol.log_std, x0, 0.1,
                             generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(r1, r2)
    # detaching mu(s) changes the gradient, not the value
    v1 = sa_regularizer_convex(pol, None, x0, 0.1)
    v2 = sa_regularizer_convex(pol, None, x0, 0.1, detach_center=True)
    torch.testing.assert_close(v1, v2)


def test_sgld_leaves_parameter_grads_untouched():
    net = policy_mean(7)
    for p in net.parameters():
        p.grad = torch.ones_like(p)
    sgld_max_deviation(net, torch.zeros(2), torch.randn(5, 4), 0.1, steps=4)
    assert all(bool((p.grad == 1).all()) for p in net.parameters())


def test_sgld_accepts_a_callable_on_sequences():
    """An LSTM-style mean over (B, T, d) through a closure; value per (B, T)."""
    net = policy_mean(8)
    x = torch.randn(3, 5, 4)
    v = sa_regularizer_sgld(lambda o: net(o), torch.zeros(2), x, 0.1, steps=2, reduction="none")
    assert v.shape == (3, 5)
    assert bool((v >= 0).all())


def test_linear_ramp():
    assert linear_ramp(0, 976, 0.075) == 0.0
    assert linear_ramp(0.75 * 976, 976, 0.075) == pytest.approx(0.075)
    assert linear_ramp(976, 976, 0.075) == pytest.approx(0.075)
    assert linear_ramp(0.375 * 976, 976, 0.075) == pytest.approx(0.0375)
    assert linear_ramp(50, 100, 1.0, fraction=1.0) == pytest.approx(0.5)
    for bad in (dict(step=-1, total=10, final=1.0), dict(step=1, total=0, final=1.0),
                dict(step=1, total=10, final=1.0, fraction=0.0)):
        with pytest.raises(ValueError):
            linear_ramp(**bad)


def test_project_linf():
    import numpy as np

    x = np.zeros((2, 3), dtype=np.float32)
    xh = np.array([[1.0, -1.0, 0.05], [0.2, -0.3, 0.0]], dtype=np.float32)
    p = project_linf(xh, x, 0.1)
    assert p.dtype == np.float32 and np.abs(p).max() <= 0.1 + 1e-7
    np.testing.assert_allclose(p[0], [0.1, -0.1, 0.05])
    pt = project_linf(torch.from_numpy(xh), torch.from_numpy(x), torch.tensor([[0.1], [0.25]]))
    torch.testing.assert_close(pt[1], torch.tensor([0.2, -0.25, 0.0]))
    torch.testing.assert_close(project_linf(pt, torch.from_numpy(x), torch.tensor([[0.1], [0.25]])),
                               pt)
    with pytest.raises(ValueError):
        project_linf(xh, x, -0.1)
    with pytest.raises(ValueError):
        project_linf(xh[:1], x, 0.1)


def test_bad_sgld_inputs():
    net = policy_mean(9)
    with pytest.raises(ValueError):
        sgld_max_deviation(net, torch.zeros(2), torch.randn(2, 4), -0.1)
    with pytest.raises(ValueError):
        sgld_max_deviation(net, torch.zeros(2), torch.randn(2, 4), 0.1, steps=-1)
    with pytest.raises(ValueError):
        sgld_max_deviation(lambda o: net(o), None, torch.randn(2, 4), 0.1)  # no log_std
    with pytest.raises(ValueError):
        sa_regularizer_convex(net, torch.zeros(2), torch.randn(2, 4), 0.1, reduction="sum")


def test_sgld_sequence_mode_is_consistent_for_a_recurrent_mean():
    """With a mean that mixes time steps (cumulative sum over T, a stand-in for an LSTM), the
    per-sequence best iterate reproduces its recorded value when re-evaluated."""
    net = policy_mean(10)

    def recurrent_mean(o):  # (B, T, d) -> (B, T, k): each step sees the running mean so far
        steps = torch.arange(1, o.shape[1] + 1, dtype=o.dtype).reshape(1, -1, 1)
        return net(torch.cumsum(o, 1) / steps)

    x = torch.randn(6, 5, 4)
    res = sgld_max_deviation(recurrent_mean, torch.zeros(2), x, 0.2, steps=6,
                             best_per="sequence", generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        again = deviation(recurrent_mean(res.obs_adv), recurrent_mean(x), torch.ones(2))
    torch.testing.assert_close(res.value, again)
    start = sgld_max_deviation(recurrent_mean, torch.zeros(2), x, 0.2, steps=0,
                               generator=torch.Generator().manual_seed(0))
    assert bool((res.value.sum(1) >= start.value.sum(1)).all())


def test_sgld_mask_equals_the_real_observations_alone():
    """A masked-out observation is not a state: SGLD on a padded batch with ``mask`` gives, on the
    real observations, what SGLD on those observations alone gives (same draws: (R, d) in
    row-major order), leaves the others unperturbed with value 0, and the regulariser is the mean
    over the real ones."""
    net = policy_mean(11)
    log_std = torch.tensor([0.2, -0.3])
    g = torch.Generator().manual_seed(4)
    x = torch.randn(5, 3, 4, generator=g)
    mask = torch.rand(5, 3, generator=g) < 0.6
    assert 0 < int(mask.sum()) < mask.numel()
    kw = dict(steps=4, keep_best=True)
    res = sgld_max_deviation(net, log_std, x, 0.2, mask=mask,
                             generator=torch.Generator().manual_seed(9), **kw)
    alone = sgld_max_deviation(net, log_std, x[mask], 0.2,
                               generator=torch.Generator().manual_seed(9), **kw)
    assert torch.equal(res.obs_adv[mask], alone.obs_adv)
    assert torch.equal(res.value[mask], alone.value)
    assert torch.equal(res.obs_adv[~mask], x[~mask]) and (res.value[~mask] == 0).all()
    reg = sa_regularizer_sgld(net, log_std, x, 0.2, mask=mask,
                              generator=torch.Generator().manual_seed(9), **kw)
    reg_alone = sa_regularizer_sgld(net, log_std, x[mask], 0.2,
                                    generator=torch.Generator().manual_seed(9), **kw)
    torch.testing.assert_close(reg, reg_alone, rtol=1e-6, atol=0)  # float32 sum order
    per = sa_regularizer_sgld(net, log_std, x, 0.2, mask=mask, reduction="none",
                              generator=torch.Generator().manual_seed(9), **kw)
    assert per.shape == mask.shape and (per[~mask] == 0).all()
    with pytest.raises(ValueError, match="mask"):
        sgld_max_deviation(net, log_std, x, 0.2, mask=mask.float())
