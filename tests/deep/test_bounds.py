"""Soundness and exactness of the IBP / CROWN bounds (samdp.deep.methods.crown).

Soundness is checked by brute force: 1000 points of each ball (all or many corners, then uniform
points) pushed through the network must lie inside the bounds. In float64 the tolerance is 1e-9
(a failure is a wrong relaxation, not rounding); float32 gets a relative 1e-5.
"""

from __future__ import annotations

import itertools

import pytest

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402

from samdp.deep.methods.crown import (  # noqa: E402
    BOUND_METHODS,
    Bounds,
    _relu_relaxation,
    _tanh_relaxation,
    as_layers,
    box_bounds,
    compute_bounds,
    crown_bounds,
    interval_bounds,
    mlp_forward,
)

ACTS = {"tanh": nn.Tanh, "relu": nn.ReLU}


def random_mlp(seed: int, act: str, depth: int, d: int = 4, width: int = 8, k: int = 3,
               scale: float = 1.5, dtype=torch.float64) -> nn.Sequential:
    """``depth`` hidden layers; weights N(0, scale^2 / fan_in) so pre-activations are O(1)."""
    g = torch.Generator().manual_seed(seed)
    dims = [d] + [width] * depth + [k]
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        lin = nn.Linear(dims[i], dims[i + 1]).to(dtype)
        with torch.no_grad():
            lin.weight.copy_(torch.randn(lin.weight.shape, generator=g, dtype=dtype)
                             * scale / dims[i] ** 0.5)
            lin.bias.copy_(torch.randn(lin.bias.shape, generator=g, dtype=dtype))
        layers.append(lin)
        if i < len(dims) - 2:
            layers.append(ACTS[act]())
    return nn.Sequential(*layers)


def ball_points(x0: torch.Tensor, eps: torch.Tensor, n: int, seed: int) -> torch.Tensor:
    """(B, n, d) points of each ball: corners first (all if 2^d <= n / 2), then uniform."""
    g = torch.Generator().manual_seed(seed)
    B, d = x0.shape
    e = eps.expand(B, d) if eps.dim() == 2 else eps.reshape(-1, 1).expand(B, d)
    n_corner = min(2 ** d, n // 2)
    if 2 ** d <= n // 2:
        signs = torch.tensor(list(itertools.product([-1.0, 1.0], repeat=d)), dtype=x0.dtype)
    else:
        signs = torch.randint(0, 2, (n_corner, d), generator=g).to(x0.dtype) * 2 - 1
    u = torch.rand(B, n - n_corner, d, generator=g, dtype=x0.dtype) * 2 - 1
    unit = torch.cat([signs.expand(B, n_corner, d), u], dim=1)
    return x0[:, None, :] + unit * e[:, None, :]


def max_violation(b: Bounds, y: torch.Tensor) -> float:
    """Largest amount by which any y (B, n, k) leaves [lower, upper], relative to 1 + |y|."""
    v = torch.maximum(b.lower[:, None] - y, y - b.upper[:, None]) / (1 + y.abs())
    return float(v.detach().max())


@pytest.mark.parametrize("method", BOUND_METHODS)
@pytest.mark.parametrize("act", ["tanh", "relu"])
@pytest.mark.parametrize("depth", [1, 2, 3])
def test_bounds_contain_sampled_outputs(method, act, depth):
    for seed in range(3):
        net = random_mlp(seed * 10 + depth, act, depth)
        g = torch.Generator().manual_seed(seed)
        x0 = torch.randn(5, 4, generator=g, dtype=torch.float64)
        eps = torch.rand(5, generator=g, dtype=torch.float64) * 1.0  # up to wide balls
        b = compute_bounds(net, x0, eps, method=method)
        assert b.lower.shape == (5, 3)
        with torch.no_grad():
            y = net(ball_points(x0, eps, 1000, seed))
        assert max_violation(b, y) <= 1e-9
        assert bool((b.lower <= b.upper).all())


@pytest.mark.parametrize("method", BOUND_METHODS)
def test_bounds_sound_float32_and_eps_shapes(method):
    net = random_mlp(7, "tanh", 2, dtype=torch.float32, scale=3.0)
    g = torch.Generator().manual_seed(1)
    x0 = torch.randn(6, 4, generator=g)
    for eps in (0.3, torch.full((6,), 0.2), torch.rand(6, 4, generator=g) * 0.5,
                torch.tensor([[0.1, 0.0, 0.4, 0.2]])):
        e = torch.as_tensor(eps, dtype=torch.float32)
        b = compute_bounds(net, x0, e, method=method)
        with torch.no_grad():
            y = net(ball_points(x0, e if e.dim() else e.reshape(1, 1).expand(1, 4), 1000, 2))
        assert max_violation(b, y) <= 1e-5


def test_linear_layer_bound_is_exact():
    lin = nn.Linear(5, 3).double()
    x0 = torch.randn(4, 5, dtype=torch.float64)
    eps = torch.rand(4, 5, dtype=torch.float64)
    centre = x0 @ lin.weight.T + lin.bias
    radius = eps @ lin.weight.abs().T  # |W| eps
    for method in BOUND_METHODS:
        for net in (lin, nn.Sequential(lin), [lin], nn.Sequential(nn.Identity(), lin)):
            b = compute_bounds(net, x0, eps, method=method)
            torch.testing.assert_close(b.lower, centre - radius)
            torch.testing.assert_close(b.upper, centre + radius)
    # the bound is attained: the corner x0 + eps * sign(W_j) reaches the upper bound of output j
    corner = x0[:, None, :] + eps[:, None, :] * torch.sign(lin.weight)[None]
    torch.testing.assert_close(torch.einsum("bjd,jd->bj", corner, lin.weight) + lin.bias,
                               centre + radius)


def test_two_linear_layers_crown_exact_ibp_not():
    """CROWN composes consecutive linear maps exactly; IBP multiplies |W2||W1| and is looser."""
    l1, l2 = nn.Linear(3, 4).double(), nn.Linear(4, 2).double()
    net = nn.Sequential(l1, l2)
    x0, eps = torch.randn(2, 3, dtype=torch.float64), 0.1
    W = l2.weight @ l1.weight
    radius = eps * W.abs().sum(1)
    centre = net(x0)
    for method in ("crown-ibp", "crown"):
        b = compute_bounds(net, x0, eps, method=method)
        torch.testing.assert_close(b.upper, centre + radius)
        torch.testing.assert_close(b.lower, centre - radius)
    ibp = interval_bounds(net, x0, eps)
    assert bool((ibp.upper >= centre + radius - 1e-12).all())


@pytest.mark.parametrize("method", BOUND_METHODS)
def test_zero_eps_gives_the_output(method):
    net = random_mlp(3, "tanh", 3)
    x0 = torch.randn(4, 4, dtype=torch.float64)
    b = compute_bounds(net, x0, 0.0, method=method)
    y = net(x0)
    torch.testing.assert_close(b.lower, y)
    torch.testing.assert_close(b.upper, y)


def test_crown_tighter_than_ibp_on_policy_sized_net():
    """Fixed seed, 64-64 tanh, small eps: CROWN-IBP and CROWN much tighter than IBP on average.

    (Measured: bench/bounds_tightness.py; at eps 0.05 IBP widths are ~8x CROWN-IBP's and ~35x
    CROWN's on an orthogonally initialised 11-64-64-3 net.)
    """
    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(11, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(),
                        nn.Linear(64, 3))
    for m in net:
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight, gain=2 ** 0.5)
    x0 = torch.randn(64, 11)
    for eps in (0.01, 0.05):
        with torch.no_grad():
            w = {m: float(compute_bounds(net, x0, eps, method=m).width.mean()) for m in BOUND_METHODS}
        assert w["crown-ibp"] < w["ibp"]
        assert w["crown"] <= w["crown-ibp"]


def test_tanh_relaxation_lines_are_sound():
    """Direct check of the linear relaxation on a dense grid, for all sign cases and extremes."""
    g = torch.Generator().manual_seed(0)
    lo = torch.cat([torch.randn(2000, generator=g, dtype=torch.float64) * 3,
                    torch.tensor([-50.0, -45.0, -3.0, -1e-3, 0.0, 0.5, 2.0, -1.0, -1e-8],
                                 dtype=torch.float64)])
    width = torch.cat([torch.rand(2000, generator=g, dtype=torch.float64) ** 3 * 8,
                       torch.tensor([60.0, 1.0, 2.9, 2e-3, 1.0, 1e-9, 0.0, 1.0 + 40, 2e-8],
                                    dtype=torch.float64)])
    l, u = lo, lo + width
    r = _tanh_relaxation(l, u)
    t = torch.linspace(0, 1, 2001, dtype=torch.float64)
    z = l[:, None] + (u - l)[:, None] * t[None]
    f = torch.tanh(z)
    up = r.a_u[:, None] * z + r.c_u[:, None]
    low = r.a_l[:, None] * z + r.c_l[:, None]
    assert float((f - up).max()) <= 1e-12
    assert float((low - f).max()) <= 1e-12
    # and not vacuous: the upper line touches tanh somewhere on [l, u] within the grid spacing
    gap = (up - f).min(1).values
    assert float(gap.max()) < 0.05


def test_relu_relaxation_lines_are_sound():
    g = torch.Generator().manual_seed(0)
    l = torch.randn(3000, generator=g, dtype=torch.float64) * 2
    u = l + torch.rand(3000, generator=g, dtype=torch.float64) * 4
    r = _relu_relaxation(l, u)
    z = l[:, None] + (u - l)[:, None] * torch.linspace(0, 1, 501, dtype=torch.float64)[None]
    f = torch.relu(z)
    assert float((f - (r.a_u[:, None] * z + r.c_u[:, None])).max()) <= 1e-12
    assert float(((r.a_l[:, None] * z + r.c_l[:, None]) - f).max()) <= 1e-12


@pytest.mark.parametrize("method", BOUND_METHODS)
def test_bounds_are_differentiable(method):
    net = random_mlp(5, "tanh", 2, dtype=torch.float32)
    x0 = torch.randn(8, 4, requires_grad=True)
    b = compute_bounds(net, x0, 0.2, method=method)
    (b.upper - b.lower).sum().backward()
    grads = [p.grad for p in net.parameters()]
    assert all(gr is not None and bool(torch.isfinite(gr).all()) for gr in grads)
    assert any(float(gr.abs().sum()) > 0 for gr in grads)
    assert x0.grad is not None and bool(torch.isfinite(x0.grad).all())


def test_ibp_weight_mixes_bounds():
    net = random_mlp(2, "tanh", 2)
    x0 = torch.randn(3, 4, dtype=torch.float64)
    ibp = compute_bounds(net, x0, 0.3, method="ibp")
    cr = compute_bounds(net, x0, 0.3, method="crown-ibp")
    half = compute_bounds(net, x0, 0.3, method="crown-ibp", ibp_weight=0.5)
    torch.testing.assert_close(half.upper, 0.5 * (ibp.upper + cr.upper))
    torch.testing.assert_close(compute_bounds(net, x0, 0.3, ibp_weight=1.0).lower, ibp.lower)
    with pytest.raises(ValueError, match="mixing weight"):
        compute_bounds(net, x0, 0.3, ibp_weight=1.5)


def test_helpers_and_bounds_dataclass():
    net = random_mlp(4, "relu", 1)
    x0 = torch.randn(3, 4, dtype=torch.float64)
    a = crown_bounds(net, x0, 0.1)
    b = crown_bounds(net, x0, 0.1, intermediate="crown")
    i = a.intersect(interval_bounds(net, x0, 0.1))
    assert bool((i.width <= a.width + 1e-12).all())
    assert bool(a.contains(net(x0)).all()) and bool(b.contains(net(x0)).all())
    torch.testing.assert_close(a.center, 0.5 * (a.lower + a.upper))
    torch.testing.assert_close(mlp_forward(net, x0), net(x0))


def test_network_ending_in_activation_and_nested_sequential():
    inner = nn.Sequential(nn.Linear(3, 5), nn.Tanh())
    net = nn.Sequential(inner, nn.Sequential(nn.Linear(5, 2), nn.Tanh())).double()
    x0 = torch.randn(4, 3, dtype=torch.float64)
    assert len(as_layers(net)) == 4
    for method in BOUND_METHODS:
        b = compute_bounds(net, x0, 0.4, method=method)
        with torch.no_grad():
            y = net(ball_points(x0, torch.tensor(0.4, dtype=torch.float64).reshape(1, 1)
                                .expand(1, 3), 1000, 0))
        assert max_violation(b, y) <= 1e-9


class _Wrapper(nn.Module):
    """Policy-like module: MLP mean in ``mean_net``, and a forward that scales it."""

    def __init__(self, forward_scale: float = 1.0) -> None:
        super().__init__()
        self.mean_net = nn.Sequential(nn.Linear(4, 6), nn.Tanh(), nn.Linear(6, 2))
        self.forward_scale = forward_scale

    def forward(self, x):
        return self.forward_scale * self.mean_net(x)


def test_accepted_networks():
    from samdp.deep.engine.networks import MLPPolicyNet, MLPValueNet

    w = _Wrapper()
    x0 = torch.randn(3, 4)
    ref = compute_bounds(w.mean_net, x0, 0.1)
    for net in (list(w.mean_net), nn.ModuleList(w.mean_net)):
        torch.testing.assert_close(compute_bounds(net, x0, 0.1).upper, ref.upper)
    pol, val = MLPPolicyNet(4, 2), MLPValueNet(4)
    torch.testing.assert_close(compute_bounds(pol, x0, 0.1).upper,
                               compute_bounds(pol.mean_net, x0, 0.1).upper)
    torch.testing.assert_close(compute_bounds(val, x0, 0.1).upper,
                               compute_bounds(val.net, x0, 0.1).upper)


def test_other_modules_are_refused_not_searched():
    """A module's forward may compute more than the layers it holds (here 2x): never guessed."""
    for net in (_Wrapper(), _Wrapper(forward_scale=2.0)):
        with pytest.raises(TypeError, match="nn.Sequential"):
            compute_bounds(net, torch.randn(3, 4), 0.1)


def test_unsupported_layers_raise_type_error():
    for bad in (nn.Sequential(nn.Linear(3, 3), nn.Sigmoid(), nn.Linear(3, 1)),
                nn.Sequential(nn.Linear(3, 3), nn.Dropout(), nn.Linear(3, 1)),
                nn.LSTM(3, 3), nn.Sequential(nn.Tanh())):
        with pytest.raises(TypeError):
            compute_bounds(bad, torch.randn(2, 3), 0.1)
    with pytest.raises(TypeError):
        as_layers("not a network")


def test_bad_inputs_raise_value_error():
    net = nn.Sequential(nn.Linear(3, 2))
    with pytest.raises(ValueError, match="non-negative"):
        compute_bounds(net, torch.randn(2, 3), -0.1)
    with pytest.raises(ValueError, match=r"\(B, d\)"):
        compute_bounds(net, torch.randn(3), 0.1)
    with pytest.raises(ValueError, match="one radius per sample"):
        compute_bounds(net, torch.randn(2, 3), torch.ones(3))
    with pytest.raises(ValueError, match="does not match"):
        compute_bounds(net, torch.randn(2, 3), torch.ones(2, 4))
    with pytest.raises(ValueError, match="input dimension"):
        compute_bounds(net, torch.randn(2, 5), 0.1)
    with pytest.raises(ValueError, match="unknown bound method"):
        compute_bounds(net, torch.randn(2, 3), 0.1, method="lp")


def test_layers_without_bias_and_identity_between_linears():
    torch.manual_seed(3)
    net = nn.Sequential(nn.Linear(3, 6, bias=False), nn.ReLU(), nn.Linear(6, 5), nn.Identity(),
                        nn.Linear(5, 4, bias=False), nn.Tanh(), nn.Linear(4, 2)).double()
    x0 = torch.randn(4, 3, dtype=torch.float64)
    eps = torch.tensor(0.3, dtype=torch.float64).reshape(1, 1).expand(1, 3)
    with torch.no_grad():
        y = net(ball_points(x0, eps, 1000, 0))
    for method in BOUND_METHODS:
        assert max_violation(compute_bounds(net, x0, 0.3, method=method), y) <= 1e-9


def test_box_bounds_on_an_asymmetric_box_and_bad_boxes():
    net = random_mlp(11, "tanh", 2)
    g = torch.Generator().manual_seed(0)
    lo = torch.randn(3, 4, generator=g, dtype=torch.float64)
    hi = lo + torch.rand(3, 4, generator=g, dtype=torch.float64)
    pts = lo[:, None] + (hi - lo)[:, None] * torch.rand(3, 1000, 4, generator=g, dtype=torch.float64)
    with torch.no_grad():
        y = net(pts)
    for method in BOUND_METHODS:
        assert max_violation(box_bounds(net, Bounds(lo, hi), method=method), y) <= 1e-9
    with pytest.raises(ValueError, match="exceeds"):
        box_bounds(net, Bounds(hi, lo))
    with pytest.raises(ValueError, match=r"must both be \(B, d\)"):
        box_bounds(net, Bounds(lo, hi[:2]))
